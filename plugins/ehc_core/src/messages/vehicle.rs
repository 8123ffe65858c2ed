//! Vehicle state (written by backends in `Sense`) and commands (written in `Control`, drained by
//! backends in `Act`).
use bevy::prelude::*;

use super::sensing::StampS;

/// The vehicle's battery as the flight controller reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryState {
    /// Terminal voltage, volts.
    pub voltage_v: f32,
    /// Current drawn, amperes.
    pub current_a: f32,
    /// Charge left, 0..1.
    pub remaining: f32,
    /// Charge used since start, milliampere-hours.
    pub consumed_mah: f32,
}

/// The drone's state: pose in the local ENU frame, velocity, battery. `Sense`.
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// When it was measured.
    pub stamp_s: StampS,
    /// Position, ENU metres.
    pub position_m: Vec3,
    /// Velocity, ENU metres per second.
    pub velocity_m_s: Vec3,
    /// Attitude: rotation from the body frame (x forward, y left, z up) to ENU.
    pub attitude: Quat,
    /// Heading, radians, clockwise from north (compass convention), in [0, 2π).
    pub heading_rad: f32,
    /// Battery.
    pub battery: BatteryState,
    /// Motors armed.
    pub armed: bool,
    /// On the ground.
    pub landed: bool,
}

/// A velocity setpoint in the body frame, the form both the PID servo and the flight controller
/// use. `Control`.
#[derive(Message, Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityCommand {
    /// Forward (nose direction, horizontal), m/s.
    pub forward_m_s: f32,
    /// Right, m/s.
    pub right_m_s: f32,
    /// Up, m/s.
    pub up_m_s: f32,
    /// Yaw rate, rad/s, positive clockwise seen from above (turn right).
    pub yaw_rate_rad_s: f32,
}

/// The horizontal ENU vector `v` in the body frame of a vehicle at compass `heading_rad`
/// (clockwise from north): (forward, right), the axes of [`VelocityCommand`].
pub fn to_body(v: Vec2, heading_rad: f32) -> (f32, f32) {
    let forward = Vec2::new(heading_rad.sin(), heading_rad.cos());
    let right = Vec2::new(heading_rad.cos(), -heading_rad.sin());
    (v.dot(forward), v.dot(right))
}

impl VelocityCommand {
    /// Hold position: all zero.
    pub const HOLD: VelocityCommand =
        VelocityCommand { forward_m_s: 0.0, right_m_s: 0.0, up_m_s: 0.0, yaw_rate_rad_s: 0.0 };

    /// Whether every component is a finite number.
    pub fn is_finite(&self) -> bool {
        self.forward_m_s.is_finite()
            && self.right_m_s.is_finite()
            && self.up_m_s.is_finite()
            && self.yaw_rate_rad_s.is_finite()
    }
}

/// Switch the bee-sound emitter on or off. `Control`.
#[derive(Message, Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoundCommand {
    /// On or off.
    pub on: bool,
}

/// Switch the camera (and what it feeds: detector, tracker) on or off. `Control`; a backend
/// that never receives one keeps its camera on.
#[derive(Message, Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraCommand {
    /// On or off.
    pub on: bool,
}

/// What a flight-controller backend reports about the autopilot itself (not its telemetry).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightControllerEventKind {
    /// The autopilot is heard (first time).
    Connected,
    /// Its heartbeat stopped: the link is lost.
    LinkLost,
    /// Its heartbeat is back.
    LinkRestored,
    /// It reports armed.
    Armed,
    /// The arming sequence failed (a step refused or unanswered, or still disarmed after it).
    ArmingFailed,
    /// A command was refused.
    CommandRejected,
    /// A command went unanswered after every retry.
    CommandTimeout,
    /// A mode change to the companion-controlled mode was refused.
    ModeRefused,
    /// Armed in the companion-controlled mode, it switched to another (a pilot took over, or
    /// its own failsafe): the autonomy no longer flies it.
    ModeLost,
    /// An accepted takeoff did not leave the ground in time, or the vehicle disarmed during
    /// it: the sortie cannot start (not retried by the backend).
    TakeoffFailed,
}

impl FlightControllerEventKind {
    /// The `MissionEvent` kind that logs it (`fc_link_lost`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::Connected => "fc_connected",
            Self::LinkLost => "fc_link_lost",
            Self::LinkRestored => "fc_link_restored",
            Self::Armed => "fc_armed",
            Self::ArmingFailed => "fc_arming_failed",
            Self::CommandRejected => "fc_command_rejected",
            Self::CommandTimeout => "fc_command_timeout",
            Self::ModeRefused => "fc_mode_refused",
            Self::ModeLost => "fc_mode_lost",
            Self::TakeoffFailed => "fc_takeoff_failed",
        }
    }

    /// The kind logged as `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Self::Connected,
            Self::LinkLost,
            Self::LinkRestored,
            Self::Armed,
            Self::ArmingFailed,
            Self::CommandRejected,
            Self::CommandTimeout,
            Self::ModeRefused,
            Self::ModeLost,
            Self::TakeoffFailed,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }
}

/// Point the camera's gimbal: pitch of the optical axis below the body's horizon, degrees
/// (−90 = nadir). `Control`; the backend slews toward it at its gimbal's rate and keeps the
/// `CameraGeometry` resource current. A backend without a steerable gimbal ignores it (the
/// geometry then keeps its pitch, which is what the autonomy reads).
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct GimbalCommand {
    /// Wanted pitch, degrees.
    pub pitch_deg: f32,
}

/// The flight controller's own news, typed, for the mission to react to (`Sense`; also logged
/// as a `MissionEvent` with the same reason by the backend).
#[derive(Message, Debug, Clone, PartialEq)]
pub struct FlightControllerEvent {
    /// When.
    pub stamp_s: StampS,
    /// What.
    pub kind: FlightControllerEventKind,
    /// In words (the command, the result, the modes).
    pub reason: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enu_vectors_in_the_body_frame() {
        // Facing east, north is to the left.
        let (f, r) = to_body(Vec2::new(0.0, 1.0), std::f32::consts::FRAC_PI_2);
        assert!(f.abs() < 1e-6 && (r + 1.0).abs() < 1e-6);
    }
}
