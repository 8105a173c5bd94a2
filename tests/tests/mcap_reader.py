"""An independent reader of a CinePilot MCAP recording (the `mcap` package from PyPI), for
tests/tests/recording.rs: prints one JSON object describing every channel.

Usage: python3 mcap_reader.py FILE.mcap

Per channel: message count, schema name and encoding, message encoding, how many log times
stepped back (must be 0), and for the raw JSON channels the (publisher, seq) gaps and the largest first seq of a publisher (a publisher
is the `process` of a stats message, else the topic: one publisher each). Camera images are
decoded with OpenCV (cv2); the count of those that do not decode is reported.
"""

import collections
import json
import sys

import cv2
import numpy as np
from mcap.reader import make_reader


def main(path):
    channels = {}
    last_log = {}
    seqs = collections.defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            c = channels.setdefault(
                channel.topic,
                {
                    "count": 0,
                    "schema": schema.name if schema else None,
                    "schema_encoding": schema.encoding if schema else None,
                    "schema_bytes": len(schema.data) if schema else 0,
                    "encoding": channel.message_encoding,
                    "log_time_back": 0,
                    "not_decoded": 0,
                    "bytes": 0,
                },
            )
            c["count"] += 1
            c["bytes"] += len(message.data)
            if channel.topic in last_log and message.log_time < last_log[channel.topic]:
                c["log_time_back"] += 1
            last_log[channel.topic] = message.log_time
            if channel.message_encoding == "json":
                m = json.loads(message.data)
                publisher = m.get("process", channel.topic)
                seqs[(channel.topic, publisher)].append(m["seq"])
            if channel.topic == "/camera/image":
                image = cv2.imdecode(np.frombuffer(image_data(message.data), np.uint8), cv2.IMREAD_COLOR)
                if image is None or image.size == 0:
                    c["not_decoded"] += 1
                else:
                    c["image_shape"] = list(image.shape)
    for (topic, _publisher), s in seqs.items():
        s.sort()
        gaps = sum(b - a - 1 for a, b in zip(s, s[1:]) if b > a + 1)
        channels[topic]["seq_gaps"] = channels[topic].get("seq_gaps", 0) + gaps
        channels[topic]["first_seq"] = max(channels[topic].get("first_seq", 0), s[0])
    out = {
        "channels": channels,
        "summary_channels": len(summary.channels) if summary else None,
    }
    print(json.dumps(out))


def image_data(proto):
    """The `data` field (number 2, bytes) of a foxglove.CompressedImage protobuf message."""
    i = 0
    while i < len(proto):
        key, i = varint(proto, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            _, i = varint(proto, i)
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            n, i = varint(proto, i)
            if field == 2:
                return proto[i : i + n]
            i += n
        else:
            raise ValueError(f"wire type {wire}")
    return b""


def varint(b, i):
    v, shift = 0, 0
    while True:
        x = b[i]
        i += 1
        v |= (x & 0x7F) << shift
        shift += 7
        if x < 0x80:
            return v, i


if __name__ == "__main__":
    main(sys.argv[1])
