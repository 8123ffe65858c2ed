//! The frame detector: which tiles to look at, the network on each, and the merged result.
//!
//! [`FrameDetector`] is plain Rust (no Bevy): give it a frame and the boxes currently tracked and
//! it returns the detections of this run, in frame pixels, filtered by class and confidence and
//! merged across tiles. What runs on a tile is a [`TileInference`]: [`OnnxTileInference`] (the
//! real network) or [`SimulatedSsd`](crate::simulated::SimulatedSsd); everything else — tile
//! layout, scheduler, class filter, thresholds, merging — is shared, so simulation exercises the
//! same code as hardware. Tiles come at two scales: the search grid, and zoom tiles on confirmed
//! tracks and focus hints ([`crate::zoom`]); the scheduler ranks both.
use std::time::{Duration, Instant};

use ehc_core::messages::{Detection, DetectorFocus, PixelBox, TruthCamera, TruthObject};

use crate::config::{DetectionMode, DetectorConfig, DetectorFormat};
use crate::error::DetectorError;
use crate::labels::LabelMap;
use crate::merge::{MergeParams, TileDetection, merge_detections};
use crate::model::{INPUT_SIDE, RawDetection, SessionOptions, SsdModel};
use crate::resize::TileResizer;
use crate::runtime::{OnnxRuntime, resolve_library_path};
use crate::scheduler::{ScheduledTile, TileScheduler, attention_from_boxes};
use crate::tiles::{CutEdges, TileGrid, TileRect};
use crate::yolo::YoloModel;
use crate::zoom::{TrackedBox, ZoomAges, ZoomConfig, ZoomKey, ZoomTile};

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

/// The network behind [`OnnxTileInference`].
pub enum Network {
    /// SSD: the tile resized (stretched) to 300×300.
    Ssd(SsdModel),
    /// YOLO: the tile letterboxed into the model's input.
    Yolo(Box<YoloModel>),
}

/// The real network on a tile: crop and resize (SSD) or letterbox (YOLO), run, map boxes back.
pub struct OnnxTileInference {
    model: Network,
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
        let options = SessionOptions::from_config(config);
        match config.format {
            DetectorFormat::Ssd => Ok(Self::new(SsdModel::load(&runtime, &config.model, options)?)),
            DetectorFormat::Yolo => {
                let labels = LabelMap::read(&config.labels)?;
                let model = YoloModel::load(
                    &runtime,
                    &config.model,
                    options,
                    &labels,
                    config.yolo_labels.as_deref(),
                    config.confidence_threshold,
                    config.nms_iou,
                )?;
                Ok(Self::with_network(Network::Yolo(Box::new(model))))
            }
        }
    }

    /// Wraps a loaded SSD.
    pub fn new(model: SsdModel) -> Self {
        Self::with_network(Network::Ssd(model))
    }

    /// Wraps a loaded YOLO model.
    pub fn yolo(model: YoloModel) -> Self {
        Self::with_network(Network::Yolo(Box::new(model)))
    }

    fn with_network(model: Network) -> Self {
        Self {
            model,
            resizer: TileResizer::new(),
            input: Vec::new(),
            raw: Vec::new(),
            times: StageTimes::default(),
        }
    }

    /// The network.
    pub fn network(&self) -> &Network {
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
        let (t1, t2) = match &mut self.model {
            Network::Ssd(model) => {
                self.resizer.resize(frame.rgb, frame.width, tile, INPUT_SIDE, INPUT_SIDE, &mut self.input);
                let t1 = Instant::now();
                model.infer(&self.input, &mut self.raw)?;
                (t1, Instant::now())
            }
            Network::Yolo(model) => {
                let letterbox = model.prepare(frame.rgb, frame.width, tile);
                let t1 = Instant::now();
                model.run(&letterbox, tile, &mut self.raw)?;
                (t1, Instant::now())
            }
        };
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
    /// The zoom tiles processed.
    pub zoom_tiles: Vec<TileRect>,
    /// The processed regions (the tiles' rectangles; the whole frame for a full-frame pass); for a
    /// zoom tile only its central part (see [`zoom_covered`]).
    pub covered: Vec<PixelBox>,
}

/// The part of zoom tile `rect` where an object can be said to have been looked for: the tile
/// less a quarter of its side on every edge inside the frame (an object centred nearer such an
/// edge is cut by it, and its cut box is dropped).
pub fn zoom_covered(rect: &TileRect, width: u32, height: u32) -> PixelBox {
    let (qx, qy) = (0.25 * rect.width as f32, 0.25 * rect.height as f32);
    let b = rect.as_box();
    PixelBox {
        x_min: if rect.x > 0 { b.x_min + qx } else { b.x_min },
        y_min: if rect.y > 0 { b.y_min + qy } else { b.y_min },
        x_max: if rect.x_end() < width { b.x_max - qx } else { b.x_max },
        y_max: if rect.y_end() < height { b.y_max - qy } else { b.y_max },
    }
}

/// A grid of tiles about `side` pixels square with 25% overlap covering a `width × height` frame.
pub fn grid_of_side(width: u32, height: u32, side: u32) -> Result<TileGrid, DetectorError> {
    const OVERLAP: f32 = 0.25;
    let count = |extent: u32| -> u32 {
        let side = side.clamp(1, extent) as f32;
        // cols·side − (cols − 1)·overlap·side ≥ extent
        (((extent as f32 - OVERLAP * side) / (side * (1.0 - OVERLAP))).ceil() as u32).max(1)
    };
    TileGrid::new(width, height, count(width), count(height), OVERLAP)
        .map_err(|e| DetectorError::Frame(e.to_string()))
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
    /// Zoom tiles processed.
    pub zoom_visits: u64,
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
    zoom: ZoomConfig,
    zoom_ages: ZoomAges,
    zoom_candidates: Vec<ZoomTile>,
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
            zoom: config.zoom.clone(),
            zoom_ages: ZoomAges::default(),
            zoom_candidates: Vec::new(),
            tile_out: Vec::new(),
            candidates: Vec::new(),
            stats: DetectorStats::default(),
        }
    }

    /// The tile inference (e.g. to read its stage times).
    pub fn inference(&self) -> &I {
        &self.inference
    }

    /// The tile inference, to run it on a tile directly (benchmarks).
    pub fn inference_mut(&mut self) -> &mut I {
        &mut self.inference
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
    /// `tracked` boxes' attention; in full-frame mode the whole frame is one tile. Search tiles
    /// only (the tools' and replays' pass): see [`Self::detect_focused`] for zoom tiles.
    pub fn detect<'b>(
        &mut self,
        frame: &FrameInput<'_>,
        tracked: impl IntoIterator<Item = &'b PixelBox>,
    ) -> Result<DetectionRun, DetectorError> {
        let tracked: Vec<TrackedBox> = tracked
            .into_iter()
            .enumerate()
            .map(|(i, b)| TrackedBox { id: i as u64, bbox: *b, confirmed: false })
            .collect();
        self.run_scheduled(frame, &tracked, None, false)
    }

    /// One detection run on `frame` with zoom tiles ([`crate::zoom`]) on the confirmed `tracked`
    /// boxes and on `focus`'s hints, ranked by the scheduler beside the search tiles; a track
    /// with a zoom tile draws no search attention (the zoom tile looks at it).
    pub fn detect_focused(
        &mut self,
        frame: &FrameInput<'_>,
        tracked: &[TrackedBox],
        focus: Option<&DetectorFocus>,
    ) -> Result<DetectionRun, DetectorError> {
        self.run_scheduled(frame, tracked, focus, true)
    }

    fn run_scheduled(
        &mut self,
        frame: &FrameInput<'_>,
        tracked: &[TrackedBox],
        focus: Option<&DetectorFocus>,
        zoom: bool,
    ) -> Result<DetectionRun, DetectorError> {
        let started = Instant::now();
        if self.mode == DetectionMode::FullFrame {
            return self.run_tiles(frame, &[], Vec::new(), Vec::new(), Duration::ZERO);
        }
        self.ensure_grid(frame.width, frame.height)?;
        let (hints, hints_stamp) = focus.map_or((&[][..], f64::NEG_INFINITY), |f| (&f.hints[..], f.stamp_s));
        let targets =
            if zoom { self.zoom.targets(tracked, hints, hints_stamp, frame.stamp_s) } else { Vec::new() };
        self.zoom_candidates = self.zoom.tiles(&targets, frame.width, frame.height);
        let ages = self.zoom_ages.advance(&self.zoom_candidates);
        let priority: Vec<f32> = ages.iter().map(|&a| self.zoom.attention_weight + a as f32).collect();
        let zoomed: std::collections::HashSet<u64> = self
            .zoom_candidates
            .iter()
            .flat_map(|t| t.keys.iter())
            .filter_map(|k| match k {
                ZoomKey::Track(id) => Some(*id),
                ZoomKey::Hint(_) => None,
            })
            .collect();
        let grid = self.grid.as_ref().expect("grid made above");
        let layout = grid.tiles().to_vec();
        attention_from_boxes(
            grid,
            tracked.iter().filter(|t| !zoomed.contains(&t.id)).map(|t| &t.bbox),
            &mut self.attention,
        );
        let chosen =
            self.scheduler.as_mut().expect("made with the grid").next_with_zoom(&self.attention, &priority);
        let mut tiles = Vec::new();
        let mut zooms = Vec::new();
        for c in chosen {
            match c {
                ScheduledTile::Search(i) => tiles.push(i),
                ScheduledTile::Zoom(j) => {
                    let z = &self.zoom_candidates[j];
                    self.zoom_ages.processed(z);
                    zooms.push(z.rect);
                }
            }
        }
        let scheduling = started.elapsed();
        self.run_tiles(frame, &layout, tiles, zooms, scheduling)
    }

    /// A run over every tile of the grid (tiled mode's view of the whole frame, for tools and
    /// tests); the scheduler is not consulted or changed.
    pub fn detect_all_tiles(&mut self, frame: &FrameInput<'_>) -> Result<DetectionRun, DetectorError> {
        self.ensure_grid(frame.width, frame.height)?;
        let layout = self.grid.as_ref().map(|g| g.tiles().to_vec()).unwrap_or_default();
        let tiles = (0..layout.len()).collect();
        self.run_tiles(frame, &layout, tiles, Vec::new(), Duration::ZERO)
    }

    /// A run over a grid of tiles of about `tile_side_px` square (25% overlap), covering the
    /// frame: evaluation at a chosen scale (a 300 px side is the network's native resolution).
    /// The scheduler is not consulted or changed.
    pub fn detect_grid(
        &mut self,
        frame: &FrameInput<'_>,
        tile_side_px: u32,
    ) -> Result<DetectionRun, DetectorError> {
        let grid = grid_of_side(frame.width, frame.height, tile_side_px)?;
        let layout = grid.tiles().to_vec();
        let tiles = (0..layout.len()).collect();
        self.run_tiles(frame, &layout, tiles, Vec::new(), Duration::ZERO)
    }

    /// The zoom tiles offered to the scheduler in the last run.
    pub fn zoom_candidates(&self) -> &[ZoomTile] {
        &self.zoom_candidates
    }

    fn run_tiles(
        &mut self,
        frame: &FrameInput<'_>,
        layout: &[TileRect],
        tiles: Vec<usize>,
        zooms: Vec<TileRect>,
        scheduling: Duration,
    ) -> Result<DetectionRun, DetectorError> {
        self.stats.runs += 1;
        self.candidates.clear();
        let mut overhead = scheduling;
        // (search tile index, zoom tile?, rectangle)
        let rects: Vec<(Option<usize>, bool, TileRect)> = if tiles.is_empty() && zooms.is_empty() {
            vec![(None, false, TileRect::full(frame.width, frame.height))]
        } else {
            tiles
                .iter()
                .map(|&i| (Some(i), false, layout[i]))
                .chain(zooms.iter().map(|&z| (None, true, z)))
                .collect()
        };
        for &(index, zoom, rect) in &rects {
            if let Err(e) = self.inference.infer_tile(frame, rect, &mut self.tile_out) {
                self.stats.errors += 1;
                return Err(e);
            }
            let t0 = Instant::now();
            if let Some(i) = index
                && let Some(v) = self.stats.tile_visits.get_mut(i)
            {
                *v += 1;
            }
            if zoom {
                self.stats.zoom_visits += 1;
            }
            for d in &self.tile_out {
                if d.score < self.confidence_threshold || !self.class_ids.contains(&d.class_id) {
                    continue;
                }
                let cut = rect.cut_edges(&d.bbox, frame.width, frame.height, self.cut_tolerance_px);
                if zoom && cut.any() {
                    // What a zoom tile cuts, the search tiles see.
                    continue;
                }
                let cut = if index.is_some() { cut } else { CutEdges::default() };
                self.candidates.push(TileDetection { detection: *d, tile: index, cut });
            }
            overhead += t0.elapsed();
        }
        let t0 = Instant::now();
        merge_detections(&mut self.candidates, layout, self.merge);
        let detections: Vec<Detection> = self.candidates.iter().map(|c| c.detection).collect();
        overhead += t0.elapsed();
        self.stats.overhead += overhead;
        self.stats.detections += detections.len() as u64;
        let covered = rects
            .iter()
            .map(
                |&(_, zoom, rect)| {
                    if zoom { zoom_covered(&rect, frame.width, frame.height) } else { rect.as_box() }
                },
            )
            .collect();
        Ok(DetectionRun { frame_id: frame.frame_id, tiles, zoom_tiles: zooms, detections, covered })
    }
}
