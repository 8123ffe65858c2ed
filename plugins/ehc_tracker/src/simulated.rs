//! Simulated optical flow: the flow tracker's output made from a simulated camera's ground truth
//! instead of its pixels, for runs whose camera publishes truth alone (campaigns). It writes the
//! same `FlowMeasurements` the real tracker writes, so the association and everything after it
//! run unchanged.
//!
//! * **Background**: the homography the ground plane (z = 0) induces between two consecutive
//!   camera poses, `H = K·R₂ᵀ·(I − (c₁ − c₂)·ẑᵀ / c₁z)·R₁·K⁻¹` (Hartley & Zisserman 2004,
//!   §13.1, for the plane z = 0 seen from centres `c₁`, `c₂` with camera → world rotations
//!   `R₁`, `R₂`), exactly what the real tracker's RANSAC fit estimates from ground features.
//! * **Boxes**: each track of the previous frame is moved by `H` and matched to the truth object
//!   it overlaps best (IoU ≥ `min_iou`, visible at least `min_visible_fraction`: flow needs
//!   texture to follow); its measurement is that object's box with Gaussian corner noise of
//!   `box_std_per_extent` of the box's width (x) or height (y). Others are skipped
//!   (`TooFewTracked`), as a box whose points were lost.
//!
//! Fit qualities are zero point counts with an inlier ratio of 1: there are no points.
use bevy::math::{Mat3, Vec2};
use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::plugin::FlowSystems;

/// `[tracker.simulated]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulatedFlowConfig {
    /// Corner noise of a measured box, fraction of its width (x) or height (y).
    pub box_std_per_extent: f32,
    /// Less visible objects are not followed.
    pub min_visible_fraction: f32,
    /// A track follows the truth object it overlaps at least this well after the camera motion.
    pub min_iou: f32,
}

impl Default for SimulatedFlowConfig {
    fn default() -> Self {
        Self { box_std_per_extent: 0.02, min_visible_fraction: 0.3, min_iou: 0.3 }
    }
}

impl Validate for SimulatedFlowConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("box_std_per_extent", self.box_std_per_extent.into(), 0.0, 1.0);
        v.range("min_visible_fraction", self.min_visible_fraction.into(), 0.0, 1.0);
        v.range("min_iou", self.min_iou.into(), 0.0, 1.0);
    }
}

/// The ground-plane homography from the camera `a` to the camera `b` (both of `width × height`
/// with the principal point at the centre), row-major with `h[8] = 1`; `None` if degenerate.
pub fn ground_homography(a: &TruthCamera, b: &TruthCamera, width: u32, height: u32) -> Option<[f64; 9]> {
    if a.position_m.z <= 0.0 {
        return None;
    }
    let p = Vec2::new(width as f32, height as f32) * 0.5;
    let k = |f: f32| Mat3::from_cols(Vec3::new(f, 0.0, 0.0), Vec3::new(0.0, f, 0.0), p.extend(1.0));
    let (ka, kb) = (k(a.focal_px), k(b.focal_px));
    let plane = Mat3::IDENTITY
        - Mat3::from_cols(Vec3::ZERO, Vec3::ZERO, (a.position_m - b.position_m) / a.position_m.z);
    let h = kb * Mat3::from_quat(b.rotation).transpose() * plane * Mat3::from_quat(a.rotation) * ka.inverse();
    let scale = h.z_axis.z;
    if !h.is_finite() || scale.abs() < 1e-9 {
        return None;
    }
    // glam is column-major: row r, column c is `h.col(c)[r]`.
    Some(std::array::from_fn(|i| f64::from(h.col(i % 3)[i / 3] / scale)))
}

/// The warped box of `b` under `h` (the bounding box of its moved corners).
fn warp_box(h: &[f64; 9], b: &PixelBox) -> Option<PixelBox> {
    let corners = [(b.x_min, b.y_min), (b.x_max, b.y_min), (b.x_min, b.y_max), (b.x_max, b.y_max)];
    let moved: Option<Vec<(f64, f64)>> =
        corners.iter().map(|&(x, y)| map_homography(h, f64::from(x), f64::from(y))).collect();
    let moved = moved?;
    let (xs, ys): (Vec<f64>, Vec<f64>) = moved.into_iter().unzip();
    let fold = |v: &[f64], f: fn(f64, f64) -> f64, init: f64| v.iter().copied().fold(init, f) as f32;
    Some(PixelBox {
        x_min: fold(&xs, f64::min, f64::INFINITY),
        y_min: fold(&ys, f64::min, f64::INFINITY),
        x_max: fold(&xs, f64::max, f64::NEG_INFINITY),
        y_max: fold(&ys, f64::max, f64::NEG_INFINITY),
    })
}

/// The simulated flow's state.
#[derive(Resource)]
pub struct SimulatedFlow {
    config: SimulatedFlowConfig,
    rng: ChaCha8Rng,
    previous: Option<(u64, TruthCamera)>,
    latest_tracks: Vec<(u64, PixelBox)>,
}

/// Adds the simulated flow (instead of [`crate::FlowTrackerPlugin`]): reads `CameraTruth` and
/// `Tracks`, writes `FlowMeasurements` in [`FlowSystems`] (`Perceive`). Random stream
/// `tracker.simulated`.
pub struct SimulatedFlowPlugin(pub SimulatedFlowConfig);

impl Plugin for SimulatedFlowPlugin {
    fn build(&self, app: &mut App) {
        let rng = app.world().resource::<SeededRng>().stream("tracker.simulated");
        app.add_message::<FlowMeasurements>()
            .insert_resource(SimulatedFlow {
                config: self.0.clone(),
                rng,
                previous: None,
                latest_tracks: Vec::new(),
            })
            .configure_sets(FixedUpdate, FlowSystems.in_set(EhcPhase::Perceive))
            .add_systems(FixedUpdate, simulate_flow.in_set(FlowSystems));
    }
}

fn simulate_flow(
    mut truths: MessageReader<CameraTruth>,
    mut tracks: MessageReader<Tracks>,
    mut state: ResMut<SimulatedFlow>,
    mut out: MessageWriter<FlowMeasurements>,
) {
    let state = &mut *state;
    if let Some(t) = tracks.read().last() {
        state.latest_tracks = t.tracks.iter().map(|t| (t.id, t.bbox)).collect();
    }
    let unit = Normal::new(0.0f32, 1.0).expect("unit normal");
    for truth in truths.read() {
        let Some(camera) = truth.camera else { continue };
        let previous = state.previous.replace((truth.frame_id, camera));
        let Some((previous_id, previous_camera)) = previous else {
            out.write(FlowMeasurements {
                frame_id: truth.frame_id,
                stamp_s: truth.stamp_s,
                previous_frame_id: None,
                background: Err(SkipReason::NoPreviousFrame),
                measurements: Vec::new(),
                skipped: Vec::new(),
            });
            continue;
        };
        let quality = FitQuality { points_sampled: 0, points_tracked: 0, inliers: 0, inlier_ratio: 1.0 };
        let homography = ground_homography(&previous_camera, &camera, truth.width, truth.height);
        let mut measurements = Vec::new();
        let mut skipped = Vec::new();
        for &(track_id, bbox) in &state.latest_tracks {
            let predicted = homography.and_then(|h| warp_box(&h, &bbox)).unwrap_or(bbox);
            let best = truth
                .objects
                .iter()
                .filter(|o| o.visible_fraction >= state.config.min_visible_fraction)
                .map(|o| (o, predicted.iou(&o.bbox)))
                .filter(|(_, v)| *v >= state.config.min_iou)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((object, _)) = best else {
                skipped.push(SkippedBox { track_id, reason: SkipReason::TooFewTracked });
                continue;
            };
            let b = object.bbox;
            let (sx, sy) =
                (b.width() * state.config.box_std_per_extent, b.height() * state.config.box_std_per_extent);
            let mut noisy = || unit.sample(&mut state.rng);
            let moved = PixelBox {
                x_min: b.x_min + sx * noisy(),
                y_min: b.y_min + sy * noisy(),
                x_max: b.x_max + sx * noisy(),
                y_max: b.y_max + sy * noisy(),
            };
            // The similarity that maps the previous box onto the moved one (scale by width).
            let scale = f64::from(moved.width() / bbox.width().max(1e-3));
            let (c0, c1) = (bbox.center().as_dvec2(), moved.center().as_dvec2());
            measurements.push(BoxMeasurement {
                track_id,
                bbox: moved,
                affine: [scale, 0.0, c1.x - scale * c0.x, 0.0, scale, c1.y - scale * c0.y],
                scale,
                rotation_rad: 0.0,
                quality,
            });
        }
        out.write(FlowMeasurements {
            frame_id: truth.frame_id,
            stamp_s: truth.stamp_s,
            previous_frame_id: Some(previous_id),
            background: homography
                .map(|homography| CameraMotion { homography, quality })
                .ok_or(SkipReason::DegenerateTransform),
            measurements,
            skipped,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(position: Vec3, rotation: Quat) -> TruthCamera {
        TruthCamera { position_m: position, rotation, focal_px: 800.0 }
    }

    /// Camera → world rotation looking straight down, image x east, image y south.
    fn nadir() -> Quat {
        Quat::from_mat3(&Mat3::from_cols(Vec3::X, Vec3::NEG_Y, Vec3::NEG_Z))
    }

    fn project(c: &TruthCamera, p: Vec3) -> Vec2 {
        let q = c.rotation.inverse() * (p - c.position_m);
        Vec2::new(q.x / q.z, q.y / q.z) * c.focal_px + Vec2::new(640.0, 360.0)
    }

    #[test]
    fn ground_homography_maps_ground_points_between_two_poses() {
        let a = camera(Vec3::new(0.0, 0.0, 20.0), nadir() * Quat::from_rotation_x(0.3));
        let b = camera(
            Vec3::new(2.0, 1.0, 19.0),
            Quat::from_rotation_z(0.1) * nadir() * Quat::from_rotation_x(0.35),
        );
        let h = ground_homography(&a, &b, 1280, 720).unwrap();
        for g in [Vec3::new(1.0, 3.0, 0.0), Vec3::new(-4.0, 8.0, 0.0), Vec3::new(6.0, 2.0, 0.0)] {
            let (pa, pb) = (project(&a, g), project(&b, g));
            let (x, y) = map_homography(&h, f64::from(pa.x), f64::from(pa.y)).unwrap();
            assert!(
                (x as f32 - pb.x).abs() < 0.05 && (y as f32 - pb.y).abs() < 0.05,
                "{pa} -> ({x}, {y}) vs {pb}"
            );
        }
        // The same pose: identity.
        let id = ground_homography(&a, &a, 1280, 720).unwrap();
        for (i, v) in id.iter().enumerate() {
            assert!((v - if i % 4 == 0 { 1.0 } else { 0.0 }).abs() < 1e-3, "{id:?}");
        }
        // From under the ground: none.
        assert!(ground_homography(&camera(Vec3::new(0.0, 0.0, -1.0), nadir()), &a, 1280, 720).is_none());
    }

    #[test]
    fn tracks_follow_their_objects_and_unmatched_ones_are_skipped() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(SimulatedFlowPlugin(SimulatedFlowConfig::default()));
        app.update();
        let cam = camera(Vec3::new(0.0, 0.0, 20.0), nadir());
        let object = |x: f32| TruthObject {
            id: 1,
            class_id: 21,
            bbox: PixelBox { x_min: x, y_min: 300.0, x_max: x + 100.0, y_max: 380.0 },
            visible_fraction: 1.0,
        };
        let frame = |id: u64, x: f32| CameraTruth {
            frame_id: id,
            stamp_s: id as f64 / 30.0,
            width: 1280,
            height: 720,
            objects: vec![object(x)],
            camera: Some(cam),
        };
        app.world_mut().write_message(frame(0, 500.0));
        app.update();
        let track = |id, x: f32| Track {
            id,
            bbox: PixelBox { x_min: x, y_min: 300.0, x_max: x + 100.0, y_max: 380.0 },
            class_id: 21,
            age_frames: 5,
            frames_since_detection: 0,
            confirmed: true,
            source: BoxSource::Detection,
            corner_covariance: [[0.0; 4]; 4],
        };
        app.world_mut().write_message(Tracks {
            frame_id: 0,
            stamp_s: 0.0,
            tracks: vec![track(7, 500.0), track(8, 1000.0)],
        });
        app.world_mut().write_message(frame(1, 510.0));
        app.update();
        let messages = app.world().resource::<bevy::ecs::message::Messages<FlowMeasurements>>();
        let last = messages.iter_current_update_messages().last().expect("a measurement");
        assert_eq!(last.frame_id, 1);
        let m = last.measurement(7).expect("track 7 follows the object");
        assert!((m.bbox.x_min - 510.0).abs() < 10.0 && (m.scale - 1.0).abs() < 0.1, "{m:?}");
        assert_eq!(last.skipped, vec![SkippedBox { track_id: 8, reason: SkipReason::TooFewTracked }]);
        assert!(last.homography().is_some());
    }
}
