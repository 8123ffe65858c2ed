//! Times the camera renderer alone on the camera scenario's view (drone at 25 m over the farm's
//! eastern edge, looking east at five elephants, mid-morning): `cargo run --release -p ehc_sim
//! --example render_bench [frames] [out.ppm]`. Prints the median CPU time of this thread per
//! frame; with a path, writes the last frame (binary PPM) for a look.
use bevy::math::{Quat, Vec3};
use ehc_core::world::{GeoOrigin, ProtectedArea, WorldConfig};
use ehc_sim::camera::{CameraConfig, CameraPose, Lighting};
use ehc_sim::render::{ElephantPose, Scene, SceneRenderer};

fn thread_cpu_ns() -> u64 {
    ehc_core::time::thread_cpu_ns().expect("clock_gettime")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames: u32 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(100);
    let noise = std::env::var("NOISE").map_or(true, |v| v != "0");
    let config = CameraConfig {
        enabled: true,
        width_px: 1280,
        height_px: 720,
        hfov_deg: 75.0,
        frame_rate_hz: 30.0,
        gimbal_pitch_deg: -60.0,
        gimbal_yaw_deg: 0.0,
        stabilised: false,
        mount_offset_m: [0.05, 0.0, -0.08],
        ground_texel_m: 0.05,
        ground_tile_px: std::env::var("TILE").ok().and_then(|t| t.parse().ok()).unwrap_or(2048),
        full_well_e: 6000.0,
        read_noise_e: 3.0,
        max_exposure_ratio: 100.0,
        max_gain: 32.0,
        elephant_stride_m: 2.0,
        output: ehc_sim::camera::CameraOutput::Pixels,
    };
    let world = WorldConfig {
        base: GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 },
        home_m: [-20.0, -15.0],
        protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
    };
    let mut r = SceneRenderer::new(&config, &world, [1.6, 0.7, 1.3], 3);
    r.set_noise(noise);
    r.set_simd(std::env::var("SIMD").map_or(true, |v| v != "0"));
    let light = match std::env::var("SUN").ok().and_then(|s| s.parse::<f32>().ok()) {
        Some(el) => Lighting::from_sun(el, 110.0),
        None => Lighting::from_sun(35.0, 110.0),
    };
    let mut times = Vec::new();
    let mut last = None;
    for k in 0..frames {
        let t = k as f32 / 30.0;
        let attitude = Quat::from_euler(bevy::math::EulerRot::ZYX, 0.02 * t.sin(), 0.03, 0.01 * t.cos());
        let pose = CameraPose::on_drone(&config, Vec3::new(485.0, 15.0, 25.0), attitude);
        let herd: Vec<ElephantPose> = (0..5)
            .map(|i| ElephantPose {
                id: i,
                position_m: Vec3::new(512.0 + 3.0 * i as f32 - 1.4 * t, 15.0 + 4.0 * (i as f32 - 2.0), 1.3),
                yaw_rad: std::f32::consts::PI + 0.1 * i as f32,
                gait_phase_rad: 2.0 * t + i as f32,
                speed_m_s: 1.4,
            })
            .collect();
        let scene = Scene { elephants: &herd, lighting: light, markers: &[] };
        let c = thread_cpu_ns();
        let frame = r.render(&pose, &scene, u64::from(k));
        times.push((thread_cpu_ns() - c) as f64 * 1e-6);
        last = Some(frame);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{frames} frames: median {:.2} ms, min {:.2} ms (CPU time of this thread)",
        times[times.len() / 2],
        times[0]
    );
    if let (Some(path), Some(f)) = (args.get(2), last) {
        let mut out = format!("P6\n{} {}\n255\n", f.width, f.height).into_bytes();
        out.extend_from_slice(&f.rgb);
        std::fs::write(path, out).expect("write the frame");
        println!("{} boxes: {:?}", f.gt.len(), f.gt);
    }
}
