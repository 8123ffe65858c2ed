//! What one flow step measured: a box per track, the camera's motion, and what was skipped why.
use ehc_core::messages::PixelBox;

/// How well a robust fit is supported by the points.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitQuality {
    /// Points sampled in the previous frame (Shi-Tomasi corners in a box, grid points outside).
    pub points_sampled: u32,
    /// Of those, points that Lucas-Kanade tracked, that stayed in the frame and that passed the
    /// forward-backward check: the points the fit was given.
    pub points_tracked: u32,
    /// Of those, RANSAC inliers of the fitted transform: the points used.
    pub inliers: u32,
    /// `inliers / points_tracked`, 0..1.
    pub inlier_ratio: f32,
}

impl FitQuality {
    /// The quality of a fit given `points_tracked` points and RANSAC's inlier `mask` over them.
    pub fn from_mask(points_sampled: u32, points_tracked: u32, mask: impl IntoIterator<Item = u8>) -> Self {
        let inliers = mask.into_iter().filter(|&v| v != 0).count() as u32;
        Self { points_sampled, points_tracked, inliers, inlier_ratio: inliers as f32 / points_tracked as f32 }
    }
}

/// A track's box moved by optical flow from the previous frame into this one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxMeasurement {
    /// The track whose previous-frame box was moved.
    pub track_id: u64,
    /// The box in this frame, pixels: the previous box's centre mapped by [`affine`](Self::affine),
    /// its width and height multiplied by the fitted scale (the in-plane rotation moves the centre
    /// but does not turn the axis-aligned box). Camera motion is included: this is where the
    /// object is in this frame, not where it moved relative to the background.
    pub bbox: PixelBox,
    /// The fitted similarity (rotation, uniform scale, translation), row-major 2×3
    /// `[a, -b, tx, b, a, ty]`, previous-frame pixels → this frame's pixels.
    pub affine: [f64; 6],
    /// Uniform scale of `affine` (`sqrt(a² + b²)`).
    pub scale: f64,
    /// Rotation of `affine`, radians, counter-clockwise in image axes (x right, y down).
    pub rotation_rad: f64,
    /// Support of the fit.
    pub quality: FitQuality,
}

impl BoxMeasurement {
    /// Where the fitted transform sends the previous-frame point `(x, y)`.
    pub fn map_point(&self, x: f64, y: f64) -> (f64, f64) {
        map_affine(&self.affine, x, y)
    }
}

/// Where the row-major 2×3 affine `m` sends `(x, y)`.
pub(crate) fn map_affine(m: &[f64; 6], x: f64, y: f64) -> (f64, f64) {
    (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5])
}

/// The camera's motion between the two frames, seen in the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMotion {
    /// Homography, row-major 3×3 with `h[8] == 1`, previous-frame pixels → this frame's pixels
    /// (what `ehc_association`'s `CornerKalman::warp_by_homography` takes, as nalgebra's
    /// `Matrix3::from_row_slice(&h)`).
    pub homography: [f64; 9],
    /// Support of the fit.
    pub quality: FitQuality,
}

impl CameraMotion {
    /// Where the homography sends the previous-frame point `(x, y)`; `None` at infinity.
    pub fn map_point(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        map_homography(&self.homography, x, y)
    }
}

/// Where the row-major homography `h` sends `(x, y)`; `None` when the point goes to infinity.
pub(crate) fn map_homography(h: &[f64; 9], x: f64, y: f64) -> Option<(f64, f64)> {
    let w = h[6] * x + h[7] * y + h[8];
    if !w.is_finite() || w.abs() < 1e-12 {
        return None;
    }
    Some(((h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w))
}

/// Why a box (or the background) got no measurement this frame. A skipped measurement is never
/// a wrong one: the consumer predicts instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum SkipReason {
    /// The first frame, or the first after an invalid frame or a change of frame size.
    #[error("no previous frame to track from")]
    NoPreviousFrame,
    /// This frame is empty, smaller than the Lucas-Kanade window or its buffer has the wrong length.
    #[error("the frame is empty, too small or malformed")]
    InvalidFrame,
    /// The box has a non-finite coordinate or `x_max < x_min` / `y_max < y_min`.
    #[error("the box is not finite or inverted")]
    InvalidBox,
    /// The part of the box inside the frame is thinner than `box_min_side_px` (this includes
    /// boxes entirely outside the frame).
    #[error("the box is (nearly) outside the frame or too small")]
    OutsideFrame,
    /// Fewer Shi-Tomasi corners (or background grid points) than the fit needs.
    #[error("too few corners to track")]
    TooFewPoints,
    /// Too few points survived Lucas-Kanade, leaving the frame and the forward-backward check.
    #[error("too few points tracked through the forward-backward check")]
    TooFewTracked,
    /// RANSAC found no transform, or too few / too small a share of inliers.
    #[error("no transform with enough inliers")]
    FitFailed,
    /// The transform is not finite, singular, or changes scale, rotation or perspective more
    /// than the limits allow.
    #[error("degenerate or implausible transform")]
    DegenerateTransform,
    /// The moved box is (nearly) outside this frame.
    #[error("the moved box left the frame")]
    LeftFrame,
    /// OpenCV returned an error (see [`FlowTracker::last_error`](crate::FlowTracker::last_error)).
    #[error("OpenCV error")]
    OpenCv,
}

/// A track that got no flow measurement this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkippedBox {
    /// The track.
    pub track_id: u64,
    /// Why.
    pub reason: SkipReason,
}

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
