//! The frame detector: which tiles to look at, the network on each, and the merged result.
//!
//! [`FrameDetector`] is plain Rust (no Bevy): give it a frame and the boxes currently tracked and
//! it returns the detections of this run, in frame pixels, filtered by class and confidence and
//! merged across tiles. What runs on a tile is a [`TileInference`]: [`OnnxTileInference`] (the
//! real network) or [`SimulatedSsd`](crate::simulated::SimulatedSsd); everything else — tile
//! layout, scheduler, class filter, thresholds, merging — is shared, so simulation exercises the
//! same code as hardware.
use std::time::{Duration, Instant};

use ehc_core::messages::{Detection, PixelBox, TruthCamera, TruthObject};

use crate::config::{DetectionMode, DetectorConfig};
use crate::error::DetectorError;
use crate::labels::LabelMap;
use crate::merge::{MergeParams, TileDetection, merge_detections};
use crate::model::{INPUT_SIDE, RawDetection, SessionOptions, SsdModel};
use crate::resize::TileResizer;
use crate::runtime::{OnnxRuntime, resolve_library_path};
use crate::scheduler::{TileScheduler, attention_from_boxes};
use crate::tiles::{CutEdges, TileGrid, TileRect};

/// One frame as the detector sees it.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// The frame's id (detections are stamped with it).
    pub frame_id: u64,
    /// Its exposure time, seconds.
    pub stamp_s: f64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB8 pixels, row-major (may be empty for an inference that does not read pixels).
    pub rgb: &'a [u8],
    /// What the frame really shows, where known (only the simulated inference reads it).
    pub truth: &'a [TruthObject],
    /// Where the camera really was, where known (the simulated inference reads the view from it).
    pub camera: Option<TruthCamera>,
}

/// Runs the network (or its model) on one tile.
pub trait TileInference: Send + Sync {
    /// Writes into `out` every detection in `tile` of `frame`, in frame pixels, unfiltered.
    fn infer_tile(
        &mut self,
        frame: &FrameInput<'_>,
        tile: TileRect,
        out: &mut Vec<Detection>,
    ) -> Result<(), DetectorError>;
}

/// Where the time of a run went (wall clock, accumulated).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Crop + resize to the network input.
    pub preprocess: Duration,
    /// The network itself.
    pub inference: Duration,
    /// Mapping back to frame pixels.
    pub postprocess: Duration,
}

/// The real network on a tile: crop and resize to 300×300, run, map boxes back.
pub struct OnnxTileInference {
    model: SsdModel,
    resizer: TileResizer,
    input: Vec<u8>,
    raw: Vec<RawDetection>,
    /// Time spent per stage, for benchmarks.
    pub times: StageTimes,
}

impl OnnxTileInference {
    /// Loads ONNX Runtime (see [`resolve_library_path`]) and the model `config` names, with its
    /// execution provider and threads.
    pub fn load(config: &DetectorConfig) -> Result<Self, DetectorError> {
        let runtime = OnnxRuntime::load(&resolve_library_path(&config.onnxruntime_library))?;
        let model = SsdModel::load(&runtime, &config.model, SessionOptions::from_config(config))?;
        Ok(Self::new(model))
    }

    /// Wraps a loaded model.
    pub fn new(model: SsdModel) -> Self {
        Self {
            model,
            resizer: TileResizer::new(),
            input: Vec::new(),
            raw: Vec::new(),
            times: StageTimes::default(),
        }
    }

    /// The model.
    pub fn model(&self) -> &SsdModel {
        &self.model
    }
}

impl TileInference for OnnxTileInference {
    fn infer_tile(
        &mut self,
        frame: &FrameInput<'_>,
        tile: TileRect,
        out: &mut Vec<Detection>,
    ) -> Result<(), DetectorError> {
        check_frame(frame)?;
        let t0 = Instant::now();
        self.resizer.resize(frame.rgb, frame.width, tile, INPUT_SIDE, INPUT_SIDE, &mut self.input);
        let t1 = Instant::now();
        self.model.infer(&self.input, &mut self.raw)?;
        let t2 = Instant::now();
        out.clear();
        out.extend(self.raw.iter().map(|r| Detection {
            bbox: tile.to_frame(r.x_min, r.y_min, r.x_max, r.y_max),
            class_id: r.class_id,
            score: r.score,
        }));
        let t3 = Instant::now();
        self.times.preprocess += t1 - t0;
        self.times.inference += t2 - t1;
        self.times.postprocess += t3 - t2;
        Ok(())
    }
}

fn check_frame(frame: &FrameInput<'_>) -> Result<(), DetectorError> {
    let expected = frame.width as usize * frame.height as usize * 3;
    if frame.rgb.len() != expected {
        return Err(DetectorError::Frame(format!(
            "frame {} is {}×{} but holds {} bytes (expected {expected})",
            frame.frame_id,
            frame.width,
            frame.height,
            frame.rgb.len()
        )));
    }
    Ok(())
}

/// The result of one detection run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DetectionRun {
    /// The frame it ran on.
    pub frame_id: u64,
    /// The tiles processed (empty for a full-frame pass).
    pub tiles: Vec<usize>,
    /// Merged, filtered detections in frame pixels, best first.
    pub detections: Vec<Detection>,
    /// The processed regions (the tiles' rectangles; the whole frame for a full-frame pass).
    pub covered: Vec<PixelBox>,
}

/// Counters over a detector's life.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectorStats {
    /// Detection runs.
    pub runs: u64,
    /// Times each tile was processed.
    pub tile_visits: Vec<u64>,
    /// Detections published.
    pub detections: u64,
    /// Runs that failed (inference error, bad frame).
    pub errors: u64,
    /// Time in the scheduler and merging (everything but the tile inference).
    pub overhead: Duration,
}

/// Schedules tiles, runs an inference on them and merges the results (see the module docs).
pub struct FrameDetector<I: TileInference> {
    inference: I,
    mode: DetectionMode,
    layout: (u32, u32, f32),
    grid: Option<TileGrid>,
    scheduler: Option<TileScheduler>,
    scheduler_config: crate::scheduler::SchedulerConfig,
    seed: u64,
    class_ids: Vec<u16>,
    confidence_threshold: f32,
    merge: MergeParams,
    cut_tolerance_px: f32,
    attention: Vec<f32>,
    tile_out: Vec<Detection>,
    candidates: Vec<TileDetection>,
    stats: DetectorStats,
}

impl<I: TileInference> FrameDetector<I> {
    /// A detector with `config`'s layout, thresholds and classes (names resolved in `labels`);
    /// the scheduler's tie-breaks come from `seed`.
    pub fn new(
        inference: I,
        config: &DetectorConfig,
        labels: &LabelMap,
        seed: u64,
    ) -> Result<Self, DetectorError> {
        Ok(Self::with_class_ids(inference, config, config.class_ids(labels)?, seed))
    }

    /// As [`Self::new`] with the class ids given directly.
    pub fn with_class_ids(inference: I, config: &DetectorConfig, class_ids: Vec<u16>, seed: u64) -> Self {
        Self {
            inference,
            mode: config.mode,
            layout: (config.tiles.cols, config.tiles.rows, config.tiles.overlap),
            grid: None,
            scheduler: None,
            scheduler_config: config.scheduler.clone(),
            seed,
            class_ids,
            confidence_threshold: config.confidence_threshold,
            merge: MergeParams { nms_iou: config.nms_iou, cut_merge_iou: config.cut_merge_iou },
            cut_tolerance_px: config.cut_edge_tolerance_px,
            attention: Vec::new(),
            tile_out: Vec::new(),
            candidates: Vec::new(),
            stats: DetectorStats::default(),
        }
    }

    /// The tile inference (e.g. to read its stage times).
    pub fn inference(&self) -> &I {
        &self.inference
    }

    /// The mode in use.
    pub fn mode(&self) -> DetectionMode {
        self.mode
    }

    /// Switches between tiled and full-frame passes.
    pub fn set_mode(&mut self, mode: DetectionMode) {
        self.mode = mode;
    }

    /// Counters.
    pub fn stats(&self) -> &DetectorStats {
        &self.stats
    }

    /// The tile grid of the last frame size seen.
    pub fn grid(&self) -> Option<&TileGrid> {
        self.grid.as_ref()
    }

    /// The scheduler (once a frame has been seen).
    pub fn scheduler(&self) -> Option<&TileScheduler> {
        self.scheduler.as_ref()
    }

    fn ensure_grid(&mut self, width: u32, height: u32) -> Result<(), DetectorError> {
        if self.grid.as_ref().map(TileGrid::frame_size) != Some((width, height)) {
            let (cols, rows, overlap) = self.layout;
            let grid = TileGrid::new(width, height, cols, rows, overlap)
                .map_err(|e| DetectorError::Frame(e.to_string()))?;
            self.scheduler = Some(TileScheduler::new(grid.len(), &self.scheduler_config, self.seed));
            self.stats.tile_visits = vec![0; grid.len()];
            self.grid = Some(grid);
        }
        Ok(())
    }

    /// One detection run on `frame`: in tiled mode the scheduler picks the tile(s) from the
    /// `tracked` boxes' attention; in full-frame mode the whole frame is one tile.
    pub fn detect<'b>(
        &mut self,
        frame: &FrameInput<'_>,
        tracked: impl IntoIterator<Item = &'b PixelBox>,
    ) -> Result<DetectionRun, DetectorError> {
        let started = Instant::now();
        let tiles = match self.mode {
            DetectionMode::FullFrame => Vec::new(),
            DetectionMode::Tiled => {
                self.ensure_grid(frame.width, frame.height)?;
                let grid = self.grid.as_ref().expect("grid made above");
                attention_from_boxes(grid, tracked, &mut self.attention);
                self.scheduler.as_mut().expect("made with the grid").next(&self.attention).to_vec()
            }
        };
        let scheduling = started.elapsed();
        self.run_tiles(frame, tiles, scheduling)
    }

    /// A run over every tile of the grid (tiled mode's view of the whole frame, for tools and
    /// tests); the scheduler is not consulted or changed.
    pub fn detect_all_tiles(&mut self, frame: &FrameInput<'_>) -> Result<DetectionRun, DetectorError> {
        self.ensure_grid(frame.width, frame.height)?;
        let tiles = (0..self.grid.as_ref().map_or(0, TileGrid::len)).collect();
        self.run_tiles(frame, tiles, Duration::ZERO)
    }

    fn run_tiles(
        &mut self,
        frame: &FrameInput<'_>,
        tiles: Vec<usize>,
        scheduling: Duration,
    ) -> Result<DetectionRun, DetectorError> {
        self.stats.runs += 1;
        self.candidates.clear();
        let mut overhead = scheduling;
        let rects: Vec<(Option<usize>, TileRect)> = if tiles.is_empty() {
            vec![(None, TileRect::full(frame.width, frame.height))]
        } else {
            let grid = self.grid.as_ref().expect("tiles come from the grid");
            tiles.iter().map(|&i| (Some(i), grid.tiles()[i])).collect()
        };
        for (index, rect) in rects {
            if let Err(e) = self.inference.infer_tile(frame, rect, &mut self.tile_out) {
                self.stats.errors += 1;
                return Err(e);
            }
            let t0 = Instant::now();
            if let Some(i) = index {
                self.stats.tile_visits[i] += 1;
            }
            for d in &self.tile_out {
                if d.score < self.confidence_threshold || !self.class_ids.contains(&d.class_id) {
                    continue;
                }
                let cut = match index {
                    Some(_) => rect.cut_edges(&d.bbox, frame.width, frame.height, self.cut_tolerance_px),
                    None => CutEdges::default(),
                };
                self.candidates.push(TileDetection { detection: *d, tile: index, cut });
            }
            overhead += t0.elapsed();
        }
        let t0 = Instant::now();
        let rects = self.grid.as_ref().map(TileGrid::tiles).unwrap_or(&[]);
        merge_detections(&mut self.candidates, rects, self.merge);
        let detections: Vec<Detection> = self.candidates.iter().map(|c| c.detection).collect();
        overhead += t0.elapsed();
        self.stats.overhead += overhead;
        self.stats.detections += detections.len() as u64;
        let covered = match self.grid.as_ref() {
            Some(grid) if !tiles.is_empty() => tiles.iter().map(|&i| grid.tiles()[i].as_box()).collect(),
            _ => vec![TileRect::full(frame.width, frame.height).as_box()],
        };
        Ok(DetectionRun { frame_id: frame.frame_id, tiles, detections, covered })
    }
}
