//! # ehc_pid — visual-servo PID loops (mission issue)
//!
//! Will own: the PID loops that turn the tracked box's offset and size into yaw-rate, lateral and
//! forward velocity commands (anti-windup, filtered derivative, output and rate limits). Reads
//! `Tracks` and `VehicleState`, writes `VelocityCommand`, runs in `EhcPhase::Control`.
//! Nothing is implemented yet.
