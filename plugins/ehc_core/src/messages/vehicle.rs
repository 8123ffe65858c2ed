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
