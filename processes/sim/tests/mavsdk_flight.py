#!/usr/bin/env python3
"""Flies the simulator's MAVLink server with MAVSDK (PyPI `mavsdk` >= 4, the native binding).

Listens on --port (MAVSDK's server mode, `udpin://`), waits for the autopilot, its position
and health, arms, takes off, streams a position NED setpoint, starts offboard, flies to
(north, east, down) = (5, 3, -4) and checks that telemetry gets there. Prints one JSON line;
exits 1 on failure, with the reason in "error". Bounded by --timeout seconds overall.
"""
import argparse
import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, PositionNedYaw
from mavsdk.plugins.telemetry import Telemetry

TARGET_NED = (5.0, 3.0, -4.0)


def wait_for(what, predicate, deadline, period=0.1):
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    raise TimeoutError(f"timed out waiting for {what}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--timeout", type=float, default=50.0)
    args = ap.parse_args()
    deadline = time.monotonic() + args.timeout
    report = {"steps": []}

    def step(name, **kv):
        report["steps"].append({"t": round(time.monotonic(), 3), "step": name, **kv})

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        report["mavsdk_version"] = mavsdk.version()
        mavsdk.add_any_connection(f"udpin://127.0.0.1:{args.port}")
        system = mavsdk.first_autopilot(15.0)
        if system is None:
            raise TimeoutError("no autopilot discovered")
        step("connected", system_id=system.get_system_id())
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)

        def pos_ned():
            p = telemetry.position_velocity_ned().position
            return (p.north_m, p.east_m, p.down_m)

        wait_for("global position", lambda: math.isfinite(telemetry.position().latitude_deg), deadline)
        wait_for("local position", lambda: all(map(math.isfinite, pos_ned())), deadline)
        step("position", lat=telemetry.position().latitude_deg, ned=pos_ned())
        # MAVSDK's own health checks (from SYS_STATUS, HOME_POSITION, GPS...).
        try:
            wait_for("health", telemetry.health_all_ok, min(deadline, time.monotonic() + 5.0))
        except TimeoutError:
            pass
        h = telemetry.health()
        report["health"] = {k: v for k, v in vars(h).items() if k.startswith("is_")}
        step("health", all_ok=telemetry.health_all_ok())

        action.arm()
        step("armed", armed=telemetry.armed())
        action.takeoff()
        wait_for("takeoff to 2 m", lambda: pos_ned()[2] < -2.0, deadline)
        step("took_off", ned=pos_ned())

        # MAVSDK streams the setpoint once set; the vehicle wants a live stream before
        # OFFBOARD, so give it over a second, and retry if it was still refused.
        hover = pos_ned()
        offboard.set_position_ned(PositionNedYaw(hover[0], hover[1], hover[2], 0.0))
        time.sleep(1.5)
        for attempt in range(5):
            try:
                offboard.start()
                break
            except Exception as e:  # OffboardError: not yet accepted
                step("offboard_start_refused", attempt=attempt, error=str(e))
                time.sleep(0.5)
        else:
            raise RuntimeError("offboard never started")
        step("offboard", flight_mode=str(telemetry.flight_mode()))

        offboard.set_position_ned(PositionNedYaw(*TARGET_NED, 0.0))

        def arrived():
            p = pos_ned()
            err = sum((a - b) ** 2 for a, b in zip(p, TARGET_NED)) ** 0.5
            return err < 0.3 and p

        final = wait_for("arrival at the offboard target", arrived, deadline)
        step("arrived", ned=final)
        report["final_ned"] = final
        report["flight_mode"] = str(telemetry.flight_mode())
        offboard.stop()
        report["ok"] = True
    except Exception as e:
        report["ok"] = False
        report["error"] = f"{type(e).__name__}: {e}"
    finally:
        mavsdk.destroy()
    json.dump(report, sys.stdout)
    sys.stdout.write("\n")
    sys.stdout.flush()
    sys.exit(0 if report["ok"] else 1)


if __name__ == "__main__":
    main()
