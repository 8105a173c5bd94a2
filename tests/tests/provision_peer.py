#!/usr/bin/env python3
"""A flight controller that takes a signing key, written with pymavlink: it listens on UDP
--port, answers every datagram's sender with an unsigned HEARTBEAT at 2 Hz until a
SETUP_SIGNING for system 1 / component 1 arrives, then signs every HEARTBEAT with the key it
was given (as PX4 does once provisioned). Prints the key it took (hex) and exits after
--duration seconds.
"""
import argparse
import os
import socket
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../processes/autopilot/tests"))
from mav_peer import endpoint, mavlink2, pack  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, default=6.0)
    args = ap.parse_args()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", args.port))
    s.settimeout(0.05)
    fc = endpoint(1, 1)
    m = mavlink2
    peer = None
    key = None
    next_hb = 0.0
    start = time.monotonic()
    while time.monotonic() - start < args.duration:
        try:
            data, peer = s.recvfrom(4096)
            for msg in fc.parse_buffer(data) or []:
                if msg.get_type() == "SETUP_SIGNING" and (msg.target_system, msg.target_component) == (1, 1):
                    if key is None:
                        key = bytes(msg.secret_key)
                        fc = endpoint(1, 1, key)
        except socket.timeout:
            pass
        if peer and time.monotonic() >= next_hb:
            next_hb = time.monotonic() + 0.5
            hb = m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, m.MAV_STATE_STANDBY, 3)
            s.sendto(pack(fc, hb), peer)
    print(key.hex() if key else "none", flush=True)


if __name__ == "__main__":
    main()
