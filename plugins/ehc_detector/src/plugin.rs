//! The Bevy side: [`DetectorPlugin`] runs a [`FrameDetector`] every N-th camera frame.
use std::sync::{Arc, Mutex};

use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, futures_lite::future};
use ehc_core::messages::{CameraFrame, CameraTruth, Detections, MissionEvent, PixelBox, Tracks};
use ehc_core::{EhcPhase, SeededRng};
use rand::Rng;

use crate::config::DetectorConfig;
use crate::detector::{DetectionRun, FrameDetector, FrameInput, OnnxTileInference, TileInference};
use crate::error::DetectorError;
use crate::labels::LabelMap;
use crate::simulated::SimulatedSsd;

/// The detector's system set, in [`EhcPhase::Perceive`].
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DetectorSystems;

/// Boxed tile inference, so one plugin type serves the network and its simulation.
pub type DynTileInference = Box<dyn TileInference>;

impl<T: TileInference + ?Sized> TileInference for Box<T> {
    fn infer_tile(
        &mut self,
        frame: &FrameInput<'_>,
        tile: crate::tiles::TileRect,
        out: &mut Vec<ehc_core::messages::Detection>,
    ) -> Result<(), DetectorError> {
        (**self).infer_tile(frame, tile, out)
    }
}

/// What the detector looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectorInput {
    /// `CameraFrame` pixels (the network).
    Pixels,
    /// `CameraTruth` objects (the simulated network; no pixels needed).
    Truth,
}

/// The detector's state: the detector itself (absent while a task holds it), the boxes last
/// tracked (the scheduler's attention), counters and the last error.
#[derive(Resource)]
pub struct DetectorState {
    detector: Option<FrameDetector<DynTileInference>>,
    in_flight: Option<Task<(FrameDetector<DynTileInference>, Result<DetectionRun, DetectorError>, f64)>>,
    input: DetectorInput,
    every_n: u64,
    on_task_pool: bool,
    tracked: Vec<PixelBox>,
    /// Frames seen (of the input kind).
    pub frames_seen: u64,
    /// Frames on which a run was due but the previous one was still running (task pool only).
    pub frames_skipped_busy: u64,
    /// Runs that failed.
    pub errors: u64,
    /// The last error, as text.
    pub last_error: Option<String>,
}

impl DetectorState {
    /// The detector, unless a task holds it right now.
    pub fn detector(&self) -> Option<&FrameDetector<DynTileInference>> {
        self.detector.as_ref()
    }

    /// Whether a run is in progress on the task pool.
    pub fn busy(&self) -> bool {
        self.in_flight.is_some()
    }
}

/// Runs the tiled detector in `Perceive` (see the crate docs).
pub struct DetectorPlugin {
    config: DetectorConfig,
    class_ids: Vec<u16>,
    input: DetectorInput,
    inference: Mutex<Option<DynTileInference>>,
    on_task_pool: bool,
}

impl DetectorPlugin {
    /// The real network: loads ONNX Runtime, the model and the labels named by `config` (errors
    /// name what is missing or wrong). Inference runs on Bevy's async task pool when
    /// `config.run_on_task_pool` is set and the pool exists, else synchronously.
    pub fn onnx(config: DetectorConfig) -> Result<Self, DetectorError> {
        let class_ids = config.class_ids(&LabelMap::read(&config.labels)?)?;
        let inference = OnnxTileInference::load(&config)?;
        let on_task_pool = config.run_on_task_pool;
        Ok(Self {
            config,
            class_ids,
            input: DetectorInput::Pixels,
            inference: Mutex::new(Some(Box::new(inference))),
            on_task_pool,
        })
    }

    /// The simulated network ([`SimulatedSsd`]) on `CameraTruth`; always synchronous, so a
    /// simulated run is deterministic for its seed (stream `detector.simulated`).
    pub fn simulated(config: DetectorConfig) -> Result<Self, DetectorError> {
        let class_ids = config.class_ids(&LabelMap::read(&config.labels)?)?;
        Ok(Self {
            config,
            class_ids,
            input: DetectorInput::Truth,
            inference: Mutex::new(None),
            on_task_pool: false,
        })
    }

    /// The backend `config.backend` names (see [`Self::onnx`] and [`Self::simulated`]).
    pub fn from_config(config: DetectorConfig) -> Result<Self, DetectorError> {
        match config.backend {
            crate::config::DetectorBackend::Onnx => Self::onnx(config),
            crate::config::DetectorBackend::Simulated => Self::simulated(config),
        }
    }
}

impl Plugin for DetectorPlugin {
    fn build(&self, app: &mut App) {
        let (scheduler_seed, sim_seed) = match app.world().get_resource::<SeededRng>() {
            Some(rng) => {
                (rng.stream("detector.scheduler").random(), rng.stream("detector.simulated").random())
            }
            None => (0, 0),
        };
        let inference = self
            .inference
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
            .unwrap_or_else(|| Box::new(SimulatedSsd::new(self.config.simulated.clone(), sim_seed)));
        let detector =
            FrameDetector::with_class_ids(inference, &self.config, self.class_ids.clone(), scheduler_seed);
        app.insert_resource(self.config.clone())
            .insert_resource(DetectorState {
                detector: Some(detector),
                in_flight: None,
                input: self.input,
                every_n: self.config.detect_every_n_frames.max(1) as u64,
                on_task_pool: self.on_task_pool,
                tracked: Vec::new(),
                frames_seen: 0,
                frames_skipped_busy: 0,
                errors: 0,
                last_error: None,
            })
            .configure_sets(FixedUpdate, DetectorSystems.in_set(EhcPhase::Perceive))
            .add_systems(FixedUpdate, (remember_tracks, detect).chain().in_set(DetectorSystems));
    }
}

/// Keeps the newest `Tracks` boxes: the scheduler's attention.
fn remember_tracks(mut tracks: MessageReader<Tracks>, mut state: ResMut<DetectorState>) {
    if let Some(latest) = tracks.read().last() {
        state.tracked.clear();
        state.tracked.extend(latest.tracks.iter().map(|t| t.bbox));
    }
}

/// An owned copy of what a run needs, so it can move into a task.
struct OwnedFrame {
    frame_id: u64,
    stamp_s: f64,
    width: u32,
    height: u32,
    rgb: Arc<[u8]>,
    truth: Vec<ehc_core::messages::TruthObject>,
    camera: Option<ehc_core::messages::TruthCamera>,
}

impl OwnedFrame {
    fn input(&self) -> FrameInput<'_> {
        FrameInput {
            frame_id: self.frame_id,
            stamp_s: self.stamp_s,
            width: self.width,
            height: self.height,
            rgb: &self.rgb,
            truth: &self.truth,
            camera: self.camera,
        }
    }
}

fn detect(
    mut frames: MessageReader<CameraFrame>,
    mut truths: MessageReader<CameraTruth>,
    mut state: ResMut<DetectorState>,
    mut detections: MessageWriter<Detections>,
    mut events: MessageWriter<MissionEvent>,
) {
    let state = &mut *state;
    // A finished task first: its detections belong to an earlier frame and say so.
    if let Some(task) = state.in_flight.as_mut()
        && let Some((detector, result, stamp_s)) = block_on(future::poll_once(task))
    {
        state.in_flight = None;
        state.detector = Some(detector);
        publish(state, result, stamp_s, &mut detections, &mut events);
    }
    // Only every N-th frame is copied out of its message and run.
    let every_n = state.every_n;
    let mut seen = state.frames_seen;
    let mut is_due = || {
        let due = seen % every_n == 0;
        seen += 1;
        due
    };
    let due: Vec<OwnedFrame> = match state.input {
        DetectorInput::Pixels => frames
            .read()
            .filter(|_| is_due())
            .map(|f| OwnedFrame {
                frame_id: f.frame_id,
                stamp_s: f.stamp_s,
                width: f.width,
                height: f.height,
                rgb: f.rgb.clone(),
                truth: Vec::new(),
                camera: None,
            })
            .collect(),
        DetectorInput::Truth => truths
            .read()
            .filter(|_| is_due())
            .map(|t| OwnedFrame {
                frame_id: t.frame_id,
                stamp_s: t.stamp_s,
                width: t.width,
                height: t.height,
                rgb: Arc::from([]),
                truth: t.objects.clone(),
                camera: t.camera,
            })
            .collect(),
    };
    state.frames_seen = seen;
    for frame in due {
        let Some(mut detector) = state.detector.take() else {
            state.frames_skipped_busy += 1;
            continue;
        };
        let tracked = state.tracked.clone();
        match AsyncComputeTaskPool::try_get().filter(|_| state.on_task_pool) {
            Some(pool) => {
                let stamp_s = frame.stamp_s;
                state.in_flight = Some(pool.spawn(async move {
                    let result = detector.detect(&frame.input(), tracked.iter());
                    (detector, result, stamp_s)
                }));
            }
            None => {
                let result = detector.detect(&frame.input(), tracked.iter());
                state.detector = Some(detector);
                publish(state, result, frame.stamp_s, &mut detections, &mut events);
            }
        }
    }
}

fn publish(
    state: &mut DetectorState,
    result: Result<DetectionRun, DetectorError>,
    stamp_s: f64,
    detections: &mut MessageWriter<Detections>,
    events: &mut MessageWriter<MissionEvent>,
) {
    match result {
        Ok(run) => {
            detections.write(Detections {
                frame_id: run.frame_id,
                stamp_s,
                detections: run.detections,
                covered: run.covered,
            });
        }
        Err(e) => {
            state.errors += 1;
            let text = e.to_string();
            if state.last_error.as_deref() != Some(text.as_str()) {
                log::warn!(target: "ehc_detector", "{text}");
                events.write(MissionEvent { stamp_s, kind: "detector_error".into(), reason: text.clone() });
            }
            state.last_error = Some(text);
        }
    }
}
