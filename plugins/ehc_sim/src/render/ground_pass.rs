//! The ground pass: the plane z = 0 as the camera sees it, into the frame's packed scene buffer
//! (one `u32` per pixel).
//!
//! Along an image row the ground point is a projective function of the column: it is computed
//! exactly (one ray–plane division) at span ends every [`SPAN`] pixels and interpolated linearly
//! between, in 16.16 fixed-point texture coordinates (perspective-correct span interpolation,
//! the error bounded per row, see [`SPAN`]). A row is prepared before any of its pixels: its
//! mip level (from the ground-sample distance, so no shimmer), each span end's texture
//! coordinates and low-frequency modulation gain (exact at every end), and each span's texture,
//! savanna or crops, from where the row's ground segment crosses the protected area's boundary
//! (spans with a crossing test each pixel). Per pixel there is then only the bilinear sample
//! ([`Level::sample`], eight pixels at a time with AVX2). Rows where a ray misses the ground
//! (sky) or too near the horizon of a rolled camera for the interpolation go per pixel, exactly.
use bevy::math::{Mat3, Vec2, Vec3};

use super::ground::{GroundTexture, Level, MipTexture, floor_i32, pack};
use super::simd;
use crate::camera::{CameraPose, PinholeCamera};

/// Pixels per span: the ground point is exact (one ray–plane division) at each span's ends and
/// linear in between. Along an image row the ground point is a projective function of the
/// column, `p(i) = (a + b·i)/(c + d·i)`, whose denominator changes only with the camera's roll
/// (`d` = the row's ray step along world z); linear interpolation over 16 pixels is off by at
/// most `SPAN²/8 · |p''|`: a row takes this path only where that stays within `SPAN_TOLERANCE`
/// texels ([`spans_accurate`]), otherwise (near the horizon of a rolled camera) the per-pixel
/// one; `span_interpolation_stays_on_the_exact_ground_point` checks every pixel against the
/// exact intersection (in f64) over many poses: ≤ 0.03 texel.
pub(super) const SPAN: usize = 16;

/// How far (texels of the level drawn) the interpolated ground point may be from the exact one.
const SPAN_TOLERANCE: f32 = 0.02;

/// A span counts as crossing the protected area's boundary (and tests each pixel) when a
/// crossing is within this of it along the row, metres: far above the rounding of the f32
/// ground points (millimetres at kilometres from the origin).
const EDGE_MARGIN_M: f32 = 0.05;

/// Which texture a span samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Savanna,
    Crops,
    /// The boundary crosses it: the farm test per pixel.
    Edge,
}

/// The ground pass, with one row's scratch (kept between frames: no allocation per frame).
#[derive(Debug, Default)]
pub(super) struct GroundPass {
    /// The row's span ends on the ground, metres.
    ex: Vec<f32>,
    ey: Vec<f32>,
    /// Their texture coordinates, 16.16 fixed point, texels of the row's level (wrapping: the
    /// sampler masks the integer part).
    u: Vec<u32>,
    v: Vec<u32>,
    /// Their modulation gain, 1.0 = 65536.
    gain: Vec<i32>,
    /// Each span's texture.
    kind: Vec<Kind>,
    /// Where the row's ground segment crosses the boundary, fractions of it, ascending.
    crossings: Vec<f32>,
}

impl GroundPass {
    /// Draw the ground seen from `pose` into `scene` (row-major, the camera's size).
    pub(super) fn draw(
        &mut self,
        camera: &PinholeCamera,
        pose: &CameraPose,
        ground: &GroundTexture,
        scene: &mut [u32],
        simd: bool,
    ) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: the caller sets `simd` only where the CPU has AVX2.
            unsafe { self.draw_avx2(camera, pose, ground, scene) };
            return;
        }
        let _ = simd;
        self.draw_with::<false>(camera, pose, ground, scene);
    }

    /// [`draw`](Self::draw) compiled for AVX2, the row loops inlined.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn draw_avx2(
        &mut self,
        camera: &PinholeCamera,
        pose: &CameraPose,
        ground: &GroundTexture,
        scene: &mut [u32],
    ) {
        self.draw_with::<true>(camera, pose, ground, scene);
    }

    #[inline(always)]
    fn draw_with<const SIMD: bool>(
        &mut self,
        camera: &PinholeCamera,
        pose: &CameraPose,
        g: &GroundTexture,
        scene: &mut [u32],
    ) {
        let w = camera.width as usize;
        assert_eq!(scene.len(), w * camera.height as usize, "scene buffer of the wrong size");
        let r = Mat3::from_quat(pose.rotation);
        let step = r.x_axis / camera.focal_px;
        let c = pose.position_m;
        let spans = w.div_ceil(SPAN);
        for (j, out) in scene.chunks_exact_mut(w).enumerate() {
            let d0 = r * camera.ray_camera(Vec2::new(0.5, j as f32 + 0.5));
            // The spans' ends reach a little past the row's last pixel. A row takes the span
            // path when they all look down and interpolating between them is accurate (not
            // near the horizon of a rolled camera).
            if hit(c, d0).is_some() && hit(c, d0 + step * (spans * SPAN) as f32).is_some() {
                // Ground-sample distance at the row's ends (its largest): one mip level per row.
                let d1 = d0 + step * (w as f32 - 1.0);
                let level = ground_level(g, d0, c, step).max(ground_level(g, d1, c, step));
                let texel = g.texel_m * (1u32 << level) as f32;
                self.span_ends(c, d0, step, spans);
                if spans_accurate(c, d0, step, &self.ex, &self.ey, texel) {
                    self.prepare_row::<SIMD>(g, level);
                    self.fill_row::<SIMD>(g, level, out);
                    continue;
                }
            }
            // The horizon is in this row: per pixel, ground or sky.
            for (i, px) in out.iter_mut().enumerate() {
                let d = d0 + step * i as f32;
                *px = match hit(c, d) {
                    Some(p) => {
                        pack(sample_ground(g, p, ground_level(g, d, c, step), g.farm.contains(p.x, p.y)))
                    }
                    None => pack(sky(d)),
                };
            }
        }
    }

    /// The exact ground points at the span ends `0, SPAN, 2·SPAN, … spans·SPAN` of the row whose
    /// pixel 0 looks along `d0` (pixel steps `step`) from `c`; every end must look down.
    #[inline(always)]
    fn span_ends(&mut self, c: Vec3, d0: Vec3, step: Vec3, spans: usize) {
        self.ex.resize(spans + 1, 0.0);
        self.ey.resize(spans + 1, 0.0);
        for (k, (x, y)) in self.ex.iter_mut().zip(&mut self.ey).enumerate() {
            let d = d0 + step * (k * SPAN) as f32;
            let t = -c.z / d.z;
            (*x, *y) = (c.x + t * d.x, c.y + t * d.y);
        }
    }

    /// From the row's span ends: their fixed-point texture coordinates at `level`, their
    /// modulation gains and each span's texture.
    #[inline(always)]
    fn prepare_row<const SIMD: bool>(&mut self, g: &GroundTexture, level: usize) {
        let n = self.ex.len();
        let s = 1.0 / (g.texel_m * (1u32 << level) as f32);
        let mask = (g.savanna.side >> level) - 1;
        // One base per row, a multiple of the tile (so of the crops' tile too) below its first
        // point: the coordinates stay within ±2¹⁵ texels (a row spans a few thousand at most).
        let fixed = |from: &[f32], to: &mut Vec<u32>| {
            let base = (floor_i32(from[0] * s - 0.5) & !(mask as i32)) as f32;
            to.resize(n, 0);
            for (o, &x) in to.iter_mut().zip(from) {
                *o = ((x * s - 0.5 - base) * 65536.0) as i32 as u32;
            }
        };
        fixed(&self.ex, &mut self.u);
        fixed(&self.ey, &mut self.v);
        self.gain.resize(n, 0);
        g.macro_gains::<SIMD>(&self.ex, &self.ey, &mut self.gain);
        self.classify(g);
    }

    /// Each span's texture: savanna or crops where the row's ground segment does not cross the
    /// protected area's boundary (one exact inside test per run of such spans), `Edge` where it
    /// does. A row of the image is a straight segment on the ground, and every span end lies on
    /// it.
    fn classify(&mut self, g: &GroundTexture) {
        let spans = self.ex.len() - 1;
        self.kind.clear();
        let farm = &g.farm;
        let (p0, p1) = (Vec2::new(self.ex[0], self.ey[0]), Vec2::new(self.ex[spans], self.ey[spans]));
        if !farm.box_meets(p0.min(p1), p0.max(p1)) {
            self.kind.resize(spans, Kind::Savanna);
            return;
        }
        farm.crossings(p0, p1, &mut self.crossings);
        let seg = p1 - p0;
        let len2 = seg.length_squared().max(1e-12);
        let margin = EDGE_MARGIN_M / len2.sqrt();
        let per_len2 = seg / len2;
        let along = |k: usize| (Vec2::new(self.ex[k], self.ey[k]) - p0).dot(per_len2);
        // The state of the current run of spans without a crossing, once tested.
        let (mut run, mut next, mut t0) = (None, 0, along(0));
        for k in 0..spans {
            let t1 = along(k + 1);
            while next < self.crossings.len() && self.crossings[next] < t0 - margin {
                next += 1;
                run = None;
            }
            let kind = if next < self.crossings.len() && self.crossings[next] <= t1 + margin {
                run = None;
                Kind::Edge
            } else {
                *run.get_or_insert_with(|| {
                    let m =
                        (Vec2::new(self.ex[k], self.ey[k]) + Vec2::new(self.ex[k + 1], self.ey[k + 1])) * 0.5;
                    if farm.contains(m.x, m.y) { Kind::Crops } else { Kind::Savanna }
                })
            };
            self.kind.push(kind);
            t0 = t1;
        }
    }

    /// The prepared row into `out`.
    #[inline(always)]
    fn fill_row<const SIMD: bool>(&self, g: &GroundTexture, level: usize, out: &mut [u32]) {
        let savanna = g.savanna.level(level);
        let crops = g.crops.level(level.min(g.crops.level_count() - 1));
        let farm = &g.farm;
        let (u, v, gain) = (&self.u[..], &self.v[..], &self.gain[..]);
        for (k, (px, &kind)) in out.chunks_mut(SPAN).zip(&self.kind).enumerate() {
            // Per pixel: the difference of the ends over the span, rounded down (wrapping).
            let per_px =
                |e: &[u32]| (e[k], (e[k + 1].wrapping_sub(e[k]) as i32 >> SPAN.trailing_zeros()) as u32);
            let (u, v) = (per_px(u), per_px(v));
            let gain = (gain[k], (gain[k + 1] - gain[k]) >> SPAN.trailing_zeros());
            match kind {
                Kind::Savanna => fill_span::<SIMD>(px, &savanna, u, v, gain),
                Kind::Crops => fill_span::<SIMD>(px, &crops, u, v, gain),
                Kind::Edge => {
                    // Across the boundary: the farm test per pixel (on the interpolated point).
                    let a = Vec2::new(self.ex[k], self.ey[k]);
                    let dp = (Vec2::new(self.ex[k + 1], self.ey[k + 1]) - a) / SPAN as f32;
                    for (i, o) in px.iter_mut().enumerate() {
                        let p = a + dp * i as f32;
                        let tex = if farm.contains(p.x, p.y) { &crops } else { &savanna };
                        let i = i as u32;
                        let gain = (gain.0 + gain.1 * i as i32).max(0) as u32 >> 8;
                        *o = tex.sample(
                            u.0.wrapping_add(u.1.wrapping_mul(i)),
                            v.0.wrapping_add(v.1.wrapping_mul(i)),
                            gain.min(256),
                        );
                    }
                }
            }
        }
    }
}

/// Where the ray `d` from `c` meets the ground, if it looks down.
#[inline(always)]
fn hit(c: Vec3, d: Vec3) -> Option<Vec2> {
    (d.z < -1e-6 && c.z > 0.0).then(|| {
        let t = -c.z / d.z;
        Vec2::new(c.x + t * d.x, c.y + t * d.y)
    })
}

/// Mip level for ground points along ray `d` from `c`: log2 of the ground-sample distance over
/// the texel size (the larger of the along-row and across-row distance).
fn ground_level(g: &GroundTexture, d: Vec3, c: Vec3, step: Vec3) -> usize {
    let t = -c.z / d.z;
    // Across the row: a pixel step moves the ray by |step|; perpendicular, by the same amount.
    // The footprint is stretched by the obliquity 1/|cos(incidence)|.
    let cos_inc = (-d.z / d.length()).max(0.05);
    let gsd = t * step.length() / cos_inc;
    let level = (gsd / g.texel_m).max(1.0).log2().round() as usize;
    level.min(g.savanna.level_count() - 1)
}

/// Whether linear interpolation between a row's span ends (`xs`, `ys`) stays within
/// `SPAN_TOLERANCE` texels (of size `texel_m`) of the exact ground points. The error is largest
/// in the middle of a span and grows toward the end whose ray is flattest (`1/d.z` is the
/// non-linear part), so the first and last spans' middles are checked exactly.
fn spans_accurate(c: Vec3, d0: Vec3, step: Vec3, xs: &[f32], ys: &[f32], texel_m: f32) -> bool {
    let last = xs.len() - 1;
    [0, last - 1].into_iter().all(|k| {
        let d = d0 + step * (k * SPAN + SPAN / 2) as f32;
        let t = -c.z / d.z;
        let exact = Vec2::new(c.x + t * d.x, c.y + t * d.y);
        let mid = Vec2::new(xs[k] + xs[k + 1], ys[k] + ys[k + 1]) * 0.5;
        t > 0.0 && exact.distance(mid) <= SPAN_TOLERANCE * texel_m
    })
}

/// Fill `out` with bilinear samples of `tex` along a span: `(start, step)` of u, v (16.16) and
/// of the modulation gain (1.0 = 65536).
///
/// `SIMD`: full spans by the AVX2 loop (only in a caller compiled for AVX2, on a CPU with it).
#[inline(always)]
fn fill_span<const SIMD: bool>(
    out: &mut [u32],
    tex: &Level,
    (mut u, du): (u32, u32),
    (mut v, dv): (u32, u32),
    gain: (i32, i32),
) {
    #[cfg(target_arch = "x86_64")]
    if SIMD && let Ok(out) = <&mut [u32; SPAN]>::try_from(&mut *out) {
        // SAFETY: `SIMD` is true only in `draw_avx2`, called where the CPU has AVX2.
        unsafe { simd::fill_span_avx2(out, tex, (u, du), (v, dv), gain) };
        return;
    }
    let (mut g, dg) = gain;
    for o in out {
        *o = tex.sample(u, v, ((g.max(0) as u32) >> 8).min(256));
        u = u.wrapping_add(du);
        v = v.wrapping_add(dv);
        g += dg;
    }
}

/// The exact per-pixel path's sample: bilinear, in floating point, at ground point `p`.
fn sample_ground(g: &GroundTexture, p: Vec2, level: usize, in_farm: bool) -> [f32; 3] {
    let (tex, level): (&MipTexture, usize) =
        if in_farm { (&g.crops, level.min(g.crops.level_count() - 1)) } else { (&g.savanna, level) };
    let s = 1.0 / (g.texel_m * (1u32 << level) as f32);
    let gain = g.macro_at(p.x, p.y);
    tex.bilinear(level, p.x * s, p.y * s).map(|v| v * gain)
}

/// Hazy tropical sky: pale at the horizon, bluer above (camera codes at daylight exposure).
fn sky(d: Vec3) -> [f32; 3] {
    let up = (d.z / d.length()).clamp(0.0, 1.0);
    [200.0 - 90.0 * up, 210.0 - 60.0 * up, 220.0 - 10.0 * up]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraConfig;
    use bevy::math::{EulerRot, Quat};
    use ehc_core::SeededRng;
    use ehc_core::world::ProtectedArea;

    fn config(pitch_deg: f32) -> CameraConfig {
        CameraConfig {
            width_px: 1280,
            height_px: 720,
            mount_offset_m: [0.05, 0.0, -0.08],
            ..crate::camera::tests::config(pitch_deg)
        }
    }

    /// The span interpolation against the exact ray–plane intersection of every pixel (in
    /// f64), over altitudes, gimbal pitches and body tilts well beyond a hover's: the
    /// interpolated point stays within 0.03 texel of the level drawn, the 16.16 texture
    /// coordinates within 0.01 texel of it, and the interpolated modulation within 1% of the
    /// exact one.
    #[test]
    fn span_interpolation_stays_on_the_exact_ground_point() {
        let area = ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 };
        let ground = GroundTexture::bake(256, 0.05, &area, &mut SeededRng::new(1).stream("g"));
        let (mut worst_m, mut worst_fixed, mut worst_gain) = (0.0f64, 0.0f64, 0.0f32);
        for (height, pitch, roll_deg, tilt_deg, yaw) in [
            (25.0, -60.0, 0.0, 0.0, 0.0),
            (25.0, -60.0, 8.0, -6.0, 0.7),
            (15.0, -45.0, -12.0, 10.0, 2.0),
            (5.0, -30.0, 15.0, 5.0, -1.2),
            (60.0, -90.0, 10.0, 10.0, 3.0),
            (3.0, -20.0, -20.0, 0.0, 0.3),
        ] {
            let c = config(pitch);
            let camera = PinholeCamera::from_config(&c);
            let attitude =
                Quat::from_euler(EulerRot::ZYX, yaw, f32::to_radians(tilt_deg), f32::to_radians(roll_deg));
            let pose = CameraPose::on_drone(&c, Vec3::new(480.0, -35.0, height), attitude);
            let r = Mat3::from_quat(pose.rotation);
            let step = r.x_axis / camera.focal_px;
            let o = pose.position_m;
            let (w, spans) = (camera.width as usize, (camera.width as usize).div_ceil(SPAN));
            let mut pass = GroundPass::default();
            let mut rows = 0;
            for j in 0..camera.height {
                let d0 = r * camera.ray_camera(Vec2::new(0.5, j as f32 + 0.5));
                let last = d0 + step * (spans * SPAN) as f32;
                if !(d0.z < -1e-6 && last.z < -1e-6) {
                    continue; // the per-pixel path (horizon rows)
                }
                let d1 = d0 + step * (w as f32 - 1.0);
                let level = ground_level(&ground, d0, o, step).max(ground_level(&ground, d1, o, step));
                let texel = f64::from(ground.texel_m) * f64::from(1u32 << level);
                let side = f64::from(ground.savanna.side >> level);
                pass.span_ends(o, d0, step, spans);
                if !spans_accurate(o, d0, step, &pass.ex, &pass.ey, texel as f32) {
                    continue; // the per-pixel path
                }
                pass.prepare_row::<false>(&ground, level);
                rows += 1;
                for i in 0..w {
                    // Exact, in f64, from the camera model itself.
                    let cam = camera.ray_camera(Vec2::new(i as f32 + 0.5, j as f32 + 0.5)).as_dvec3();
                    let d = r.as_dmat3() * cam;
                    let t = -f64::from(o.z) / d.z;
                    let exact = (f64::from(o.x) + t * d.x, f64::from(o.y) + t * d.y);
                    let (k, f) = (i / SPAN, (i % SPAN) as f64 / SPAN as f64);
                    let a = (f64::from(pass.ex[k]), f64::from(pass.ey[k]));
                    let b = (f64::from(pass.ex[k + 1]), f64::from(pass.ey[k + 1]));
                    let p = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
                    worst_m = worst_m.max((p.0 - exact.0).hypot(p.1 - exact.1) / texel);
                    // The fixed-point coordinates and gain the sampler gets, as `fill_row`.
                    let n = (i % SPAN) as u32;
                    let lerp = |e: &[u32]| {
                        let d = (e[k + 1].wrapping_sub(e[k]) as i32 >> SPAN.trailing_zeros()) as u32;
                        f64::from(e[k].wrapping_add(d.wrapping_mul(n))) / 65536.0
                    };
                    for (fixed, want) in [(lerp(&pass.u), p.0), (lerp(&pass.v), p.1)] {
                        let want = (want / texel - 0.5).rem_euclid(side);
                        let e = (fixed.rem_euclid(side) - want).abs();
                        worst_fixed = worst_fixed.max(e.min(side - e));
                    }
                    let dg = (pass.gain[k + 1] - pass.gain[k]) >> SPAN.trailing_zeros();
                    let gain = (pass.gain[k] + dg * n as i32) as f32 / 65536.0;
                    let exact_gain = ground.macro_at(exact.0 as f32, exact.1 as f32);
                    worst_gain = worst_gain.max((gain - exact_gain).abs() / exact_gain);
                }
            }
            println!("pose ({height} m, {pitch}°, roll {roll_deg}°): {rows} rows by spans");
            assert!(rows > 0, "pose ({height}, {pitch}) sees no ground");
        }
        println!(
            "span interpolation: {worst_m:.5} texel; fixed point: {worst_fixed:.5} texel; \
             modulation {:.3}%",
            worst_gain * 100.0
        );
        assert!(worst_gain < 0.01, "modulation interpolated {}% off", worst_gain * 100.0);
        assert!(worst_m < 0.03, "span interpolation off by {worst_m} texel");
        assert!(worst_fixed < 0.01, "fixed-point coordinates off by {worst_fixed} texel");
    }

    /// Each span's texture from the row's boundary crossings agrees with the exact inside test
    /// at every pixel of the spans it does not send to the per-pixel test, for a circle and a
    /// polygon (with a sharp corner), rows in many directions.
    #[test]
    fn span_kinds_match_the_exact_inside_test() {
        let areas = [
            ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 30.0 },
            ProtectedArea::Polygon {
                vertices_m: vec![[-20.0, -20.0], [25.0, -5.0], [-20.0, 0.5], [0.0, 30.0]],
            },
        ];
        let mut rng = SeededRng::new(5).stream("rows");
        for area in areas {
            let ground = GroundTexture::bake(64, 0.05, &area, &mut SeededRng::new(1).stream("g"));
            let mut pass = GroundPass::default();
            let (mut edges, mut clean) = (0, 0);
            for _ in 0..300 {
                use rand::Rng;
                let p0 = Vec2::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0));
                let p1 = p0 + Vec2::from_angle(rng.random_range(0.0..6.3)) * rng.random_range(5.0..80.0);
                // Span ends along the segment, unevenly spaced as a perspective row's.
                pass.ex.clear();
                pass.ey.clear();
                for k in 0..=40 {
                    let f = k as f32 / 40.0;
                    let p = p0 + (p1 - p0) * (f * (0.6 + 0.4 * f));
                    pass.ex.push(p.x);
                    pass.ey.push(p.y);
                }
                pass.classify(&ground);
                for (k, &kind) in pass.kind.iter().enumerate() {
                    if kind == Kind::Edge {
                        edges += 1;
                        continue;
                    }
                    clean += 1;
                    let (a, b) =
                        (Vec2::new(pass.ex[k], pass.ey[k]), Vec2::new(pass.ex[k + 1], pass.ey[k + 1]));
                    for i in 0..=SPAN {
                        let p = a + (b - a) * (i as f32 / SPAN as f32);
                        assert_eq!(area.contains(p), kind == Kind::Crops, "{area:?}: {p} in a {kind:?} span");
                    }
                }
            }
            println!("{area:?}: {edges} edge spans, {clean} clean");
            assert!(edges > 20 && clean > 1000);
        }
    }
}
