//! Written in `Perceive` (detections, optical-flow measurements) and `Associate` (tracks).
//!
//! The optical-flow types ([`FlowMeasurements`] and its parts) live here, not in the tracker
//! crate, so that the association can consume flow without depending on OpenCV: any producer
//! of box motion and camera motion (another flow implementation, a replay) can feed it.
use bevy::prelude::*;

use super::sensing::StampS;

/// An axis-aligned box in image pixels (top-left and bottom-right corners).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PixelBox {
    /// Left, pixels.
    pub x_min: f32,
    /// Top, pixels.
    pub y_min: f32,
    /// Right, pixels.
    pub x_max: f32,
    /// Bottom, pixels.
    pub y_max: f32,
}

impl PixelBox {
    /// Width, pixels (0 if degenerate).
    pub fn width(&self) -> f32 {
        (self.x_max - self.x_min).max(0.0)
    }
    /// Height, pixels (0 if degenerate).
    pub fn height(&self) -> f32 {
        (self.y_max - self.y_min).max(0.0)
    }
    /// Area, square pixels.
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }
    /// Centre, pixels.
    pub fn center(&self) -> Vec2 {
        Vec2::new(0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max))
    }
    /// Whether the point lies inside (left and top edges included, right and bottom excluded).
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.x_min && p.x < self.x_max && p.y >= self.y_min && p.y < self.y_max
    }
    /// Intersection over union with `other` (0 when either box is empty).
    pub fn iou(&self, other: &PixelBox) -> f32 {
        let w = (self.x_max.min(other.x_max) - self.x_min.max(other.x_min)).max(0.0);
        let h = (self.y_max.min(other.y_max) - self.y_min.max(other.y_min)).max(0.0);
        let inter = w * h;
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// One detected object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Box in frame pixels.
    pub bbox: PixelBox,
    /// COCO class id (21 = elephant).
    pub class_id: u16,
    /// Confidence, 0..1.
    pub score: f32,
}

/// All detections computed on one camera frame.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct Detections {
    /// The frame they were computed on.
    pub frame_id: u64,
    /// That frame's stamp.
    pub stamp_s: StampS,
    /// The detections.
    pub detections: Vec<Detection>,
    /// The regions of the frame the detector looked at (e.g. the scheduled tile); empty means the
    /// whole frame. A track outside them was not looked for, so it has not been missed.
    pub covered: Vec<PixelBox>,
}

/// Where a track's box in this frame came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BoxSource {
    /// Updated with a detector measurement.
    Detection,
    /// Updated with the optical-flow measurement.
    Flow,
    /// No measurement: Kalman prediction only.
    Prediction,
}

/// One tracked object in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Track id, never reused in a run.
    pub id: u64,
    /// Estimated box.
    pub bbox: PixelBox,
    /// COCO class id.
    pub class_id: u16,
    /// Frames since the track was born.
    pub age_frames: u32,
    /// Frames since the last detection matched it.
    pub frames_since_detection: u32,
    /// Whether it has been confirmed (enough hits).
    pub confirmed: bool,
    /// Where this frame's box came from.
    pub source: BoxSource,
    /// Covariance of the estimated corners `[x_tl, y_tl, x_br, y_br]` (the position block of the
    /// Kalman state covariance), row-major, pixels².
    pub corner_covariance: [[f32; 4]; 4],
}

impl Track {
    /// Variance of each corner coordinate `[x_tl, y_tl, x_br, y_br]`, pixels² (the diagonal of
    /// [`corner_covariance`](Self::corner_covariance)).
    pub fn corner_variance(&self) -> [f32; 4] {
        std::array::from_fn(|i| self.corner_covariance[i][i])
    }
}

/// The tracker's output for one frame.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct Tracks {
    /// The frame.
    pub frame_id: u64,
    /// That frame's stamp.
    pub stamp_s: StampS,
    /// Live tracks.
    pub tracks: Vec<Track>,
}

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
pub fn map_affine(m: &[f64; 6], x: f64, y: f64) -> (f64, f64) {
    (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5])
}

/// The camera's motion between two frames, seen in the background.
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
pub fn map_homography(h: &[f64; 9], x: f64, y: f64) -> Option<(f64, f64)> {
    let w = h[6] * x + h[7] * y + h[8];
    if !w.is_finite() || w.abs() < 1e-12 {
        return None;
    }
    Some(((h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w))
}

/// Why a box (or the background) got no flow measurement this frame. A skipped measurement is
/// never a wrong one: the consumer predicts instead.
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
    /// The part of the box inside the frame is thinner than the tracker's smallest box side
    /// (this includes boxes entirely outside the frame).
    #[error("the box is (nearly) outside the frame or too small")]
    OutsideFrame,
    /// Fewer corners (or background points) than the fit needs.
    #[error("too few corners to track")]
    TooFewPoints,
    /// Too few points survived tracking, leaving the frame and the forward-backward check.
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
    /// The image library returned an error (the producer keeps its text).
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

/// The optical-flow measurements of one camera frame: every track of the previous frame's
/// [`Tracks`] moved into this one, and the camera's motion between the two frames. Written in
/// `Perceive`, once per camera frame, by the optical-flow tracker; read in `Associate`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct FlowMeasurements {
    /// The frame measured into.
    pub frame_id: u64,
    /// That frame's stamp.
    pub stamp_s: StampS,
    /// The frame measured from (`None` for the first frame, or after an invalid one).
    pub previous_frame_id: Option<u64>,
    /// The background homography (previous → this frame), or why there is none.
    pub background: Result<CameraMotion, SkipReason>,
    /// The boxes moved by flow, one per track that could be measured.
    pub measurements: Vec<BoxMeasurement>,
    /// The tracks that could not, and why.
    pub skipped: Vec<SkippedBox>,
}

impl FlowMeasurements {
    /// The background homography, row-major 3×3 (previous → this frame), if measured.
    pub fn homography(&self) -> Option<[f64; 9]> {
        self.background.as_ref().ok().map(|m| m.homography)
    }

    /// The measured box of `track_id`, if it has one.
    pub fn measurement(&self, track_id: u64) -> Option<&BoxMeasurement> {
        self.measurements.iter().find(|m| m.track_id == track_id)
    }
}

/// One place in the frame where the detector should look closely: a zoom tile is centred on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FocusHint {
    /// Where the object is expected, frame pixels.
    pub center_px: Vec2,
    /// The object's expected size in the frame, `√(w·h)` pixels (sizes the zoom tile so the object
    /// spans enough network pixels); 0 or less when unknown.
    pub expected_size_px: f32,
    /// 1-σ uncertainty of `center_px`, pixels (the tile grows to cover about 2σ of it).
    pub uncertainty_px: f32,
    /// Who gave the hint (e.g. the collar's tag id), for logs; not interpreted by the detector.
    pub source_id: u64,
}

/// Places the detector should look at closely in the frames from `stamp_s` on (e.g. a collar's
/// GPS fix projected into the image). Written in `Perceive` or earlier by whoever knows; the
/// detector keeps the newest message and drops hints older than its own limit. An empty list
/// withdraws every hint.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct DetectorFocus {
    /// The frame the hints were computed for (the newest camera frame the writer saw).
    pub frame_id: u64,
    /// That frame's stamp.
    pub stamp_s: StampS,
    /// The hints.
    pub hints: Vec<FocusHint>,
}
