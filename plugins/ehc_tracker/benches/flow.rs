//! Full flow step at 1280×720: ms per frame for 0 (background only), 1, 10, 50 and 200 tracked
//! 80×80 boxes.
//!
//! The scene is a blurred random texture that moves by (1.7, -0.9) px per frame (sub-pixel,
//! bicubic); boxes sit at fixed seeded places of the texture and move with it, and are given at
//! their true previous-frame place (detection excluded). Timed: `FlowTracker::track` on an RGB
//! frame (grey conversion, pyramid, corners, forward and backward LK, fits, background homography).
//! OpenCV runs on one thread (`opencv::core::set_num_threads(1)`), as on the drone's shared CPU,
//! so the figures do not depend on the machine's core count.
//!
//! Each step is timed twice: wall time, and the calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`;
//! with OpenCV on one thread all the work is on it), which other processes on a shared machine
//! disturb far less. The figure quoted is the median CPU time.
//!
//! Run: `cargo bench -p ehc_tracker --bench flow`. Prints figures; asserts nothing about time.
//! `EHC_BENCH_BOXES=0,10` limits the rows; `EHC_BENCH_SET="lk_window_px=9;lk_max_level=2"`
//! overrides `[tracker]` keys (tuning runs). `EHC_BENCH_COMPARE=1` times every row twice in the
//! same run, first the previous code path (each box fitted by OpenCV's `estimateAffinePartial2D`,
//! every point's derivative window computed on its own in both passes, the 10×6 background
//! grid, kept corners tracked on all levels without a prediction), then the current one,
//! and prints their ratio. `EHC_BENCH_PREVIOUS_SET` overrides `[tracker]` keys of the previous
//! path only (on top of `EHC_BENCH_SET`).
#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use ehc_core::messages::PixelBox;
use ehc_tracker::{FlowConfig, FlowTracker, GreyOrRgbImage};
use opencv::core::Rect;
use opencv::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const W: i32 = 1280;
const H: i32 = 720;
const FRAMES: usize = 8;
const STEP: (f64, f64) = (1.7, -0.9);
const BOX_PX: f32 = 80.0;

/// The default configuration, with `EHC_BENCH_SET="key=value;key=value"` overrides (tuning runs)
/// and, for the previous code path, `EHC_BENCH_PREVIOUS_SET` ones on top.
fn config(previous: bool) -> FlowConfig {
    let mut table = toml::Table::try_from(FlowConfig::default()).unwrap();
    if previous {
        // The previous defaults: the 10×6 background grid (and, below, no prediction).
        table.extend("background_grid_cols = 10\nbackground_grid_rows = 6".parse::<toml::Table>().unwrap());
    }
    let vars =
        if previous { &["EHC_BENCH_SET", "EHC_BENCH_PREVIOUS_SET"][..] } else { &["EHC_BENCH_SET"][..] };
    for var in vars {
        let Ok(set) = std::env::var(var) else { continue };
        for kv in set.split(';').filter(|s| !s.trim().is_empty()) {
            let parsed: toml::Table = kv.parse().unwrap_or_else(|e| panic!("{var} `{kv}`: {e}"));
            table.extend(parsed);
        }
    }
    let mut cfg: FlowConfig = table.try_into().unwrap();
    let previous_sets_it =
        std::env::var("EHC_BENCH_PREVIOUS_SET").is_ok_and(|v| v.contains("lk_predicted_max_level"));
    if previous && !previous_sets_it {
        // Kept corners tracked on all levels without a prediction, as before.
        cfg.lk_predicted_max_level = cfg.lk_max_level;
    }
    cfg
}

/// This thread's CPU time, seconds.
fn thread_cpu_s() -> f64 {
    ehc_core::time::thread_cpu_ns().expect("clock_gettime") as f64 * 1e-9
}

fn main() {
    opencv::core::set_num_threads(1).expect("set OpenCV threads");
    // A texture larger than the frame; frame k is the crop of the texture moved by k·STEP.
    let margin = 40;
    let tex = common::texture(W + 2 * margin, H + 2 * margin, 1, 2.0);
    let frames: Vec<Vec<u8>> = (0..FRAMES)
        .map(|k| {
            let (dx, dy) = (k as f64 * STEP.0, k as f64 * STEP.1);
            let moved = common::warp(&tex, [1.0, 0.0, dx, 0.0, 1.0, dy]);
            let crop = Mat::roi(&moved, Rect::new(margin, margin, W, H)).unwrap().try_clone().unwrap();
            common::to_rgb(&crop)
        })
        .collect();
    // Ping-pong through the frames so consecutive frames always differ by one step.
    let order: Vec<usize> = (0..FRAMES).chain((1..FRAMES - 1).rev()).collect();

    println!("flow step, 1280x720 RGB, 80x80 boxes, OpenCV on 1 thread, {} frames per row", 300);
    println!("{:?}", config(false));
    println!(
        "{:>6} {:>11} {:>11} {:>11} {:>12} {:>10} {:>12} {:>14}",
        "boxes",
        "cpu p50 ms",
        "cpu mean ms",
        "cpu p95 ms",
        "wall p50 ms",
        "ms/box",
        "measured %",
        "bg measured %"
    );
    // Per code path (new, old): the background-only step's median.
    let mut background_only_ms = [None, None];
    let rows: Vec<usize> = std::env::var("EHC_BENCH_BOXES")
        .ok()
        .map(|v| v.split(',').filter_map(|n| n.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![0, 1, 10, 50, 200]);
    for n in rows {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let places: Vec<(f32, f32)> = (0..n)
            .map(|_| (rng.random_range(20.0..W as f32 - 120.0), rng.random_range(20.0..H as f32 - 120.0)))
            .collect();
        let boxes_at = |k: usize| -> Vec<(u64, PixelBox)> {
            let (dx, dy) = ((k as f64 * STEP.0) as f32, (k as f64 * STEP.1) as f32);
            places
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| {
                    let b = PixelBox {
                        x_min: x + dx,
                        y_min: y + dy,
                        x_max: x + dx + BOX_PX,
                        y_max: y + dy + BOX_PX,
                    };
                    (i as u64, b)
                })
                .collect()
        };
        let compare = std::env::var("EHC_BENCH_COMPARE").is_ok();
        let mut old_p50 = None;
        for old in [true, false].into_iter().filter(|&old| compare || !old) {
            let mut tracker = if old {
                FlowTracker::new(config(true)).with_opencv_box_fit().with_separate_derivative_windows()
            } else {
                FlowTracker::new(config(false))
            };
            if std::env::var("EHC_BENCH_FULL_DERIVATIVES").is_ok() {
                // OpenCV's derivatives on every pixel of every level: the cost the default saves.
                tracker = tracker.with_full_frame_derivatives();
            }
            let (mut times_ms, mut wall_ms) = (Vec::new(), Vec::new());
            let (mut measured, mut asked, mut bg) = (0usize, 0usize, 0usize);
            let mut prev = order[0];
            let first = GreyOrRgbImage::Rgb { width: W as u32, height: H as u32, data: &frames[prev] };
            tracker.track(&first, &[]);
            for i in 0..320 {
                let k = order[(i + 1) % order.len()];
                let boxes = boxes_at(prev);
                let frame = GreyOrRgbImage::Rgb { width: W as u32, height: H as u32, data: &frames[k] };
                let (t0, c0) = (Instant::now(), thread_cpu_s());
                let r = tracker.track(&frame, &boxes);
                let cpu = (thread_cpu_s() - c0) * 1e3;
                let wall = t0.elapsed().as_secs_f64() * 1e3;
                if i >= 20 {
                    // The first 20 frames warm caches and allocate the buffers.
                    times_ms.push(cpu);
                    wall_ms.push(wall);
                    measured += r.measurements.len();
                    asked += boxes.len();
                    bg += usize::from(r.background.is_ok());
                }
                prev = k;
            }
            times_ms.sort_by(f64::total_cmp);
            wall_ms.sort_by(f64::total_cmp);
            let mean = times_ms.iter().sum::<f64>() / times_ms.len() as f64;
            let pct = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
            let measured_pct = if asked == 0 { f64::NAN } else { 100.0 * measured as f64 / asked as f64 };
            let bg_pct = 100.0 * bg as f64 / times_ms.len() as f64;
            let p50 = pct(&times_ms, 0.5);
            if n == 0 {
                background_only_ms[usize::from(old)] = Some(p50);
            }
            // Marginal cost of one box over the background-only step.
            let per_box = background_only_ms[usize::from(old)]
                .filter(|_| n > 0)
                .map_or(f64::NAN, |b| (p50 - b) / n as f64);
            let label = if !compare {
                String::new()
            } else if old {
                " old".into()
            } else {
                format!(" new, {:.2}x the old", p50 / old_p50.unwrap_or(f64::NAN))
            };
            println!(
                "{n:>6} {p50:>11.3} {mean:>11.3} {:>11.3} {:>12.3} {per_box:>10.3} {measured_pct:>12.1} {bg_pct:>14.1}{label}",
                pct(&times_ms, 0.95),
                pct(&wall_ms, 0.5),
            );
            if old {
                old_p50 = Some(p50);
            }
        }
    }
}
