//! What the camera sees without the pixels: each elephant's box from the exact projection of its
//! body's ellipsoids, for runs that need the camera's ground truth but not its image (campaigns:
//! the simulated detector works on the truth, so rendering 30 frames a second would be wasted).
//!
//! A body part is an ellipsoid `{m + A·u : |u| ≤ 1}`. The image column `u` is a plane through
//! the optical centre; it touches the ellipsoid where the plane's distance to the centre `m`
//! equals the ellipsoid's support `|Aᵀn|` along its normal `n`, a quadratic in `u` whose two
//! roots are the part's left and right edges (likewise for rows). The elephant's box is the
//! union of its parts' boxes, clipped to the frame.
//!
//! Visible fraction: the clipped share of the box times the share not covered by the boxes of
//! nearer elephants. Boxes overstate a body's outline, so occlusion is overstated a little
//! against the renderer's pixel count (the `camera_truth_matches_the_renderer` test bounds it).
use bevy::math::{Mat3, Vec2, Vec3};

use crate::camera::{CameraPose, PinholeCamera};
use crate::render::elephant::{body_parts, swing_for_speed};
use crate::render::{ElephantPose, GtBox};

/// Pixel box `[lo, hi)` of one ellipsoid (`centre`, `axes` in the camera frame), or `None` if it
/// is not wholly in front of the camera.
fn ellipsoid_box(camera: &PinholeCamera, centre: Vec3, axes: Mat3) -> Option<(Vec2, Vec2)> {
    let b = axes * axes.transpose();
    let f = camera.focal_px;
    if centre.z * centre.z <= b.z_axis.z || centre.z <= 0.0 {
        return None;
    }
    // Edges along image axis k (0 = x, 1 = y): roots t of
    // t²(m_z² − B_zz) − 2ft(m_k·m_z − B_kz) + f²(m_k² − B_kk) = 0, pixel = principal + t.
    let edges = |k: usize| -> Option<(f32, f32)> {
        let (mk, bkk, bkz) = (centre[k], b.col(k)[k], b.col(2)[k]);
        let a = centre.z * centre.z - b.z_axis.z;
        let half_b = f * (mk * centre.z - bkz);
        let c = f * f * (mk * mk - bkk);
        let disc = half_b * half_b - a * c;
        (disc >= 0.0).then(|| {
            let r = disc.sqrt();
            ((half_b - r) / a, (half_b + r) / a)
        })
    };
    let (x0, x1) = edges(0)?;
    let (y0, y1) = edges(1)?;
    let p = camera.principal_px;
    Some((Vec2::new(x0, y0) + p, Vec2::new(x1, y1) + p))
}

/// Each elephant's projected box (unclipped, pixels) and the depth of its centre, or `None` if
/// some part of it is behind the camera or it is entirely outside the view.
fn projected_box(
    camera: &PinholeCamera,
    pose: &CameraPose,
    e: &ElephantPose,
    half_extents_m: Vec3,
) -> Option<(Vec2, Vec2, f32)> {
    let world_from_body = Mat3::from_rotation_z(e.yaw_rad);
    let cam_from_world = Mat3::from_quat(pose.rotation.inverse());
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for part in body_parts(half_extents_m, e.gait_phase_rad, swing_for_speed(e.speed_m_s)) {
        let centre = cam_from_world * (e.position_m + world_from_body * part.center - pose.position_m);
        let axes = cam_from_world * world_from_body * part.axes;
        let (a, b) = ellipsoid_box(camera, centre, axes)?;
        lo = lo.min(a);
        hi = hi.max(b);
    }
    let size = Vec2::new(camera.width as f32, camera.height as f32);
    let visible = hi.x > 0.0 && hi.y > 0.0 && lo.x < size.x && lo.y < size.y;
    visible.then(|| (lo, hi, (cam_from_world * (e.position_m - pose.position_m)).z))
}

fn area(lo: Vec2, hi: Vec2) -> f32 {
    (hi - lo).max(Vec2::ZERO).element_product()
}

/// The ground truth of a frame from `pose`: every elephant at least partly in view, with its box
/// clipped to the frame and its visible fraction (see the module docs).
pub fn project_truth(
    camera: &PinholeCamera,
    pose: &CameraPose,
    elephants: &[ElephantPose],
    half_extents_m: Vec3,
) -> Vec<GtBox> {
    let size = Vec2::new(camera.width as f32, camera.height as f32);
    let boxes: Vec<(u32, Vec2, Vec2, f32)> = elephants
        .iter()
        .filter_map(|e| projected_box(camera, pose, e, half_extents_m).map(|(lo, hi, z)| (e.id, lo, hi, z)))
        .collect();
    let mut out = Vec::with_capacity(boxes.len());
    for &(id, lo, hi, depth) in &boxes {
        let full = area(lo, hi);
        let (clo, chi) = (lo.max(Vec2::ZERO), hi.min(size));
        let clipped = area(clo, chi);
        if clipped < 1.0 || full <= 0.0 {
            continue;
        }
        let covered: f32 = boxes
            .iter()
            .filter(|o| o.3 < depth && o.0 != id)
            .map(|&(_, olo, ohi, _)| area(clo.max(olo), chi.min(ohi)))
            .sum();
        let visible = clipped * (1.0 - (covered / clipped).min(1.0));
        if visible < 1.0 {
            continue;
        }
        let (x0, y0) = (clo.x.floor() as u32, clo.y.floor() as u32);
        let (x1, y1) = (chi.x.ceil() as u32, chi.y.ceil() as u32);
        out.push(GtBox {
            id,
            x: x0,
            y: y0,
            w: x1.saturating_sub(x0).max(1),
            h: y1.saturating_sub(y0).max(1),
            visible_px: visible.round() as u32,
            unoccluded_px: full.round().max(1.0) as u32,
        });
    }
    out.sort_by_key(|b| b.id);
    out
}

#[cfg(test)]
mod tests {
    use bevy::math::Quat;
    use ehc_core::world::{GeoOrigin, ProtectedArea, WorldConfig};

    use super::*;
    use crate::camera::{CameraConfig, CameraOutput, Lighting};
    use crate::render::{Scene, SceneRenderer};

    fn camera() -> CameraConfig {
        CameraConfig { output: CameraOutput::Truth, ..crate::camera::tests::config(-50.0) }
    }

    fn iou(a: &GtBox, b: &GtBox) -> f32 {
        let (ax1, ay1, bx1, by1) = (a.x + a.w, a.y + a.h, b.x + b.w, b.y + b.h);
        let iw = ax1.min(bx1).saturating_sub(a.x.max(b.x)) as f32;
        let ih = ay1.min(by1).saturating_sub(a.y.max(b.y)) as f32;
        let inter = iw * ih;
        inter / ((a.w * a.h) as f32 + (b.w * b.h) as f32 - inter)
    }

    #[test]
    fn camera_truth_matches_the_renderer() {
        let c = camera();
        let world = WorldConfig {
            base: GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 },
            home_m: [0.0, 0.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 100.0 },
        };
        let half = Vec3::new(1.6, 0.7, 1.3);
        let mut renderer = SceneRenderer::new(&c, &world, half.to_array(), 3);
        renderer.set_noise(false);
        let pinhole = PinholeCamera::from_config(&c);
        // Drone at 20 m looking north; elephants ahead, one at the left edge, one hidden behind
        // another (same bearing, farther).
        let pose = CameraPose::on_drone(
            &c,
            Vec3::new(0.0, 0.0, 20.0),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let e = |id, x, y, yaw| ElephantPose {
            id,
            position_m: Vec3::new(x, y, 1.3),
            yaw_rad: yaw,
            gait_phase_rad: 0.7,
            speed_m_s: 1.2,
        };
        let elephants =
            [e(0, 0.0, 18.0, 0.3), e(1, 6.0, 14.0, 1.6), e(2, -22.0, 22.0, 0.0), e(3, 0.5, 20.0, 0.0)];
        let frame = renderer.render(
            &pose,
            &Scene { elephants: &elephants, lighting: Lighting::from_sun(50.0, 120.0), markers: &[] },
            0,
        );
        let analytic = project_truth(&pinhole, &pose, &elephants, half);
        for id in [0, 1] {
            let r = frame.gt.iter().find(|b| b.id == id).expect("rendered");
            let a = analytic.iter().find(|b| b.id == id).expect("projected");
            assert!(iou(r, a) > 0.85, "elephant {id}: rendered {r:?} vs projected {a:?}");
            assert!(a.visibility() > 0.95 && r.visibility() > 0.95, "{a:?} {r:?}");
        }
        // Cut by the frame's left edge: both see it partly.
        let (r, a) =
            (frame.gt.iter().find(|b| b.id == 2).unwrap(), analytic.iter().find(|b| b.id == 2).unwrap());
        assert_eq!(a.x, 0);
        assert!(iou(r, a) > 0.7, "{r:?} vs {a:?}");
        assert!((r.visibility() - a.visibility()).abs() < 0.25 && a.visibility() < 0.95, "{r:?} vs {a:?}");
        // Behind elephant 0: partly hidden in both.
        let (r, a) =
            (frame.gt.iter().find(|b| b.id == 3).unwrap(), analytic.iter().find(|b| b.id == 3).unwrap());
        assert!(r.visibility() < 0.9 && a.visibility() < 0.9, "{r:?} vs {a:?}");
        assert!((r.visibility() - a.visibility()).abs() < 0.3, "{r:?} vs {a:?}");
        // Nothing behind the camera or out of view is reported.
        let behind = [e(7, 0.0, -30.0, 0.0), e(8, 200.0, 18.0, 0.0)];
        assert!(project_truth(&pinhole, &pose, &behind, half).is_empty());
    }
}
