//! # ehc_tracker — optical-flow tracking and camera-motion compensation (tracking issue)
//!
//! Will own: per-track Shi-Tomasi corners and pyramidal Lucas-Kanade flow (OpenCV) giving an
//! affine per box, and the background homography that compensates camera motion. Reads
//! `CameraFrame` and `Tracks`, writes flow measurements, runs in `EhcPhase::Perceive`.
//! Nothing is implemented yet.
