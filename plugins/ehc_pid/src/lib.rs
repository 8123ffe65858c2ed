//! # ehc_pid — visual-servo PID loops
//!
//! The paper's control: PID loops turn the tracked target's box into velocity commands. This
//! crate holds the loop itself ([`pid::Pid`]: derivative on the filtered measurement, clamping
//! anti-windup, output and rate limits, reset, coasting when the target is lost). The visual
//! servo that maps the box's offset and size onto yaw, lateral and forward velocity, its plugin
//! and its tuning on the simulator come with the mission issue (they need the simulated camera).
//!
//! # Reads / Writes
//! Nothing yet: plain Rust types.
//!
//! # Runs in
//! `EhcPhase::Control` (with the visual servo).
//!
//! # Configuration
//! [`pid::PidGains`] per loop (`[pid.yaw]`, `[pid.lateral]`, `[pid.forward]` with the servo).
//!
//! # Example
//! ```
//! use ehc_pid::pid::{Pid, PidGains};
//! let mut yaw = Pid::new(PidGains { kp: 1.2, ki: 0.1, kd: 0.05, derivative_filter_s: 0.1,
//!     integral_limit: 0.3, output_limit: 1.57, rate_limit_per_s: 3.0 });
//! let rate = yaw.update(0.0, 0.25, 1.0 / 30.0); // target 25% right of centre
//! assert!(rate < 0.0);
//! ```
pub mod pid;
