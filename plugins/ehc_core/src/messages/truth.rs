//! What a camera frame really shows, from backends that know it (the simulator; a labelled
//! replay). Written in `Sense` beside the frame; read by simulated sensors (the simulated
//! detector) and by evaluation, never by autonomy logic that must also run on hardware.
use bevy::prelude::*;

use super::perception::PixelBox;
use super::sensing::StampS;

/// One object in the camera's view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthObject {
    /// The object's identity in the world (stable over the run).
    pub id: u64,
    /// COCO class id (21 = elephant).
    pub class_id: u16,
    /// Its visible extent in the frame, clipped to the frame, pixels.
    pub bbox: PixelBox,
    /// Share of the object's projected area that is not hidden by other objects, 0..1.
    pub visible_fraction: f32,
}

/// The truth of one camera frame: every object at least partly visible in it.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct CameraTruth {
    /// The frame this describes (`CameraFrame::frame_id`).
    pub frame_id: u64,
    /// That frame's stamp.
    pub stamp_s: StampS,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The visible objects.
    pub objects: Vec<TruthObject>,
    /// Where the camera was (simulated sensors derive camera motion from it), if known.
    pub camera: Option<TruthCamera>,
}

/// The camera's true pose and focal length for one frame (principal point at the image centre).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthCamera {
    /// Optical centre, ENU metres.
    pub position_m: Vec3,
    /// Camera → world rotation (camera x right, y down, z forward).
    pub rotation: Quat,
    /// Focal length, pixels.
    pub focal_px: f32,
}
