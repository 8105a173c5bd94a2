#!/usr/bin/env python3
"""Flies the simulator's MAVLink server with MAVSDK (PyPI `mavsdk` >= 4, the native binding).

Listens on --port (MAVSDK's server mode, `udpin://`), waits for the autopilot, its position
and health, sets RTL_RETURN_ALT with the Param plugin and reads it back, downloads the (empty)
mission, arms, takes off, streams a position NED setpoint for half a second and starts offboard
(once, as MAVSDK's examples do: PX4 accepts it), flies to (north, east, down) = (5, 3, -4),
repositions with goto_location (DO_REPOSITION) and returns to launch (RTL), checking each in
telemetry. Prints one JSON line; exits 1 on failure, with the reason in "error". Bounded by
--timeout seconds overall.
"""
import argparse
import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.param import Param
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

        # PARAM_SET is honoured within the parameter's range, refused (value kept) outside it.
        param = Param(system)
        param.set_param_float("RTL_RETURN_ALT", 6.0)
        report["rtl_return_alt"] = param.get_param_float("RTL_RETURN_ALT")
        try:
            param.set_param_float("RTL_RETURN_ALT", -5.0)
            report["bad_param_set"] = "accepted"
        except Exception as e:
            report["bad_param_set"] = f"refused: {e}"
        report["rtl_return_alt_after_bad_set"] = param.get_param_float("RTL_RETURN_ALT")
        step("params", rtl_return_alt=report["rtl_return_alt"])
        report["mission_items"] = len(MissionRaw(system).download_mission())
        step("mission", items=report["mission_items"])

        action.arm()
        step("armed", armed=telemetry.armed())
        action.takeoff()
        wait_for("takeoff to 2 m", lambda: pos_ned()[2] < -2.0, deadline)
        step("took_off", ned=pos_ned())

        # MAVSDK streams the setpoint once set; after half a second of it, offboard.start()
        # is accepted the first time, as PX4 accepts it (a live stream is all it asks).
        hover = pos_ned()
        offboard.set_position_ned(PositionNedYaw(hover[0], hover[1], hover[2], 0.0))
        time.sleep(0.5)
        offboard.start()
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

        # DO_REPOSITION (COMMAND_INT): hold 4 m further north at the same height.
        here = telemetry.position()
        north_deg = 4.0 / 111_320.0
        action.goto_location(here.latitude_deg + north_deg, here.longitude_deg, here.absolute_altitude_m, 0.0)
        moved = wait_for("the reposition", lambda: abs(pos_ned()[0] - (final[0] + 4.0)) < 0.4 and pos_ned(), deadline)
        step("repositioned", ned=moved, flight_mode=str(telemetry.flight_mode()))
        report["reposition_ned"] = moved

        # Return to launch: up to RTL_RETURN_ALT (6 m), home, land, disarm.
        action.return_to_launch()
        step("rtl", flight_mode=str(telemetry.flight_mode()))
        report["rtl_max_height_m"] = 0.0

        def landed_home():
            p = pos_ned()
            report["rtl_max_height_m"] = max(report["rtl_max_height_m"], -p[2])
            return (p[0] ** 2 + p[1] ** 2) ** 0.5 < 1.0 and p[2] > -0.3 and not telemetry.armed() and p
        report["rtl_final_ned"] = wait_for("landing at home", landed_home, deadline)
        step("home", ned=report["rtl_final_ned"])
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
