#!/usr/bin/env python3
"""A hostile process on the same machine as a `cinepilot sim` flight, written with pymavlink:
it sends to the autopilot link's UDP port, from its own ports, everything an attacker on the
network could:

- garbage datagrams (random bytes);
- HEARTBEATs claiming to be the flight controller (system 1, component 1), to steal the lock
  and with it where the setpoints go;
- LOCAL_POSITION_NED as the flight controller, stamped 5 s ahead and 15 m higher (to lock the
  real telemetry out and make the drone descend);
- actor fixes (GLOBAL_POSITION_INT and FOLLOW_TARGET as system 42) of a phantom actor 35 m
  away: unsigned, signed with a wrong key, and as MAVLink 1.

It runs for --duration seconds at --rate datagrams/s and prints what it sent as JSON.
"""
import argparse
import json
import os
import random
import socket
import sys
import time

# The peers' shared encoder lives beside the autopilot link's own tests.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../processes/autopilot/tests"))
from mav_peer import endpoint, mavlink2  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--rate", type=float, default=2000.0)
    ap.add_argument("--lat", type=float, default=47.397742)
    ap.add_argument("--lon", type=float, default=8.545594)
    ap.add_argument("--alt", type=float, default=488.0)
    args = ap.parse_args()
    link = ("127.0.0.1", args.port)
    socks = []
    for _ in range(4):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    fc = endpoint(1, 1)
    forged_fc = endpoint(1, 1, os.urandom(32))
    actor = endpoint(42, 220)
    forged_actor = endpoint(42, 220, os.urandom(32))
    m = mavlink2
    phantom_lat = int((args.lat + 35.0 / 111_320.0) * 1e7)
    lon = int(args.lon * 1e7)
    start = time.monotonic()

    def boot_ms(ahead_s=0.0):
        return int((time.monotonic() - start + 30.0 + ahead_s) * 1000)

    def frames():
        yield "heartbeat", m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, m.MAV_STATE_ACTIVE, 3
        ).pack(random.choice([fc, forged_fc]))
        yield "spoofed_position", m.MAVLink_local_position_ned_message(
            boot_ms(5.0), 0.0, 0.0, -15.0, 0, 0, 0
        ).pack(random.choice([fc, forged_fc]))
        fix = m.MAVLink_global_position_int_message(
            boot_ms(), phantom_lat, lon, int(args.alt * 1000), 0, 0, 0, 0, 0
        )
        yield "phantom_fix", fix.pack(random.choice([actor, forged_actor]))
        yield "phantom_fix_v1", fix.pack(actor, force_mavlink1=True)
        yield "phantom_follow_target", m.MAVLink_follow_target_message(
            boot_ms(), 1, phantom_lat, lon, args.alt, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0],
            [0, 0, 0], [0, 0, 0], 0
        ).pack(random.choice([actor, forged_actor]))
        for _ in range(5):
            yield "garbage", random.randbytes(random.randint(1, 280))

    sent = {}
    n = 0
    next_t = time.monotonic()
    while time.monotonic() - start < args.duration:
        for kind, buf in frames():
            next_t += 1.0 / args.rate
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            try:
                socks[n % len(socks)].sendto(bytes(buf), link)
                sent[kind] = sent.get(kind, 0) + 1
            except (BlockingIOError, ConnectionRefusedError):
                pass
            n += 1
    print(json.dumps(sent))


if __name__ == "__main__":
    main()
