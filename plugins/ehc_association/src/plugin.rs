//! The Bevy side: `Detections` in, `Tracks` out, one [`Tracker`] step per detections message.
use bevy::prelude::*;
use ehc_core::messages::{Detections, Tracks};
use ehc_core::{ControlStep, EhcPhase};

use crate::config::AssociationConfig;
use crate::tracker::{StepStats, Tracker};

/// Frame interval assumed for the very first frame when no [`ControlStep`] exists, seconds.
const FALLBACK_FRAME_INTERVAL_S: f64 = 1.0 / 30.0;

/// The tracker and what it last did; a camera-motion or replay tool may read it.
#[derive(Resource, Debug, Clone)]
pub struct AssociationState {
    /// The tracker.
    pub tracker: Tracker,
    /// Stamp of the last detections message, seconds.
    pub last_stamp_s: Option<f64>,
    /// What the last step did.
    pub last_step: StepStats,
    /// Detections messages processed.
    pub frames: u64,
}

/// The system set of the association system (in [`EhcPhase::Associate`]); order against it with
/// `.before(AssociationSystems)` / `.after(AssociationSystems)`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AssociationSystems;

/// Tracks detections with the corner Kalman filter and gated Hungarian matching. See the crate
/// docs.
#[derive(Debug, Clone, Default)]
pub struct AssociationPlugin {
    /// Kalman noise, gates and track lifecycle.
    pub config: AssociationConfig,
}

impl AssociationPlugin {
    /// The plugin with `config`.
    pub fn new(config: AssociationConfig) -> Self {
        Self { config }
    }
}

impl Plugin for AssociationPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<Detections>()
            .add_message::<Tracks>()
            .insert_resource(self.config.clone())
            .insert_resource(AssociationState {
                tracker: Tracker::new(self.config.clone()),
                last_stamp_s: None,
                last_step: StepStats::default(),
                frames: 0,
            })
            .add_systems(FixedUpdate, associate.in_set(EhcPhase::Associate).in_set(AssociationSystems));
    }
}

/// One tracker step per `Detections` message, in order; Δt from the stamps (the control step for
/// the first frame).
fn associate(
    mut detections: MessageReader<Detections>,
    mut tracks: MessageWriter<Tracks>,
    mut state: ResMut<AssociationState>,
    control_step: Option<Res<ControlStep>>,
) {
    let first_dt_s = control_step.map_or(FALLBACK_FRAME_INTERVAL_S, |s| s.dt_s);
    for frame in detections.read() {
        let dt_s = state.last_stamp_s.map_or(first_dt_s, |last| frame.stamp_s - last);
        state.last_stamp_s = Some(frame.stamp_s);
        state.last_step = state.tracker.step(dt_s, &frame.detections, None);
        state.frames += 1;
        tracks.write(Tracks {
            frame_id: frame.frame_id,
            stamp_s: frame.stamp_s,
            tracks: state.tracker.tracks().collect(),
        });
    }
}
