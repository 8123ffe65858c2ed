//! # ehc_pid — the visual servo's PID loops
//!
//! The paper's control: PID loops turn the tracked target's box into velocity commands.
//! [`pid::Pid`] is one loop (derivative on the filtered measurement, clamping anti-windup, output
//! and rate limits, reset, coasting when the target is lost); [`servo`] maps the box's offset and
//! size onto yaw rate, lateral and forward velocity through the camera's geometry, and
//! [`servo::VisualServoPlugin`] runs it on the tracker's output.
//!
//! # Reads
//! `Tracks`, `VehicleState`, the `CameraGeometry` resource (inserted by the camera's backend),
//! [`servo::ServoTarget`] (set by the mission: which tracks, what stand-off).
//!
//! # Writes
//! [`servo::ServoCommand`] (errors and the three loop outputs), every control step while a goal
//! is set.
//!
//! # Runs in
//! [`servo::ServoSystems::Compute`], in `EhcPhase::Control`: whoever turns the servo's output
//! into a `VelocityCommand` orders itself `.after(ServoSystems::Compute)`.
//!
//! # Configuration
//! `[servo]` ([`servo::ServoConfig`]): `[servo.yaw]`, `[servo.lateral]`, `[servo.forward]`
//! ([`pid::PidGains`] each), the target's height and apparent area, the weight of the area.
//!
//! # Example
//! ```
//! use ehc_pid::pid::{Pid, PidGains};
//! let mut yaw = Pid::new(PidGains { kp: 1.2, ki: 0.1, kd: 0.05, derivative_filter_s: 0.1,
//!     integral_limit: 0.3, output_limit: 1.57, rate_limit_per_s: 3.0, integral_band: 0.0, sqrt_accel: 0.0 });
//! let rate = yaw.update(0.0, 0.25, 1.0 / 30.0); // target 25% right of centre
//! assert!(rate < 0.0);
//! ```
pub mod pid;
pub mod servo;

pub use servo::{
    ServoCommand, ServoConfig, ServoGoal, ServoSystems, ServoTarget, VisualServo, VisualServoPlugin,
};
