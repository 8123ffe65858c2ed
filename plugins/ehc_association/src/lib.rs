//! # ehc_association — corner Kalman filter and data association
//!
//! Turns each frame's detections into tracks with stable ids (the paper's "Motion Model" and
//! "Data Association"). Every track carries a constant-velocity Kalman filter on its box's two
//! corners whose velocities are coupled (λ = 0.6) ([`kalman`]); detections are matched to the
//! tracks' predictions by the Hungarian method ([`assignment`]) on the squared Mahalanobis
//! distance, gated at the χ² 95% quantile for 4 degrees of freedom and at IoU ≥ 0.3; unmatched
//! detections start tentative tracks, confirmed after a few hits and deleted after a few misses
//! ([`tracker`], which documents the cost function). Between detections the paper's pipeline
//! (its figure, unrolled: optical flow on every frame, detection and association every N frames)
//! feeds optical flow: when a frame's
//! [`FlowMeasurements`](ehc_core::messages::FlowMeasurements) arrive, every track is first moved
//! with the camera by their background homography ([`CornerKalman::warp_by_homography`]), then
//! predicted, then each track that a detection did not match is updated with its flow box
//! ([`Tracker::step_frame`]). Flow comes as an `ehc_core` message, so this crate works with any
//! flow producer (`ehc_tracker` is one) or none. The logic is plain Rust ([`Tracker`]), usable
//! without Bevy; [`mot`] runs it on MOTChallenge files for evaluation.
//!
//! # Reads
//! - [`Detections`](ehc_core::messages::Detections) messages (from the detector, `Perceive`),
//!   on the frames the detector ran on (every frame, or every N-th); their `covered` regions
//!   (a tiled detector's processed tile) decide which tracks were looked for and can be missed.
//! - [`FlowMeasurements`](ehc_core::messages::FlowMeasurements) messages (from the optical-flow
//!   tracker, `Perceive`), one per camera frame: the previous frame's tracks moved into this
//!   frame, and the camera's motion. Optional: without them the plugin tracks detections alone.
//!   A frame's detections and flow are paired by `frame_id` and must arrive in the same step;
//!   flow alone for a frame not newer than the last one stepped is ignored and counted
//!   ([`AssociationState::stale_flow_frames`]).
//! - [`ControlStep`](ehc_core::ControlStep) resource, if present: Δt of the first frame (later
//!   frames use the difference of the messages' stamps).
//!
//! # Writes
//! - [`Tracks`](ehc_core::messages::Tracks) messages, one per camera frame with detections, flow
//!   or both, in frame order, with every live track (tentative and confirmed): id, box, corner
//!   covariance, age, and `source`: `Detection` (matched this frame), `Flow` (updated with its
//!   flow box) or `Prediction` (neither).
//! - [`AssociationState`] resource: the tracker and the last step's [`StepStats`].
//! - [`AssociationConfig`] resource (inserted by the plugin).
//!
//! # Runs in
//! `FixedUpdate`, [`EhcPhase::Associate`](ehc_core::EhcPhase::Associate), set
//! [`AssociationSystems`].
//!
//! # Configuration
//! [`AssociationConfig`], section `[association]`:
//! - `coupling_lambda = 0.6`: own-corner share of a corner's velocity (paper).
//! - `min_detection_score = 0.5`: detections scoring less are ignored.
//! - `min_birth_score = 0.9`: detections scoring at least this are matched first and may start
//!   tracks; weaker ones only extend tracks (ByteTrack's two stages).
//! - `confirm_hits = 3`: matched detections for a track to be confirmed.
//! - `max_age_frames = 12`: misses in a row before a confirmed track is deleted.
//! - `max_missed_looks = 4`: the same when `Detections` names the regions it covered (a tiled
//!   detector): only looks at the track's region without a match count.
//! - `gate_mahalanobis_sq = 9.4877`: χ²(4) 95% quantile.
//! - `gate_min_iou = 0.3`: SORT's IoU threshold.
//! - `measurement_std_per_extent = 0.2`, `position_std_per_extent_sqrt_s = 0.3`,
//!   `acceleration_std_per_extent = 4.5`, `initial_velocity_std_per_extent = 2.0`: noise as
//!   fractions of the box's width (x) or height (y), see [`kalman`].
//! - `flow_measurement_std_per_extent = 0.05`: the noise of an optical-flow box, a quarter of
//!   the detector's (see [`AssociationConfig::flow_measurement_std_per_extent`]).
//!
//! `max_age_frames` counts camera frames, flow-only frames included: with detections every
//! N = 3 frames, 12 frames are four detector runs.
//!
//! # Evaluation (MOT15)
//! `scripts/eval_mot15.sh` tracks the six MOT15 train sequences of `shared/data/mot15` with the
//! defaults and scores them with TrackEval. Combined: HOTA 37.05, MOTA 35.66, IDF1 49.27,
//! 199 ID switches, FP 3177, FN 11478, against SORT's 34.57, 33.97, 43.47, 274, 3311, 11660.
//! The defaults are one configuration for all six sequences, found by hand-driven grid search on
//! these same sequences (so the margin over SORT is an in-sample figure):
//! - measurement noise mattered most: `0.05` (DeepSORT's 1/20) gated out true matches (HOTA
//!   26.3, 821 ID switches); 0.15–0.3 are within 0.5 HOTA of each other, 0.2 is kept;
//! - the detector's score: ignoring detections below 0.8 cut false positives by a third;
//!   using 0.5–0.9 detections only to extend tracks (`min_birth_score = 0.9`) kept that gain
//!   and recovered misses (+1 HOTA, +1.5 IDF1);
//! - `max_age_frames` 12 over 1–5 (+1 HOTA, +1.5 IDF1); 20–30 raise IDF1 a little more but
//!   cost ID switches and MOTA;
//! - the corner coupling: λ = 0.6 gives HOTA 37.05, λ = 1 (uncoupled corners) 36.13, λ = 0.5
//!   37.39; the paper's 0.6 is kept;
//! - `confirm_hits` 2 or 4, a χ²(4) 99% gate (13.28), IoU gate 0.2, acceleration 1.5–9, corner
//!   random walk 0.1–0.5, initial velocity 1–4: all within ±0.5 HOTA;
//! - cost 1 − IoU or `d² + ln|S|` instead of `d²`: within ±0.2 HOTA; `d²` is kept;
//! - writing coasting tracks' predicted boxes: MOTA 35.66 → 34.90 (one frame), not done.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_association::{AssociationPlugin, AssociationState};
//! use ehc_core::prelude::*;
//!
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), AssociationPlugin::default()));
//! app.update();
//! let bbox = PixelBox { x_min: 10.0, y_min: 20.0, x_max: 50.0, y_max: 60.0 };
//! let detections = vec![Detection { bbox, class_id: 21, score: 0.95 }];
//! app.world_mut().write_message(Detections { frame_id: 0, stamp_s: 0.0, detections, covered: vec![] });
//! app.update();
//! assert_eq!(app.world().resource::<AssociationState>().tracker.len(), 1);
//! ```

pub mod assignment;
pub mod config;
pub mod kalman;
pub mod mot;
mod plugin;
pub mod tracker;

pub use assignment::HungarianSolver;
pub use config::{AssociationConfig, CHI2_095_4DOF};
pub use kalman::{CornerKalman, CornerNoise, CornerProjection};
pub use plugin::{AssociationPlugin, AssociationState, AssociationSystems};
pub use tracker::{StepStats, Tracker};
