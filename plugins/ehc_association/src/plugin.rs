//! The Bevy side: `Detections` and `FlowMeasurements` in, `Tracks` out, one [`Tracker`] step per
//! camera frame that has either.
use bevy::prelude::*;
use ehc_core::messages::{Detections, FlowMeasurements, Tracks};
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
    /// Stamp of the last frame stepped, seconds.
    pub last_stamp_s: Option<f64>,
    /// What the last step did.
    pub last_step: StepStats,
    /// Frames stepped (each with detections, flow, or both).
    pub frames: u64,
    /// Of those, frames with flow but no detections.
    pub flow_only_frames: u64,
    /// The last frame stepped.
    pub last_frame_id: Option<u64>,
    /// Flow measurements ignored because their frame (without detections in the same step) was
    /// not newer than the last frame stepped: warping by their homography again would move the
    /// tracks twice.
    pub stale_flow_frames: u64,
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
            .add_message::<FlowMeasurements>()
            .add_message::<Tracks>()
            .insert_resource(self.config.clone())
            .insert_resource(AssociationState {
                tracker: Tracker::new(self.config.clone()),
                last_stamp_s: None,
                last_step: StepStats::default(),
                frames: 0,
                flow_only_frames: 0,
                last_frame_id: None,
                stale_flow_frames: 0,
            })
            .add_systems(FixedUpdate, associate.in_set(EhcPhase::Associate).in_set(AssociationSystems));
    }
}

/// One camera frame's inputs this step.
struct FrameInputs<'a> {
    frame_id: u64,
    stamp_s: f64,
    detections: Option<&'a Detections>,
    flow: Option<&'a FlowMeasurements>,
}

/// One tracker step per camera frame with `Detections`, `FlowMeasurements` or both (paired by
/// frame id), in frame order; Δt from the stamps (the control step for the first frame).
fn associate(
    mut detections: MessageReader<Detections>,
    mut flow: MessageReader<FlowMeasurements>,
    mut tracks: MessageWriter<Tracks>,
    mut state: ResMut<AssociationState>,
    control_step: Option<Res<ControlStep>>,
) {
    let first_dt_s = control_step.map_or(FALLBACK_FRAME_INTERVAL_S, |s| s.dt_s);
    let mut frames: Vec<FrameInputs> = detections
        .read()
        .map(|d| FrameInputs { frame_id: d.frame_id, stamp_s: d.stamp_s, detections: Some(d), flow: None })
        .collect();
    for f in flow.read() {
        match frames.iter_mut().find(|x| x.frame_id == f.frame_id && x.flow.is_none()) {
            Some(x) => x.flow = Some(f),
            None => frames.push(FrameInputs {
                frame_id: f.frame_id,
                stamp_s: f.stamp_s,
                detections: None,
                flow: Some(f),
            }),
        }
    }
    // Stable: detections messages of one frame id keep their order.
    frames.sort_by_key(|f| f.frame_id);
    for frame in frames {
        if frame.detections.is_none() && state.last_frame_id.is_some_and(|last| frame.frame_id <= last) {
            state.stale_flow_frames += 1;
            continue;
        }
        state.last_frame_id = Some(frame.frame_id);
        let dt_s = state.last_stamp_s.map_or(first_dt_s, |last| frame.stamp_s - last);
        state.last_stamp_s = Some(frame.stamp_s);
        let dets = frame.detections.map(|d| d.detections.as_slice());
        let covered = frame.detections.map_or(&[][..], |d| d.covered.as_slice());
        state.last_step = state.tracker.step_frame_covered(dt_s, dets, covered, frame.flow);
        state.frames += 1;
        state.flow_only_frames += u64::from(dets.is_none());
        tracks.write(Tracks {
            frame_id: frame.frame_id,
            stamp_s: frame.stamp_s,
            tracks: state.tracker.tracks().collect(),
        });
    }
}
