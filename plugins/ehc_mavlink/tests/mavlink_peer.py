#!/usr/bin/env python3
"""A MAVLink autopilot played by pymavlink, for testing ehc's MAVLink backend.

ehc did not write pymavlink (PyPI `pymavlink`, the MAVLink project's own Python implementation),
so what this script decodes is an independent check of ehc's encoder, and what it sends checks
ehc's decoder. It behaves like a small ArduCopter or PX4 multicopter on UDP, by a profile
(`--profile`) that reproduces the rules a companion computer meets on the real autopilot. Each
rule names the file or page of the autopilot it models (facts read there, no code taken):

ArduCopter (4.5, `ArduCopter/` in the ArduPilot repository):
* GUIDED velocity control (`mode_guided.cpp`, `velaccel_control_run`): while disarmed or landed
  the motors are held at ground idle (`is_disarmed_or_landed`), so a velocity target never
  takes a landed vehicle off; any velocity target replaces the running submode, a takeoff
  included; no new target for `GUID_TIMEOUT` s (`get_timeout_ms`) zeroes the target: it hovers,
  still in GUIDED.
* MAV_CMD_NAV_TAKEOFF (`mode_guided.cpp` `do_user_takeoff_start`, `takeoff.cpp`): needs GUIDED,
  armed and landed; the motors spool up (`MOT_SPOOL_TIME` 0.5 s) and only then is the vehicle no
  longer "landed"; it climbs at `WPNAV_SPEED_UP` (2.5 m/s) to the height above home.
  EXTENDED_SYS_STATE reports TAKEOFF until the height is reached, then IN_AIR
  (`Copter::landed_state`, `GCS_Mavlink.cpp`).
* Auto-disarm (`motors.cpp`, `auto_disarm_check`): armed and landed for `DISARM_DELAY` (10 s)
  → disarmed. LAND and RTL disarm on touchdown (`mode_land.cpp`).
* GCS failsafe (`events.cpp` `failsafe_gcs_check`; `GCS_MAVLink/GCS_Common.cpp`
  `handle_heartbeat`): only heartbeats from system `SYSID_MYGCS` (default 255) count; with
  `FS_GCS_ENABLE` ≠ 0, none for `FS_GCS_TIMEOUT` (5 s) once one was heard → RTL.
* Before the EKF has an origin, GLOBAL_POSITION_INT carries lat/lon 0,0 (`GCS_Common.cpp`
  `send_global_position_int`: `ahrs.get_location` fails) and arming is refused ("PreArm: Need
  Position Estimate", `AP_Arming`); GPS_RAW_INT says no fix; HOME_POSITION and
  GPS_GLOBAL_ORIGIN follow the origin.
* Velocity limits of GUIDED (`mode_guided.cpp` `init`: the position controller takes
  `WPNAV_SPEED_UP` 2.5 m/s, `WPNAV_SPEED_DN` 1.5 m/s, `WPNAV_ACCEL` 2.5 m/s²,
  `WPNAV_ACCEL_Z` 1 m/s²).
* Telemetry at 10 Hz (`SR0_POSITION` / `SR0_EXTRA1` as requested by SET_MESSAGE_INTERVAL).
* Parameters are sent as floats cast from their value (PARAM_ENCODE_C_CAST).

PX4 (v1.14, docs "Offboard Mode", parameter reference):
* OFFBOARD is accepted only after setpoints have streamed for more than a second; arming
  needs a mode that allows it (here OFFBOARD) and a valid global position (pre-flight check).
* In OFFBOARD the velocity setpoints are flown, from the ground too (a climb takes off).
* No setpoint for `COM_OF_LOSS_T` (1 s) → the offboard-loss action `COM_OBL_RC_ACT`
  (0 Position, 3 Return, 4 Land, 5 Hold; here 0 and 5 hover in AUTO LOITER).
* Landed for `COM_DISARM_LAND` (2 s) → disarmed (`land_detector`, `commander`).
* No GLOBAL_POSITION_INT before a valid global position (`mavlink_messages.cpp` streams it
  from `vehicle_global_position` only when valid).
* Limits `MPC_Z_VEL_MAX_UP` 3 m/s, `MPC_Z_VEL_MAX_DN` 1.5 m/s, `MPC_ACC_HOR` 3 m/s²,
  `MPC_ACC_UP_MAX` 4 m/s².
* Integer parameters are sent bytewise in the float (PARAM_ENCODE_BYTEWISE).

Both: HEARTBEAT, SYS_STATUS, GPS_RAW_INT at 1 Hz; EXTENDED_SYS_STATE at 1 Hz or the interval
asked by MAV_CMD_SET_MESSAGE_INTERVAL; GLOBAL_POSITION_INT and ATTITUDE at 10 Hz; a COMMAND_ACK for every COMMAND_LONG; PARAM_VALUE for PARAM_REQUEST_READ.

Options: `--origin-after S` (the EKF origin and 3-D fix come S s after start), `--battery-after
S` (the first SYS_STATUS then), `--param NAME=VALUE` (override the profile's parameters),
`--takeoff-stuck` (a takeoff is accepted but the vehicle never leaves the ground),
`--disarm-in-takeoff S` (it disarms S s into a takeoff), `--silent-after S` / `--silent-file
PATH` (from then on, or once the file exists, it sends nothing — a dead link — but keeps
recording), `--stop-file PATH` / `--exit-on EVENT` (it ends once the file exists or the event
has happened, `--exit-on-delay S` after it), `--drop-arm-acks N`, `--fly-yaw` (the
heading follows the setpoints' yaw rate, else it stays at 30°), `--exit-after-landing S` (ends S
s after it disarmed on the ground following a flight), `--home LAT,LON`.

It records what it decoded, what it did (`events`) and its trajectory (10 Hz), and writes a JSON
report at the end.
"""
import argparse
import json
import math
import os
import struct
import sys
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: speak MAVLink 2
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

PX4_MAIN_OFFBOARD = 6  # px4_custom_mode.h
PX4_MAIN_AUTO = 4
PX4_SUB_LOITER, PX4_SUB_RTL, PX4_SUB_LAND = 3, 5, 6
ARDUCOPTER_GUIDED, ARDUCOPTER_RTL, ARDUCOPTER_LAND = 4, 6, 9  # ArduCopter mode.h
HEADING_DEG = 30.0
HOME_AMSL_M = 150.0
EXTENDED_SYS_STATE_ID = 245

INT, FLOAT = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32
# Defaults of the parameters each profile uses (ArduCopter 4.5 / PX4 1.14 parameter references).
PROFILES = {
    "ardupilot": {
        "SYSID_MYGCS": (255, INT), "FS_GCS_ENABLE": (0, INT), "FS_GCS_TIMEOUT": (5.0, FLOAT),
        "GUID_TIMEOUT": (3.0, FLOAT), "DISARM_DELAY": (10, INT), "MOT_SPOOL_TIME": (0.5, FLOAT),
        "WPNAV_SPEED_UP": (250.0, FLOAT), "WPNAV_SPEED_DN": (150.0, FLOAT),
        "WPNAV_ACCEL": (250.0, FLOAT), "WPNAV_ACCEL_Z": (100.0, FLOAT), "LAND_SPEED": (50, INT),
    },
    "px4": {
        "COM_OF_LOSS_T": (1.0, FLOAT), "COM_OBL_RC_ACT": (0, INT), "COM_DISARM_LAND": (2.0, FLOAT),
        "MPC_Z_VEL_MAX_UP": (3.0, FLOAT), "MPC_Z_VEL_MAX_DN": (1.5, FLOAT),
        "MPC_ACC_HOR": (3.0, FLOAT), "MPC_ACC_UP_MAX": (4.0, FLOAT), "MPC_LAND_SPEED": (0.7, FLOAT),
    },
}


def custom_mode_px4(main, sub=0):
    return (main << 16) | (sub << 24)


def approach(value, target, max_step):
    return value + max(-max_step, min(max_step, target - value))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="pymavlink connection, e.g. udpout:127.0.0.1:14540")
    ap.add_argument("--profile", choices=sorted(PROFILES), required=True)
    ap.add_argument("--duration", type=float, required=True, help="seconds until the report is written")
    ap.add_argument("--origin-after", type=float, default=0.0, help="EKF origin and 3-D fix after S s")
    ap.add_argument("--battery-after", type=float, default=0.0, help="first SYS_STATUS after S s")
    ap.add_argument("--param", action="append", default=[], help="NAME=VALUE over the profile's defaults")
    ap.add_argument("--takeoff-stuck", action="store_true", help="accept takeoffs, never leave the ground")
    ap.add_argument("--disarm-in-takeoff", type=float, default=None, help="disarm S s into a takeoff")
    ap.add_argument("--silent-after", type=float, default=None, help="stop sending after this many seconds")
    ap.add_argument("--silent-file", default=None, help="stop sending once this file exists")
    ap.add_argument("--stop-file", default=None, help="end (and report) once this file exists")
    ap.add_argument("--exit-on", default=None, help="end (and report) once this event has happened")
    ap.add_argument("--exit-on-delay", type=float, default=0.0, help="... this many seconds after it")
    ap.add_argument("--drop-arm-acks", type=int, default=0, help="ignore the first N arm commands (no ACK)")
    ap.add_argument("--fly-yaw", action="store_true", help="integrate the setpoints' yaw rate")
    ap.add_argument("--exit-after-landing", type=float, default=None, help="end S s after landing")
    ap.add_argument("--home", default="7.957,80.76", help="LAT,LON of the start")
    ap.add_argument("--report", required=True)
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(args.connect, source_system=1, source_component=1, dialect="common")
    mav = conn.mav
    px4 = args.profile == "px4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4 if px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    params = {name: [value, kind] for name, (value, kind) in PROFILES[args.profile].items()}
    for item in args.param:
        name, value = item.split("=", 1)
        if name not in params:
            sys.exit(f"--param {name}: not a parameter of the {args.profile} profile")
        params[name][0] = float(value) if params[name][1] == FLOAT else int(float(value))

    def p(name):
        return float(params[name][0])

    t0 = time.monotonic()
    unix0 = time.time()
    now = lambda: time.monotonic() - t0  # noqa: E731

    home_lat, home_lon = (float(v) for v in args.home.split(","))
    st = {"armed": False, "custom_mode": 0, "north": 0.0, "east": 0.0, "up": 0.0,
          "vel": [0.0, 0.0, 0.0],  # NED, m/s: what the vehicle flies
          "target_body": (0.0, 0.0, 0.0), "yaw_rate": 0.0, "heading_deg": HEADING_DEG,
          # ArduCopter: None | "takeoff" | "velocity"; PX4: unused.
          "submode": None, "takeoff_alt": None, "takeoff_at": None, "takeoff_reached": False,
          "land_complete": True, "landed_since": 0.0, "last_setpoint_t": None,
          "gcs_heartbeat_t": None, "timeout_reported": False}
    flight = {"max_up_m": 0.0, "max_distance_m": 0.0, "flew": False,
              "disarmed_after_flight_at": None, "auto_disarms": 0, "arms": 0}
    events = []
    trajectory = []
    counts = {}
    setpoints = []
    commands = []
    heartbeats = []
    params_requested = []
    arm_drops = args.drop_arm_acks
    next_fast = next_slow = next_trajectory = next_landed_state = 0.0
    landed_state_period = [1.0]
    last_step = now()
    last_heartbeat_sent = None
    silent = False
    origin_sent = False

    def event(t, what, **detail):
        events.append({"t": t, "what": what, **detail})

    def origin(t):
        return t >= args.origin_after

    def companion_mode():
        if px4:
            return (st["custom_mode"] >> 16) & 0xFF == PX4_MAIN_OFFBOARD
        return st["custom_mode"] == ARDUCOPTER_GUIDED

    def disarm(t, why):
        if st["armed"]:
            st["armed"] = False
            st["submode"] = None
            event(t, "disarm", why=why, up_m=st["up"])

    def set_mode(t, mode, why):
        if mode != st["custom_mode"]:
            st["custom_mode"] = mode
            event(t, "mode", custom_mode=mode, why=why)

    def on_command(m, t):
        nonlocal arm_drops
        rec = {"t": t, "command": m.command, "name": mavlink.enums["MAV_CMD"][m.command].name,
               "confirmation": m.confirmation,
               # NaN ("use the default") is not JSON: null.
               "params": [None if math.isnan(v) else v for v in
                          (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)],
               "target": [m.target_system, m.target_component], "result": None}
        commands.append(rec)
        result = mavlink.MAV_RESULT_ACCEPTED
        if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and int(m.param1) == EXTENDED_SYS_STATE_ID:
            # Honoured for the landed state (both autopilots stream at requested intervals).
            landed_state_period[0] = max(0.02, m.param2 * 1e-6) if m.param2 > 0 else 1.0
        if m.command == mavlink.MAV_CMD_DO_SET_MODE:
            if px4:
                recent = [s for s in setpoints if t - s["t"] <= 1.5]
                streamed_s = recent[-1]["t"] - recent[0]["t"] if len(recent) > 1 else 0.0
                if int(m.param2) == PX4_MAIN_OFFBOARD and streamed_s <= 1.0:
                    result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                else:
                    set_mode(t, custom_mode_px4(int(m.param2), int(m.param3)), "command")
            else:
                set_mode(t, int(m.param2), "command")
                st["submode"] = None
        elif m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 == 1.0 and arm_drops > 0:
                arm_drops -= 1
                rec["result"] = "dropped"
                return
            if m.param1 == 1.0 and (not companion_mode() or not origin(t)):
                # No companion mode, or "PreArm: Need Position Estimate".
                result = mavlink.MAV_RESULT_DENIED
            elif m.param1 == 1.0:
                if not st["armed"]:
                    flight["arms"] += 1
                    event(t, "arm")
                st["armed"] = True
                st["landed_since"] = t
            elif st["land_complete"]:
                disarm(t, "command")
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif m.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            if px4 or not (st["armed"] and companion_mode() and st["land_complete"]):
                result = mavlink.MAV_RESULT_ACCEPTED if px4 else mavlink.MAV_RESULT_FAILED
            else:
                st["submode"] = "takeoff"
                st["takeoff_alt"] = m.param7
                st["takeoff_at"] = t
                st["takeoff_reached"] = False
                event(t, "takeoff_accepted", altitude_m=m.param7)
        elif m.command == mavlink.MAV_CMD_NAV_LAND:
            set_mode(t, custom_mode_px4(PX4_MAIN_AUTO, PX4_SUB_LAND) if px4 else ARDUCOPTER_LAND, "command")
        elif m.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            set_mode(t, custom_mode_px4(PX4_MAIN_AUTO, PX4_SUB_RTL) if px4 else ARDUCOPTER_RTL, "command")
        rec["result"] = mavlink.enums["MAV_RESULT"][result].name
        if not silent:
            mav.command_ack_send(m.command, result)

    def send_param(name):
        value, kind = params[name]
        if px4 and kind == INT:
            # PX4: the int32's bytes in the float.
            wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        else:
            wire = float(value)
        index = sorted(params).index(name)
        mav.param_value_send(name.encode(), wire, kind, len(params), index)

    def mode_kind():
        """What the vehicle does in its current mode: companion, hover, rtl or land."""
        if px4:
            main_mode, sub = (st["custom_mode"] >> 16) & 0xFF, (st["custom_mode"] >> 24) & 0xFF
            if main_mode == PX4_MAIN_OFFBOARD:
                return "companion"
            if main_mode == PX4_MAIN_AUTO and sub == PX4_SUB_RTL:
                return "rtl"
            if main_mode == PX4_MAIN_AUTO and sub == PX4_SUB_LAND:
                return "land"
            return "hover"
        return {ARDUCOPTER_GUIDED: "companion", ARDUCOPTER_RTL: "rtl", ARDUCOPTER_LAND: "land"}.get(
            st["custom_mode"], "hover")

    next_file_check = 0.0
    while now() < args.duration:
        t = now()
        if t >= next_file_check:
            next_file_check = t + 0.05
            if args.stop_file and os.path.exists(args.stop_file):
                break
            if not silent and args.silent_file and os.path.exists(args.silent_file):
                silent = True
                args.silent_after = t
        if args.exit_on and any(e["what"] == args.exit_on and t - e["t"] >= args.exit_on_delay for e in events):
            break
        silent = silent or (args.silent_after is not None and t >= args.silent_after)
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
                st["target_body"] = (msg.vx, msg.vy, msg.vz)
                st["yaw_rate"] = msg.yaw_rate
                st["last_setpoint_t"] = t
                st["timeout_reported"] = False
                if not px4 and companion_mode():
                    if st["submode"] == "takeoff" and not st["takeoff_reached"]:
                        event(t, "takeoff_cancelled", up_m=st["up"], landed=st["land_complete"])
                    st["submode"] = "velocity"
            elif name == "COMMAND_LONG":
                on_command(msg, t)
            elif name == "PARAM_REQUEST_READ":
                pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
                params_requested.append(pid)
                if pid in params and not silent:
                    send_param(pid)
            elif name == "HEARTBEAT":
                heartbeats.append({"t": t, "type": msg.type, "autopilot": msg.autopilot,
                                   "src": [msg.get_srcSystem(), msg.get_srcComponent()],
                                   "mavlink_version": msg.mavlink_version})
                if not px4 and msg.get_srcSystem() == int(p("SYSID_MYGCS")):
                    st["gcs_heartbeat_t"] = t
        elif msg is not None:
            counts["BAD_DATA"] = counts.get("BAD_DATA", 0) + 1

        # --- Dynamics.
        dt, last_step = t - last_step, t
        kind = mode_kind()
        h = math.radians(st["heading_deg"])
        if px4:
            up_max, down_max = p("MPC_Z_VEL_MAX_UP"), p("MPC_Z_VEL_MAX_DN")
            acc_h, acc_z = p("MPC_ACC_HOR"), p("MPC_ACC_UP_MAX")
            timeout = p("COM_OF_LOSS_T")
        else:
            up_max, down_max = p("WPNAV_SPEED_UP") / 100, p("WPNAV_SPEED_DN") / 100
            acc_h, acc_z = p("WPNAV_ACCEL") / 100, p("WPNAV_ACCEL_Z") / 100
            timeout = p("GUID_TIMEOUT")
        stale = st["last_setpoint_t"] is None or t - st["last_setpoint_t"] > timeout
        target_ned = (0.0, 0.0, 0.0)
        motors = st["armed"]
        if st["armed"] and kind == "companion":
            if px4 and stale and st["last_setpoint_t"] is not None:
                act = int(p("COM_OBL_RC_ACT"))
                sub = {3: PX4_SUB_RTL, 4: PX4_SUB_LAND}.get(act, PX4_SUB_LOITER)
                set_mode(t, custom_mode_px4(PX4_MAIN_AUTO, sub), "offboard_loss")
                event(t, "offboard_loss", action=act)
            elif not px4 and st["submode"] == "takeoff":
                spooled = t - st["takeoff_at"] >= p("MOT_SPOOL_TIME")
                if args.disarm_in_takeoff is not None and t - st["takeoff_at"] >= args.disarm_in_takeoff:
                    disarm(t, "takeoff_disarm_fault")
                elif spooled and not args.takeoff_stuck:
                    if st["land_complete"]:
                        st["land_complete"] = False
                        event(t, "lift_off")
                    if st["up"] < st["takeoff_alt"] - 0.05:
                        # Climb, braking at the vertical acceleration limit to stop at the height.
                        remaining = st["takeoff_alt"] - st["up"]
                        target_ned = (0.0, 0.0, -min(up_max, math.sqrt(2.0 * acc_z * remaining)))
                    elif not st["takeoff_reached"]:
                        st["takeoff_reached"] = True
                        event(t, "takeoff_reached", up_m=st["up"])
            elif not px4 and (st["submode"] != "velocity" or st["land_complete"]):
                # Ground idle while landed (velocity control), or holding after a takeoff.
                motors = not st["land_complete"]
            else:
                if stale:
                    if not st["timeout_reported"] and st["last_setpoint_t"] is not None:
                        st["timeout_reported"] = True
                        event(t, "setpoint_timeout", up_m=st["up"])
                else:
                    vx, vy, vz = st["target_body"]
                    target_ned = (vx * math.cos(h) - vy * math.sin(h), vx * math.sin(h) + vy * math.cos(h), vz)
                    if args.fly_yaw:
                        st["heading_deg"] = (st["heading_deg"] + math.degrees(st["yaw_rate"]) * dt) % 360.0
                if px4 and st["land_complete"] and target_ned[2] < -0.1:
                    st["land_complete"] = False
                    event(t, "lift_off")
        elif st["armed"] and kind == "rtl":
            d = math.hypot(st["north"], st["east"])
            if d > 1.0:
                s = min(5.0, d)
                target_ned = (-st["north"] / d * s, -st["east"] / d * s, 0.0)
            else:
                target_ned = (0.0, 0.0, down_max)
        elif st["armed"] and kind == "land":
            target_ned = (0.0, 0.0, min(down_max, 1.0))
        if not motors or st["land_complete"]:
            st["vel"] = [0.0, 0.0, 0.0]
        else:
            n, e, d = st["vel"]
            dn, de = target_ned[0] - n, target_ned[1] - e
            dh = math.hypot(dn, de)
            k = min(1.0, acc_h * dt / dh) if dh > 0 else 0.0
            vz_target = max(-up_max, min(down_max, target_ned[2]))
            st["vel"] = [n + dn * k, e + de * k, approach(d, vz_target, acc_z * dt)]
        vn, ve, vd = st["vel"]
        st["north"] += vn * dt
        st["east"] += ve * dt
        st["up"] = max(0.0, st["up"] - vd * dt)
        # Touchdown: descending onto the ground ends the flight (the land detector).
        if st["up"] <= 0.0 and not st["land_complete"] and vd >= 0.0 and st["armed"] and target_ned[2] >= 0.0:
            if flight["flew"]:
                st["land_complete"] = True
                st["landed_since"] = t
                st["vel"] = [0.0, 0.0, 0.0]
                event(t, "touchdown")
                if kind in ("rtl", "land"):
                    disarm(t, "landed")
        if st["armed"] and st["up"] > 1.0:
            flight["flew"] = True
        flight["max_up_m"] = max(flight["max_up_m"], st["up"])
        flight["max_distance_m"] = max(flight["max_distance_m"], math.hypot(st["north"], st["east"]))
        # Auto-disarm on the ground.
        delay = p("COM_DISARM_LAND") if px4 else p("DISARM_DELAY")
        if st["armed"] and st["land_complete"]:
            if delay > 0 and t - st["landed_since"] >= delay:
                disarm(t, "COM_DISARM_LAND" if px4 else "DISARM_DELAY")
                flight["auto_disarms"] += 1
        else:
            st["landed_since"] = t
        # ArduCopter's GCS failsafe.
        if (not px4 and p("FS_GCS_ENABLE") != 0 and st["armed"] and not st["land_complete"]
                and st["gcs_heartbeat_t"] is not None and t - st["gcs_heartbeat_t"] > p("FS_GCS_TIMEOUT")
                and kind == "companion"):
            set_mode(t, ARDUCOPTER_RTL, "gcs_failsafe")
            event(t, "gcs_failsafe", silent_s=t - st["gcs_heartbeat_t"])
        if flight["flew"] and not st["armed"] and st["up"] < 0.2 and flight["disarmed_after_flight_at"] is None:
            flight["disarmed_after_flight_at"] = t
        if t >= next_trajectory:
            next_trajectory = t + 0.1
            trajectory.append([round(t, 3), round(st["north"], 3), round(st["east"], 3), round(st["up"], 3),
                               st["armed"]])
        if (args.exit_after_landing is not None and flight["disarmed_after_flight_at"] is not None
                and t - flight["disarmed_after_flight_at"] >= args.exit_after_landing):
            break

        if silent:
            continue
        boot_ms = int(t * 1000)
        has_origin = origin(t)
        if has_origin and not origin_sent:
            origin_sent = True
            event(t, "origin")
            mav.gps_global_origin_send(int(home_lat * 1e7), int(home_lon * 1e7), int(HOME_AMSL_M * 1000))
        if t >= next_fast:
            next_fast = t + 0.1
            # Metres per degree on WGS84 at the home latitude (meridian and parallel radii).
            phi = math.radians(home_lat)
            a, e2 = 6378137.0, 6.69437999014e-3
            w = 1.0 - e2 * math.sin(phi) ** 2
            m_per_deg_lat = math.radians(a * (1.0 - e2) / w ** 1.5)
            m_per_deg_lon = math.radians(a / math.sqrt(w) * math.cos(phi))
            lat = home_lat + st["north"] / m_per_deg_lat
            lon = home_lon + st["east"] / m_per_deg_lon
            if has_origin:
                mav.global_position_int_send(boot_ms, int(lat * 1e7), int(lon * 1e7),
                                             int((HOME_AMSL_M + st["up"]) * 1000), int(st["up"] * 1000),
                                             int(vn * 100), int(ve * 100), int(vd * 100),
                                             int(st["heading_deg"] * 100))
            elif not px4:
                mav.global_position_int_send(boot_ms, 0, 0, 0, int(st["up"] * 1000), 0, 0, 0,
                                             int(st["heading_deg"] * 100))
            yaw = math.radians(st["heading_deg"])
            mav.attitude_send(boot_ms, 0.05, -0.1, yaw if yaw <= math.pi else yaw - 2 * math.pi, 0.0, 0.0,
                              st["yaw_rate"] if args.fly_yaw else 0.0)
        if t >= next_landed_state:
            next_landed_state = t + landed_state_period[0]
            if st["land_complete"]:
                landed = mavlink.MAV_LANDED_STATE_ON_GROUND
            elif not px4 and st["submode"] == "takeoff" and not st["takeoff_reached"]:
                landed = mavlink.MAV_LANDED_STATE_TAKEOFF
            else:
                landed = mavlink.MAV_LANDED_STATE_IN_AIR
            mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)
        if t >= next_slow:
            next_slow = t + 1.0
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if st["armed"]:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            mav.heartbeat_send(mavlink.MAV_TYPE_HEXAROTOR, autopilot, base, st["custom_mode"],
                               mavlink.MAV_STATE_ACTIVE if st["armed"] else mavlink.MAV_STATE_STANDBY)
            last_heartbeat_sent = t
            if t >= args.battery_after:
                mav.sys_status_send(0, 0, 0, 250, 24100, 1520, 87, 0, 0, 0, 0, 0, 0)
            fix = mavlink.GPS_FIX_TYPE_3D_FIX if has_origin else mavlink.GPS_FIX_TYPE_NO_FIX
            mav.gps_raw_int_send(boot_ms * 1000, fix, int(lat * 1e7) if has_origin else 0,
                                 int(lon * 1e7) if has_origin else 0, int(HOME_AMSL_M * 1000), 90, 120, 0, 0,
                                 12 if has_origin else 3)
            if has_origin:
                mav.home_position_send(int(home_lat * 1e7), int(home_lon * 1e7), int(HOME_AMSL_M * 1000),
                                       0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    sp_times = [s["t"] for s in setpoints]
    gaps = [b - a for a, b in zip(sp_times, sp_times[1:])]
    report = {
        "profile": args.profile,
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
        "params_requested": params_requested,
        "events": events,
        "trajectory": trajectory,
        "final": {"armed": st["armed"], "custom_mode": st["custom_mode"], "up_m": st["up"],
                  "north_m": st["north"], "east_m": st["east"], "heading_deg": st["heading_deg"]},
        "flight": flight,
        "ended_s": now(),
    }
    with open(args.report, "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
