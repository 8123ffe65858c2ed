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
//! Run: `cargo bench -p ehc_tracker`. Prints figures; asserts nothing about time.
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
    println!(
        "{:>6} {:>9} {:>9} {:>9} {:>12} {:>12}",
        "boxes", "mean ms", "p50 ms", "p95 ms", "measured %", "bg measured %"
    );
    for n in [0usize, 1, 10, 50, 200] {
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
        let mut tracker = FlowTracker::new(FlowConfig::default());
        let mut times_ms = Vec::new();
        let (mut measured, mut asked, mut bg) = (0usize, 0usize, 0usize);
        let mut prev = order[0];
        let first = GreyOrRgbImage::Rgb { width: W as u32, height: H as u32, data: &frames[prev] };
        tracker.track(&first, &[]);
        for i in 0..320 {
            let k = order[(i + 1) % order.len()];
            let boxes = boxes_at(prev);
            let frame = GreyOrRgbImage::Rgb { width: W as u32, height: H as u32, data: &frames[k] };
            let t0 = Instant::now();
            let r = tracker.track(&frame, &boxes);
            let dt = t0.elapsed().as_secs_f64() * 1e3;
            if i >= 20 {
                // The first 20 frames warm caches and allocate the buffers.
                times_ms.push(dt);
                measured += r.measurements.len();
                asked += boxes.len();
                bg += usize::from(r.background.is_ok());
            }
            prev = k;
        }
        times_ms.sort_by(f64::total_cmp);
        let mean = times_ms.iter().sum::<f64>() / times_ms.len() as f64;
        let pct = |p: f64| times_ms[((times_ms.len() - 1) as f64 * p).round() as usize];
        let measured_pct = if asked == 0 { f64::NAN } else { 100.0 * measured as f64 / asked as f64 };
        let bg_pct = 100.0 * bg as f64 / times_ms.len() as f64;
        println!(
            "{n:>6} {mean:>9.3} {:>9.3} {:>9.3} {measured_pct:>12.1} {bg_pct:>12.1}",
            pct(0.5),
            pct(0.95)
        );
    }
}
