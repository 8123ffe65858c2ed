//! The phases of one ehc control step, in one page.
//!
//! Every system of every ehc plugin runs in [`FixedUpdate`] inside one of these chained sets, so the
//! data flow of the whole application reads top to bottom:
//!
//! | phase | who runs there | reads | writes |
//! |---|---|---|---|
//! | [`Sense`](EhcPhase::Sense) | backends only (sim world, serial XBee, camera, MAVLink) | hardware / simulated world | raw sensor messages: `RadioBytes`, `NmeaSentence`, `CameraFrame`, `VehicleState`, `FlightControllerEvent`; `CameraTruth` where the backend knows it |
//! | [`Perceive`](EhcPhase::Perceive) | tag radio, GPS, detector, optical-flow tracker | raw sensor messages; the flow tracker and the detector's tile attention also the previous step's `Tracks` | `TagReport`, `GpsFix`, `Detections` (every N-th frame), `FlowMeasurements` (every frame) |
//! | [`Associate`](EhcPhase::Associate) | Kalman filter and matching | `Detections`, `FlowMeasurements` | `Tracks` (every frame with either) |
//! | [`Decide`](EhcPhase::Decide) | mission state machine, failsafes | tracks, fixes, vehicle state | `MissionEvent`, targets, waypoints |
//! | [`Control`](EhcPhase::Control) | PID visual servo, waypoint follower, flight envelope | targets, vehicle state | `VelocityCommand`, `SoundCommand`, `CameraCommand`, `GimbalCommand` |
//! | [`Act`](EhcPhase::Act) | backends only | commands | actuators / simulated forces |
//!
//! Tracking is the paper's pipeline unrolled: on every camera frame the flow tracker (`Perceive`)
//! moves the tracks of the *previous* frame's `Tracks` into this frame and measures the camera's
//! motion; the association (`Associate`) warps its tracks by that motion, predicts, matches the
//! frame's detections if the detector ran on it, updates the other tracks with their flow boxes
//! and writes this frame's `Tracks`, which the flow tracker reads on the next frame.
//!
//! Simulated physics (rapier) steps in `FixedPostUpdate`, i.e. after `Act`; the next step's `Sense`
//! reads its result. Nothing else about ordering is promised: order your own systems with
//! `.in_set(EhcPhase::X)` and, inside a phase, `.before/.after` the public sets a plugin exports.
use bevy::prelude::*;

/// The chained phases of a control step (see the module docs for the table).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EhcPhase {
    /// Backends publish what sensors measured.
    Sense,
    /// Decode, detect, flow: raw data becomes observations.
    Perceive,
    /// Kalman prediction/update and detection-to-track matching.
    Associate,
    /// The mission decides what to do.
    Decide,
    /// Controllers turn decisions into velocity and actuator commands.
    Control,
    /// Backends apply commands to the (real or simulated) vehicle.
    Act,
}

impl EhcPhase {
    /// All phases in execution order.
    pub const ALL: [EhcPhase; 6] = [
        EhcPhase::Sense,
        EhcPhase::Perceive,
        EhcPhase::Associate,
        EhcPhase::Decide,
        EhcPhase::Control,
        EhcPhase::Act,
    ];
}

/// Chains the phases in `FixedUpdate`. Called by [`crate::EhcCorePlugin`].
pub(crate) fn configure_phases(app: &mut App) {
    app.configure_sets(
        FixedUpdate,
        (
            EhcPhase::Sense,
            EhcPhase::Perceive,
            EhcPhase::Associate,
            EhcPhase::Decide,
            EhcPhase::Control,
            EhcPhase::Act,
        )
            .chain(),
    );
}
