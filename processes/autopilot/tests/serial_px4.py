#!/usr/bin/env python3
"""A PX4 on a serial line, written with pymavlink: it opens a pseudo-terminal, prints the
device path of its far end (what the link opens as `serial:PATH:BAUD`, as a companion
computer opens /dev/ttyTHS1), then sends HEARTBEAT at 1 Hz and LOCAL_POSITION_NED + ATTITUDE
at 30 Hz over it and counts the setpoints that come back. After --duration seconds it prints
one JSON report and exits.
"""
import argparse
import json
import os
import pty
import select
import time
import tty

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402


class Master:
    def __init__(self, fd):
        self.fd = fd

    def write(self, buf):
        os.write(self.fd, buf)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=5.0)
    args = ap.parse_args()
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    print(os.ttyname(slave), flush=True)
    m = mavlink2
    mav = m.MAVLink(Master(master), srcSystem=1, srcComponent=1)
    report = {"setpoints": 0, "heartbeats_from_link": 0, "bad": 0}
    start = time.monotonic()
    next_hb = next_pos = 0.0
    while time.monotonic() - start < args.duration:
        now = time.monotonic()
        boot_ms = int((now - start) * 1000)
        if now >= next_hb:
            next_hb = now + 1.0
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
            mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, 3 << 16, m.MAV_STATE_ACTIVE)
        if now >= next_pos:
            next_pos = now + 1 / 30
            mav.local_position_ned_send(boot_ms, 3.0, 4.0, -10.0, 0, 0, 0)
            mav.attitude_send(boot_ms, 0, 0, 0.5, 0, 0, 0)
        ready, _, _ = select.select([master], [], [], 0.005)
        if ready:
            try:
                data = os.read(master, 4096)
            except OSError:
                continue
            try:
                msgs = mav.parse_buffer(data) or []
            except Exception:
                report["bad"] += 1
                msgs = []
            for msg in msgs:
                kind = msg.get_type()
                if kind == "SET_POSITION_TARGET_LOCAL_NED":
                    report["setpoints"] += 1
                elif kind == "HEARTBEAT":
                    report["heartbeats_from_link"] += 1
    print(json.dumps(report), flush=True)
    os.close(slave)


if __name__ == "__main__":
    main()
