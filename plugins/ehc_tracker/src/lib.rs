//! # ehc_tracker — optical-flow box tracking and camera-motion compensation
//!
//! Between two detections, and whenever the detector misses, a track's box is carried to the next
//! frame by optical flow, and the camera's own motion is measured from the background so that the
//! Kalman filter can compensate it. Per track, Shi-Tomasi corners ("good features to track") are
//! sampled inside its box at a fixed density, tracked into the new frame by pyramidal
//! Lucas-Kanade, kept only if they pass the forward-backward check (Kalal et al. 2010), and fitted
//! by a robust similarity (rotation, uniform scale, translation: a deterministic consensus over
//! point pairs refitted by least squares, [`box_flow::fit_partial_affine`]) that moves the box. Points on a
//! grid outside every box give the background homography (RANSAC), the camera-motion matrix. Each
//! frame is converted to grey straight into its pyramid's bordered level 0 (bit-identical to
//! OpenCV's `cvtColor`, tested); the pyramid is built once and reused by all tracks and by the
//! next frame, and its
//! Scharr derivatives are computed only in the windows Lucas-Kanade reads, overlapping windows
//! merged and a kept corner's reused from the last frame (bit-identical to OpenCV's full-frame
//! ones, a test checks). The defaults were tuned for speed on the `stages`
//! and `flow` benches within the synthetic accuracy tests' 0.1 px (see the README). A fit that
//! is missing, poorly supported, singular or implausibly scaled or turned is *skipped* with its
//! [`SkipReason`] and counted, never reported: a bad measurement cannot poison a track. The logic
//! is plain Rust ([`FlowTracker`]), usable without Bevy; see [`tracker`] for the step and
//! [`box_flow`] / [`background`] for the fits.
//!
//! Simulated runs whose camera publishes its ground truth without pixels use
//! [`SimulatedFlowPlugin`] ([`simulated`]) instead: the same `FlowMeasurements`, made from the
//! camera's true poses and the truth boxes (`[tracker.simulated]`).
//!
//! # Reads
//! - [`CameraFrame`](ehc_core::messages::CameraFrame) messages (RGB8, from a backend, `Sense`).
//! - [`Tracks`](ehc_core::messages::Tracks) messages (from the association, `Associate`): the
//!   newest one is kept, and its boxes are tracked from its frame into the next one. A frame whose
//!   predecessor has no `Tracks` gets only the background measured
//!   ([`FlowStats::frames_without_tracks`]).
//! - [`FlowConfig`] resource (inserted by the plugin).
//!
//! # Writes
//! - [`FlowMeasurements`] messages (an `ehc_core` message, so that consumers such as
//!   `ehc_association` need not depend on this crate), one per `CameraFrame`: the frame's id and stamp, the
//!   background homography (row-major 3×3, previous → this frame) or why there is none, one
//!   [`BoxMeasurement`] per track that could be moved (box in this frame's pixels, the fitted
//!   similarity, points used and inlier ratio), and every other track as a [`SkippedBox`].
//! - [`FlowTrackerState`] resource: the tracker and the [`FlowStats`] counters (OpenCV errors
//!   count as [`SkipReason::OpenCv`]; the last one's text is kept there).
//!
//! # Runs in
//! `FixedUpdate`, [`EhcPhase::Perceive`](ehc_core::EhcPhase::Perceive), set [`FlowSystems`].
//!
//! # Configuration
//! [`FlowConfig`], section `[tracker]` (see its fields for units and sources):
//! - corners: `corners_per_1000_px2 = 4.0`, `max_corners_per_box = 60`, `corner_box_inset = 0.1`,
//!   `corner_quality_level = 0.01`, `corner_min_distance_px = 4.0`, `corner_level = 1`;
//! - corner reuse: `corner_redetect_fraction = 0.6`, `corner_redetect_interval_frames = 10`,
//!   `corner_redetect_box_change = 0.1`;
//! - Lucas-Kanade: `lk_window_px = 9`, `lk_max_level = 2`, `lk_predicted_max_level = 1`,
//!   `lk_max_iterations = 10`, `lk_epsilon_px = 0.03`; `fb_max_error_px = 1.0` (Kalal et al.);
//! - box fit: `box_ransac_threshold_px = 1.0`, `box_min_inliers = 6`, `box_min_inlier_ratio = 0.5`,
//!   `box_max_scale_change = 1.25`, `box_max_rotation_deg = 15.0`, `box_min_side_px = 8.0`;
//! - background: `background_grid_cols = 8`, `background_grid_rows = 5`,
//!   `background_box_margin_px = 8.0`, `background_ransac_threshold_px = 1.5`,
//!   `background_min_inliers = 12`, `background_min_inlier_ratio = 0.5`,
//!   `background_max_scale_change = 1.25`.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_tracker::{FlowMeasurements, FlowTrackerPlugin, FlowTrackerState};
//!
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), FlowTrackerPlugin::default()));
//! app.update();
//! let rgb: std::sync::Arc<[u8]> = vec![128; 64 * 48 * 3].into();
//! app.world_mut().write_message(CameraFrame { frame_id: 0, stamp_s: 0.0, width: 64, height: 48, rgb });
//! app.update();
//! assert_eq!(app.world().resource::<FlowTrackerState>().stats.frames, 1);
//! ```

pub mod background;
pub mod box_flow;
pub mod config;
pub mod image;
pub mod measurement;
mod plugin;
pub mod pyramid;
pub mod sequence;
pub mod simulated;
pub mod tracker;

pub use config::FlowConfig;
pub use ehc_core::messages::FlowMeasurements;
pub use image::{GreyOrRgbImage, ImageError};
pub use measurement::{
    BoxMeasurement, CameraMotion, FitQuality, FlowResult, SkipCounts, SkipReason, SkippedBox,
};
pub use plugin::{FlowStats, FlowSystems, FlowTrackerPlugin, FlowTrackerState};
pub use sequence::{ImageSequence, RgbFrame, SequenceError};
pub use simulated::{SimulatedFlowConfig, SimulatedFlowPlugin};
pub use tracker::FlowTracker;
