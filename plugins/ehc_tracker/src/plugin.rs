//! The Bevy side: `CameraFrame` + the previous frame's `Tracks` in, `FlowMeasurements` out.
use bevy::prelude::*;
use ehc_core::EhcPhase;
use ehc_core::messages::{CameraFrame, FlowMeasurements, PixelBox, Tracks};

use crate::config::FlowConfig;
use crate::image::GreyOrRgbImage;
use crate::measurement::SkipCounts;
use crate::tracker::FlowTracker;

/// What the flow tracker did since the app started.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlowStats {
    /// Camera frames processed (= `FlowMeasurements` written).
    pub frames: u64,
    /// Box measurements written.
    pub box_measurements: u64,
    /// Box measurements skipped, by reason.
    pub box_skips: SkipCounts,
    /// Background homographies written.
    pub homographies: u64,
    /// Frames without a background homography, by reason.
    pub background_skips: SkipCounts,
    /// Frames whose previous frame had no `Tracks` message (the latest one was for another frame),
    /// so no box was tracked.
    pub frames_without_tracks: u64,
    /// The last OpenCV error that made a whole frame skip ([`SkipReason::OpenCv`](crate::SkipReason::OpenCv)), with its frame.
    pub last_opencv_error: Option<String>,
}

/// The tracker, the latest `Tracks`, and the counters.
#[derive(Resource, Debug)]
pub struct FlowTrackerState {
    /// The flow tracker (holds the previous frame's pyramid).
    pub tracker: FlowTracker,
    /// Counters.
    pub stats: FlowStats,
    /// The id of the last frame processed.
    previous_frame_id: Option<u64>,
    /// The newest `Tracks` message seen: its frame id and boxes.
    latest_tracks: Option<(u64, Vec<(u64, PixelBox)>)>,
}

/// The flow tracker's systems (in [`EhcPhase::Perceive`]).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FlowSystems;

/// Adds the flow tracker: see the crate docs.
#[derive(Debug, Clone, Default)]
pub struct FlowTrackerPlugin {
    /// `[tracker]` configuration.
    pub config: FlowConfig,
}

impl Plugin for FlowTrackerPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<FlowMeasurements>()
            .insert_resource(self.config.clone())
            .insert_resource(FlowTrackerState {
                tracker: FlowTracker::new(self.config.clone()),
                stats: FlowStats::default(),
                previous_frame_id: None,
                latest_tracks: None,
            })
            .configure_sets(FixedUpdate, FlowSystems.in_set(EhcPhase::Perceive))
            .add_systems(FixedUpdate, track_frames.in_set(FlowSystems));
    }
}

fn track_frames(
    mut frames: MessageReader<CameraFrame>,
    mut tracks: MessageReader<Tracks>,
    mut state: ResMut<FlowTrackerState>,
    mut out: MessageWriter<FlowMeasurements>,
) {
    let state = &mut *state;
    for t in tracks.read() {
        if state.latest_tracks.as_ref().is_none_or(|(id, _)| t.frame_id >= *id) {
            let boxes = t.tracks.iter().map(|tr| (tr.id, tr.bbox)).collect();
            state.latest_tracks = Some((t.frame_id, boxes));
        }
    }
    for frame in frames.read() {
        let image = GreyOrRgbImage::Rgb { width: frame.width, height: frame.height, data: &frame.rgb };
        let boxes: &[(u64, PixelBox)] = match (&state.latest_tracks, state.previous_frame_id) {
            (Some((tracks_frame, boxes)), Some(prev)) if *tracks_frame == prev => boxes,
            (_, Some(_)) => {
                state.stats.frames_without_tracks += 1;
                &[]
            }
            _ => &[],
        };
        let had_previous = state.tracker.previous_frame_size() == Some((frame.width, frame.height));
        let result = state.tracker.track(&image, boxes);
        let tracked_from =
            state.previous_frame_id.filter(|_| had_previous && state.tracker.previous_frame_size().is_some());
        if let Some(err) = state.tracker.last_error() {
            state.stats.last_opencv_error = Some(format!("frame {}: {err}", frame.frame_id));
        }
        let stats = &mut state.stats;
        stats.frames += 1;
        stats.box_measurements += result.measurements.len() as u64;
        result.skipped.iter().for_each(|s| stats.box_skips.record(s.reason));
        match result.background {
            Ok(_) => stats.homographies += 1,
            Err(reason) => stats.background_skips.record(reason),
        }
        state.previous_frame_id = state.tracker.previous_frame_size().map(|_| frame.frame_id);
        out.write(FlowMeasurements {
            frame_id: frame.frame_id,
            stamp_s: frame.stamp_s,
            previous_frame_id: tracked_from,
            background: result.background,
            measurements: result.measurements,
            skipped: result.skipped,
        });
    }
}
