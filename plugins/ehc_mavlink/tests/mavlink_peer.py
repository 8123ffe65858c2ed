#!/usr/bin/env python3
"""A MAVLink autopilot played by pymavlink, for testing ehc's MAVLink backend.

ehc did not write pymavlink (PyPI `pymavlink`, the MAVLink project's own Python implementation),
so what this script decodes is an independent check of ehc's encoder, and what it sends checks
ehc's decoder. It behaves like a small PX4 or ArduPilot Copter on UDP:

* HEARTBEAT at 1 Hz (armed flag, custom mode), GLOBAL_POSITION_INT and ATTITUDE at 10 Hz,
  SYS_STATUS and EXTENDED_SYS_STATE at 1 Hz;
* a COMMAND_ACK for every COMMAND_LONG, with the firmware's rules: PX4 accepts OFFBOARD only
  after setpoints have streamed for more than a second (PX4 docs, "Offboard Mode"); arming
  needs the companion mode (OFFBOARD / GUIDED); ArduPilot's NAV_TAKEOFF needs GUIDED and armed;
* kinematics: while armed it flies the latest SET_POSITION_TARGET_LOCAL_NED velocity (body NED
  frame, rotated by its heading), or climbs to a takeoff altitude at 1 m/s;
* `--silent-after S`: from then on it sends nothing (a dead link) but keeps recording;
* `--fly-yaw`: the heading follows the setpoints' yaw rate (else it stays at 30°);
* `--auto-disarm S`: disarms after S seconds on the ground, armed and not climbing (PX4's
  COM_DISARM_LAND, 2 s by default);
* `--exit-after-landing S`: ends (and reports) S seconds after it disarmed on the ground
  following a flight, instead of waiting for `--duration`;
* `--home LAT,LON`: where it stands (default 7.957,80.76).

It records what it decoded and writes a JSON report when `--duration` is over.
"""
import argparse
import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: speak MAVLink 2
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

PX4_MAIN_OFFBOARD = 6  # px4_custom_mode.h
ARDUCOPTER_GUIDED = 4  # ArduCopter mode.h
HEADING_DEG = 30.0


def custom_mode_px4(main, sub=0):
    return (main << 16) | (sub << 24)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="pymavlink connection, e.g. udpout:127.0.0.1:14540")
    ap.add_argument("--firmware", choices=["px4", "ardupilot"], required=True)
    ap.add_argument("--duration", type=float, required=True, help="seconds until the report is written")
    ap.add_argument("--silent-after", type=float, default=None, help="stop sending after this many seconds")
    ap.add_argument("--drop-arm-acks", type=int, default=0, help="ignore the first N arm commands (no ACK)")
    ap.add_argument("--fly-yaw", action="store_true", help="integrate the setpoints' yaw rate")
    ap.add_argument("--auto-disarm", type=float, default=None, help="disarm after S s landed")
    ap.add_argument("--exit-after-landing", type=float, default=None, help="end S s after landing")
    ap.add_argument("--home", default="7.957,80.76", help="LAT,LON of the start")
    ap.add_argument("--report", required=True)
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(args.connect, source_system=1, source_component=1, dialect="common")
    mav = conn.mav
    px4 = args.firmware == "px4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4 if px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    t0 = time.monotonic()
    unix0 = time.time()
    now = lambda: time.monotonic() - t0  # noqa: E731

    home_lat, home_lon = (float(v) for v in args.home.split(","))
    state = {"armed": False, "custom_mode": 0, "north": 0.0, "east": 0.0, "up": 0.0,
             "vel_body": (0.0, 0.0, 0.0), "yaw_rate": 0.0, "heading_deg": HEADING_DEG,
             "takeoff_alt": None}
    flight = {"max_up_m": 0.0, "max_distance_m": 0.0, "flew": False, "landed_since": None,
              "disarmed_after_flight_at": None, "auto_disarms": 0}
    counts = {}
    setpoints = []
    commands = []
    heartbeats = []
    arm_drops = args.drop_arm_acks
    next_fast = next_slow = 0.0
    last_step = now()
    last_heartbeat_sent = None
    silent = False

    def companion_mode():
        if px4:
            return (state["custom_mode"] >> 16) & 0xFF == PX4_MAIN_OFFBOARD
        return state["custom_mode"] == ARDUCOPTER_GUIDED

    def on_command(m, t):
        nonlocal arm_drops
        rec = {"t": t, "command": m.command, "name": mavlink.enums["MAV_CMD"][m.command].name,
               "confirmation": m.confirmation,
               # NaN ("use the default") is not JSON: null.
               "params": [None if math.isnan(p) else p for p in
                          (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)],
               "target": [m.target_system, m.target_component], "result": None}
        commands.append(rec)
        result = mavlink.MAV_RESULT_ACCEPTED
        if m.command == mavlink.MAV_CMD_DO_SET_MODE:
            if px4:
                recent = [s for s in setpoints if t - s["t"] <= 1.5]
                streamed_s = recent[-1]["t"] - recent[0]["t"] if len(recent) > 1 else 0.0
                if int(m.param2) == PX4_MAIN_OFFBOARD and streamed_s <= 1.0:
                    result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                else:
                    state["custom_mode"] = custom_mode_px4(int(m.param2), int(m.param3))
            else:
                state["custom_mode"] = int(m.param2)
        elif m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 == 1.0 and arm_drops > 0:
                arm_drops -= 1
                rec["result"] = "dropped"
                return
            if m.param1 == 1.0 and not companion_mode():
                result = mavlink.MAV_RESULT_DENIED
            else:
                state["armed"] = m.param1 == 1.0
        elif m.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            if px4 or not (state["armed"] and companion_mode()):
                result = mavlink.MAV_RESULT_DENIED if not px4 else mavlink.MAV_RESULT_ACCEPTED
            if result == mavlink.MAV_RESULT_ACCEPTED:
                state["takeoff_alt"] = m.param7
        rec["result"] = mavlink.enums["MAV_RESULT"][result].name
        if not silent:
            mav.command_ack_send(m.command, result)

    while now() < args.duration:
        t = now()
        silent = args.silent_after is not None and t >= args.silent_after
        msg = conn.recv_match(blocking=True, timeout=0.005)
        t = now()
        if msg is not None and msg.get_type() != "BAD_DATA":
            name = msg.get_type()
            counts[name] = counts.get(name, 0) + 1
            if name == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append({"t": t, "type_mask": msg.type_mask, "frame": msg.coordinate_frame,
                                  "vx": msg.vx, "vy": msg.vy, "vz": msg.vz, "yaw_rate": msg.yaw_rate,
                                  "target": [msg.target_system, msg.target_component],
                                  "src": [msg.get_srcSystem(), msg.get_srcComponent()]})
                state["vel_body"] = (msg.vx, msg.vy, msg.vz)
                state["yaw_rate"] = msg.yaw_rate
            elif name == "COMMAND_LONG":
                on_command(msg, t)
            elif name == "HEARTBEAT":
                heartbeats.append({"t": t, "type": msg.type, "autopilot": msg.autopilot,
                                   "src": [msg.get_srcSystem(), msg.get_srcComponent()],
                                   "mavlink_version": msg.mavlink_version})
        elif msg is not None:
            counts["BAD_DATA"] = counts.get("BAD_DATA", 0) + 1

        # Kinematics.
        dt, last_step = t - last_step, t
        vn = ve = vd = 0.0
        if state["armed"]:
            if state["takeoff_alt"] is not None and state["up"] < state["takeoff_alt"]:
                vd = -1.0
            else:
                vx, vy, vz = state["vel_body"]
                if args.fly_yaw:
                    state["heading_deg"] = (state["heading_deg"] + math.degrees(state["yaw_rate"]) * dt) % 360.0
                h = math.radians(state["heading_deg"])
                vn, ve, vd = vx * math.cos(h) - vy * math.sin(h), vx * math.sin(h) + vy * math.cos(h), vz
            state["north"] += vn * dt
            state["east"] += ve * dt
            state["up"] = max(0.0, state["up"] - vd * dt)
        on_ground = state["up"] < 0.2
        flight["max_up_m"] = max(flight["max_up_m"], state["up"])
        flight["max_distance_m"] = max(flight["max_distance_m"], math.hypot(state["north"], state["east"]))
        if state["armed"] and state["up"] > 1.0:
            flight["flew"] = True
        climbing = state["vel_body"][2] < -0.1
        if state["armed"] and on_ground and not climbing:
            if flight["landed_since"] is None:
                flight["landed_since"] = t
            if args.auto_disarm is not None and t - flight["landed_since"] >= args.auto_disarm:
                state["armed"] = False
                flight["auto_disarms"] += 1
        else:
            flight["landed_since"] = None
        if flight["flew"] and not state["armed"] and on_ground and flight["disarmed_after_flight_at"] is None:
            flight["disarmed_after_flight_at"] = t
        if (args.exit_after_landing is not None and flight["disarmed_after_flight_at"] is not None
                and t - flight["disarmed_after_flight_at"] >= args.exit_after_landing):
            break

        if silent:
            continue
        boot_ms = int(t * 1000)
        if t >= next_fast:
            next_fast = t + 0.1
            # Metres per degree on WGS84 at the home latitude (meridian and parallel radii).
            phi = math.radians(home_lat)
            a, e2 = 6378137.0, 6.69437999014e-3
            w = 1.0 - e2 * math.sin(phi) ** 2
            m_per_deg_lat = math.radians(a * (1.0 - e2) / w ** 1.5)
            m_per_deg_lon = math.radians(a / math.sqrt(w) * math.cos(phi))
            lat = home_lat + state["north"] / m_per_deg_lat
            lon = home_lon + state["east"] / m_per_deg_lon
            mav.global_position_int_send(boot_ms, int(lat * 1e7), int(lon * 1e7),
                                         int((150.0 + state["up"]) * 1000), int(state["up"] * 1000),
                                         int(vn * 100), int(ve * 100), int(vd * 100),
                                         int(state["heading_deg"] * 100))
            yaw = math.radians(state["heading_deg"])
            mav.attitude_send(boot_ms, 0.05, -0.1, yaw if yaw <= math.pi else yaw - 2 * math.pi, 0.0, 0.0,
                              state["yaw_rate"] if args.fly_yaw else 0.0)
        if t >= next_slow:
            next_slow = t + 1.0
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if state["armed"]:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            mav.heartbeat_send(mavlink.MAV_TYPE_HEXAROTOR, autopilot, base, state["custom_mode"],
                               mavlink.MAV_STATE_ACTIVE if state["armed"] else mavlink.MAV_STATE_STANDBY)
            last_heartbeat_sent = t
            mav.sys_status_send(0, 0, 0, 250, 24100, 1520, 87, 0, 0, 0, 0, 0, 0)
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND if on_ground else mavlink.MAV_LANDED_STATE_IN_AIR
            mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)

    sp_times = [s["t"] for s in setpoints]
    gaps = [b - a for a, b in zip(sp_times, sp_times[1:])]
    report = {
        "firmware": args.firmware,
        "unix_t0": unix0,
        "silent_after_s": args.silent_after,
        "last_heartbeat_sent_s": last_heartbeat_sent,
        "message_types": counts,
        "receive_errors": mav.total_receive_errors,
        "heartbeats": heartbeats,
        "setpoints": {
            "count": len(setpoints),
            "rate_hz": (len(setpoints) - 1) / (sp_times[-1] - sp_times[0]) if len(setpoints) > 1 else 0.0,
            "max_gap_s": max(gaps) if gaps else None,
            "first_t": sp_times[0] if sp_times else None,
            "last_t": sp_times[-1] if sp_times else None,
            "type_masks": sorted({s["type_mask"] for s in setpoints}),
            "frames": sorted({s["frame"] for s in setpoints}),
            "targets": sorted({tuple(s["target"]) for s in setpoints}),
            "sources": sorted({tuple(s["src"]) for s in setpoints}),
            "last": setpoints[-1] if setpoints else None,
            "all": setpoints,
        },
        "commands": commands,
        "final": {"armed": state["armed"], "custom_mode": state["custom_mode"], "up_m": state["up"],
                  "north_m": state["north"], "east_m": state["east"], "heading_deg": state["heading_deg"]},
        "flight": flight,
        "ended_s": now(),
    }
    with open(args.report, "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
