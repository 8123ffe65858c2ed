//! The camera's geometry as the autonomy needs it: a pinhole camera (square pixels, principal
//! point at the image centre, no distortion) on a gimbal under the body. A backend inserts the
//! [`CameraGeometry`] resource for the camera it drives (the simulator from `[sim.camera]`, the
//! hardware backend from its calibration); autonomy plugins turn pixels into world rays with it.
//!
//! Frames: world ENU; body x forward, y left, z up (the attitude in `VehicleState` is body →
//! world); camera x right, y down, z along the optical axis. Pixel `(i, j)` covers
//! `[i, i+1) × [j, j+1)`.
use bevy::math::{Mat3, Quat, Vec2, Vec3};
use bevy::prelude::Resource;

/// A camera's intrinsics and its mount on the drone.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct CameraGeometry {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length, pixels.
    pub focal_px: f32,
    /// Gimbal pitch of the optical axis from the body's horizontal plane, degrees (−90 = nadir).
    pub gimbal_pitch_deg: f32,
    /// Gimbal yaw from the nose, degrees, positive right.
    pub gimbal_yaw_deg: f32,
    /// A 3-axis gimbal that cancels the body's roll and pitch.
    pub stabilised: bool,
    /// Optical centre in the body frame, metres.
    pub mount_offset_m: Vec3,
}

impl CameraGeometry {
    /// A `width × height` camera with horizontal field of view `hfov_deg` on a gimbal at
    /// `pitch_deg` / `yaw_deg`, fixed to the body (not stabilised), at the body centre.
    pub fn new(width_px: u32, height_px: u32, hfov_deg: f32, pitch_deg: f32, yaw_deg: f32) -> Self {
        Self {
            width_px,
            height_px,
            focal_px: 0.5 * width_px as f32 / (0.5 * hfov_deg.to_radians()).tan(),
            gimbal_pitch_deg: pitch_deg,
            gimbal_yaw_deg: yaw_deg,
            stabilised: false,
            mount_offset_m: Vec3::ZERO,
        }
    }

    /// The principal point, pixels.
    pub fn principal_px(&self) -> Vec2 {
        Vec2::new(self.width_px as f32, self.height_px as f32) * 0.5
    }

    /// Camera → world rotation for a body with `attitude` (body → world).
    pub fn rotation(&self, attitude: Quat) -> Quat {
        let mount = if self.stabilised {
            let fwd = attitude * Vec3::X;
            Quat::from_rotation_z(fwd.y.atan2(fwd.x))
        } else {
            attitude
        };
        let (pitch, yaw) = (self.gimbal_pitch_deg.to_radians(), -self.gimbal_yaw_deg.to_radians());
        // The optical axis in the body frame before the gimbal's yaw; image x is the body's right.
        let axis = Vec3::new(pitch.cos(), 0.0, pitch.sin());
        let image_x = Vec3::NEG_Y;
        let gimbal = Quat::from_rotation_z(yaw)
            * Quat::from_mat3(&Mat3::from_cols(image_x, axis.cross(image_x), axis));
        (mount * gimbal).normalize()
    }

    /// The optical centre in the world for a body at `position_m` with `attitude`.
    pub fn centre_world(&self, position_m: Vec3, attitude: Quat) -> Vec3 {
        position_m + attitude * self.mount_offset_m
    }

    /// The unit world direction of the ray through image point `px`.
    pub fn ray_world(&self, px: Vec2, attitude: Quat) -> Vec3 {
        let d = ((px - self.principal_px()) / self.focal_px).extend(1.0);
        (self.rotation(attitude) * d).normalize()
    }

    /// Where world point `p` lands on the image, or `None` behind the camera (it may be outside
    /// the image).
    pub fn project(&self, p: Vec3, position_m: Vec3, attitude: Quat) -> Option<Vec2> {
        let c = self.rotation(attitude).inverse() * (p - self.centre_world(position_m, attitude));
        (c.z > 1e-6).then(|| Vec2::new(c.x, c.y) / c.z * self.focal_px + self.principal_px())
    }

    /// Where the ray through `px` meets the horizontal plane at `height_m` (ENU z), or `None` if
    /// it does not go down to it.
    pub fn intersect_height(
        &self,
        px: Vec2,
        position_m: Vec3,
        attitude: Quat,
        height_m: f32,
    ) -> Option<Vec3> {
        let origin = self.centre_world(position_m, attitude);
        let d = self.ray_world(px, attitude);
        let drop = origin.z - height_m;
        (d.z < -1e-4 && drop > 0.0).then(|| origin + d * (drop / -d.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nadir_camera_sees_the_point_below_at_the_centre() {
        let g = CameraGeometry::new(1280, 720, 75.0, -90.0, 0.0);
        let p = g.project(Vec3::new(10.0, 20.0, 0.0), Vec3::new(10.0, 20.0, 30.0), Quat::IDENTITY).unwrap();
        assert!((p - Vec2::new(640.0, 360.0)).length() < 1e-3, "{p}");
    }

    #[test]
    fn ray_and_projection_are_inverse_and_the_ground_hit_is_right() {
        let g = CameraGeometry {
            mount_offset_m: Vec3::new(0.05, 0.0, -0.08),
            ..CameraGeometry::new(1280, 720, 75.0, -60.0, 10.0)
        };
        let attitude = Quat::from_rotation_z(0.7) * Quat::from_rotation_y(0.1);
        let pos = Vec3::new(3.0, -4.0, 20.0);
        for px in [Vec2::new(100.0, 600.0), Vec2::new(640.0, 360.0), Vec2::new(1200.0, 50.0)] {
            let hit = g.intersect_height(px, pos, attitude, 1.3).unwrap();
            assert!((hit.z - 1.3).abs() < 1e-4);
            let back = g.project(hit, pos, attitude).unwrap();
            assert!((back - px).length() < 0.05, "{px} -> {hit} -> {back}");
        }
        // Level body, no gimbal yaw: the image centre looks 60° down, straight ahead.
        let g = CameraGeometry::new(1280, 720, 75.0, -60.0, 0.0);
        let heading_north = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let hit = g
            .intersect_height(Vec2::new(640.0, 360.0), Vec3::new(0.0, 0.0, 20.0), heading_north, 0.0)
            .unwrap();
        assert!(hit.x.abs() < 1e-3 && (hit.y - 20.0 / 60f32.to_radians().tan()).abs() < 1e-3, "{hit}");
        // A point to the right of the nose lands right of centre.
        let right = g.project(Vec3::new(5.0, 11.5, 0.0), Vec3::new(0.0, 0.0, 20.0), heading_north).unwrap();
        assert!(right.x > 700.0, "{right}");
        // Looking up: no ground hit.
        let up = CameraGeometry::new(1280, 720, 75.0, 20.0, 0.0);
        assert!(
            up.intersect_height(Vec2::new(640.0, 360.0), Vec3::new(0.0, 0.0, 20.0), Quat::IDENTITY, 0.0)
                .is_none()
        );
    }
}
