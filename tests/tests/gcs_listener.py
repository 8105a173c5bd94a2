#!/usr/bin/env python3
"""A ground station nobody here wrote (pymavlink) listening where the autopilot link forwards
the flight controller's stream (`gcs = "udpout:..."`): counts what arrives per message type
and source for --seconds after the first message, and prints one JSON line with the rates."""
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
    a = ap.parse_args()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{a.port}", source_system=255)
    seen = {}
    first = None
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline:
        msg = gcs.recv_match(blocking=True, timeout=0.2)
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
