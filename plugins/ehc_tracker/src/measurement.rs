//! What one flow step measured: a box per track, the camera's motion, and what was skipped why.
//!
//! The parts that cross plugin boundaries ([`BoxMeasurement`], [`CameraMotion`], [`FitQuality`],
//! [`SkipReason`], [`SkippedBox`]) are `ehc_core::messages` types, re-exported here; this module
//! adds the plain-Rust step result [`FlowResult`] and the [`SkipCounts`] counters.
use ehc_core::messages::PixelBox;
pub use ehc_core::messages::{BoxMeasurement, CameraMotion, FitQuality, SkipReason, SkippedBox};
pub(crate) use ehc_core::messages::{map_affine, map_homography};

/// Everything one [`FlowTracker::track`](crate::FlowTracker::track) call measured.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowResult {
    /// The camera's motion, or why there is none this frame.
    pub background: Result<CameraMotion, SkipReason>,
    /// One measurement per box that could be moved, in input order.
    pub measurements: Vec<BoxMeasurement>,
    /// Every other box, in input order.
    pub skipped: Vec<SkippedBox>,
}

impl FlowResult {
    /// The background homography (row-major, previous → this frame), if one was measured.
    pub fn homography(&self) -> Option<[f64; 9]> {
        self.background.as_ref().ok().map(|m| m.homography)
    }

    /// The measurement of `track_id`, if it has one.
    pub fn measurement(&self, track_id: u64) -> Option<&BoxMeasurement> {
        self.measurements.iter().find(|m| m.track_id == track_id)
    }

    /// Why `track_id` was skipped, if it was.
    pub fn skip_reason(&self, track_id: u64) -> Option<SkipReason> {
        self.skipped.iter().find(|s| s.track_id == track_id).map(|s| s.reason)
    }

    /// A result with every box (and the background) skipped for `reason`.
    pub(crate) fn all_skipped(boxes: &[(u64, PixelBox)], reason: SkipReason) -> Self {
        Self {
            background: Err(reason),
            measurements: Vec::new(),
            skipped: boxes.iter().map(|&(track_id, _)| SkippedBox { track_id, reason }).collect(),
        }
    }
}

/// How many measurements were skipped, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SkipCounts {
    /// [`SkipReason::NoPreviousFrame`].
    pub no_previous_frame: u64,
    /// [`SkipReason::InvalidFrame`].
    pub invalid_frame: u64,
    /// [`SkipReason::InvalidBox`].
    pub invalid_box: u64,
    /// [`SkipReason::OutsideFrame`].
    pub outside_frame: u64,
    /// [`SkipReason::TooFewPoints`].
    pub too_few_points: u64,
    /// [`SkipReason::TooFewTracked`].
    pub too_few_tracked: u64,
    /// [`SkipReason::FitFailed`].
    pub fit_failed: u64,
    /// [`SkipReason::DegenerateTransform`].
    pub degenerate_transform: u64,
    /// [`SkipReason::LeftFrame`].
    pub left_frame: u64,
    /// [`SkipReason::OpenCv`].
    pub opencv: u64,
}

impl SkipCounts {
    /// Count one skip for `reason`.
    pub fn record(&mut self, reason: SkipReason) {
        let counter = match reason {
            SkipReason::NoPreviousFrame => &mut self.no_previous_frame,
            SkipReason::InvalidFrame => &mut self.invalid_frame,
            SkipReason::InvalidBox => &mut self.invalid_box,
            SkipReason::OutsideFrame => &mut self.outside_frame,
            SkipReason::TooFewPoints => &mut self.too_few_points,
            SkipReason::TooFewTracked => &mut self.too_few_tracked,
            SkipReason::FitFailed => &mut self.fit_failed,
            SkipReason::DegenerateTransform => &mut self.degenerate_transform,
            SkipReason::LeftFrame => &mut self.left_frame,
            SkipReason::OpenCv => &mut self.opencv,
        };
        *counter += 1;
    }

    /// All skips.
    pub fn total(&self) -> u64 {
        self.no_previous_frame
            + self.invalid_frame
            + self.invalid_box
            + self.outside_frame
            + self.too_few_points
            + self.too_few_tracked
            + self.fit_failed
            + self.degenerate_transform
            + self.left_frame
            + self.opencv
    }
}
