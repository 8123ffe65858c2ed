//! The simulated camera's renderer, outside Bevy: projection, ground-truth boxes, occlusion,
//! determinism and low light. Small frames: none of these properties depends on the size.
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::{Arc, OnceLock};

use bevy::math::{EulerRot, Quat, Vec2, Vec3};
use ehc_core::world::{GeoOrigin, ProtectedArea, WorldConfig};
use ehc_sim::camera::{CameraConfig, CameraPose, Lighting, PinholeCamera};
use ehc_sim::render::elephant::body_parts;
use ehc_sim::render::elephant::swing_for_speed;
use ehc_sim::render::ground::GroundTexture;
use ehc_sim::render::{ElephantPose, Marker, Scene, SceneRenderer};

const HALF: [f32; 3] = [1.6, 0.7, 1.3];

fn config(width: u32, height: u32) -> CameraConfig {
    CameraConfig {
        enabled: true,
        width_px: width,
        height_px: height,
        hfov_deg: 75.0,
        frame_rate_hz: 30.0,
        gimbal_pitch_deg: -60.0,
        gimbal_yaw_deg: 0.0,
        stabilised: false,
        mount_offset_m: [0.05, 0.0, -0.15],
        ground_texel_m: 0.05,
        ground_tile_px: 256,
        full_well_e: 6000.0,
        read_noise_e: 3.0,
        max_exposure_ratio: 100.0,
        max_gain: 32.0,
        elephant_stride_m: 2.0,
        output: ehc_sim::camera::CameraOutput::Pixels,
    }
}

fn world() -> WorldConfig {
    WorldConfig {
        base: GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 },
        home_m: [-20.0, -15.0],
        protected_area: ProtectedArea::Polygon {
            vertices_m: vec![[-40.0, -40.0], [10.0, -40.0], [10.0, 40.0], [-40.0, 40.0]],
        },
    }
}

/// Baked grounds by seed.
type Grounds = std::sync::Mutex<Vec<(u64, Arc<GroundTexture>)>>;

/// One baked ground per seed for the whole test binary.
fn renderer(width: u32, height: u32, seed: u64) -> SceneRenderer {
    static GROUNDS: OnceLock<Grounds> = OnceLock::new();
    let c = config(width, height);
    let grounds = GROUNDS.get_or_init(Default::default);
    let mut g = grounds.lock().unwrap();
    let ground = match g.iter().find(|(s, _)| *s == seed) {
        Some((_, t)) => t.clone(),
        None => {
            let t = SceneRenderer::new(&c, &world(), HALF, seed).ground();
            g.push((seed, t.clone()));
            t
        }
    };
    SceneRenderer::with_ground(&c, ground, HALF, seed)
}

/// A drone 15 m up over (0, 0), nose 17° north of east, rolled 4° and pitched 7° nose down
/// (accelerating).
fn tilted_pose(c: &CameraConfig) -> CameraPose {
    let attitude = Quat::from_euler(EulerRot::ZYX, 0.3, 7f32.to_radians(), 4f32.to_radians());
    CameraPose::on_drone(c, Vec3::new(0.0, 0.0, 15.0), attitude)
}

fn day() -> Lighting {
    Lighting::from_sun(55.0, 120.0)
}

fn walking(id: u32, x: f32, y: f32, yaw: f32) -> ElephantPose {
    ElephantPose {
        id,
        position_m: Vec3::new(x, y, HALF[2]),
        yaw_rad: yaw,
        gait_phase_rad: 1.0,
        speed_m_s: 1.5,
    }
}

/// The pixel centroid of what a marker changes in the frame lands within 0.5 px of where the
/// pinhole model projects the marker's centre, with a tilted body; the projection itself is
/// checked against an analytic formula in `ehc_sim::camera`'s unit tests.
#[test]
fn a_marker_appears_at_its_projected_pixel() {
    let (w, h) = (480, 270);
    let c = config(w, h);
    let pose = tilted_pose(&c);
    let cam = PinholeCamera::from_config(&c);
    let mut r = renderer(w, h, 1);
    let plain = r.render(&pose, &Scene { elephants: &[], lighting: day(), markers: &[] }, 5);
    // Points on the ground and above it, spread over the image.
    for p in [
        Vec3::new(8.0, -1.0, 0.3),
        Vec3::new(12.0, 4.0, 2.0),
        Vec3::new(5.0, -3.0, 0.0),
        Vec3::new(13.0, -4.0, 1.0),
    ] {
        let want = pose.project(&cam, p).expect("in front of the camera");
        assert!(
            want.x > 10.0 && want.y > 10.0 && want.x < w as f32 - 10.0 && want.y < h as f32 - 10.0,
            "{p} -> {want}"
        );
        let m = [Marker { position_m: p, radius_m: 0.2 }];
        let marked = r.render(&pose, &Scene { elephants: &[], lighting: day(), markers: &m }, 5);
        let (mut sum, mut n) = (Vec2::ZERO, 0.0);
        for (i, (a, b)) in plain.rgb.chunks(3).zip(marked.rgb.chunks(3)).enumerate() {
            if a != b {
                sum += Vec2::new((i as u32 % w) as f32 + 0.5, (i as u32 / w) as f32 + 0.5);
                n += 1.0;
            }
        }
        assert!(n >= 8.0, "marker at {p} covers {n} px");
        let got = sum / n;
        assert!(got.distance(want) < 0.5, "marker at {p}: centroid {got}, projected {want}");
    }
}

/// The extent of an ellipsoid-built body, computed independently of the renderer: dense points
/// on every part's surface, projected.
fn projected_extent(c: &CameraConfig, pose: &CameraPose, e: &ElephantPose) -> (Vec2, Vec2) {
    let cam = PinholeCamera::from_config(c);
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    let yaw = Quat::from_rotation_z(e.yaw_rad);
    for p in body_parts(Vec3::from_array(HALF), e.gait_phase_rad, swing_for_speed(e.speed_m_s)) {
        for i in 0..=60 {
            for j in 0..120 {
                let (th, ph) =
                    (std::f32::consts::PI * i as f32 / 60.0, std::f32::consts::TAU * j as f32 / 120.0);
                let s = Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                let q = e.position_m + yaw * (p.center + p.axes * s);
                let px = pose.project(&cam, q).unwrap();
                lo = lo.min(px);
                hi = hi.max(px);
            }
        }
    }
    (lo, hi)
}

#[test]
fn ground_truth_boxes_match_projected_bodies_and_occlusion() {
    let (w, h) = (480, 270);
    let c = config(w, h);
    let pose = tilted_pose(&c);
    let mut r = renderer(w, h, 1);
    let alone = walking(3, 9.0, 2.5, 0.4);
    let frame = r.render(&pose, &Scene { elephants: &[alone], lighting: day(), markers: &[] }, 0);
    assert_eq!(frame.gt.len(), 1);
    let b = frame.gt[0];
    let (lo, hi) = projected_extent(&c, &pose, &alone);
    // Pixels whose centres fall inside the silhouette: within one pixel of the exact extent.
    let edges =
        [(b.x as f32, lo.x), (b.y as f32, lo.y), ((b.x + b.w) as f32, hi.x), ((b.y + b.h) as f32, hi.y)];
    for (got, want) in edges {
        assert!((got - want).abs() <= 1.0, "box {b:?} vs extent {lo}..{hi}");
    }
    assert_eq!(b.id, 3);
    assert!((b.visibility() - 1.0).abs() < 1e-6 && b.visible_px > 800, "{b:?}");
    assert!(b.mot_line(1).starts_with(&format!("1,4,{},{},{},{},1,1,1.000", b.x + 1, b.y + 1, b.w, b.h)));

    // Seen from lower and flatter (6 m up, gimbal 30° down), a second elephant between it and
    // the camera hides part of it; the near one's box is what it is alone.
    let low = CameraConfig { gimbal_pitch_deg: -30.0, ..c.clone() };
    let attitude = Quat::from_euler(EulerRot::ZYX, 0.3, 7f32.to_radians(), 4f32.to_radians());
    let low_pose = CameraPose::on_drone(&low, Vec3::new(0.0, 0.0, 6.0), attitude);
    let mut r_low = SceneRenderer::with_ground(&low, r.ground(), HALF, 1);
    let across = 0.3 + std::f32::consts::FRAC_PI_2;
    let back = walking(3, 12.0, 3.7, across);
    let front = walking(9, 9.0, 2.8, across);
    let render = |r: &mut SceneRenderer, e: &[ElephantPose]| {
        r.render(&low_pose, &Scene { elephants: e, lighting: day(), markers: &[] }, 0).gt
    };
    let back_alone = render(&mut r_low, &[back])[0];
    let near_alone = render(&mut r_low, &[front])[0];
    let both = render(&mut r_low, &[back, front]);
    let far = both.iter().find(|g| g.id == 3).unwrap();
    let near = both.iter().find(|g| g.id == 9).unwrap();
    assert_eq!(*near, near_alone);
    assert!(far.visibility() < 0.9 && far.visibility() > 0.05, "{far:?}");
    assert_eq!(far.unoccluded_px, back_alone.unoccluded_px);
    assert!(far.visible_px < back_alone.visible_px);

    // At the frame's left edge: the box is clipped to the frame, the visibility counts the rest.
    let cam = PinholeCamera::from_config(&c);
    let mut edge = walking(5, 9.0, 2.5, 0.4);
    // Slide it left until its centre projects onto column 0.
    for _ in 0..60 {
        let px = pose.project(&cam, edge.position_m).unwrap();
        if px.x.abs() < 1.0 {
            break;
        }
        let left = pose.rotation * Vec3::NEG_X;
        edge.position_m += Vec3::new(left.x, left.y, 0.0).normalize() * px.x * 0.8 * (17.0 / cam.focal_px);
    }
    let g = r.render(&pose, &Scene { elephants: &[edge], lighting: day(), markers: &[] }, 0).gt[0];
    assert_eq!(g.x, 0, "{g:?}");
    assert!(g.visibility() > 0.25 && g.visibility() < 0.75, "{g:?}");
}

fn hash(bytes: &[u8]) -> u64 {
    let mut h = DefaultHasher::new();
    bytes.hash(&mut h);
    h.finish()
}

#[test]
fn frames_are_deterministic_for_a_seed() {
    let (w, h) = (160, 90);
    let c = config(w, h);
    let pose = tilted_pose(&c);
    let herd = [walking(0, 9.0, 0.0, 2.0), walking(1, 12.0, 3.0, 2.5)];
    let scene = Scene { elephants: &herd, lighting: day(), markers: &[] };
    let a = renderer(w, h, 7).render(&pose, &scene, 3);
    let b = renderer(w, h, 7).render(&pose, &scene, 3);
    assert_eq!(hash(&a.rgb), hash(&b.rgb));
    assert_eq!(a.gt, b.gt);
    let other_seed = renderer(w, h, 8).render(&pose, &scene, 3);
    assert_ne!(hash(&a.rgb), hash(&other_seed.rgb));
    // The next frame's noise differs, the geometry does not.
    let next = renderer(w, h, 7).render(&pose, &scene, 4);
    assert_ne!(hash(&a.rgb), hash(&next.rgb));
    assert_eq!(a.gt, next.gt);
}

/// Temporal noise (two frames of a still scene) and spatial contrast (their mean), in grey.
fn contrast_and_noise(r: &mut SceneRenderer, pose: &CameraPose, light: Lighting) -> (f64, f64, f64) {
    let herd = [walking(0, 9.0, 1.0, 2.0)];
    let scene = Scene { elephants: &herd, lighting: light, markers: &[] };
    let a = r.render(pose, &scene, 10);
    let b = r.render(pose, &scene, 11);
    let grey = |f: &[u8]| -> Vec<f64> {
        f.chunks(3).map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0).collect()
    };
    let (ga, gb) = (grey(&a.rgb), grey(&b.rgb));
    let n = ga.len() as f64;
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let diff: Vec<f64> = ga.iter().zip(&gb).map(|(x, y)| x - y).collect();
    let mean: Vec<f64> = ga.iter().zip(&gb).map(|(x, y)| 0.5 * (x + y)).collect();
    let noise = std(&diff) / 2f64.sqrt();
    // The mean of two frames still holds noise / √2; take it out of the spatial variance.
    let contrast = (std(&mean).powi(2) - noise * noise / 2.0).max(0.0).sqrt();
    (contrast, noise, ga.iter().sum::<f64>() / n)
}

#[test]
fn low_light_has_lower_contrast_and_more_noise() {
    let (w, h) = (320, 180);
    let c = config(w, h);
    let pose = tilted_pose(&c);
    let mut r = renderer(w, h, 2);
    let (day_c, day_n, day_mean) = contrast_and_noise(&mut r, &pose, Lighting::from_sun(50.0, 100.0));
    let (dusk_c, dusk_n, dusk_mean) = contrast_and_noise(&mut r, &pose, Lighting::from_sun(-2.0, 250.0));
    let (night_c, night_n, night_mean) = contrast_and_noise(&mut r, &pose, Lighting::from_sun(-5.0, 250.0));
    println!("day: contrast {day_c:.2} noise {day_n:.2} mean {day_mean:.1}");
    println!("dusk: contrast {dusk_c:.2} noise {dusk_n:.2} mean {dusk_mean:.1}");
    println!("night: contrast {night_c:.2} noise {night_n:.2} mean {night_mean:.1}");
    assert!(dusk_n > 2.0 * day_n, "noise day {day_n} dusk {dusk_n}");
    assert!(dusk_c / dusk_n < 0.5 * day_c / day_n, "SNR day {} dusk {}", day_c / day_n, dusk_c / dusk_n);
    assert!(
        night_c < 0.5 * day_c && night_mean < 0.5 * day_mean,
        "night contrast {night_c} mean {night_mean}"
    );
    assert!(night_c / night_n < dusk_c / dusk_n);
}
