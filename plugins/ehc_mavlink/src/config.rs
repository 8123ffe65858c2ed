//! `[mavlink]`: how to reach the flight controller and the protocol's timing.
use std::fmt;
use std::net::SocketAddr;

use ehc_core::{Validate, Validator};
use serde::Deserialize;

/// Which autopilot firmware is on the other end; decides the mode numbers and the arming
/// sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AutopilotKind {
    /// Read it from the autopilot's HEARTBEAT (`autopilot` field: 12 PX4, 3 ArduPilot).
    #[default]
    Auto,
    /// PX4: OFFBOARD mode, entered once setpoints stream.
    Px4,
    /// ArduPilot Copter: GUIDED mode, takeoff by MAV_CMD_NAV_TAKEOFF.
    Ardupilot,
}

/// `[mavlink]` in `configs/default.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavlinkConfig {
    /// Where the autopilot is: `udpin:ADDR:PORT` (listen; answer whoever speaks),
    /// `udpout:ADDR:PORT` (send there from an ephemeral port) or `serial:PATH:BAUD`.
    pub connection: String,
    /// Our MAVLink system id (a companion computer shares the vehicle's, 1 by default).
    pub system_id: u8,
    /// Our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// The autopilot's system id; 0 = the first autopilot whose HEARTBEAT is heard.
    pub target_system: u8,
    /// `auto`, `px4` or `ardupilot`.
    pub autopilot: AutopilotKind,
    /// Our HEARTBEAT rate, Hz (MAVLink heartbeat protocol: 1 Hz).
    pub heartbeat_rate_hz: f64,
    /// The autopilot is lost after this long without its HEARTBEAT, seconds.
    pub link_timeout_s: f64,
    /// Rate at which the latest velocity setpoint is streamed, Hz.
    pub setpoint_rate_hz: f64,
    /// A setpoint is streamed for this long after the autonomy last sent one, seconds; then
    /// the stream stops and the autopilot's own offboard-loss failsafe takes over.
    pub setpoint_hold_s: f64,
    /// PX4 accepts OFFBOARD only after setpoints have streamed "for more than a second" (PX4
    /// docs, Offboard Mode): stream this long first, seconds.
    pub offboard_prestream_s: f64,
    /// Wait this long for a COMMAND_ACK before resending a COMMAND_LONG, seconds.
    pub command_ack_timeout_s: f64,
    /// Resends of an unacknowledged COMMAND_LONG before giving up.
    pub command_retries: u32,
    /// After a failed arming sequence, wait this long before trying again, seconds.
    pub arm_retry_after_s: f64,
    /// Height of the takeoff command (ArduPilot GUIDED, or a takeoff request), metres above home.
    pub takeoff_altitude_m: f32,
    /// ArduPilot: a takeoff not airborne this long after MAV_CMD_NAV_TAKEOFF was accepted has
    /// failed, seconds.
    pub takeoff_timeout_s: f64,
    /// Rate requested for GLOBAL_POSITION_INT and ATTITUDE (MAV_CMD_SET_MESSAGE_INTERVAL),
    /// Hz; 0 leaves the autopilot's own rates.
    pub telemetry_rate_hz: f64,
    /// Armed and lower than this above home without EXTENDED_SYS_STATE: counted as landed, metres.
    pub landed_height_m: f32,
}

impl Default for MavlinkConfig {
    fn default() -> Self {
        Self {
            connection: "udpin:0.0.0.0:14540".into(),
            system_id: 1,
            component_id: 191,
            target_system: 0,
            autopilot: AutopilotKind::Auto,
            heartbeat_rate_hz: 1.0,
            link_timeout_s: 3.0,
            setpoint_rate_hz: 20.0,
            setpoint_hold_s: 0.5,
            offboard_prestream_s: 1.5,
            command_ack_timeout_s: 1.0,
            command_retries: 3,
            arm_retry_after_s: 5.0,
            takeoff_altitude_m: 5.0,
            takeoff_timeout_s: 15.0,
            telemetry_rate_hz: 10.0,
            landed_height_m: 0.3,
        }
    }
}

/// Where the MAVLink bytes go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Connection {
    /// Bind this address and answer the last sender.
    UdpIn(SocketAddr),
    /// Send to this address from an ephemeral local port.
    UdpOut(SocketAddr),
    /// A serial device at a baud rate.
    Serial {
        /// Device path, e.g. `/dev/ttyTHS1`.
        path: String,
        /// Bits per second.
        baud: u32,
    },
}

impl fmt::Display for Connection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Connection::UdpIn(a) => write!(f, "udpin:{a}"),
            Connection::UdpOut(a) => write!(f, "udpout:{a}"),
            Connection::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

/// A `connection` string that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "mavlink connection `{text}`: {why} (expected udpin:ADDR:PORT, udpout:ADDR:PORT or serial:PATH:BAUD)"
)]
pub struct ConnectionParseError {
    /// The string.
    pub text: String,
    /// What is wrong.
    pub why: String,
}

impl std::str::FromStr for Connection {
    type Err = ConnectionParseError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let err = |why: &str| ConnectionParseError { text: text.to_string(), why: why.to_string() };
        let (scheme, rest) = text.split_once(':').ok_or_else(|| err("no scheme"))?;
        match scheme {
            "udpin" | "udpout" => {
                let addr: SocketAddr =
                    rest.parse().map_err(|_| err("not an IP address and port, e.g. 127.0.0.1:14550"))?;
                // `udpin` may bind port 0 (any free port: tests); nobody listens on port 0.
                if scheme == "udpout" && addr.port() == 0 {
                    return Err(err("port 0"));
                }
                Ok(if scheme == "udpin" { Connection::UdpIn(addr) } else { Connection::UdpOut(addr) })
            }
            "serial" => {
                let (path, baud) = rest.rsplit_once(':').ok_or_else(|| err("no baud rate after the path"))?;
                if path.trim().is_empty() {
                    return Err(err("empty device path"));
                }
                let baud: u32 = baud.parse().map_err(|_| err("the baud rate is not a number"))?;
                if !(1200..=4_000_000).contains(&baud) {
                    return Err(err("baud rate outside 1200..4000000"));
                }
                Ok(Connection::Serial { path: path.to_string(), baud })
            }
            _ => Err(err(&format!("unknown scheme `{scheme}`"))),
        }
    }
}

impl MavlinkConfig {
    /// The parsed `connection`.
    pub fn parsed_connection(&self) -> Result<Connection, ConnectionParseError> {
        self.connection.parse()
    }
}

impl Validate for MavlinkConfig {
    fn validate(&self, v: &mut Validator) {
        if let Err(e) = self.parsed_connection() {
            v.fail("connection", e);
        }
        if self.system_id == 0 {
            v.fail("system_id", "0 is the broadcast id; use 1..255");
        }
        if self.component_id == 0 {
            v.fail("component_id", "0 is the broadcast id; use 1..255 (191 = onboard computer)");
        }
        v.range("heartbeat_rate_hz", self.heartbeat_rate_hz, 0.2, 10.0);
        v.range("link_timeout_s", self.link_timeout_s, 0.5, 60.0);
        // PX4 leaves OFFBOARD when setpoints come slower than 2 Hz; the issue asks for 10 Hz.
        v.range("setpoint_rate_hz", self.setpoint_rate_hz, 10.0, 100.0);
        v.range("setpoint_hold_s", self.setpoint_hold_s, 0.05, 5.0);
        v.range("offboard_prestream_s", self.offboard_prestream_s, 0.0, 5.0);
        v.range("command_ack_timeout_s", self.command_ack_timeout_s, 0.05, 10.0);
        v.range("command_retries", self.command_retries.into(), 0.0, 20.0);
        v.range("arm_retry_after_s", self.arm_retry_after_s, 0.1, 600.0);
        v.range("takeoff_altitude_m", self.takeoff_altitude_m.into(), 1.0, 120.0);
        v.range("takeoff_timeout_s", self.takeoff_timeout_s, 1.0, 120.0);
        v.range("telemetry_rate_hz", self.telemetry_rate_hz, 0.0, 100.0);
        v.range("landed_height_m", self.landed_height_m.into(), 0.0, 5.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connection_strings_parse_or_name_the_fault() {
        assert_eq!(
            "udpin:0.0.0.0:14540".parse::<Connection>().unwrap(),
            Connection::UdpIn("0.0.0.0:14540".parse().unwrap())
        );
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<Connection>().unwrap(),
            Connection::UdpOut("127.0.0.1:14550".parse().unwrap())
        );
        assert_eq!(
            "serial:/dev/ttyTHS1:921600".parse::<Connection>().unwrap(),
            Connection::Serial { path: "/dev/ttyTHS1".into(), baud: 921_600 }
        );
        for (bad, why) in [
            ("tcp:1.2.3.4:5", "unknown scheme"),
            ("udpin:localhost", "not an IP"),
            ("udpout:127.0.0.1:0", "port 0"),
            ("serial:/dev/ttyUSB0", "no baud rate"),
            ("serial:/dev/ttyUSB0:fast", "not a number"),
            ("serial::57600", "empty device path"),
            ("serial:/dev/ttyUSB0:12", "outside"),
            ("14550", "no scheme"),
        ] {
            let e = bad.parse::<Connection>().unwrap_err().to_string();
            assert!(e.contains(why) && e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn default_is_valid_and_bad_values_are_reported_by_key() {
        let mut v = Validator::new();
        MavlinkConfig::default().validate(&mut v);
        assert!(v.into_issues().is_empty());
        let bad = MavlinkConfig {
            connection: "udp:x".into(),
            system_id: 0,
            setpoint_rate_hz: 2.0,
            ..Default::default()
        };
        let mut v = Validator::new();
        v.section("mavlink", &bad);
        let keys: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert_eq!(keys, ["mavlink.connection", "mavlink.system_id", "mavlink.setpoint_rate_hz"]);
    }
}
