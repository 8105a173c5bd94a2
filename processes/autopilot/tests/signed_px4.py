#!/usr/bin/env python3
"""A signed PX4 and a signed actor GPS module written with pymavlink, plus an attacker on
other ports of the same machine: the independent peers of the link's security test.

pymavlink signs what the flight controller and the actor's module send, and checks what the
link sends (a frame with a bad or missing signature is refused and counted, as PX4 does once a
key is provisioned), so the setpoints counted here are only ones that our signing got right.

Timeline, seconds from the first HEARTBEAT:
  0..       flight controller (its own socket): HEARTBEAT 1 Hz (armed, POSCTL until the link
            asks for OFFBOARD), LOCAL_POSITION_NED + ATTITUDE 30 Hz at a fixed position.
            Actor module (another socket, another port): signed GLOBAL_POSITION_INT at 5 Hz.
  2..3      attacker (a third socket): phantom actor fixes 35 m away, each N times: signed
            with a wrong key, unsigned, MAVLink 1; and N replays of a captured real fix.
  4..5      spoofed LOCAL_POSITION_NED stamped 5 s ahead, 15 m up: unsigned from the attacker,
            signed with a wrong key from the attacker, and unsigned from the flight
            controller's own socket.
  6..11     garbage flood from the attacker: --flood-rate datagrams/s of random bytes and of
            well-formed unsigned frames claiming the flight controller's ids.
  --duration  the JSON report on stdout, and exit.

Times are time.monotonic() (CLOCK_MONOTONIC), the clock of the Rust test.
"""
import argparse
import json
import random
import socket
import time

from mav_peer import endpoint, mavlink2, pack

POSCTL = 3 << 16
OFFBOARD = 6 << 16
POS_NED = (3.0, 4.0, -10.0)
ACTOR = (47.3977420, 8.5455940, 488.5)
PHANTOM = (47.3980570, 8.5455940, 488.5)  # 35 m north


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the link listens on")
    ap.add_argument("--key", required=True, help="flight controller key, 64 hex digits")
    ap.add_argument("--actor-key", required=True, help="actor module key, 64 hex digits")
    ap.add_argument("--duration", type=float, default=13.0)
    ap.add_argument("--attacks", type=int, default=10, help="frames per attack kind")
    ap.add_argument("--flood-rate", type=float, default=5000.0)
    args = ap.parse_args()
    link = ("127.0.0.1", args.port)
    key = bytes.fromhex(args.key)
    actor_key = bytes.fromhex(args.actor_key)

    def sock():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        return s

    fc_sock, actor_sock, evil_sock = sock(), sock(), sock()
    fc = endpoint(1, 1, key)
    actor = endpoint(42, 220, actor_key)
    wrong = endpoint(42, 220, bytes(32))
    wrong_fc = endpoint(1, 1, bytes(32))
    unsigned_actor = endpoint(42, 220)
    unsigned_fc = endpoint(1, 1)
    m = mavlink2

    report = {
        "fc_port": fc_sock.getsockname()[1],
        "actor_port": actor_sock.getsockname()[1],
        "attacker_port": evil_sock.getsockname()[1],
        "setpoints": [],
        "setpoint_z": [],
        "mode_requests": 0,
        "offboard_t": None,
        "left_offboard": 0,
        "heartbeats_from_link": 0,
        "refused_by_fc": 0,
        "actor_fixes_sent": 0,
        "attacks_sent": {},
        "flood_sent": 0,
        "flood_window": None,
    }
    custom_mode = POSCTL
    boot = time.monotonic()

    def boot_ms(t=None):
        return int(((t or time.monotonic()) - boot) * 1000) & 0xFFFFFFFF

    def gpi(src, pos, v1=False):
        lat, lon, alt = pos
        return pack(
            src,
            m.MAVLink_global_position_int_message(
                boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0, 0, 0, 0, 0
            ),
            v1,
        )

    def lpn(src, ahead_s=0.0, z=POS_NED[2]):
        t = time.monotonic() + ahead_s
        return pack(src, m.MAVLink_local_position_ned_message(boot_ms(t), POS_NED[0], POS_NED[1], z, 0, 0, 0))

    captured_fix = None
    start = time.monotonic()
    next_hb = next_pos = next_fix = 0.0
    attacked = spoofed = False
    pending = []
    flood_start, flood_end = 6.0, 11.0
    flood_next = None
    rx = bytearray()
    while True:
        now = time.monotonic()
        t = now - start
        if t > args.duration:
            break
        if now >= next_hb:
            next_hb = now + 1.0
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
            fc_sock.sendto(
                pack(fc, m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, custom_mode, m.MAV_STATE_ACTIVE, 3)),
                link,
            )
        if now >= next_pos:
            next_pos = now + 1 / 30
            fc_sock.sendto(lpn(fc), link)
            fc_sock.sendto(pack(fc, m.MAVLink_attitude_message(boot_ms(), 0, 0, 0, 0, 0, 0)), link)
        if now >= next_fix:
            next_fix = now + 0.2
            buf = gpi(actor, ACTOR)
            actor_sock.sendto(buf, link)
            report["actor_fixes_sent"] += 1
            captured_fix = captured_fix or buf
        if t >= 2.0 and not attacked:
            attacked = True
            kinds = {
                "wrong_key": lambda: gpi(wrong, PHANTOM),
                "unsigned": lambda: gpi(unsigned_actor, PHANTOM),
                "mavlink1": lambda: gpi(unsigned_actor, PHANTOM, v1=True),
                "replayed": lambda: captured_fix,
            }
            for name, make in kinds.items():
                pending += [(evil_sock, make) for _ in range(args.attacks)]
                report["attacks_sent"][name] = args.attacks
        if t >= 4.0 and not spoofed:
            spoofed = True
            for _ in range(args.attacks):
                pending.append((evil_sock, lambda: lpn(unsigned_fc, 5.0, -25.0)))
                pending.append((evil_sock, lambda: lpn(wrong_fc, 5.0, -25.0)))
                pending.append((fc_sock, lambda: lpn(unsigned_fc, 5.0, -25.0)))
            report["attacks_sent"]["spoofed_positions"] = 3 * args.attacks
        # One attack frame per turn of the loop, so the real peers keep their rates.
        if pending:
            s, make = pending.pop(0)
            s.sendto(make(), link)
        if flood_start <= t < flood_end:
            if flood_next is None:
                flood_next = now
                report["flood_window"] = [now, now + flood_end - flood_start]
            frame = lpn(unsigned_fc, 5.0, -25.0)
            while flood_next <= now:
                flood_next += 1.0 / args.flood_rate
                if report["flood_sent"] % 2:
                    payload = frame
                else:
                    payload = random.randbytes(random.randint(8, 280))
                try:
                    evil_sock.sendto(payload, link)
                    report["flood_sent"] += 1
                except BlockingIOError:
                    pass
        # What the link sends, checked by pymavlink against the key.
        while True:
            try:
                data, _ = fc_sock.recvfrom(4096)
            except BlockingIOError:
                break
            try:
                msgs = fc.parse_buffer(data) or []
            except Exception:
                msgs = []
                report["refused_by_fc"] += 1
            for msg in msgs:
                kind = msg.get_type()
                if kind == "BAD_DATA":
                    report["refused_by_fc"] += 1
                elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                    report["setpoints"].append(time.monotonic())
                    report["setpoint_z"].append(msg.z)
                elif kind == "HEARTBEAT":
                    report["heartbeats_from_link"] += 1
                elif kind == "COMMAND_LONG" and msg.command == m.MAV_CMD_DO_SET_MODE:
                    report["mode_requests"] += 1
                    if custom_mode != OFFBOARD:
                        custom_mode = OFFBOARD
                        report["offboard_t"] = time.monotonic()
                    fc_sock.sendto(
                        pack(fc, m.MAVLink_command_ack_message(msg.command, m.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())),
                        link,
                    )
        if flood_start <= t < flood_end:
            time.sleep(0.0002)
        else:
            time.sleep(0.002)
    report["fc_signatures"] = {
        "good": fc.signing.goodsig_count,
        "bad": fc.signing.badsig_count,
        "unsigned": fc.signing.unsigned_count,
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
