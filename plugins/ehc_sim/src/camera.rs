//! The simulated camera's geometry and light: a pinhole camera on a gimbal under the drone
//! ([`PinholeCamera`], [`CameraPose`]), the sun's position from the simulated clock and the
//! day/night light it gives ([`Lighting`]), and `[sim.camera]` ([`CameraConfig`]).
//!
//! Frames (all right-handed):
//! * world: ENU metres (x east, y north, z up);
//! * drone body: x forward, y left, z up (the rapier body's rotation is body → world);
//! * camera: OpenCV's, x right, y down, z along the optical axis. Pixel `(i, j)` covers
//!   `[i, i+1) × [j, j+1)` in image coordinates, so its centre is at `(i + 0.5, j + 0.5)` and the
//!   principal point of a `W×H` image is `(W/2, H/2)`.
use bevy::math::{Mat3, Quat, Vec2, Vec3};
use ehc_core::config::{Validate, Validator};
use serde::Deserialize;

/// `[sim.camera]`: the gimbal camera under the drone and its sensor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Add the camera to the simulated app (`ehc render` turns it on whatever this says).
    pub enabled: bool,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    /// Frames per second; must divide the control step rate (`core.step_hz`).
    pub frame_rate_hz: f64,
    /// Gimbal pitch of the optical axis from the body's horizontal plane, degrees (−90 = nadir).
    pub gimbal_pitch_deg: f32,
    /// Gimbal yaw from the nose, degrees, positive to the right.
    pub gimbal_yaw_deg: f32,
    /// Whether the gimbal cancels the body's roll and pitch (a 3-axis gimbal); `false`: the
    /// camera tilts with the body (a fixed mount, or a gimbal at its limits).
    pub stabilised: bool,
    /// The camera's optical centre in the body frame (x forward, y left, z up), metres.
    pub mount_offset_m: [f32; 3],
    /// Size of one ground texel at full resolution, metres.
    pub ground_texel_m: f32,
    /// Side of the baked, tiled ground texture, texels (a power of two).
    pub ground_tile_px: u32,
    /// Sensor full-well capacity, electrons.
    pub full_well_e: f32,
    /// Sensor read noise, electrons RMS.
    pub read_noise_e: f32,
    /// Longest exposure over the exposure at full daylight (auto exposure headroom, no noise cost).
    pub max_exposure_ratio: f32,
    /// Highest analog gain (amplifies signal and noise alike).
    pub max_gain: f32,
    /// Walking elephants' stride length (one full leg cycle), metres.
    pub elephant_stride_m: f32,
    /// What the camera publishes: rendered frames with their truth, or the truth alone.
    #[serde(default)]
    pub output: CameraOutput,
}

/// What the simulated camera publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraOutput {
    /// Rendered RGB frames (`CameraFrame`) and their ground truth (`CameraTruth`).
    #[default]
    Pixels,
    /// The ground truth alone (`CameraTruth`, from [`crate::camera_truth`]): enough for the
    /// simulated detector, and free of the renderer's cost (campaigns).
    Truth,
}

impl CameraConfig {
    /// The camera's geometry as the autonomy sees it (the resource the sim backend inserts).
    pub fn geometry(&self) -> ehc_core::CameraGeometry {
        ehc_core::CameraGeometry {
            stabilised: self.stabilised,
            mount_offset_m: Vec3::from_array(self.mount_offset_m),
            ..ehc_core::CameraGeometry::new(
                self.width_px,
                self.height_px,
                self.hfov_deg,
                self.gimbal_pitch_deg,
                self.gimbal_yaw_deg,
            )
        }
    }
}

impl Validate for CameraConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("width_px", self.width_px.into(), 16.0, 8192.0);
        v.range("height_px", self.height_px.into(), 16.0, 8192.0);
        v.range("hfov_deg", self.hfov_deg.into(), 5.0, 150.0);
        v.range("frame_rate_hz", self.frame_rate_hz, 0.1, 240.0);
        v.range("gimbal_pitch_deg", self.gimbal_pitch_deg.into(), -90.0, 30.0);
        v.range("gimbal_yaw_deg", self.gimbal_yaw_deg.into(), -180.0, 180.0);
        for (i, m) in self.mount_offset_m.iter().enumerate() {
            v.range(&format!("mount_offset_m[{i}]"), (*m).into(), -2.0, 2.0);
        }
        v.range("ground_texel_m", self.ground_texel_m.into(), 0.005, 1.0);
        v.range("ground_tile_px", self.ground_tile_px.into(), 64.0, 8192.0);
        if !self.ground_tile_px.is_power_of_two() {
            v.fail("ground_tile_px", format!("{} is not a power of two", self.ground_tile_px));
        }
        v.range("full_well_e", self.full_well_e.into(), 100.0, 1.0e6);
        v.range("read_noise_e", self.read_noise_e.into(), 0.0, 100.0);
        v.range("max_exposure_ratio", self.max_exposure_ratio.into(), 1.0, 1000.0);
        v.range("max_gain", self.max_gain.into(), 1.0, 1000.0);
        v.range("elephant_stride_m", self.elephant_stride_m.into(), 0.3, 10.0);
    }
}

/// Intrinsics of an ideal pinhole camera with square pixels and no distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Focal length, pixels (the same along both axes).
    pub focal_px: f32,
    /// Principal point, pixels.
    pub principal_px: Vec2,
}

impl PinholeCamera {
    /// A `width × height` camera with horizontal field of view `hfov_deg`, principal point at the
    /// image centre.
    pub fn new(width: u32, height: u32, hfov_deg: f32) -> Self {
        let focal_px = 0.5 * width as f32 / (0.5 * hfov_deg.to_radians()).tan();
        Self { width, height, focal_px, principal_px: Vec2::new(width as f32, height as f32) * 0.5 }
    }

    /// The camera of `[sim.camera]`.
    pub fn from_config(c: &CameraConfig) -> Self {
        Self::new(c.width_px, c.height_px, c.hfov_deg)
    }

    /// Vertical field of view, degrees.
    pub fn vfov_deg(&self) -> f32 {
        (2.0 * (0.5 * self.height as f32 / self.focal_px).atan()).to_degrees()
    }

    /// Where a point given in the camera frame lands on the image, or `None` behind the camera.
    pub fn project_camera(&self, p: Vec3) -> Option<Vec2> {
        (p.z > 1e-6).then(|| Vec2::new(p.x / p.z, p.y / p.z) * self.focal_px + self.principal_px)
    }

    /// The camera-frame ray (with z = 1) through image point `px`.
    pub fn ray_camera(&self, px: Vec2) -> Vec3 {
        ((px - self.principal_px) / self.focal_px).extend(1.0)
    }
}

/// Where the camera is and where it looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// The optical centre, ENU metres.
    pub position_m: Vec3,
    /// Camera → world rotation (columns: the camera's x right, y down, z forward in ENU).
    pub rotation: Quat,
}

impl CameraPose {
    /// The camera → body rotation of a gimbal at `pitch_deg` (negative down) and `yaw_deg`
    /// (positive right of the nose).
    pub fn gimbal_rotation(pitch_deg: f32, yaw_deg: f32) -> Quat {
        let (p, y) = (pitch_deg.to_radians(), -yaw_deg.to_radians());
        // In the body frame (x forward, y left, z up), before the gimbal's yaw:
        let forward = Vec3::new(p.cos(), 0.0, p.sin());
        let right = Vec3::NEG_Y;
        let down = forward.cross(right);
        Quat::from_rotation_z(y) * Quat::from_mat3(&Mat3::from_cols(right, down, forward))
    }

    /// The camera of `[sim.camera]` on a drone at `drone_position_m` with body → world
    /// `drone_attitude` (the rapier body's pose, tilt included).
    pub fn on_drone(c: &CameraConfig, drone_position_m: Vec3, drone_attitude: Quat) -> Self {
        let mount = if c.stabilised { yaw_only(drone_attitude) } else { drone_attitude };
        Self {
            position_m: drone_position_m + drone_attitude * Vec3::from_array(c.mount_offset_m),
            rotation: (mount * Self::gimbal_rotation(c.gimbal_pitch_deg, c.gimbal_yaw_deg)).normalize(),
        }
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, p_world: Vec3) -> Vec3 {
        self.rotation.inverse() * (p_world - self.position_m)
    }

    /// Where world point `p_world` lands on the image of `camera`, or `None` behind it.
    pub fn project(&self, camera: &PinholeCamera, p_world: Vec3) -> Option<Vec2> {
        camera.project_camera(self.to_camera(p_world))
    }
}

/// The heading part of a body → world rotation (what a 3-axis gimbal keeps).
fn yaw_only(q: Quat) -> Quat {
    let fwd = q * Vec3::X;
    Quat::from_rotation_z(fwd.y.atan2(fwd.x))
}

/// The sun's elevation and azimuth (degrees; azimuth clockwise from north) at Unix time `unix_s`
/// seen from `lat_deg`, `lon_deg`: the low-precision solar coordinates of the Astronomical
/// Almanac (about 0.01° over 1950–2050), with Greenwich mean sidereal time for the hour angle.
pub fn sun_position_deg(unix_s: f64, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
    let d = unix_s / 86_400.0 - 10_957.5; // days since J2000.0 (2000-01-01 12:00 UT)
    let g = (357.529 + 0.985_600_28 * d).to_radians();
    let q = 280.459 + 0.985_647_36 * d;
    let l = (q + 1.915 * g.sin() + 0.020 * (2.0 * g).sin()).to_radians();
    let e = (23.439 - 0.000_000_36 * d).to_radians();
    let ra = (e.cos() * l.sin()).atan2(l.cos());
    let dec = (e.sin() * l.sin()).asin();
    let gmst_deg = 280.460_618_37 + 360.985_647_366_29 * d;
    let h = (gmst_deg + lon_deg).to_radians() - ra;
    let lat = lat_deg.to_radians();
    let elevation = (lat.sin() * dec.sin() + lat.cos() * dec.cos() * h.cos()).asin();
    let azimuth = (-h.sin()).atan2(dec.tan() * lat.cos() - lat.sin() * h.cos());
    (elevation.to_degrees(), azimuth.to_degrees().rem_euclid(360.0))
}

/// The light on the scene, relative to a clear sky with the sun overhead (≈ 100 klx).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector toward the sun, ENU.
    pub sun_dir: Vec3,
    /// Direct sunlight on a surface facing the sun.
    pub direct: f32,
    /// Diffuse sky light on a horizontal surface.
    pub sky: f32,
}

impl Lighting {
    /// Clear-sky light with the sun at `elevation_deg` and `azimuth_deg` (clockwise from north).
    ///
    /// Horizontal illuminance follows standard figures: ~100 klx with the sun overhead, ~13 klx at
    /// 10° elevation, ~500 lx at sunset, ~3 lx at the end of civil twilight (−6°), and a 0.1 lx
    /// (moonlit) floor; a fifth of it is sky light by day, all of it below the horizon.
    pub fn from_sun(elevation_deg: f32, azimuth_deg: f32) -> Self {
        let (el, az) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
        let sun_dir = Vec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin());
        let (direct, sky) = if el > 0.0 {
            let s = el.sin();
            (0.8 * s.powf(0.2), 0.005 + 0.195 * s.powf(1.2))
        } else {
            (0.0, (0.005 * 10f32.powf(elevation_deg / 2.4)).max(1e-6))
        };
        Self { sun_dir, direct, sky }
    }

    /// The light at Unix time `unix_s` over `lat_deg`, `lon_deg`.
    pub fn at(unix_s: f64, lat_deg: f64, lon_deg: f64) -> Self {
        let (el, az) = sun_position_deg(unix_s, lat_deg, lon_deg);
        Self::from_sun(el as f32, az as f32)
    }

    /// Light on flat ground in the open (sky + sun), relative to the overhead sun.
    pub fn horizontal(&self) -> f32 {
        self.sky + self.direct * self.sun_dir.z.max(0.0)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small camera for unit tests (640x360, 256-texel ground tile, at the body centre);
    /// other modules' tests override what they need.
    pub(crate) fn config(pitch: f32) -> CameraConfig {
        CameraConfig {
            enabled: true,
            width_px: 640,
            height_px: 360,
            hfov_deg: 75.0,
            frame_rate_hz: 30.0,
            gimbal_pitch_deg: pitch,
            gimbal_yaw_deg: 0.0,
            stabilised: false,
            mount_offset_m: [0.0, 0.0, 0.0],
            ground_texel_m: 0.05,
            ground_tile_px: 256,
            full_well_e: 6000.0,
            read_noise_e: 3.0,
            max_exposure_ratio: 100.0,
            max_gain: 32.0,
            elephant_stride_m: 2.0,
            output: CameraOutput::Pixels,
        }
    }

    /// Independent derivation: a nadir camera on a north-facing drone at height h sees ground
    /// point (e, n) at u = cx + f·e/h, v = cy − f·n/h (image right = east, image up = north).
    #[test]
    fn nadir_projection_matches_the_pinhole_formula() {
        let c = config(-90.0);
        let cam = PinholeCamera::from_config(&c);
        let h = 30.0;
        let pose = CameraPose::on_drone(
            &c,
            Vec3::new(10.0, 20.0, h),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let f = 320.0 / (37.5f32).to_radians().tan();
        for (e, n) in [(0.0, 0.0), (5.0, -3.0), (-12.0, 7.5)] {
            let px = pose.project(&cam, Vec3::new(10.0 + e, 20.0 + n, 0.0)).unwrap();
            let want = Vec2::new(320.0 + f * e / h, 180.0 - f * n / h);
            assert!(px.distance(want) < 1e-3, "({e}, {n}): {px} vs {want}");
        }
    }

    /// A camera pitched down by θ on a drone facing east, tilted nose-down by α while
    /// accelerating, sees the ground point along its optical axis at the image centre, and a
    /// point at depression angle β on the image's vertical centre line at v = cy + f·tan(β − θ − α).
    #[test]
    fn oblique_projection_follows_the_depression_angle_with_body_tilt() {
        let c = config(-45.0);
        let cam = PinholeCamera::from_config(&c);
        let h = 20.0f32;
        let alpha = 10f32.to_radians(); // nose down: a rotation about body +y (left) by +α
        let pose = CameraPose::on_drone(&c, Vec3::new(0.0, 0.0, h), Quat::from_rotation_y(alpha));
        for beta_deg in [45.0f32 + 10.0, 60.0, 70.0, 40.0] {
            let beta = beta_deg.to_radians();
            let px = pose.project(&cam, Vec3::new(h / beta.tan(), 0.0, 0.0)).unwrap();
            let v = 180.0 + cam.focal_px * (beta - 45f32.to_radians() - alpha).tan();
            assert!((px.x - 320.0).abs() < 1e-3 && (px.y - v).abs() < 1e-2, "β={beta_deg}: {px} vs v={v}");
        }
        // Stabilised, the tilt is gone: the 45° point is at the centre.
        let pose = CameraPose::on_drone(
            &CameraConfig { stabilised: true, ..c },
            Vec3::new(0.0, 0.0, h),
            Quat::from_rotation_y(alpha),
        );
        let px = pose.project(&cam, Vec3::new(h, 0.0, 0.0)).unwrap();
        assert!(px.distance(Vec2::new(320.0, 180.0)) < 1e-2, "{px}");
    }

    #[test]
    fn sun_is_high_at_local_noon_and_down_at_midnight() {
        // Sri Lanka (80.76° E): local solar noon ≈ 06:37 UTC.
        let noon = 1_765_000_000.0 - (1_765_000_000.0 % 86_400.0) + 6.6 * 3600.0;
        let (el, az) = sun_position_deg(noon, 7.957, 80.76);
        // Early December: declination ≈ −22.5°, so elevation ≈ 90 − 7.96 − 22.5 ≈ 59.5°, due south.
        assert!((el - 59.5).abs() < 1.5 && (az - 180.0).abs() < 10.0, "el {el} az {az}");
        let (el, _) = sun_position_deg(noon + 12.0 * 3600.0, 7.957, 80.76);
        assert!(el < -50.0, "midnight elevation {el}");
        let day = Lighting::from_sun(60.0, 180.0);
        let dusk = Lighting::from_sun(-4.0, 250.0);
        assert!(day.horizontal() > 0.5 && dusk.horizontal() < 1e-3);
    }

    #[test]
    fn the_autonomy_geometry_projects_as_the_simulated_camera_does() {
        for stabilised in [false, true] {
            let c = CameraConfig {
                stabilised,
                mount_offset_m: [0.05, 0.0, -0.08],
                gimbal_yaw_deg: 12.0,
                ..config(-60.0)
            };
            let camera = PinholeCamera::from_config(&c);
            let geometry = c.geometry();
            let attitude =
                Quat::from_rotation_z(1.1) * Quat::from_rotation_x(0.12) * Quat::from_rotation_y(-0.2);
            let drone = Vec3::new(4.0, -7.0, 18.0);
            let pose = CameraPose::on_drone(&c, drone, attitude);
            for p in [Vec3::new(10.0, 5.0, 0.0), Vec3::new(-3.0, 2.0, 1.3), Vec3::new(20.0, -30.0, 0.5)] {
                let (a, b) = (pose.project(&camera, p), geometry.project(p, drone, attitude));
                match (a, b) {
                    (Some(a), Some(b)) => assert!((a - b).length() < 1e-2, "{a} vs {b}"),
                    (None, None) => {}
                    other => panic!("{other:?}"),
                }
            }
        }
    }
}
