//! Written in `Perceive` (detections) and `Associate` (tracks).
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
    /// Diagonal of the corner-state covariance (x_tl, y_tl, x_br, y_br), pixels².
    pub corner_variance: [f32; 4],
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
