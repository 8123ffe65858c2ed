//! `ehc detect` and `ehc bench detector`: the real network on a user's image or video, and its
//! figures.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ehc_detector::media::{self, AnnotatedVideo, RgbImage, VideoFrames};
use ehc_detector::{
    DetectionMode, DetectorConfig, FrameDetector, FrameInput, LabelMap, OnnxRuntime, OnnxTileInference,
    resolve_library_path,
};

use crate::config::project_root;

/// How `ehc detect` covers each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DetectPass {
    /// Every tile of the 3 × 2 grid, merged: what the tiled detector can see in the frame.
    AllTiles,
    /// The whole frame resized to 300×300 once.
    FullFrame,
    /// The flight pipeline: one scheduled tile every `detect_every_n_frames` frames.
    Scheduled,
    /// A grid of square tiles of `--grid-tile-px` (25% overlap) over the whole frame, merged:
    /// evaluation at one scale (300 = the network's native resolution, smaller = upsampled).
    Grid,
}

/// A relative path that does not exist from the working directory is taken from the project root.
fn resolve(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() { path.to_owned() } else { project_root().join(path) }
}

/// `config` with its model, labels and library paths resolved (relative paths that do not exist
/// from the working directory are taken from the project root; `ORT_DYLIB_PATH` applied).
pub fn resolved(config: &DetectorConfig) -> DetectorConfig {
    DetectorConfig {
        model: resolve(&config.model),
        labels: resolve(&config.labels),
        onnxruntime_library: resolve(&resolve_library_path(&config.onnxruntime_library)),
        ..config.clone()
    }
}

/// The config's files resolved, ONNX Runtime loaded, the model checked, and a detector built.
pub fn load_detector(
    config: &DetectorConfig,
) -> Result<(FrameDetector<OnnxTileInference>, LabelMap, DetectorConfig)> {
    let config = resolved(config);
    let labels = LabelMap::read(&config.labels)?;
    let detector = FrameDetector::new(OnnxTileInference::load(&config)?, &config, &labels, 0)?;
    Ok((detector, labels, config))
}

/// One pass of `pass` over `frame` (`grid_tile_px`: the tile side of [`DetectPass::Grid`]).
pub fn run_pass(
    detector: &mut FrameDetector<OnnxTileInference>,
    pass: DetectPass,
    grid_tile_px: u32,
    frame: &FrameInput<'_>,
    tracked: &[ehc_core::messages::PixelBox],
) -> Result<Vec<ehc_core::messages::Detection>> {
    let run = match pass {
        DetectPass::Grid => {
            detector.set_mode(DetectionMode::Tiled);
            detector.detect_grid(frame, grid_tile_px)?
        }
        DetectPass::AllTiles => {
            detector.set_mode(DetectionMode::Tiled);
            detector.detect_all_tiles(frame)?
        }
        DetectPass::FullFrame => {
            detector.set_mode(DetectionMode::FullFrame);
            detector.detect(frame, [].iter())?
        }
        DetectPass::Scheduled => {
            detector.set_mode(DetectionMode::Tiled);
            detector.detect(frame, tracked.iter())?
        }
    };
    Ok(run.detections)
}

/// `ehc detect --image FILE | --video FILE [--out DIR]`.
pub fn detect_command(
    config: &DetectorConfig,
    image: Option<&Path>,
    video: Option<&Path>,
    out: &Path,
    pass: DetectPass,
    grid_tile_px: u32,
    max_frames: Option<u64>,
) -> Result<()> {
    anyhow::ensure!(grid_tile_px >= 16, "--grid-tile-px must be at least 16 (got {grid_tile_px})");
    let (mut detector, labels, config) = load_detector(config)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output directory {}", out.display()))?;
    let det_path = out.join("det.txt");
    let mut det_file = crate::output::AtomicFile::create(&det_path)?;
    let name = |labels: &LabelMap, id: u16| labels.name(id).unwrap_or("?").to_owned();
    if let Some(path) = image {
        let img = media::read_image(path)?;
        let frame = img.frame(0, 0.0);
        let started = Instant::now();
        let detections = run_pass(&mut detector, pass, grid_tile_px, &frame, &[])?;
        let elapsed = started.elapsed();
        for d in &detections {
            writeln!(det_file, "{}", media::mot_det_line(1, d))?;
            println!(
                "{:>10} {:.2}  x {:.0}..{:.0}  y {:.0}..{:.0}",
                name(&labels, d.class_id),
                d.score,
                d.bbox.x_min,
                d.bbox.x_max,
                d.bbox.y_min,
                d.bbox.y_max
            );
        }
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("image");
        let annotated = out.join(format!("{stem}_detections.png"));
        crate::output::write_with(&annotated, |temp| {
            Ok(media::write_annotated_image(temp, &img, &detections, &labels)?)
        })?;
        det_file.commit()?;
        println!(
            "{} detections in {:.0} ms ({pass:?}); wrote {} and {}",
            detections.len(),
            ms(elapsed),
            annotated.display(),
            det_path.display()
        );
        return Ok(());
    }
    let path = video.context("give --image FILE or --video FILE")?;
    let mut frames = VideoFrames::open(path)?;
    let annotated_path = out.join("detections.avi");
    let mut writer: Option<AnnotatedVideo> = None;
    let mut last: Vec<ehc_core::messages::Detection> = Vec::new();
    let (mut n, mut total) = (0u64, 0usize);
    let started = Instant::now();
    let every_n = u64::from(config.detect_every_n_frames.max(1));
    while let Some(img) = frames.next_frame()? {
        if max_frames.is_some_and(|m| n >= m) {
            break;
        }
        if writer.is_none() {
            let temp = crate::output::temp_path(&annotated_path);
            writer = Some(AnnotatedVideo::create(&temp, img.width, img.height, frames.fps)?);
        }
        let w = writer.as_mut().expect("created above");
        let frame = img.frame(n, n as f64 / frames.fps.max(1.0));
        if pass != DetectPass::Scheduled || n % every_n == 0 {
            let tracked: Vec<_> = last.iter().map(|d| d.bbox).collect();
            last = run_pass(&mut detector, pass, grid_tile_px, &frame, &tracked)?;
            for d in &last {
                writeln!(det_file, "{}", media::mot_det_line(n + 1, d))?;
            }
            total += last.len();
        }
        w.write(&img, &last, &labels)?;
        n += 1;
    }
    let elapsed = started.elapsed().as_secs_f64();
    det_file.commit()?;
    if writer.take().is_some() {
        crate::output::finish_temp(&annotated_path)?;
    }
    println!(
        "{n} frames, {total} detections ({pass:?}) in {elapsed:.1} s ({:.1} frames/s); wrote {} and {}",
        n as f64 / elapsed.max(1e-9),
        annotated_path.display(),
        det_path.display()
    );
    Ok(())
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `ehc bench detector`: per-tile latency, tiles per second, and what the scheduler, resize and
/// merging cost next to the network, on a frame of `image` (or a synthetic 1280×720 frame).
pub fn bench_detector(config: &DetectorConfig, image: Option<&Path>, tiles: u32) -> Result<()> {
    let (mut detector, _, config) = load_detector(config)?;
    let img = match image {
        Some(p) => media::read_image(p)?,
        None => synthetic_frame(1280, 720),
    };
    let frame = img.frame(0, 0.0);
    // Warm-up: the first runs allocate and let ONNX Runtime pick its kernels.
    for _ in 0..3 {
        detector.detect(&frame, [].iter())?;
    }
    let before_times = detector.inference().times;
    let before_overhead = detector.stats().overhead;
    let tracked = [ehc_core::messages::PixelBox { x_min: 100.0, y_min: 100.0, x_max: 200.0, y_max: 180.0 }];
    let started = Instant::now();
    for _ in 0..tiles {
        detector.detect(&frame, tracked.iter())?;
    }
    let wall = started.elapsed();
    let times = detector.inference().times;
    let n = f64::from(tiles);
    let pre = ms(times.preprocess - before_times.preprocess) / n;
    let inf = ms(times.inference - before_times.inference) / n;
    let post = ms(times.postprocess - before_times.postprocess) / n;
    let overhead = ms(detector.stats().overhead - before_overhead) / n;
    println!(
        "detector bench: {} tiles of a {}x{} frame, {} provider, {} intra-op thread(s), {}",
        tiles,
        img.width,
        img.height,
        config.execution_provider.name(),
        config.intra_threads,
        OnnxRuntime::load(&config.onnxruntime_library)?.library().display()
    );
    println!("  per tile, wall       {:8.3} ms   ({:.1} tiles/s)", ms(wall) / n, n / wall.as_secs_f64());
    println!("  network (inference)  {inf:8.3} ms");
    println!("  crop + resize        {pre:8.3} ms");
    println!("  box mapping          {post:8.4} ms");
    println!("  scheduler + filter + merge {overhead:8.4} ms");
    let share = 100.0 * (pre + post + overhead) / inf;
    println!("  everything but the network: {share:.2}% of inference time (goal < 5%)");
    // The scheduler alone, many times: it is far below timer resolution per call.
    let mut scheduler = ehc_detector::TileScheduler::new(6, &config.scheduler, 0);
    let grid = ehc_detector::TileGrid::new(
        img.width,
        img.height,
        config.tiles.cols,
        config.tiles.rows,
        config.tiles.overlap,
    )?;
    let boxes: Vec<_> = (0..10)
        .map(|i| ehc_core::messages::PixelBox {
            x_min: 100.0 * i as f32,
            y_min: 50.0 * i as f32,
            x_max: 100.0 * i as f32 + 80.0,
            y_max: 50.0 * i as f32 + 60.0,
        })
        .collect();
    let mut attention = Vec::new();
    let reps = 200_000u32;
    let started = Instant::now();
    let mut checksum = 0usize;
    for _ in 0..reps {
        ehc_detector::scheduler::attention_from_boxes(&grid, boxes.iter(), &mut attention);
        checksum += scheduler.next(&attention)[0];
    }
    let per = started.elapsed().as_secs_f64() * 1e6 / f64::from(reps);
    println!("  scheduler alone (10 tracked boxes): {per:.3} µs per run (checksum {checksum})");
    bench_scales(&mut detector, &frame, &config, tiles)
}

/// What one tile costs at each scale the scheduler places: a search tile, zoom tiles from the
/// smallest to the largest side, and the full frame; per tile and per camera frame (one tile
/// every `detect_every_n_frames`).
fn bench_scales(
    detector: &mut FrameDetector<OnnxTileInference>,
    frame: &FrameInput<'_>,
    config: &DetectorConfig,
    tiles: u32,
) -> Result<()> {
    use ehc_detector::{TileInference, TileRect};
    let grid = ehc_detector::TileGrid::new(
        frame.width,
        frame.height,
        config.tiles.cols,
        config.tiles.rows,
        config.tiles.overlap,
    )?;
    let search = grid.tiles()[0];
    let square = |side: u32| {
        let side = side.min(frame.width).min(frame.height);
        TileRect { x: (frame.width - side) / 2, y: (frame.height - side) / 2, width: side, height: side }
    };
    let z = &config.zoom;
    let scales = [
        (format!("search tile {}x{}", search.width, search.height), search),
        (format!("zoom tile {0}x{0} (min side)", z.min_side_px), square(z.min_side_px)),
        ("zoom tile 300x300 (native)".to_owned(), square(300)),
        (format!("zoom tile {0}x{0} (max side)", z.max_side_px), square(z.max_side_px)),
        (format!("full frame {}x{}", frame.width, frame.height), TileRect::full(frame.width, frame.height)),
    ];
    let every_n = f64::from(config.detect_every_n_frames.max(1));
    println!("  cost per scale ({tiles} tiles each; per camera frame = per tile / {every_n}):");
    let mut out = Vec::new();
    let n = f64::from(tiles);
    for (name, rect) in scales {
        let inference = detector.inference_mut();
        inference.infer_tile(frame, rect, &mut out)?;
        let before = inference.times;
        let started = Instant::now();
        for _ in 0..tiles {
            inference.infer_tile(frame, rect, &mut out)?;
        }
        let wall = ms(started.elapsed()) / n;
        let after = inference.times;
        println!(
            "    {name:<30} {wall:8.3} ms per tile (resize {:6.3}, network {:7.3}), {:7.3} ms per camera frame",
            ms(after.preprocess - before.preprocess) / n,
            ms(after.inference - before.inference) / n,
            wall / every_n
        );
    }
    Ok(())
}

/// A deterministic textured 1280×720 frame for benchmarks without an image.
fn synthetic_frame(width: u32, height: u32) -> RgbImage {
    let mut rgb = Vec::with_capacity((width * height * 3) as usize);
    let mut state = 0x9E37_79B9u32;
    for y in 0..height {
        for x in 0..width {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let base = ((x / 16 + y / 16) % 2) as u8 * 60 + 90;
            rgb.extend_from_slice(&[
                base + (state & 31) as u8,
                base,
                base.saturating_sub((state >> 8 & 31) as u8),
            ]);
        }
    }
    RgbImage { width, height, rgb }
}
