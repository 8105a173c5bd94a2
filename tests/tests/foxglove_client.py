"""A Foxglove WebSocket client (protocol foxglove.sdk.v1 / foxglove.websocket.v1, with the `websockets` package
from PyPI), for tests/tests/recording.rs: connects to the bridge, subscribes to the channels
named, counts the messages they bring within the time given, then advertises `shot_request` and
publishes the JSON given (and one that is not a valid request). Prints one JSON object.

Usage: python3 foxglove_client.py URL SECONDS REQUEST_JSON TOPIC...
"""

import json
import struct
import sys
import time

from websockets.sync.client import connect


def main(url, seconds, request, topics):
    out = {"advertised": [], "received": {t: 0 for t in topics}, "server": None}
    # The foxglove crate's server speaks foxglove.sdk.v1, the successor of foxglove.websocket.v1
    # (the same messages); a client offers both, as the Foxglove app does.
    with connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=10) as ws:
        sub_topic = {}
        subscribed = set()
        end = time.monotonic() + seconds
        next_sub = 1
        while time.monotonic() < end and not all(out["received"].values()):
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                m = json.loads(frame)
                if m["op"] == "serverInfo":
                    out["server"] = {"name": m["name"], "capabilities": m["capabilities"]}
                elif m["op"] == "advertise":
                    subs = []
                    for ch in m["channels"]:
                        out["advertised"].append(ch["topic"])
                        if ch["topic"] in topics and ch["topic"] not in subscribed:
                            subscribed.add(ch["topic"])
                            sub_topic[next_sub] = ch["topic"]
                            subs.append({"id": next_sub, "channelId": ch["id"]})
                            next_sub += 1
                    if subs:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame and frame[0] == 0x01:
                sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
                topic = sub_topic.get(sub_id)
                if topic:
                    out["received"][topic] += 1
        ws.send(json.dumps({"op": "advertise", "channels": [{
            "id": 7, "topic": "shot_request", "encoding": "json",
            "schemaName": "cinepilot.shot_request"}]}))
        for payload in [b"{\"shot\": \"not a shot\"}", request.encode()]:
            ws.send(b"\x01" + struct.pack("<I", 7) + payload)
        # Let the server read them before the socket closes.
        time.sleep(0.5)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4:])
