//! Written in `Decide`: what the mission did and why.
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

/// The ground base decided a tagged elephant is inside (or approaching) the protected area.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct IntrusionAlert {
    /// When.
    pub stamp_s: StampS,
    /// The tag.
    pub tag_id: u16,
    /// Its last position, ENU metres.
    pub position_m: Vec3,
}
