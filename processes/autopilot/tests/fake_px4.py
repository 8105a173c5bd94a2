#!/usr/bin/env python3
"""A fake PX4 vehicle written with pymavlink, as an independent peer for the autopilot link.

It sends what PX4 sends to an offboard computer (HEARTBEAT as MAV_AUTOPILOT_PX4, armed, in
POSCTL; LOCAL_POSITION_NED at a fixed position; ATTITUDE; EXTENDED_SYS_STATE), answers
DO_SET_MODE (the first request TEMPORARILY_REJECTED, then ACCEPTED and switches to OFFBOARD),
triggers one failsafe (OFFBOARD -> AUTO.LOITER) 2 s after entering OFFBOARD, accepts the
gimbal manager claim, and records everything the link sends. After `--duration` seconds from
the first setpoint it prints one JSON report on stdout and exits.

Run with MAVLINK20=1 (the link speaks MAVLink 2). Times are time.monotonic() (CLOCK_MONOTONIC),
the clock of the Rust test.
"""
import argparse
import json
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

POSCTL = 3 << 16
OFFBOARD = 6 << 16
LOITER = (4 << 16) | (3 << 24)
# Position NED reported by the vehicle (never moves: a hold must land exactly here).
POS_NED = (3.0, 4.0, -10.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the link listens on")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--timeout", type=float, default=20.0, help="give up without setpoints")
    ap.add_argument("--no-attitude", action="store_true",
                    help="never send ATTITUDE (a flight controller without an attitude stream)")
    args = ap.parse_args()

    mav = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{args.port}", source_system=1, source_component=1, dialect="common"
    )
    m = mavutil.mavlink
    boot = time.monotonic()
    custom_mode = POSCTL
    report = {
        "heartbeats_from_link": [],
        "setpoints": [],
        "mode_requests": [],
        "acks_sent": [],
        "offboard_entered_t": None,
        "failsafe_t": None,
        "gimbal_configure": [],
        "gimbal_rates": [],
        "foreign": 0,
    }
    next_hb = next_pos = 0.0
    first_sp = None

    def now():
        return time.monotonic()

    def boot_ms():
        return int((now() - boot) * 1000) & 0xFFFFFFFF

    def send_heartbeat():
        base = (m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
                | m.MAV_MODE_FLAG_STABILIZE_ENABLED)
        mav.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, custom_mode,
                               m.MAV_STATE_ACTIVE)

    def ack(command, result):
        mav.mav.command_ack_send(command, result)
        report["acks_sent"].append({"t": now(), "command": command, "result": result})

    start = now()
    while True:
        t = now()
        if first_sp is None and t - start > args.timeout:
            break
        if first_sp is not None and t - first_sp > args.duration:
            break
        if t >= next_hb:
            next_hb = t + 1.0
            send_heartbeat()
            mav.mav.extended_sys_state_send(m.MAV_VTOL_STATE_UNDEFINED,
                                            m.MAV_LANDED_STATE_IN_AIR)
        if t >= next_pos:
            next_pos = t + 0.05
            mav.mav.local_position_ned_send(boot_ms(), *POS_NED, 0.0, 0.0, 0.0)
            if not args.no_attitude:
                mav.mav.attitude_send(boot_ms(), 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
        entered = report["offboard_entered_t"]
        if custom_mode == OFFBOARD and entered and report["failsafe_t"] is None and t - entered > 2.0:
            custom_mode = LOITER
            report["failsafe_t"] = t
            send_heartbeat()

        msg = mav.recv_match(blocking=True, timeout=0.002)
        if msg is None:
            continue
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 191:
            report["foreign"] += 1
            continue
        kind = msg.get_type()
        t = now()
        if kind == "HEARTBEAT":
            report["heartbeats_from_link"].append(
                {"t": t, "type": msg.type, "autopilot": msg.autopilot})
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if first_sp is None:
                first_sp = t
            report["setpoints"].append({
                "t": t, "ms": msg.time_boot_ms, "x": msg.x, "y": msg.y, "z": msg.z, "vx": msg.vx, "vy": msg.vy,
                "vz": msg.vz, "yaw": msg.yaw, "mask": msg.type_mask,
                "frame": msg.coordinate_frame, "target": [msg.target_system, msg.target_component],
            })
        elif kind == "COMMAND_LONG" and msg.command == m.MAV_CMD_DO_SET_MODE:
            # The link sends a request right after a setpoint, in order on one socket: the
            # setpoint's time_boot_ms dates the request on the link's clock.
            link_ms = report["setpoints"][-1]["ms"] if report["setpoints"] else None
            report["mode_requests"].append({
                "t": t, "link_ms": link_ms, "param1": msg.param1, "param2": msg.param2, "param3": msg.param3,
                "confirmation": msg.confirmation})
            if len(report["mode_requests"]) == 1:
                ack(msg.command, m.MAV_RESULT_TEMPORARILY_REJECTED)
            elif int(msg.param2) == 6:
                ack(msg.command, m.MAV_RESULT_ACCEPTED)
                custom_mode = OFFBOARD
                if report["offboard_entered_t"] is None:
                    report["offboard_entered_t"] = t
                send_heartbeat()
            else:
                ack(msg.command, m.MAV_RESULT_UNSUPPORTED)
        elif kind == "COMMAND_LONG" and msg.command == m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE:
            report["gimbal_configure"].append(
                {"t": t, "sysid": msg.param1, "compid": msg.param2, "device": msg.param7})
            ack(msg.command, m.MAV_RESULT_ACCEPTED)
        elif kind == "GIMBAL_MANAGER_SET_PITCHYAW":
            report["gimbal_rates"].append({
                "t": t, "pitch": None if msg.pitch != msg.pitch else msg.pitch,
                "yaw": None if msg.yaw != msg.yaw else msg.yaw,
                "pitch_rate": msg.pitch_rate, "yaw_rate": msg.yaw_rate, "flags": msg.flags})

    # Rates and delays on the link's clock (time_boot_ms): this process's own receive times
    # include its scheduling stalls on a busy machine. The arrival rate is reported beside.
    sps = report["setpoints"]
    if len(sps) >= 2:
        span_s = (sps[-1]["ms"] - sps[0]["ms"]) / 1000.0
        report["setpoint_rate_hz"] = (len(sps) - 1) / span_s
        report["setpoint_max_gap_s"] = max(b["ms"] - a["ms"] for a, b in zip(sps, sps[1:])) / 1000.0
        report["setpoint_arrival_rate_hz"] = (len(sps) - 1) / (sps[-1]["t"] - sps[0]["t"])
    else:
        report["setpoint_rate_hz"] = 0.0
        report["setpoint_max_gap_s"] = None
    if report["mode_requests"] and sps:
        first = report["mode_requests"][0]["link_ms"]
        report["first_mode_request_after_first_setpoint_s"] = (first - sps[0]["ms"]) / 1000.0
    report["vehicle_position_ned"] = POS_NED
    # FAKE_PX4_DUMP=FILE keeps a copy of the report (setpoint arrival times for jitter figures).
    if os.environ.get("FAKE_PX4_DUMP"):
        json.dump(report, open(os.environ["FAKE_PX4_DUMP"], "w"))
    json.dump(report, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
