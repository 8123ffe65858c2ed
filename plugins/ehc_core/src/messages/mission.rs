//! Written in `Decide`: what the ground base and the mission decided, and why.
use bevy::prelude::*;

use super::sensing::StampS;

/// Something the mission (or a failsafe) did, with its reason, for logs and the run report.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct MissionEvent {
    /// When.
    pub stamp_s: StampS,
    /// Short machine-readable kind, e.g. `waypoint_reached`, `return_low_battery`.
    pub kind: String,
    /// Human-readable reason.
    pub reason: String,
}

/// Whether a tagged elephant came into or left the protected area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IntrusionKind {
    /// It is inside (by at least the geofence's entry margin).
    Entered,
    /// It is outside again (by at least the exit margin).
    Left,
}

/// The ground base's geofence decided a tagged elephant entered or left the protected area.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct IntrusionEvent {
    /// Entered or left.
    pub kind: IntrusionKind,
    /// When the report that decided it was received.
    pub stamp_s: StampS,
    /// The tag.
    pub tag_id: u16,
    /// The herd the tag belongs to, if configured.
    pub herd: Option<String>,
    /// The tag's position, ENU metres.
    pub position_m: Vec3,
}

/// The ground base asks for the drone: a tagged elephant is inside the protected area. The
/// mission consumes it (mission issue).
#[derive(Message, Debug, Clone, PartialEq)]
pub struct DispatchRequest {
    /// When.
    pub stamp_s: StampS,
    /// The tag to go to.
    pub tag_id: u16,
    /// Its latest position, ENU metres.
    pub position_m: Vec3,
    /// Its velocity estimated from consecutive reports, ENU m/s (zero with one report).
    pub velocity_m_s: Vec3,
}
