//! `[detector]`: the detector's parameters, their defaults and their checks.
use std::path::PathBuf;

use bevy::prelude::Resource;
use ehc_core::{Validate, Validator};
use serde::{Deserialize, Serialize};

use crate::runtime::ExecutionProvider;
use crate::scheduler::SchedulerConfig;
use crate::simulated::SimulatedDetectorConfig;
use crate::zoom::ZoomConfig;

/// Whether the network sees the tiles or the whole frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DetectionMode {
    /// The paper's: scheduled tiles, one (or `tiles_per_run`) per detection run.
    #[default]
    Tiled,
    /// The whole frame resized to the network input, every run.
    FullFrame,
}

/// Which network answers: the real one or its simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DetectorBackend {
    /// SSD MobileNet v2 on ONNX Runtime, on `CameraFrame` pixels (hardware, replays).
    #[default]
    Onnx,
    /// [`SimulatedSsd`](crate::simulated::SimulatedSsd) on `CameraTruth` (simulated runs).
    Simulated,
}

/// The network's output layout (see [`crate::model`] and [`crate::yolo`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DetectorFormat {
    /// SSD with TFLite post-processing in the graph (the shipped model).
    #[default]
    Ssd,
    /// Ultralytics YOLO v8 / v11 export: `[1, 4 + classes, anchors]`, NMS in ehc.
    Yolo,
}

/// `[detector.tiles]`: the tile layout (see [`crate::tiles`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileLayoutConfig {
    /// Tiles across.
    pub cols: u32,
    /// Tiles down.
    pub rows: u32,
    /// Overlap of neighbouring tiles, fraction of a tile's side.
    pub overlap: f32,
}

impl Default for TileLayoutConfig {
    fn default() -> Self {
        // The paper: six tiles, 3 × 2, 25% overlap.
        Self { cols: 3, rows: 2, overlap: 0.25 }
    }
}

/// `[detector]`.
#[derive(Resource, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// `onnx` (the network on pixels) or `simulated` (its model on the simulator's truth).
    pub backend: DetectorBackend,
    /// `ssd` or `yolo`: the model's output layout.
    pub format: DetectorFormat,
    /// The ONNX model (relative paths: to the working directory).
    pub model: PathBuf,
    /// For `yolo`: a file naming the model's classes (`index name`, the model's own indexing);
    /// absent: the model's `names` metadata.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yolo_labels: Option<PathBuf>,
    /// Its labels file.
    pub labels: PathBuf,
    /// The ONNX Runtime shared library (`ORT_DYLIB_PATH` overrides it).
    pub onnxruntime_library: PathBuf,
    /// `cpu`, `cuda` or `tensorrt` (see [`crate::runtime`]).
    pub execution_provider: ExecutionProvider,
    /// GPU index for CUDA / TensorRT.
    pub device_id: i32,
    /// CPU threads per inference (0: one per core).
    pub intra_threads: u32,
    /// `tiled` or `full_frame`.
    pub mode: DetectionMode,
    /// Run the detector on every N-th camera frame (the paper's N; 1 = every frame).
    pub detect_every_n_frames: u32,
    /// Keep detections scoring at least this (the paper: 0.5).
    pub confidence_threshold: f32,
    /// Class names to keep (names of the labels file).
    pub classes: Vec<String>,
    /// Same-class boxes overlapping at least this IoU are one (NMS).
    pub nms_iou: f32,
    /// A box cut by a tile edge joins a box of the neighbouring tile when their parts inside the
    /// two tiles' shared region overlap at least this IoU.
    pub cut_merge_iou: f32,
    /// A box within this many pixels of an interior tile edge counts as cut by it.
    pub cut_edge_tolerance_px: f32,
    /// On hardware, run inference on Bevy's async task pool (never in simulation).
    pub run_on_task_pool: bool,
    /// `[detector.tiles]`.
    pub tiles: TileLayoutConfig,
    /// `[detector.scheduler]`.
    pub scheduler: SchedulerConfig,
    /// `[detector.zoom]`.
    pub zoom: ZoomConfig,
    /// `[detector.simulated]`.
    pub simulated: SimulatedDetectorConfig,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            backend: DetectorBackend::Onnx,
            format: DetectorFormat::Ssd,
            yolo_labels: None,
            model: "assets/models/ssd_mobilenet_v2_coco_quant.onnx".into(),
            labels: "assets/models/coco_labels.txt".into(),
            onnxruntime_library: "vendor/onnxruntime/libonnxruntime.so.1.32.0".into(),
            execution_provider: ExecutionProvider::Cpu,
            device_id: 0,
            intra_threads: 1,
            mode: DetectionMode::Tiled,
            detect_every_n_frames: 3,
            confidence_threshold: 0.5,
            classes: ["elephant", "person", "car", "truck"].map(String::from).to_vec(),
            nms_iou: 0.5,
            cut_merge_iou: 0.5,
            cut_edge_tolerance_px: 2.0,
            run_on_task_pool: true,
            tiles: TileLayoutConfig::default(),
            scheduler: SchedulerConfig::default(),
            zoom: ZoomConfig::default(),
            simulated: SimulatedDetectorConfig::default(),
        }
    }
}

impl DetectorConfig {
    /// The ids of [`classes`](Self::classes) in `labels`, or the first name that is not a label.
    pub fn class_ids(
        &self,
        labels: &crate::labels::LabelMap,
    ) -> Result<Vec<u16>, crate::error::DetectorError> {
        labels
            .ids(self.classes.iter().map(String::as_str))
            .map_err(|name| crate::error::DetectorError::UnknownClass { name, labels: self.labels.clone() })
    }
}

impl Validate for DetectorConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("device_id", self.device_id.into(), 0.0, 64.0);
        v.range("intra_threads", self.intra_threads.into(), 0.0, 256.0);
        v.range("detect_every_n_frames", self.detect_every_n_frames.into(), 1.0, 1000.0);
        v.range("confidence_threshold", self.confidence_threshold.into(), 0.0, 1.0);
        if self.classes.is_empty() {
            v.fail("classes", "must name at least one class");
        }
        v.range("nms_iou", self.nms_iou.into(), 0.0, 1.0);
        v.range("cut_merge_iou", self.cut_merge_iou.into(), 0.0, 1.0);
        v.range("cut_edge_tolerance_px", self.cut_edge_tolerance_px.into(), 0.0, 100.0);
        v.range("tiles.cols", self.tiles.cols.into(), 1.0, 16.0);
        v.range("tiles.rows", self.tiles.rows.into(), 1.0, 16.0);
        v.range("tiles.overlap", self.tiles.overlap.into(), 0.0, 0.9);
        v.range("scheduler.attention_weight", self.scheduler.attention_weight.into(), 0.0, 1000.0);
        let tiles = self.tiles.cols * self.tiles.rows;
        v.range("scheduler.tiles_per_run", self.scheduler.tiles_per_run.into(), 1.0, tiles.max(1).into());
        v.section("zoom", &self.zoom);
        v.section("simulated", &self.simulated);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        let mut v = Validator::new();
        DetectorConfig::default().validate(&mut v);
        assert!(v.into_issues().is_empty());
        let bad = DetectorConfig {
            detect_every_n_frames: 0,
            confidence_threshold: 1.5,
            classes: vec![],
            tiles: TileLayoutConfig { cols: 3, rows: 2, overlap: 0.95 },
            scheduler: SchedulerConfig { attention_weight: 2.0, tiles_per_run: 7 },
            ..DetectorConfig::default()
        };
        let mut v = Validator::new();
        v.section("detector", &bad);
        let keys: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert_eq!(
            keys,
            [
                "detector.detect_every_n_frames",
                "detector.confidence_threshold",
                "detector.classes",
                "detector.tiles.overlap",
                "detector.scheduler.tiles_per_run"
            ]
        );
    }
}
