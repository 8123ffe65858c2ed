//! The messages that cross plugin boundaries, grouped by the phase that writes them.
//!
//! Coordinates: the world frame is local ENU (x east, y north, z up, metres) anchored at the
//! ground base ([`crate::world::GeoOrigin`]). Vehicle body frame for commands is forward-right-up
//! with yaw rate positive clockwise seen from above (the MAVLink convention turned upright).
//! Image coordinates are pixels, origin top-left, x right, y down.
use bevy::prelude::*;

mod mission;
mod perception;
mod sensing;
mod truth;
mod vehicle;

pub use mission::*;
pub use perception::*;
pub use sensing::*;
pub use truth::*;
pub use vehicle::*;

/// Registers every ehc message with the app (called by [`crate::EhcCorePlugin`]).
pub(crate) fn register_messages(app: &mut App) {
    app.add_message::<RadioBytes>()
        .add_message::<NmeaSentence>()
        .add_message::<TagReport>()
        .add_message::<GpsFix>()
        .add_message::<CameraFrame>()
        .add_message::<CameraTruth>()
        .add_message::<Detections>()
        .add_message::<DetectorFocus>()
        .add_message::<FlowMeasurements>()
        .add_message::<Tracks>()
        .add_message::<VehicleState>()
        .add_message::<VelocityCommand>()
        .add_message::<SoundCommand>()
        .add_message::<CameraCommand>()
        .add_message::<GimbalCommand>()
        .add_message::<FlightControllerEvent>()
        .add_message::<MissionEvent>()
        .add_message::<IntrusionEvent>()
        .add_message::<DispatchRequest>();
}
