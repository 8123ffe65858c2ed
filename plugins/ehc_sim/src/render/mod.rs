//! The simulated camera's CPU renderer: what the drone's camera sees, and the ground truth of
//! every frame. Plain Rust (no Bevy app needed): give it a seed, the world, the elephants' poses
//! and a camera pose; it returns the RGB8 frame and each visible elephant's box.
//!
//! A frame is made in four passes, all deterministic for a (seed, frame id):
//! 1. **Ground** (`ground_pass`, over the textures of [`ground`]): the ground is the plane
//!    z = 0, so along an image row the ground point is a projective function of the column: it
//!    is computed exactly (one ray–plane division) every 16 pixels and interpolated linearly
//!    between, in 16.16 fixed-point texture coordinates (perspective-correct span
//!    interpolation, error bounded per row). Each row is prepared first: its texture level from
//!    the ground-sample distance (no shimmer), the span ends' texture coordinates and
//!    low-frequency modulation gain (which hides the texture's tiling), and each span's texture
//!    (crops inside the protected area, from where the row's ground segment crosses its
//!    boundary; spans with a crossing test each pixel). Per pixel there is then only the
//!    bilinear sample, integer arithmetic on packed texels. Sky where a ray misses the ground
//!    (those rows, and rows too near the horizon for the interpolation, per pixel). The scene is
//!    one packed `u32` per pixel.
//! 2. **Shadows**: each elephant's torso and head shadow the ground along the sun direction,
//!    drawn over the screen box of their ground shadows only.
//! 3. **Elephants** ([`elephant`]): ray–ellipsoid tests inside each body part's projected box,
//!    a z-buffer between all elephants and an id buffer; Lambert shading with sun and sky, a
//!    wrinkled skin texture.
//! 4. **Sensor** ([`sensor`]): auto exposure, shot and read noise, gain, 8-bit output, through
//!    one table lookup per channel.
//!
//! The ground span, the row's modulation gains and the sensor have AVX2 loops, chosen at run
//! time, that give the same frames bit for bit as the scalar ones (`simd_and_scalar_agree`).
//!
//! Ground truth ([`GtBox`]): an elephant's box is the bounding box of its pixels in the id buffer
//! (its visible extent, clipped to the frame); its visibility is the number of those pixels over
//! the pixels its body covers with nothing in front (counted beyond the frame's edges too, so
//! an elephant half out of the frame has visibility ≈ 0.5).
//!
//! ```no_run
//! use ehc_sim::camera::{CameraPose, Lighting};
//! use ehc_sim::render::{ElephantPose, Scene, SceneRenderer};
//! # fn inputs() -> (ehc_sim::camera::CameraConfig, ehc_core::world::WorldConfig, CameraPose) { unimplemented!() }
//! let (config, world, pose) = inputs();
//! let mut renderer = SceneRenderer::new(&config, &world, [1.6, 0.7, 1.3], 7);
//! let elephants = [ElephantPose { id: 0, position_m: [30.0, 5.0, 1.3].into(), yaw_rad: 0.0, gait_phase_rad: 0.0, speed_m_s: 1.0 }];
//! let frame = renderer.render(&pose, &Scene { elephants: &elephants, lighting: Lighting::from_sun(50.0, 120.0), markers: &[] }, 0);
//! println!("{} visible elephants", frame.gt.len());
//! ```
pub mod elephant;
pub mod ground;
mod ground_pass;
pub mod sensor;
mod simd;

use std::sync::Arc;

use bevy::math::{Mat3, Vec2, Vec3};
use ehc_core::SeededRng;
use ehc_core::world::WorldConfig;

use crate::camera::{CameraConfig, CameraPose, Lighting, PinholeCamera};
use elephant::{BodyPart, Ellipsoid, body_parts, swing_for_speed};
use ground::{GroundTexture, scale_packed};
use ground_pass::GroundPass;
use sensor::Sensor;

/// One elephant as the camera needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElephantPose {
    /// Elephant id (the MOTChallenge track id is `id + 1`).
    pub id: u32,
    /// Centre of its collision box, ENU metres (z = half its height on flat ground).
    pub position_m: Vec3,
    /// Body yaw, ENU, counter-clockwise from east, radians.
    pub yaw_rad: f32,
    /// Where its legs are in the stride cycle, radians (see [`GaitTracker`]).
    pub gait_phase_rad: f32,
    /// Ground speed, m/s (sets the legs' swing).
    pub speed_m_s: f32,
}

/// A small bright sphere, as a calibration target (not part of the ground truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Centre, ENU metres.
    pub position_m: Vec3,
    /// Radius, metres.
    pub radius_m: f32,
}

/// What is in front of the camera this frame.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The elephants (any order).
    pub elephants: &'a [ElephantPose],
    /// Sun and sky.
    pub lighting: Lighting,
    /// Calibration markers.
    pub markers: &'a [Marker],
}

/// One visible elephant's ground truth in a frame. Pixel coordinates are 0-based: the box covers
/// pixel columns `x .. x + w` and rows `y .. y + h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtBox {
    /// Elephant id.
    pub id: u32,
    /// Leftmost visible pixel column.
    pub x: u32,
    /// Topmost visible pixel row.
    pub y: u32,
    /// Width, pixels.
    pub w: u32,
    /// Height, pixels.
    pub h: u32,
    /// Visible pixels.
    pub visible_px: u32,
    /// Pixels of the body with nothing in front, counted beyond the frame's edges too.
    pub unoccluded_px: u32,
}

impl GtBox {
    /// Visible fraction, 0..1.
    pub fn visibility(&self) -> f32 {
        self.visible_px as f32 / self.unoccluded_px.max(1) as f32
    }

    /// The MOTChallenge ground-truth line (`frame,id,bb_left,bb_top,width,height,1,1,visibility`)
    /// for 1-based `frame`: ids are `id + 1` and `bb_left`/`bb_top` 1-based, as MOT15 gt files.
    pub fn mot_line(&self, frame: u64) -> String {
        format!(
            "{frame},{},{},{},{},{},1,1,{:.3}",
            self.id + 1,
            self.x + 1,
            self.y + 1,
            self.w,
            self.h,
            self.visibility()
        )
    }
}

/// A rendered frame and its ground truth.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB8, row-major, tightly packed.
    pub rgb: Vec<u8>,
    /// Every elephant with at least one visible pixel, by id.
    pub gt: Vec<GtBox>,
}

/// Keeps each elephant's place in its stride from how far it has walked.
#[derive(Debug, Clone, Default)]
pub struct GaitTracker {
    phases: std::collections::BTreeMap<u32, f32>,
}

impl GaitTracker {
    /// Advance elephant `id` by `speed_m_s` for `dt_s` with stride `stride_m`; its new phase.
    pub fn advance(&mut self, id: u32, speed_m_s: f32, dt_s: f32, stride_m: f32) -> f32 {
        let p = self.phases.entry(id).or_insert(0.0);
        *p = (*p + std::f32::consts::TAU * speed_m_s * dt_s / stride_m).rem_euclid(std::f32::consts::TAU);
        *p
    }
}

/// A body part placed in the world for one frame, in the camera's terms.
struct PlacedPart {
    /// Maps camera-frame offsets into the part's unit-sphere space.
    to_unit: Mat3,
    /// The camera centre in unit-sphere space.
    origin: Vec3,
    /// `|origin|² − 1`.
    c: f32,
    /// Unit-sphere point → world normal (unnormalised).
    normal: Mat3,
    /// Unit-sphere point → body frame (for the skin texture).
    body: Mat3,
    body_center: Vec3,
    /// Pixel box (clamped to `limit`), half-open.
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
    part: BodyPart,
}

/// A shadow caster in the ground pass's terms: its unit-sphere coordinates are affine in the
/// ground point, `o = o0 + ox·x + oy·y`; the sun's direction there is `dir`.
struct ShadowCaster {
    ox: Vec3,
    oy: Vec3,
    o0: Vec3,
    dir: Vec3,
    inv_qa: f32,
}

/// An elephant's shadow: its casters and the pixel box (half-open, in the frame) it may darken.
struct Shadow {
    casters: [ShadowCaster; 2],
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
}

/// Renders frames of one world for one camera. Build once per run (the ground is baked here).
pub struct SceneRenderer {
    camera: PinholeCamera,
    ground: Arc<GroundTexture>,
    sensor: Sensor,
    half_extents_m: Vec3,
    skin: Vec<f32>,
    /// The scene before the sensor: packed RGB codes at daylight exposure, one per pixel.
    scene: Vec<u32>,
    /// The ground pass and its scratch.
    ground_pass: GroundPass,
    /// Run the AVX2 loops (where the CPU has them; the same frames as the scalar loops).
    simd: bool,
    /// Z-buffer and id buffer: infinity and 0 but in the boxes of `dirty` (pixel columns
    /// `x0..x1`, rows `y0..y1`), where the latest frame drew.
    depth: Vec<f32>,
    ids: Vec<u16>,
    dirty: Vec<(usize, usize, usize, usize)>,
    own_depth: Vec<f32>,
    own_part: Vec<u8>,
}

/// Side of the skin texture, texels (2 cm each).
const SKIN_SIDE: usize = 128;
const SKIN_TEXEL_M: f32 = 0.02;

impl SceneRenderer {
    /// A renderer for `config`'s camera over `world`, elephants of collision half extents
    /// `elephant_half_extents_m`, for `seed` (streams `sim.camera.ground`, `sim.camera.noise`
    /// and `sim.camera`).
    pub fn new(
        config: &CameraConfig,
        world: &WorldConfig,
        elephant_half_extents_m: [f32; 3],
        seed: u64,
    ) -> Self {
        let rng = SeededRng::new(seed);
        let ground = GroundTexture::bake(
            config.ground_tile_px,
            config.ground_texel_m,
            &world.protected_area,
            &mut rng.stream("sim.camera.ground"),
        );
        Self::with_ground(config, Arc::new(ground), elephant_half_extents_m, seed)
    }

    /// As [`new`](Self::new), sharing an already baked ground (e.g. between test cases).
    pub fn with_ground(
        config: &CameraConfig,
        ground: Arc<GroundTexture>,
        elephant_half_extents_m: [f32; 3],
        seed: u64,
    ) -> Self {
        let rng = SeededRng::new(seed);
        let camera = PinholeCamera::from_config(config);
        let n = (camera.width * camera.height) as usize;
        let skin = skin_texture(seed);
        Self {
            camera,
            ground,
            sensor: Sensor::new(config, rng.stream("sim.camera.noise"), rng.stream("sim.camera")),
            half_extents_m: Vec3::from_array(elephant_half_extents_m),
            skin,
            scene: vec![0; n],
            ground_pass: GroundPass::default(),
            simd: simd::available(),
            depth: vec![f32::INFINITY; n],
            ids: vec![0; n],
            dirty: Vec::new(),
            own_depth: Vec::new(),
            own_part: Vec::new(),
        }
    }

    /// The camera's intrinsics.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The baked ground (to share with another renderer).
    pub fn ground(&self) -> Arc<GroundTexture> {
        self.ground.clone()
    }

    /// Use the AVX2 loops where the CPU has them (the default), or the scalar ones (which give
    /// the same frames, bit for bit).
    pub fn set_simd(&mut self, on: bool) {
        self.simd = on && simd::available();
        self.sensor.simd = self.simd;
    }

    /// Turn the sensor noise off (geometry tests) or on.
    pub fn set_noise(&mut self, on: bool) {
        self.sensor.noise = on;
    }

    /// Render frame `frame_id` of `scene` seen from `pose`.
    pub fn render(&mut self, pose: &CameraPose, scene: &Scene, frame_id: u64) -> RenderedFrame {
        let mut rgb = vec![0u8; self.scene.len() * 3];
        let gt = self.render_into(pose, scene, frame_id, &mut rgb);
        RenderedFrame { width: self.camera.width, height: self.camera.height, rgb, gt }
    }

    /// As [`render`](Self::render), into `rgb` (`width · height · 3` bytes); returns the ground truth.
    pub fn render_into(
        &mut self,
        pose: &CameraPose,
        scene: &Scene,
        frame_id: u64,
        rgb: &mut [u8],
    ) -> Vec<GtBox> {
        assert_eq!(rgb.len(), self.scene.len() * 3, "rgb buffer of the wrong size");
        let light = &scene.lighting;
        self.ground_pass.draw(&self.camera, pose, &self.ground, &mut self.scene, self.simd);
        let mut elephants: Vec<ElephantPose> = scene.elephants.to_vec();
        elephants.sort_by_key(|e| e.id);
        let bodies: Vec<Vec<PlacedPart>> = elephants.iter().map(|e| self.place(pose, e)).collect();
        if light.sun_dir.z > 0.03 && light.direct > 0.0 {
            for e in &elephants {
                if let Some(shadow) = self.shadow(pose, e, light) {
                    self.draw_shadow(pose, &shadow, light);
                }
            }
        }
        let w = self.camera.width as usize;
        // Reset the z-buffer and the id buffer where the last frame drew into them.
        for (x0, x1, y0, y1) in self.dirty.drain(..) {
            for y in y0..y1 {
                self.depth[y * w + x0..y * w + x1].fill(f32::INFINITY);
                self.ids[y * w + x0..y * w + x1].fill(0);
            }
        }
        let mut unoccluded = Vec::with_capacity(elephants.len());
        for (index, parts) in bodies.iter().enumerate() {
            unoccluded.push(self.draw_body(parts, index as u16 + 1, light));
        }
        for m in scene.markers {
            self.draw_marker(pose, m);
        }
        let gt = self.ground_truth(&elephants, &bodies, &unoccluded);
        self.sensor.expose(&self.scene, rgb, light.horizontal(), frame_id);
        gt
    }

    /// World ray (camera z = 1) through the centre of pixel `(i, j)`.
    fn ray(&self, r: &Mat3, i: f32, j: f32) -> Vec3 {
        *r * self.camera.ray_camera(Vec2::new(i + 0.5, j + 0.5))
    }

    /// Each body part in camera terms, with its pixel box.
    fn place(&self, pose: &CameraPose, e: &ElephantPose) -> Vec<PlacedPart> {
        let (w, h) = (self.camera.width as i32, self.camera.height as i32);
        let world_from_body = Mat3::from_rotation_z(e.yaw_rad);
        let cam_from_world = Mat3::from_quat(pose.rotation.inverse());
        body_parts(self.half_extents_m, e.gait_phase_rad, swing_for_speed(e.speed_m_s))
            .into_iter()
            .filter_map(|p: Ellipsoid| {
                let axes_world = world_from_body * p.axes;
                let center_world = e.position_m + world_from_body * p.center;
                let axes_cam = cam_from_world * axes_world;
                let center_cam = cam_from_world * (center_world - pose.position_m);
                let to_unit = axes_cam.inverse();
                let origin = -(to_unit * center_cam);
                let c = origin.length_squared() - 1.0;
                if c <= 0.0 || !to_unit.is_finite() {
                    return None; // the camera is inside this part: not drawn
                }
                // Pixel box: the projected corners of the part's bounding parallelepiped.
                let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
                let mut behind = false;
                for k in 0..8 {
                    let s = Vec3::new(
                        if k & 1 == 0 { -1.0 } else { 1.0 },
                        if k & 2 == 0 { -1.0 } else { 1.0 },
                        if k & 4 == 0 { -1.0 } else { 1.0 },
                    );
                    let q = center_cam + axes_cam * s;
                    match self.camera.project_camera(q) {
                        Some(px) if q.z > 0.05 => {
                            lo = lo.min(px);
                            hi = hi.max(px);
                        }
                        _ => behind = true,
                    }
                }
                // Wholly behind the camera: nothing to draw (the corners bound the part).
                if (0..8).all(|k| {
                    let s = Vec3::new(
                        if k & 1 == 0 { -1.0 } else { 1.0 },
                        if k & 2 == 0 { -1.0 } else { 1.0 },
                        if k & 4 == 0 { -1.0 } else { 1.0 },
                    );
                    (center_cam + axes_cam * s).z <= 0.0
                }) {
                    return None;
                }
                // Beyond the frame the box is searched up to one frame away (for visibility);
                // a part reaching behind the camera is searched in the frame only.
                let (x0, y0, x1, y1) = if behind {
                    (0, 0, w, h)
                } else {
                    (
                        (lo.x.floor() as i32).clamp(-w, 2 * w),
                        (lo.y.floor() as i32).clamp(-h, 2 * h),
                        (hi.x.ceil() as i32 + 1).clamp(-w, 2 * w),
                        (hi.y.ceil() as i32 + 1).clamp(-h, 2 * h),
                    )
                };
                Some(PlacedPart {
                    to_unit,
                    origin,
                    c,
                    normal: axes_world.inverse().transpose(),
                    body: p.axes,
                    body_center: p.center,
                    x0,
                    x1,
                    y0,
                    y1,
                    part: p.part,
                })
            })
            .collect()
    }

    /// Draw one elephant into the z-buffer; returns its unoccluded pixel count.
    fn draw_body(&mut self, parts: &[PlacedPart], id: u16, light: &Lighting) -> u32 {
        if parts.is_empty() {
            return 0;
        }
        let x0 = parts.iter().map(|p| p.x0).min().unwrap_or(0);
        let x1 = parts.iter().map(|p| p.x1).max().unwrap_or(0);
        let y0 = parts.iter().map(|p| p.y0).min().unwrap_or(0);
        let y1 = parts.iter().map(|p| p.y1).max().unwrap_or(0);
        let (bw, bh) = ((x1 - x0).max(0) as usize, (y1 - y0).max(0) as usize);
        self.own_depth.clear();
        self.own_depth.resize(bw * bh, f32::INFINITY);
        self.own_part.clear();
        self.own_part.resize(bw * bh, 0);
        let (f, pp) = (self.camera.focal_px, self.camera.principal_px);
        for (k, p) in parts.iter().enumerate() {
            let step = p.to_unit.x_axis / f;
            let a = (p.x0 as f32 + 0.5 - pp.x) / f;
            let (from, to) = ((p.x0 - x0) as usize, (p.x1 - x0) as usize);
            for y in p.y0..p.y1 {
                let b = (y as f32 + 0.5 - pp.y) / f;
                let d0 = p.to_unit * Vec3::new(a, b, 1.0);
                let row = (y - y0) as usize * bw;
                let depth = &mut self.own_depth[row + from..row + to];
                let part = &mut self.own_part[row + from..row + to];
                let ray = RowRays { d0, step, origin: p.origin, c: p.c };
                #[cfg(target_arch = "x86_64")]
                if self.simd {
                    // SAFETY: `simd` is set only where the CPU has AVX2.
                    unsafe { ray.nearest_avx2(k as u8, depth, part) };
                    continue;
                }
                ray.nearest(k as u8, depth, part);
            }
        }
        // Resolve against the other elephants and shade the winners.
        let (w, h) = (self.camera.width as i32, self.camera.height as i32);
        self.dirty.push(clip_box(x0, x1, y0, y1, w, h));
        let horizontal = light.horizontal().max(1e-9);
        let mut count = 0u32;
        for y in y0..y1 {
            for x in x0..x1 {
                let i = (y - y0) as usize * bw + (x - x0) as usize;
                let t = self.own_depth[i];
                if !t.is_finite() {
                    continue;
                }
                count += 1;
                if x < 0 || y < 0 || x >= w || y >= h {
                    continue;
                }
                let pi = (y * w + x) as usize;
                if t >= self.depth[pi] {
                    continue;
                }
                self.depth[pi] = t;
                self.ids[pi] = id;
                let p = &parts[self.own_part[i] as usize];
                let cam_ray = Vec3::new((x as f32 + 0.5 - pp.x) / f, (y as f32 + 0.5 - pp.y) / f, 1.0);
                let s = p.origin + t * (p.to_unit * cam_ray);
                let n = (p.normal * s).normalize_or_zero();
                let direct = light.direct * n.dot(light.sun_dir).max(0.0);
                // Sky from above, light reflected by the ground (albedo ~0.25) from below.
                let sky = light.sky * (0.6 + 0.4 * n.z) + 0.25 * horizontal * (0.5 - 0.5 * n.z);
                let shade = (direct + sky) / horizontal;
                let q = p.body_center + p.body * s;
                let skin = self.skin_at(q.x + 0.6 * q.y, q.z + 0.6 * q.y);
                // Codes rounded down (truncation: the value is not negative).
                let code = |a: f32| (a * skin * shade).clamp(0.0, 255.0) as u32;
                let [r, g, b] = p.part.albedo();
                self.scene[pi] = code(r) | code(g) << 8 | code(b) << 16;
            }
        }
        count
    }

    fn skin_at(&self, u_m: f32, v_m: f32) -> f32 {
        let m = SKIN_SIDE as i32 - 1;
        let x = (u_m / SKIN_TEXEL_M) as i32 & m;
        let y = (v_m / SKIN_TEXEL_M) as i32 & m;
        self.skin[y as usize * SKIN_SIDE + x as usize]
    }

    /// Elephant `e`'s shadow casters (torso and head) and the pixel box of their shadow on the
    /// ground (none near the camera's plane).
    fn shadow(&self, pose: &CameraPose, e: &ElephantPose, light: &Lighting) -> Option<Shadow> {
        let world_from_body = Mat3::from_rotation_z(e.yaw_rad);
        let sun = light.sun_dir;
        // The oblique projection along the sun onto z = 0 (linear part): a caster's shadow is
        // the image of its ellipsoid, an ellipse whose box is its centre's image ± the row
        // norms of the projected axes.
        let along = |x: Vec3| Vec2::new(x.x - x.z / sun.z * sun.x, x.y - x.z / sun.z * sun.y);
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        let casters: [ShadowCaster; 2] =
            body_parts(self.half_extents_m, e.gait_phase_rad, swing_for_speed(e.speed_m_s))
                .into_iter()
                .take(2) // torso and head
                .map(|p| {
                    let axes = world_from_body * p.axes;
                    let center = e.position_m + world_from_body * p.center;
                    let (a, b, c) = (along(axes.x_axis), along(axes.y_axis), along(axes.z_axis));
                    let reach = Vec2::new(
                        (a.x * a.x + b.x * b.x + c.x * c.x).sqrt(),
                        (a.y * a.y + b.y * b.y + c.y * c.y).sqrt(),
                    );
                    let mid = along(center);
                    lo = lo.min(mid - reach);
                    hi = hi.max(mid + reach);
                    let to_unit = axes.inverse();
                    let dir = to_unit * sun;
                    ShadowCaster {
                        ox: to_unit.x_axis,
                        oy: to_unit.y_axis,
                        o0: -(to_unit * center),
                        dir,
                        inv_qa: 1.0 / dir.length_squared(),
                    }
                })
                .collect::<Vec<_>>()
                .try_into()
                .ok()?;
        let (w, h) = (self.camera.width as i32, self.camera.height as i32);
        let (mut px_lo, mut px_hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for g in [lo, Vec2::new(hi.x, lo.y), Vec2::new(lo.x, hi.y), hi] {
            match pose.project(&self.camera, g.extend(0.0)) {
                Some(px) => {
                    px_lo = px_lo.min(px);
                    px_hi = px_hi.max(px);
                }
                None => return None, // near the camera's plane: skip the blob
            }
        }
        Some(Shadow {
            casters,
            x0: (px_lo.x.floor() as i32).clamp(0, w),
            x1: (px_hi.x.ceil() as i32 + 1).clamp(0, w),
            y0: (px_lo.y.floor() as i32).clamp(0, h),
            y1: (px_hi.y.ceil() as i32 + 1).clamp(0, h),
        })
    }

    /// Darken the ground where the sun's rays pass through the casters of `shadow`.
    fn draw_shadow(&mut self, pose: &CameraPose, shadow: &Shadow, light: &Lighting) {
        let Shadow { ref casters, x0, x1, y0, y1 } = *shadow;
        let w = self.camera.width as i32;
        let r = Mat3::from_quat(pose.rotation);
        let step = r.x_axis / self.camera.focal_px;
        let c = pose.position_m;
        let shadowed = light.sky / light.horizontal().max(1e-9);
        for y in y0..y1 {
            let ray = ShadowRow { d0: self.ray(&r, x0 as f32, y as f32), step, c, casters, shadowed };
            let row = &mut self.scene[(y * w + x0) as usize..(y * w + x1) as usize];
            #[cfg(target_arch = "x86_64")]
            if self.simd {
                // SAFETY: `simd` is set only where the CPU has AVX2.
                unsafe { ray.darken_avx2(row) };
                continue;
            }
            ray.darken(row);
        }
    }

    fn draw_marker(&mut self, pose: &CameraPose, m: &Marker) {
        let center = pose.to_camera(m.position_m);
        let Some(px) = self.camera.project_camera(center) else { return };
        let reach = (m.radius_m / center.z * self.camera.focal_px * 1.5 + 2.0).ceil() as i32;
        let (w, h) = (self.camera.width as i32, self.camera.height as i32);
        let (f, pp) = (self.camera.focal_px, self.camera.principal_px);
        let (y0, y1) = ((px.y as i32 - reach).max(0), (px.y as i32 + reach).min(h));
        self.dirty.push(clip_box(px.x as i32 - reach, px.x as i32 + reach, y0, y1, w, h));
        for y in y0..y1 {
            for x in (px.x as i32 - reach).max(0)..(px.x as i32 + reach).min(w) {
                let d = Vec3::new((x as f32 + 0.5 - pp.x) / f, (y as f32 + 0.5 - pp.y) / f, 1.0);
                // Ray through the pixel centre against the sphere.
                let qa = d.length_squared();
                let qb = d.dot(center);
                let disc = qb * qb - qa * (center.length_squared() - m.radius_m * m.radius_m);
                if disc >= 0.0 {
                    let t = (qb - disc.sqrt()) / qa;
                    let pi = (y * w + x) as usize;
                    if t > 0.0 && t < self.depth[pi] {
                        self.depth[pi] = t;
                        self.scene[pi] = 0xFF_FFFF;
                    }
                }
            }
        }
    }

    fn ground_truth(
        &self,
        elephants: &[ElephantPose],
        bodies: &[Vec<PlacedPart>],
        unoccluded: &[u32],
    ) -> Vec<GtBox> {
        let (w, h) = (self.camera.width as i32, self.camera.height as i32);
        let mut gt = Vec::new();
        for (index, (e, parts)) in elephants.iter().zip(bodies).enumerate() {
            let id = index as u16 + 1;
            let x0 = parts.iter().map(|p| p.x0).min().unwrap_or(0).max(0);
            let x1 = parts.iter().map(|p| p.x1).max().unwrap_or(0).min(w);
            let y0 = parts.iter().map(|p| p.y0).min().unwrap_or(0).max(0);
            let y1 = parts.iter().map(|p| p.y1).max().unwrap_or(0).min(h);
            let (mut lo_x, mut lo_y, mut hi_x, mut hi_y, mut n) = (i32::MAX, i32::MAX, -1, -1, 0u32);
            for y in y0..y1 {
                let row = &self.ids[(y * w) as usize..((y + 1) * w) as usize];
                for x in x0..x1 {
                    if row[x as usize] == id {
                        n += 1;
                        lo_x = lo_x.min(x);
                        hi_x = hi_x.max(x);
                        lo_y = lo_y.min(y);
                        hi_y = hi_y.max(y);
                    }
                }
            }
            if n > 0 {
                gt.push(GtBox {
                    id: e.id,
                    x: lo_x as u32,
                    y: lo_y as u32,
                    w: (hi_x - lo_x + 1) as u32,
                    h: (hi_y - lo_y + 1) as u32,
                    visible_px: n,
                    unoccluded_px: unoccluded[index].max(n),
                });
            }
        }
        gt
    }

    /// The elephant id seen at pixel `(x, y)` in the latest frame, if any.
    pub fn id_at(&self, x: u32, y: u32, elephants: &[ElephantPose]) -> Option<u32> {
        let mut sorted: Vec<u32> = elephants.iter().map(|e| e.id).collect();
        sorted.sort_unstable();
        let k = *self.ids.get((y * self.camera.width + x) as usize)?;
        (k > 0).then(|| sorted[k as usize - 1])
    }
}

/// One row of a shadow: pixel `i`'s ray `d0 + i·step` from `c` to the ground, and from there
/// toward the sun against the casters (ground in full shadow: `shadowed` of its light).
struct ShadowRow<'a> {
    d0: Vec3,
    step: Vec3,
    c: Vec3,
    casters: &'a [ShadowCaster; 2],
    shadowed: f32,
}

impl ShadowRow<'_> {
    /// Darken the row's pixels in the shadow, by how deep in it the sun's ray passes through
    /// a caster. Branch-free (selects), so that it vectorises.
    #[inline(always)]
    fn darken(&self, row: &mut [u32]) {
        let c = self.c;
        for (i, px) in row.iter_mut().enumerate() {
            let d = self.d0 + self.step * (i as i32) as f32;
            let t = -c.z / d.z;
            let (gx, gy) = (c.x + t * d.x, c.y + t * d.y);
            let mut depth = 0.0f32;
            for k in self.casters {
                let o = k.o0 + k.ox * gx + k.oy * gy;
                let qb = o.dot(k.dir);
                // The squared distance of the ray from the centre.
                let miss2 = o.length_squared() - qb * qb * k.inv_qa;
                let inside = ((1.0 - miss2) * 4.0).clamp(0.0, 1.0);
                depth = if qb < 0.0 { depth.max(inside) } else { depth };
            }
            let dark = scale_packed(*px, ((1.0 - depth * (1.0 - self.shadowed)) * 256.0) as i32 as u32);
            *px = if d.z < -1e-6 && depth > 0.0 { dark } else { *px };
        }
    }

    /// [`darken`](Self::darken) compiled for AVX2 (vectorised by LLVM; the same results).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn darken_avx2(&self, row: &mut [u32]) {
        self.darken(row);
    }
}

/// The rays of a run of pixels against one body part, in its unit-sphere space: pixel `i`'s ray
/// is `d0 + i·step` from `origin` (`c = |origin|² − 1`).
struct RowRays {
    d0: Vec3,
    step: Vec3,
    origin: Vec3,
    c: f32,
}

impl RowRays {
    /// Where the ray of pixel `i` meets the sphere in front nearer than `depth[i]`: its
    /// distance into `depth[i]` and `k` into `part[i]`. Branch-free (selects), so that it
    /// vectorises.
    #[inline(always)]
    fn nearest(&self, k: u8, depth: &mut [f32], part: &mut [u8]) {
        for (i, (depth, part)) in depth.iter_mut().zip(part).enumerate() {
            let d = self.d0 + self.step * (i as i32) as f32;
            let qa = d.length_squared();
            let qb = self.origin.dot(d);
            let disc = qb * qb - qa * self.c;
            let t = (-qb - disc.max(0.0).sqrt()) / qa;
            let nearer = disc >= 0.0 && t > 0.0 && t < *depth;
            *depth = if nearer { t } else { *depth };
            *part = if nearer { k } else { *part };
        }
    }

    /// [`nearest`](Self::nearest) compiled for AVX2 (LLVM vectorises it eight pixels at a time,
    /// the same IEEE operations per pixel: the same results).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn nearest_avx2(&self, k: u8, depth: &mut [f32], part: &mut [u8]) {
        self.nearest(k, depth, part);
    }
}

/// Pixel box `x0..x1`, `y0..y1` clipped to a `w × h` frame, as indices (empty if outside).
fn clip_box(x0: i32, x1: i32, y0: i32, y1: i32, w: i32, h: i32) -> (usize, usize, usize, usize) {
    let (x0, x1) = (x0.clamp(0, w), x1.clamp(0, w));
    let (y0, y1) = (y0.clamp(0, h), y1.clamp(0, h));
    (x0 as usize, x1.max(x0) as usize, y0 as usize, y1.max(y0) as usize)
}

/// Skin: fine wrinkles (stretched noise) over blotches of dust, gain around 1.
fn skin_texture(seed: u64) -> Vec<f32> {
    let mut out = Vec::with_capacity(SKIN_SIDE * SKIN_SIDE);
    let hash = |x: u64, y: u64, salt: u64| -> f32 {
        let mut z = x.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt;
        z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z ^= z >> 29;
        (z >> 40) as f32 / (1u64 << 24) as f32
    };
    let n = SKIN_SIDE as u64;
    for y in 0..n {
        for x in 0..n {
            let blotch = hash(x / 16, y / 16, seed ^ 1) * 0.5 + hash(x / 8, y / 8, seed ^ 2) * 0.5;
            // Wrinkles: thin dark lines every few texels, wavy.
            let wave = ((y as f32 * 0.9 + 3.0 * (x as f32 * 0.15).sin()) % 5.0) / 5.0;
            let wrinkle = if wave < 0.2 { 0.75 } else { 1.0 };
            out.push((0.85 + 0.3 * blotch) * wrinkle * (0.92 + 0.16 * hash(x, y, seed ^ 3)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::{EulerRot, Quat};
    use ehc_core::world::{GeoOrigin, ProtectedArea};

    fn config(width: u32, height: u32, pitch_deg: f32) -> CameraConfig {
        CameraConfig {
            width_px: width,
            height_px: height,
            mount_offset_m: [0.05, 0.0, -0.08],
            ..crate::camera::tests::config(pitch_deg)
        }
    }

    fn world() -> WorldConfig {
        WorldConfig {
            base: GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 },
            home_m: [-20.0, -15.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
        }
    }

    /// The AVX2 loops give the same frame as the scalar ones, bit for bit (noise, shadows,
    /// crops and the farm's edge included).
    #[test]
    fn simd_and_scalar_agree() {
        if !simd::available() {
            println!("no AVX2 here: only the scalar loops run");
            return;
        }
        let c = config(320, 180, -60.0);
        let mut r = SceneRenderer::new(&c, &world(), [1.6, 0.7, 1.3], 4);
        let pose = CameraPose::on_drone(
            &c,
            Vec3::new(485.0, 15.0, 25.0),
            Quat::from_euler(EulerRot::ZYX, 0.1, 0.05, 0.04),
        );
        let herd: Vec<ElephantPose> = (0..3)
            .map(|i| ElephantPose {
                id: i,
                position_m: Vec3::new(505.0 + 3.0 * i as f32, 15.0 + 4.0 * (i as f32 - 1.0), 1.3),
                yaw_rad: 3.0,
                gait_phase_rad: i as f32,
                speed_m_s: 1.4,
            })
            .collect();
        for light in [Lighting::from_sun(35.0, 110.0), Lighting::from_sun(-3.0, 250.0)] {
            let scene = Scene { elephants: &herd, lighting: light, markers: &[] };
            r.set_simd(true);
            let a = r.render(&pose, &scene, 9);
            r.set_simd(false);
            let b = r.render(&pose, &scene, 9);
            assert_eq!(a.gt, b.gt);
            assert!(a.gt.len() == 3, "{:?}", a.gt);
            let differ = a.rgb.iter().zip(&b.rgb).filter(|(x, y)| x != y).count();
            assert_eq!(differ, 0, "{differ} bytes differ");
        }
    }
}
