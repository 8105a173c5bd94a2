#!/usr/bin/env python3
"""A ground station nobody here wrote (pymavlink) listening where the autopilot link forwards
the flight controller's stream (`gcs = "udpout:..."`): counts what arrives per message type
and source for --seconds after the first message, and prints one JSON line with the rates.
With --follow-me LAT,LON it is also QGroundControl's Follow Me: FOLLOW_TARGET at 5 Hz from
system 255, sent back to where the stream comes from, as QGroundControl answers its link."""
import argparse
import json
import os
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--follow-me", default=None)
    a = ap.parse_args()
    follow = tuple(float(v) for v in a.follow_me.split(",")) if a.follow_me else None
    next_follow = 0.0
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{a.port}", source_system=255)
    seen = {}
    first = None
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline:
        now = time.monotonic()
        if follow and first and now >= next_follow:
            next_follow = now + 0.2
            t_ms = int(now * 1000)
            # est_capabilities 1: the position is valid; position_cov: 3 m horizontal, 5 m vertical.
            gcs.mav.follow_target_send(t_ms, 1, int(follow[0] * 1e7), int(follow[1] * 1e7), 500.0,
                                       [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                                       [0.0, 0.0, 0.0], [3.0, 5.0, 0.0], 0)
        msg = gcs.recv_match(blocking=True, timeout=0.05)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        now = time.monotonic()
        first = first or now
        if now - first > a.seconds:
            break
        key = f"{msg.get_type()}@{msg.get_srcSystem()}.{msg.get_srcComponent()}"
        seen.setdefault(key, []).append(now)
    span = a.seconds
    print(json.dumps({
        "counts": {k: len(v) for k, v in seen.items()},
        "rates_hz": {k: len(v) / span for k, v in seen.items()},
        "first_after_s": None if first is None else round(first - (deadline - a.timeout), 3),
    }))


if __name__ == "__main__":
    main()
