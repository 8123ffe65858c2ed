//! Cost of each OpenCV stage of the flow step at 1280×720, one thread (for tuning).
#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use opencv::calib3d;
use opencv::core::{
    BORDER_CONSTANT, BORDER_REFLECT_101, Mat, Point2f, Rect, Size, TermCriteria, Vector, no_array,
};
use opencv::prelude::*;
use opencv::{imgproc, video};

/// This thread's CPU time, seconds (a busy shared machine disturbs it far less than wall time).
fn thread_cpu_s() -> f64 {
    ehc_core::time::thread_cpu_ns().expect("clock_gettime") as f64 * 1e-9
}

/// Mean wall and CPU time of `f` over `reps` calls, after one warm-up call.
fn time<R>(label: &str, reps: usize, mut f: impl FnMut() -> R) {
    f();
    let (t0, c0) = (Instant::now(), thread_cpu_s());
    for _ in 0..reps {
        std::hint::black_box(f());
    }
    let cpu = (thread_cpu_s() - c0) * 1e3 / reps as f64;
    let wall = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
    println!("{label:<52} cpu {cpu:>8.3} ms   wall {wall:>8.3} ms");
}

fn main() {
    opencv::core::set_num_threads(1).unwrap();
    let (w, h) = (1280, 720);
    let tex = common::texture(w, h, 1, 2.0);
    let moved = common::warp(&tex, [1.0, 0.0, 1.7, 0.0, 1.0, -0.9]);
    let (g0, g1) = (common::to_grey(&tex), common::to_grey(&moved));
    let rgb = common::to_rgb(&tex);
    let m0 = Mat::new_rows_cols_with_data(h, w, &g0).unwrap().try_clone().unwrap();
    let m1 = Mat::new_rows_cols_with_data(h, w, &g1).unwrap().try_clone().unwrap();
    let mrgb = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(h, w, &rgb).unwrap().try_clone().unwrap();
    let mut grey = Mat::default();
    time("cvtColor RGB->grey", 50, || {
        imgproc::cvt_color(&mrgb, &mut grey, imgproc::COLOR_RGB2GRAY, 0).unwrap()
    });
    let mut ours = vec![0u8; (w * h) as usize];
    time("ehc_tracker::image::rgb_row_to_grey, whole frame", 50, || {
        for (src, dst) in rgb.chunks_exact(3 * w as usize).zip(ours.chunks_exact_mut(w as usize)) {
            ehc_tracker::image::rgb_row_to_grey(src, dst);
        }
    });
    time("memory floor: max of the RGB frame's bytes", 50, || rgb.iter().fold(0u8, |a, &b| a.max(b)));
    time("rgb_row_to_grey, a quarter frame (in cache)", 200, || {
        for (src, dst) in rgb.chunks_exact(3 * w as usize).zip(ours.chunks_exact_mut(w as usize)).take(180) {
            ehc_tracker::image::rgb_row_to_grey(src, dst);
        }
    });
    for (win, levels) in [(21, 3), (15, 3), (15, 2), (11, 3), (11, 2), (9, 2)] {
        let ws = Size::new(win, win);
        let (mut p0, mut p1) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        for deriv in [true, false] {
            time(&format!("pyramid win {win} levels {levels} derivs {deriv}"), 30, || {
                video::build_optical_flow_pyramid(
                    &m0,
                    &mut p0,
                    ws,
                    levels,
                    deriv,
                    BORDER_REFLECT_101,
                    BORDER_CONSTANT,
                    false,
                )
                .unwrap()
            });
        }
        video::build_optical_flow_pyramid(
            &m0,
            &mut p0,
            ws,
            levels,
            true,
            BORDER_REFLECT_101,
            BORDER_CONSTANT,
            false,
        )
        .unwrap();
        video::build_optical_flow_pyramid(
            &m1,
            &mut p1,
            ws,
            levels,
            true,
            BORDER_REFLECT_101,
            BORDER_CONSTANT,
            false,
        )
        .unwrap();
        let pts: Vector<Point2f> = (0..400)
            .map(|i| Point2f::new(40.0 + (i % 40) as f32 * 30.0, 40.0 + (i / 40) as f32 * 60.0))
            .collect();
        let (mut next, mut st, mut err) =
            (Vector::<Point2f>::new(), Vector::<u8>::new(), Vector::<f32>::new());
        let few: Vector<Point2f> = pts.iter().take(40).collect();
        time(&format!("LK 40 pts win {win} levels {levels} it 30 eps 0.01"), 20, || {
            let crit = TermCriteria::new(3, 30, 0.01).unwrap();
            video::calc_optical_flow_pyr_lk(
                &p0, &p1, &few, &mut next, &mut st, &mut err, ws, levels, crit, 0, 1e-4,
            )
            .unwrap()
        });
        for (iters, eps) in [(30, 0.01), (10, 0.03), (5, 0.05)] {
            let crit = TermCriteria::new(3, iters, eps).unwrap();
            time(&format!("LK 400 pts win {win} levels {levels} it {iters} eps {eps}"), 20, || {
                video::calc_optical_flow_pyr_lk(
                    &p0, &p1, &pts, &mut next, &mut st, &mut err, ws, levels, crit, 0, 1e-4,
                )
                .unwrap()
            });
        }
    }
    let mut corners = Vector::<Point2f>::new();
    let roi = Mat::roi(&m0, Rect::new(300, 300, 64, 64)).unwrap();
    for n in [33, 12] {
        time(&format!("goodFeaturesToTrack 64x64 roi, {n}"), 200, || {
            imgproc::good_features_to_track(&roi, &mut corners, n, 0.01, 4.0, &no_array(), 3, false, 0.04)
                .unwrap()
        });
    }
    let mut eig = Mat::default();
    time("cornerMinEigenVal 64x64 roi", 200, || {
        imgproc::corner_min_eigen_val(&roi, &mut eig, 3, 3, opencv::core::BORDER_DEFAULT).unwrap()
    });
    let from: Vector<Point2f> =
        (0..33).map(|i| Point2f::new((i * 7 % 64) as f32, (i * 13 % 64) as f32)).collect();
    let to: Vector<Point2f> = from.iter().map(|p| Point2f::new(p.x + 1.3, p.y - 0.7)).collect();
    let mut inl = Vector::<u8>::new();
    time("estimateAffinePartial2D 33 pts", 200, || {
        calib3d::estimate_affine_partial_2d(&from, &to, &mut inl, calib3d::RANSAC, 1.0, 2000, 0.99, 10)
            .unwrap()
    });
    let from: Vector<Point2f> =
        (0..140).map(|i| Point2f::new((i * 37 % 1280) as f32, (i * 53 % 720) as f32)).collect();
    let to: Vector<Point2f> = from.iter().map(|p| Point2f::new(p.x + 1.3, p.y - 0.7)).collect();
    time("findHomography 140 pts", 100, || {
        calib3d::find_homography(&from, &to, &mut inl, calib3d::RANSAC, 1.5).unwrap()
    });
}
