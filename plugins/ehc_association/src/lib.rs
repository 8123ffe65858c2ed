//! # ehc_association — corner Kalman filter and data association (tracking issue)
//!
//! Will own: the constant-velocity Kalman filter on box corners with coupled velocities,
//! Mahalanobis and IoU gating, Hungarian assignment and the track lifecycle. Reads `Detections`
//! and flow measurements, writes `Tracks`, runs in `EhcPhase::Associate`.
//! Nothing is implemented yet.
