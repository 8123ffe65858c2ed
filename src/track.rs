//! `ehc track --images`: the full tracking pipeline on a MOTChallenge-layout image sequence.
//!
//! The frames are replayed through the same plugins the drone runs, in one Bevy app with a
//! simulated clock at the sequence's frame rate: each step, the replay (as the camera backend,
//! in `Sense`) publishes frame `k` as a `CameraFrame` and, on the frames the detector is to run
//! on (`1, 1 + N, 1 + 2N, ...` for `--detect-every N`), that frame's file detections as
//! `Detections`; the optical-flow tracker (`Perceive`) moves frame `k − 1`'s `Tracks` into frame
//! `k` and measures the camera's motion; the association (`Associate`) compensates that motion,
//! predicts, matches detections when there are any, updates the other tracks with their flow
//! boxes and writes frame `k`'s `Tracks`.
//!
//! A frame's result rows are its confirmed tracks whose box was measured in that frame (matched
//! to a detection, or moved by flow), as in the detections-only path (which writes the matched
//! ones): coasting predictions are not written. The score column is the track's last matched
//! detection's.
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use bevy::prelude::*;
use ehc_association::mot::{MOT_CLASS_ID, MotDetection, MotResult, SeqInfo};
use ehc_association::{AssociationConfig, AssociationPlugin, AssociationState, AssociationSystems};
use ehc_core::EhcCorePlugin;
use ehc_core::messages::{BoxSource, CameraFrame, Detection, Detections, PixelBox, Tracks};
use ehc_tracker::{FlowConfig, FlowTrackerPlugin, FlowTrackerState, ImageSequence};

/// What one image-sequence run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageTrackStats {
    /// Frames read and tracked.
    pub frames: u32,
    /// Frames the detections were used on.
    pub detection_frames: u32,
    /// Result rows whose box came from a detection.
    pub rows_from_detections: usize,
    /// Result rows whose box came from optical flow.
    pub rows_from_flow: usize,
    /// Frames with a measured background homography.
    pub homographies: u64,
}

/// Each step's `Tracks`, drained by the replay after the step.
#[derive(Resource, Default)]
struct Collected(Vec<Tracks>);

fn collect(mut tracks: MessageReader<Tracks>, mut out: ResMut<Collected>) {
    out.0.extend(tracks.read().cloned());
}

/// The drone's tracking stages in one Bevy app with a simulated clock at the footage's frame
/// rate: the optical-flow tracker and the association, fed one frame (and, on detection frames,
/// that frame's detections) per fixed step. Shared by `ehc track --images` (detections from a
/// file) and `ehc replay` (the real detector).
pub struct TrackingPipeline {
    app: App,
    dt_s: f64,
}

/// What one [`TrackingPipeline::step`] produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameOutput {
    /// The frame's result rows (confirmed tracks measured in it, by detection or flow), by id.
    pub rows: Vec<MotResult>,
    /// Of those, rows whose box came from optical flow.
    pub rows_from_flow: usize,
    /// Every live track's box after the step (the detector's attention for the next run).
    pub live_boxes: Vec<PixelBox>,
}

impl TrackingPipeline {
    /// The flow tracker and the association at `frame_rate_hz`.
    pub fn new(frame_rate_hz: f64, association: &AssociationConfig, flow: &FlowConfig) -> Self {
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins,
            EhcCorePlugin::simulated(frame_rate_hz, 1),
            FlowTrackerPlugin { config: flow.clone() },
            AssociationPlugin::new(association.clone()),
        ))
        .init_resource::<Collected>()
        .add_systems(FixedUpdate, collect.after(AssociationSystems));
        // The first update only initialises time; no fixed step runs.
        app.update();
        Self { app, dt_s: 1.0 / frame_rate_hz }
    }

    /// Tracks 1-based frame `frame` (`width × height` RGB8 `rgb`), with `detections` run on it
    /// when there are any (`covered`: where the detector looked; empty for the whole frame).
    pub fn step(
        &mut self,
        frame: u32,
        width: u32,
        height: u32,
        rgb: Arc<[u8]>,
        detections: Option<(Vec<Detection>, Vec<PixelBox>)>,
    ) -> FrameOutput {
        let stamp_s = f64::from(frame - 1) * self.dt_s;
        let frame_id = u64::from(frame);
        let world = self.app.world_mut();
        world.write_message(CameraFrame { frame_id, stamp_s, width, height, rgb });
        if let Some((detections, covered)) = detections {
            world.write_message(Detections { frame_id, stamp_s, detections, covered });
        }
        self.app.update();

        let tracks = std::mem::take(&mut self.app.world_mut().resource_mut::<Collected>().0);
        let state = self.app.world().resource::<AssociationState>();
        let mut out = FrameOutput::default();
        for t in tracks.iter().filter(|t| t.frame_id == frame_id) {
            out.live_boxes = t.tracks.iter().map(|tr| tr.bbox).collect();
            for track in t.tracks.iter().filter(|tr| tr.confirmed && tr.source != BoxSource::Prediction) {
                let score = state
                    .tracker
                    .tracks_with_scores()
                    .find(|(other, _)| other.id == track.id)
                    .map_or(1.0, |(_, s)| s);
                out.rows.push(MotResult { frame, id: track.id, bbox: track.bbox, score });
                if track.source == BoxSource::Flow {
                    out.rows_from_flow += 1;
                }
            }
        }
        out.rows.sort_by_key(|r| r.id);
        out
    }

    /// Frames with a measured background homography so far.
    pub fn homographies(&self) -> u64 {
        self.app.world().resource::<FlowTrackerState>().stats.homographies
    }
}

/// Track the sequence `images` (frames `1..=seqinfo.seq_length`) with `detections` used on every
/// `detect_every`-th frame. Fails, naming the file, on a missing or unreadable frame or one whose
/// size is not `seqinfo`'s.
pub fn track_image_sequence(
    images: &mut ImageSequence,
    seqinfo: &SeqInfo,
    detections: &[MotDetection],
    association: &AssociationConfig,
    flow: &FlowConfig,
    detect_every: u32,
) -> Result<(Vec<MotResult>, ImageTrackStats)> {
    anyhow::ensure!(detect_every >= 1, "--detect-every must be at least 1, got {detect_every}");
    let mut pipeline = TrackingPipeline::new(seqinfo.frame_rate_hz, association, flow);
    let mut by_frame: Vec<Vec<Detection>> = vec![Vec::new(); seqinfo.seq_length as usize + 1];
    for d in detections.iter().filter(|d| d.frame <= seqinfo.seq_length) {
        by_frame[d.frame as usize].push(Detection { bbox: d.bbox, class_id: MOT_CLASS_ID, score: d.score });
    }
    let mut stats = ImageTrackStats::default();
    let mut results = Vec::new();
    for frame in 1..=seqinfo.seq_length {
        let image = images.read_rgb(frame).with_context(|| format!("frame {frame} of {}", seqinfo.name))?;
        let detections = (frame - 1).is_multiple_of(detect_every).then(|| {
            stats.detection_frames += 1;
            (std::mem::take(&mut by_frame[frame as usize]), Vec::new())
        });
        let out = pipeline.step(frame, image.width, image.height, image.rgb.into(), detections);
        stats.frames += 1;
        stats.rows_from_flow += out.rows_from_flow;
        stats.rows_from_detections += out.rows.len() - out.rows_from_flow;
        results.extend(out.rows);
    }
    stats.homographies = pipeline.homographies();
    Ok((results, stats))
}

/// Open the sequence `dir` as `seqinfo` describes it (`imDir`, `imExt`, `imWidth` × `imHeight`).
pub fn open_sequence(dir: &Path, seqinfo: &SeqInfo) -> Result<ImageSequence> {
    Ok(ImageSequence::open(
        dir,
        seqinfo.image_dir.as_deref(),
        seqinfo.image_ext.as_deref(),
        Some((seqinfo.image_width_px, seqinfo.image_height_px)),
    )?)
}
