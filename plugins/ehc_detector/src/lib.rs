//! # ehc_detector — the paper's tiled SSD detector, on ONNX Runtime and in simulation
//!
//! An SSD MobileNet v2 (COCO, 300×300) finds elephants — and people, cars and trucks, which the
//! mission must not herd — in the camera frame. The 1280×720 frame is covered by six overlapping
//! tiles (3 × 2, 25% overlap; [`tiles`]) so that a distant elephant is not shrunk to nothing by a
//! full-frame resize; every N-th frame (default 3) the [`scheduler`] picks the tile to process by
//! *attention* (tracked objects in it) and *aging* (runs since it was last seen), with a proven
//! starvation bound. Boxes are mapped back to frame pixels, filtered by confidence (0.5, the
//! paper's) and class, and merged across tiles ([`merge`]). The network runs through `ort`
//! ([`runtime`], [`model`]); the simulated network ([`simulated`]) replaces only the per-tile
//! inference, behind the same [`TileInference`] trait, so simulation runs the same scheduler and
//! merging as the aircraft (why it lives here and not in `ehc_sim`: see [`simulated`]).
//!
//! # Reads
//! - `CameraFrame` (the network, [`DetectorInput::Pixels`]) or `CameraTruth` (the simulated
//!   network, [`DetectorInput::Truth`]), from a backend in `Sense`.
//! - `Tracks` (the newest one): the tiles' attention, and the confirmed tracks' zoom tiles.
//! - `DetectorFocus` (the newest one): places to zoom on (e.g. a collar fix in the image).
//!
//! # Writes
//! - `Detections`, one per detection run, stamped with the frame it was computed on (on the task
//!   pool that is an earlier frame than the current one) and naming the regions it `covered`
//!   (the processed tile, or the whole frame), so the association only counts a track as missed
//!   where the detector looked; an empty list means "looked there, found nothing".
//! - `MissionEvent` `detector_error` when inference fails (once per distinct error; the loop goes
//!   on without detections).
//! - [`DetectorState`] resource: counters, the last error, the detector and its stats.
//!
//! # Runs in
//! `FixedUpdate`, [`EhcPhase::Perceive`](ehc_core::EhcPhase::Perceive), set [`DetectorSystems`].
//! On hardware (`run_on_task_pool = true`) inference runs on Bevy's `AsyncComputeTaskPool` and
//! never blocks the control loop: a run due while the last is still going is skipped and counted.
//! The simulated detector is always synchronous, so a simulated run is deterministic for its seed.
//!
//! # Configuration
//! `[detector]` ([`DetectorConfig`]): `backend = "onnx" | "simulated"`, `format = "ssd" | "yolo"`
//! (ultralytics v8/v11 exports, [`yolo`]; `yolo_labels` names their classes if the model's
//! metadata does not), `model`, `labels`, `onnxruntime_library` (or
//! `ORT_DYLIB_PATH`), `execution_provider = "cpu" | "cuda" | "tensorrt"` (see [`runtime`]),
//! `mode = "tiled" | "full_frame"`, `detect_every_n_frames = 3`, `confidence_threshold = 0.5`,
//! `classes = ["elephant", "person", "car", "truck"]`, `nms_iou = 0.5`,
//! `[detector.tiles]` 3 × 2 with `overlap = 0.25`, `[detector.scheduler]` `attention_weight = 4`,
//! `tiles_per_run = 1`, `[detector.zoom]` (zoom tiles on confirmed tracks and focus hints, see
//! [`zoom`]), `[detector.simulated]` (see [`simulated`]).
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_detector::{DetectorConfig, DetectorPlugin, DetectorState};
//!
//! let config = DetectorConfig {
//!     labels: concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/models/coco_labels.txt").into(),
//!     ..DetectorConfig::default()
//! };
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)));
//! app.add_plugins(DetectorPlugin::simulated(config).expect("labels load"));
//! app.update();
//! assert_eq!(app.world().resource::<DetectorState>().frames_seen, 0);
//! ```
//! [`DetectorPlugin::from_config`] picks by `backend`; the network directly:
//! `DetectorPlugin::onnx(config)?`, which fails with a clear
//! [`DetectorError`] when the runtime library, the model or the labels are missing or wrong.

pub mod calibration_fit;
pub mod config;
pub mod detector;
pub mod error;
pub mod labels;
#[cfg(feature = "media")]
pub mod media;
pub mod merge;
pub mod model;
pub mod plugin;
pub mod resize;
pub mod runtime;
pub mod scheduler;
pub mod simulated;
pub mod tiles;
pub mod yolo;
pub mod zoom;

pub use config::{DetectionMode, DetectorBackend, DetectorConfig, DetectorFormat, TileLayoutConfig};
pub use detector::{
    DetectionRun, DetectorStats, FrameDetector, FrameInput, OnnxTileInference, StageTimes, TileInference,
};
pub use error::DetectorError;
pub use labels::{ELEPHANT_CLASS_ID, LabelMap};
pub use model::{INPUT_SIDE, RawDetection, SessionOptions, SsdModel};
pub use plugin::{DetectorInput, DetectorPlugin, DetectorState, DetectorSystems, DynTileInference};
pub use runtime::{ExecutionProvider, OnnxRuntime, resolve_library_path};
pub use scheduler::{SchedulerConfig, TileScheduler};
pub use simulated::{SimulatedDetectorConfig, SimulatedSsd};
pub use tiles::{TileGrid, TileRect};
pub use yolo::YoloModel;
pub use zoom::{TrackedBox, ZoomConfig};
