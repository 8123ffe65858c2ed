//! The savanna floor as the camera sees it, baked once per seed: a tiled savanna texture (value
//! noise at several scales for soil and grass, bare patches, bushes and tree crowns stamped in), a
//! tiled crop-row texture for the farm, a mask of the protected area, and a low-frequency
//! world-scale modulation that hides the tiles' period. Every texture has a mip chain; the
//! renderer picks a level per image row from the ground-sample distance, so the texture does not
//! alias (shimmer) as the camera moves: shimmering destroys optical flow. Texels are packed RGB
//! bytes in a `u32`; a bilinear sample ([`Level::sample`]) is integer arithmetic on them with
//! 8-bit weights, the modulation's gain folded into the weights.
use bevy::math::Vec2;
use ehc_core::world::ProtectedArea;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A square, power-of-two, wrapping RGB texture with its mip chain (RGBX packed in `u32`).
///
/// Texels are stored in Morton (Z) order, so texels near each other in any direction are near
/// each other in memory: an image row crosses the ground texture in any direction, and with
/// row-major storage every pixel of a row walking along the texture's columns would miss the
/// cache (and the TLB, in a 16 MB texture).
#[derive(Debug, Clone)]
pub struct MipTexture {
    /// Level 0 first; level `k` is `side >> k` texels wide; Morton order.
    levels: Vec<Vec<u32>>,
    /// Side of level 0, texels.
    pub side: u32,
    /// `spread[x]`: the bits of `x` spread to the even bit positions.
    spread: Vec<u32>,
}

/// The bits of `x` (< 2^16) on the even bit positions.
fn spread_bits(x: u32) -> u32 {
    let mut v = x & 0xFFFF;
    v = (v | (v << 8)) & 0x00FF_00FF;
    v = (v | (v << 4)) & 0x0F0F_0F0F;
    v = (v | (v << 2)) & 0x3333_3333;
    (v | (v << 1)) & 0x5555_5555
}

/// RGB bytes into one `u32`.
pub fn pack(rgb: [f32; 3]) -> u32 {
    let c = |v: f32| v.clamp(0.0, 255.0).round() as u32;
    c(rgb[0]) | (c(rgb[1]) << 8) | (c(rgb[2]) << 16)
}

/// One channel (0 = R) of a packed texel.
#[inline(always)]
pub fn channel(t: u32, c: u32) -> f32 {
    ((t >> (8 * c)) & 0xff) as f32
}

/// `Σ tᵢ·wᵢ / 256` on each 8-bit channel of four packed texels, weights summing to ≤ 256: red
/// and blue in one multiply, green in another (no 16-bit lane overflows: 255 · 256 < 2¹⁶).
/// [`Level::sample`] and its AVX2 twin in `crate::render` compute exactly this.
#[inline(always)]
pub fn weigh_packed(t: [u32; 4], w: [u32; 4]) -> u32 {
    let (mut rb, mut g) = (0u32, 0u32);
    for (t, w) in t.into_iter().zip(w) {
        rb += (t & 0x00FF_00FF) * w;
        g += ((t >> 8) & 0x00FF_00FF) * w;
    }
    ((rb >> 8) & 0x00FF_00FF) | (g & 0xFF00_FF00)
}

/// The bilinear weights of texels `(x0, y0)`, `(x1, y0)`, `(x0, y1)`, `(x1, y1)` for 8-bit
/// fractions `wu`, `wv` (0..=255), summing to `gain` (≤ 256).
#[inline(always)]
pub fn bilinear_weights(wu: u32, wv: u32, gain: u32) -> [u32; 4] {
    let bottom = (wv * gain) >> 8;
    let top = gain - bottom;
    let w10 = (wu * top) >> 8;
    let w11 = (wu * bottom) >> 8;
    [top - w10, w10, bottom - w11, w11]
}

/// One mip level, as the span sampler wants it.
#[derive(Clone, Copy)]
pub struct Level<'a> {
    /// Texels, Morton order; `(mask + 1)²` of them.
    pub(crate) tex: &'a [u32],
    /// `spread` of level 0, at least `mask + 1` long.
    pub(crate) spread: &'a [u32],
    /// Side − 1.
    pub(crate) mask: u32,
}

impl Level<'_> {
    /// Side − 1, texels (coordinates wrap with it).
    pub fn mask(&self) -> u32 {
        self.mask
    }

    /// Bilinear sample at texel coordinates `(u, v)` in 16.16 fixed point (texel centres at
    /// `k + 0.5`, so the caller subtracts half a texel; wrapping), times `gain / 256`
    /// (`gain` ≤ 256), as packed RGB bytes. The weights have 8 bits, as a GPU's texture units.
    #[inline(always)]
    pub fn sample(&self, u: u32, v: u32, gain: u32) -> u32 {
        let m = self.mask;
        let (x0, y0) = ((u >> 16) & m, (v >> 16) & m);
        let (x1, y1) = ((x0 + 1) & m, (y0 + 1) & m);
        let w = bilinear_weights((u >> 8) & 0xFF, (v >> 8) & 0xFF, gain);
        debug_assert!(self.spread.len() > m as usize && self.tex.len() == (m as usize + 1).pow(2));
        // SAFETY: x0, x1, y0, y1 are masked to 0..=m < spread.len(), and interleaving two
        // coordinates ≤ m gives an index below (m + 1)² = tex.len() (checked in `level`).
        unsafe {
            let spread = |k: u32| *self.spread.get_unchecked(k as usize);
            let (sx0, sx1) = (spread(x0), spread(x1));
            let (sy0, sy1) = (spread(y0) << 1, spread(y1) << 1);
            let at = |i: u32| *self.tex.get_unchecked(i as usize);
            weigh_packed([at(sx0 | sy0), at(sx1 | sy0), at(sx0 | sy1), at(sx1 | sy1)], w)
        }
    }
}

impl MipTexture {
    /// The texture with row-major `level0` (side × side, packed RGB) and its box-filtered mips
    /// down to 1 × 1.
    pub fn new(level0: Vec<u32>, side: u32) -> Self {
        assert!(side.is_power_of_two() && level0.len() == (side * side) as usize);
        let mut rows = vec![level0];
        let mut s = side;
        while s > 1 {
            let prev = rows.last().expect("level 0 exists");
            let n = s / 2;
            let mut next = Vec::with_capacity((n * n) as usize);
            for y in 0..n {
                for x in 0..n {
                    let at = |dx: u32, dy: u32| prev[((2 * y + dy) * s + 2 * x + dx) as usize];
                    let t = [at(0, 0), at(1, 0), at(0, 1), at(1, 1)];
                    let mut rgb = [0.0; 3];
                    for (c, v) in rgb.iter_mut().enumerate() {
                        *v = t.iter().map(|&t| channel(t, c as u32)).sum::<f32>() * 0.25;
                    }
                    next.push(pack(rgb));
                }
            }
            rows.push(next);
            s = n;
        }
        let spread: Vec<u32> = (0..side).map(spread_bits).collect();
        let levels = rows
            .into_iter()
            .enumerate()
            .map(|(k, row_major)| {
                let s = side >> k;
                let mut z = vec![0u32; row_major.len()];
                for y in 0..s {
                    for x in 0..s {
                        z[(spread[x as usize] | (spread[y as usize] << 1)) as usize] =
                            row_major[(y * s + x) as usize];
                    }
                }
                z
            })
            .collect();
        Self { levels, side, spread }
    }

    /// The texel at `(x, y)` of `level` (no wrapping).
    #[inline(always)]
    pub fn texel(&self, level: usize, x: u32, y: u32) -> u32 {
        self.levels[level][(self.spread[x as usize] | (self.spread[y as usize] << 1)) as usize]
    }

    /// Level `level` for [`Level::sample`].
    pub fn level(&self, level: usize) -> Level<'_> {
        let side = self.side >> level;
        let tex = &self.levels[level];
        assert!(tex.len() == (side * side) as usize && self.spread.len() >= side as usize);
        Level { tex, spread: &self.spread[..side as usize], mask: side - 1 }
    }

    /// Bilinear sample of `level` at texel coordinates `(u, v)` of that level (wrapping), RGB.
    #[inline(always)]
    pub fn bilinear(&self, level: usize, u: f32, v: f32) -> [f32; 3] {
        let mask = (self.side >> level) as i32 - 1;
        let (u, v) = (u - 0.5, v - 0.5);
        let (fu, fv) = (floor_i32(u), floor_i32(v));
        let (wu, wv) = (u - fu as f32, v - fv as f32);
        let (x0, y0) = ((fu & mask) as u32, (fv & mask) as u32);
        let (x1, y1) = (((fu + 1) & mask) as u32, ((fv + 1) & mask) as u32);
        let t00 = self.texel(level, x0, y0);
        let t10 = self.texel(level, x1, y0);
        let t01 = self.texel(level, x0, y1);
        let t11 = self.texel(level, x1, y1);
        let mut out = [0.0; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let c = c as u32;
            let top = channel(t00, c) + (channel(t10, c) - channel(t00, c)) * wu;
            let bottom = channel(t01, c) + (channel(t11, c) - channel(t01, c)) * wu;
            *o = top + (bottom - top) * wv;
        }
        out
    }

    /// Number of mip levels.
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }
}

/// `floor(x)` as an integer without a libm call (x86-64's baseline has no rounding instruction).
#[inline(always)]
pub fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - i32::from((i as f32) > x)
}

/// Each 8-bit channel of `t` times `gain/256`, `gain` in 0..=256.
#[inline(always)]
pub fn scale_packed(t: u32, gain: u32) -> u32 {
    let rb = (((t & 0x00FF_00FF) * gain) >> 8) & 0x00FF_00FF;
    let g = ((((t >> 8) & 0x00FF_00FF) * gain) >> 8) & 0x00FF_00FF;
    rb | (g << 8)
}

/// Periodic value noise on a `period × period` lattice, smooth (smoothstep) between lattice
/// points, values in [0, 1). `x`, `y` in lattice units.
fn value_noise(x: f32, y: f32, period: u32, salt: u64) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (tx, ty) = (x - fx, y - fy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let p = period as i64;
    let at = |ix: i64, iy: i64| lattice_value(ix.rem_euclid(p) as u64, iy.rem_euclid(p) as u64, salt);
    let (ix, iy) = (fx as i64, fy as i64);
    let a = at(ix, iy) + (at(ix + 1, iy) - at(ix, iy)) * sx;
    let b = at(ix, iy + 1) + (at(ix + 1, iy + 1) - at(ix, iy + 1)) * sx;
    a + (b - a) * sy
}

/// A hash of a lattice point to [0, 1) (splitmix64 finaliser).
fn lattice_value(x: u64, y: u64, salt: u64) -> f32 {
    let mut z = x.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// Sum of octaves of periodic value noise over a `side`-texel tile: `cells` lattice cells per
/// tile at the coarsest octave, doubling per octave, amplitude `gain` per octave; in [0, 1].
fn fbm(x: f32, y: f32, side: u32, cells: u32, octaves: u32, gain: f32, salt: u64) -> f32 {
    let (mut sum, mut norm, mut amp, mut n) = (0.0, 0.0, 1.0, cells);
    for o in 0..octaves {
        let scale = n as f32 / side as f32;
        sum += amp * value_noise(x * scale, y * scale, n, salt.wrapping_add(o as u64 * 7919));
        norm += amp;
        amp *= gain;
        n *= 2;
    }
    sum / norm
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn smooth(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The tiles are baked brighter by this, the inverse of the modulation's mean gain.
const MACRO_MEAN_INV: f32 = 1.2;

// Colours are camera codes (0–255) at full daylight exposure. Laterite soil of the dry zone is
// red-brown; dry-season grass straw to olive; bushes and tree crowns dark olive green.
const SOIL: [f32; 3] = [150.0, 104.0, 74.0];
const BARE: [f32; 3] = [176.0, 136.0, 100.0];
const DRY_GRASS: [f32; 3] = [168.0, 150.0, 92.0];
const GREEN_GRASS: [f32; 3] = [104.0, 122.0, 62.0];
const BUSH: [f32; 3] = [58.0, 78.0, 40.0];
const TREE: [f32; 3] = [44.0, 66.0, 36.0];
const CROP: [f32; 3] = [70.0, 132.0, 48.0];
const FURROW: [f32; 3] = [112.0, 80.0, 58.0];

/// The baked ground of one seed.
#[derive(Debug, Clone)]
pub struct GroundTexture {
    /// The savanna tile.
    pub savanna: MipTexture,
    /// The crop-row tile (rows along world x, east).
    pub crops: MipTexture,
    /// One texel, metres.
    pub texel_m: f32,
    /// Low-frequency brightness modulation tile (`macro_side²`, one cell = `macro_cell_m`).
    pub macro_gain: Vec<f32>,
    /// Side of the modulation tile, cells (a power of two).
    pub macro_side: u32,
    /// One modulation cell, metres.
    pub macro_cell_m: f32,
    /// The protected area as a raster: 1 inside.
    pub farm: FarmMask,
}

/// The protected area rasterised on a regular grid (cheap per-pixel inside test).
#[derive(Debug, Clone)]
pub struct FarmMask {
    /// South-west corner, ENU metres.
    pub origin_m: Vec2,
    /// Cell size, metres.
    pub cell_m: f32,
    inv_cell: f32,
    /// Cells east, north.
    pub cols: u32,
    /// Cells north.
    pub rows: u32,
    /// 1 inside, 0 outside, 2 on the boundary (tested exactly), row-major from the south-west.
    pub inside: Vec<u8>,
    area: ProtectedArea,
}

impl FarmMask {
    /// Rasterise `area` at ~0.5 m (coarser for areas wider than 2 km).
    pub fn new(area: &ProtectedArea) -> Self {
        let (min, max) = match area {
            ProtectedArea::Circle { center_m, radius_m } => {
                let c = Vec2::from_array(*center_m);
                (c - Vec2::splat(*radius_m), c + Vec2::splat(*radius_m))
            }
            ProtectedArea::Polygon { vertices_m } => vertices_m
                .iter()
                .fold((Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)), |(lo, hi), v| {
                    (lo.min(Vec2::from_array(*v)), hi.max(Vec2::from_array(*v)))
                }),
        };
        let extent = (max - min).max_element().max(1.0);
        let cell_m = (extent / 4096.0).max(0.5);
        let cols = ((max.x - min.x) / cell_m).ceil() as u32 + 1;
        let rows = ((max.y - min.y) / cell_m).ceil() as u32 + 1;
        let mut inside = vec![0u8; (cols * rows) as usize];
        for r in 0..rows {
            for c in 0..cols {
                let p = min + (Vec2::new(c as f32, r as f32) + 0.5) * cell_m;
                let d = area.signed_distance(p);
                // Cells the boundary may cross (centre within a half diagonal) are tested exactly.
                inside[(r * cols + c) as usize] =
                    if d.abs() <= cell_m * 0.75 { 2 } else { u8::from(d < 0.0) };
            }
        }
        Self { origin_m: min, cell_m, inv_cell: 1.0 / cell_m, cols, rows, inside, area: area.clone() }
    }

    /// Whether the box `lo..hi` (ENU metres) meets the raster's (and so may meet the area).
    pub fn box_meets(&self, lo: Vec2, hi: Vec2) -> bool {
        let max = self.origin_m + Vec2::new(self.cols as f32, self.rows as f32) * self.cell_m;
        hi.x >= self.origin_m.x && hi.y >= self.origin_m.y && lo.x <= max.x && lo.y <= max.y
    }

    /// Where the line through `p0` and `p1` crosses the area's boundary, as fractions of the
    /// way from `p0` to `p1` (any, also beyond them), ascending, in `out`. A line along a
    /// polygon's edge reports the edge's ends; a line through a vertex may report it twice.
    pub fn crossings(&self, p0: Vec2, p1: Vec2, out: &mut Vec<f32>) {
        out.clear();
        let (o, d) = (p0.as_dvec2(), (p1 - p0).as_dvec2());
        let d2 = d.length_squared();
        if d2 == 0.0 {
            return;
        }
        match &self.area {
            ProtectedArea::Circle { center_m, radius_m } => {
                // |o + t·d − c|² = r²
                let f = o - Vec2::from_array(*center_m).as_dvec2();
                let (b, c) = (f.dot(d), f.length_squared() - f64::from(*radius_m).powi(2));
                let disc = b * b - d2 * c;
                if disc >= 0.0 {
                    let s = disc.sqrt();
                    out.extend([((-b - s) / d2) as f32, ((-b + s) / d2) as f32]);
                }
            }
            ProtectedArea::Polygon { vertices_m } => {
                let n = vertices_m.len();
                for i in 0..n {
                    let a = Vec2::from_array(vertices_m[i]).as_dvec2();
                    let e = Vec2::from_array(vertices_m[(i + 1) % n]).as_dvec2() - a;
                    let (ao, denom) = (a - o, d.perp_dot(e));
                    if denom.abs() <= 1e-9 * (d2 * e.length_squared()).sqrt() {
                        // Parallel: an edge on the line (within a centimetre) crosses all along.
                        if ao.perp_dot(d).abs() <= 0.01 * d2.sqrt() {
                            out.extend([(ao.dot(d) / d2) as f32, ((ao + e).dot(d) / d2) as f32]);
                        }
                        continue;
                    }
                    // o + t·d = a + s·e; a vertex counts for both its edges (a centimetre's pad).
                    let (t, s) = (ao.perp_dot(e) / denom, ao.perp_dot(d) / denom);
                    let pad = 0.01 / e.length();
                    if (-pad..=1.0 + pad).contains(&s) {
                        out.push(t as f32);
                    }
                }
            }
        }
        out.sort_by(f32::total_cmp);
    }

    /// Whether ground point `(x, y)` is inside.
    #[inline(always)]
    pub fn contains(&self, x: f32, y: f32) -> bool {
        let c = (x - self.origin_m.x) * self.inv_cell;
        let r = (y - self.origin_m.y) * self.inv_cell;
        if c < 0.0 || r < 0.0 || c >= self.cols as f32 || r >= self.rows as f32 {
            return false;
        }
        match self.inside[(r as u32 * self.cols + c as u32) as usize] {
            0 => false,
            1 => true,
            _ => self.area.contains(Vec2::new(x, y)),
        }
    }
}

impl GroundTexture {
    /// Bake the ground for `area`: `side`-texel tiles of `texel_m` metres, features placed by `rng`.
    pub fn bake(side: u32, texel_m: f32, area: &ProtectedArea, rng: &mut ChaCha8Rng) -> Self {
        let salt: u64 = rng.random();
        let tile_m = side as f32 * texel_m;
        let mut savanna = vec![0u32; (side * side) as usize];
        // Cells per tile of the noise octaves, from the tile's size in metres: the coarsest
        // octave has cells of ~8 m (grass/bare patches), the finest ~texel size (grass blades).
        let coarse_cells = ((tile_m / 8.0).round() as u32).max(1).next_power_of_two();
        let fine_octaves = ((side / coarse_cells).trailing_zeros()).max(1);
        for y in 0..side {
            for x in 0..side {
                let (fx, fy) = (x as f32, y as f32);
                let patch = fbm(fx, fy, side, coarse_cells, 3, 0.5, salt);
                let dryness = fbm(fx, fy, side, coarse_cells * 2, 2, 0.5, salt ^ 0x55);
                let detail = fbm(
                    fx,
                    fy,
                    side,
                    coarse_cells * 8,
                    fine_octaves.saturating_sub(2).max(1),
                    0.7,
                    salt ^ 0xAA,
                );
                let grass_cover = smooth(0.38, 0.55, patch);
                let grass = mix(GREEN_GRASS, DRY_GRASS, dryness * 1.4 - 0.2);
                let soil = mix(SOIL, BARE, smooth(0.3, 0.15, patch));
                let base = mix(soil, grass, grass_cover);
                // Grass tufts and soil grain: strong fine contrast (corner features).
                let s = (0.72 + 0.56 * detail) * MACRO_MEAN_INV;
                savanna[(y * side + x) as usize] = pack(scale(base, s));
            }
        }
        // Bushes (~1 per 80 m², 0.6–1.8 m radius) and tree crowns (~1 per 600 m², 2.5–5 m).
        let area_m2 = tile_m * tile_m;
        let stamp = |tex: &mut Vec<u32>,
                     rng: &mut ChaCha8Rng,
                     count: usize,
                     r_range: (f32, f32),
                     colour: [f32; 3]| {
            for _ in 0..count {
                let cx = rng.random::<f32>() * side as f32;
                let cy = rng.random::<f32>() * side as f32;
                let r_px = (r_range.0 + rng.random::<f32>() * (r_range.1 - r_range.0)) / texel_m;
                let tint = 0.8 + 0.4 * rng.random::<f32>();
                let lobe_salt: u64 = rng.random();
                let reach = (r_px * 1.35).ceil() as i32;
                for dy in -reach..=reach {
                    for dx in -reach..=reach {
                        let d = ((dx * dx + dy * dy) as f32).sqrt() / r_px;
                        let angle = (dy as f32).atan2(dx as f32);
                        // Noise around a circle: continuous all the way round.
                        let lobes =
                            value_noise(4.0 + 1.6 * angle.cos(), 4.0 + 1.6 * angle.sin(), 1 << 20, lobe_salt);
                        let edge = 0.8 + 0.45 * lobes;
                        if d > edge {
                            continue;
                        }
                        let x = (cx as i32 + dx).rem_euclid(side as i32) as u32;
                        let y = (cy as i32 + dy).rem_euclid(side as i32) as u32;
                        let i = (y * side + x) as usize;
                        let old = tex[i];
                        let old = [channel(old, 0), channel(old, 1), channel(old, 2)];
                        // Leaf clumps: brighter crown top, dark rim, texture from the tile below.
                        let grain = (old[0] + old[1] + old[2]) / 400.0;
                        let shade = 1.15 - 0.5 * (d / edge) * (d / edge);
                        let c = scale(colour, tint * shade * (0.7 + 0.5 * grain));
                        tex[i] = pack(mix(old, c, smooth(1.0, 0.85, d / edge)));
                    }
                }
            }
        };
        stamp(&mut savanna, rng, (area_m2 / 80.0).ceil() as usize, (0.6, 1.8), BUSH);
        stamp(&mut savanna, rng, (area_m2 / 600.0).ceil() as usize, (2.5, 5.0), TREE);

        // Crop rows along x: maize-like rows 0.8 m apart (a common maize row spacing is
        // 0.75–0.9 m), plants every ~0.3 m along a row, furrows of darker soil between rows.
        let crop_side = side.min(1024);
        let mut crops = vec![0u32; (crop_side * crop_side) as usize];
        let crop_tile_m = crop_side as f32 * texel_m;
        let rows_per_tile = (crop_tile_m / 0.8).round().max(1.0);
        let row_px = crop_side as f32 / rows_per_tile;
        let plants_per_row = (crop_tile_m / 0.3).round().max(1.0);
        let plant_px = crop_side as f32 / plants_per_row;
        let coarse = ((crop_tile_m / 8.0).round() as u32).max(1).next_power_of_two();
        for y in 0..crop_side {
            for x in 0..crop_side {
                let (fx, fy) = (x as f32, y as f32);
                let across = ((fy / row_px).fract() - 0.5).abs() * 2.0; // 0 on the row line
                let along = ((fx / plant_px).fract() - 0.5).abs() * 2.0;
                let vigour = fbm(fx, fy, crop_side, coarse, 2, 0.5, salt ^ 0x77);
                let grain = fbm(fx, fy, crop_side, coarse * 16, 3, 0.6, salt ^ 0x99);
                let leaf = smooth(0.55 + 0.2 * vigour, 0.2, across * (0.7 + 0.5 * along));
                let soil = scale(FURROW, 0.8 + 0.4 * grain);
                let plant = scale(CROP, 0.75 + 0.5 * grain * (0.6 + 0.6 * vigour));
                crops[(y * crop_side + x) as usize] = pack(scale(mix(soil, plant, leaf), MACRO_MEAN_INV));
            }
        }

        // World-scale brightness modulation: 8 m cells over a 2 km tile (no visible period).
        let macro_side = 256u32;
        let mut macro_gain = Vec::with_capacity((macro_side * macro_side) as usize);
        for y in 0..macro_side {
            for x in 0..macro_side {
                let n = fbm(x as f32, y as f32, macro_side, 8, 4, 0.55, salt ^ 0x33);
                // 0.67–1.0 (the tiles are baked 1.2× brighter): a ±20% swing around 1.
                macro_gain.push(0.667 + 0.333 * n);
            }
        }
        Self {
            savanna: MipTexture::new(savanna, side),
            crops: MipTexture::new(crops, crop_side),
            texel_m,
            macro_gain,
            macro_side,
            macro_cell_m: 8.0,
            farm: FarmMask::new(area),
        }
    }

    /// The modulation gain at ground point `(x, y)`, bilinear.
    #[inline(always)]
    pub fn macro_at(&self, x: f32, y: f32) -> f32 {
        let inv = 1.0 / self.macro_cell_m;
        self.macro_lerp(x * inv, y * inv)
    }

    /// The modulation gain at each ground point (`xs[k]`, `ys[k]`) into `out[k]`, in fixed
    /// point (1.0 = 65536). `SIMD`: eight at a time by the AVX2 loop (the same values; only in a
    /// caller compiled for AVX2, on a CPU with it).
    #[inline(always)]
    pub(crate) fn macro_gains<const SIMD: bool>(&self, xs: &[f32], ys: &[f32], out: &mut [i32]) {
        assert!(xs.len() == out.len() && ys.len() == out.len());
        let inv = 1.0 / self.macro_cell_m;
        #[allow(unused_mut)]
        let mut first = 0;
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is true only in callers compiled for AVX2 and run where the CPU has
            // it; the table is `macro_side²` long and the slices of one length (asserted).
            first =
                unsafe { super::simd::macro_gains_avx2(&self.macro_gain, self.macro_side, inv, xs, ys, out) };
        }
        for k in first..out.len() {
            out[k] = (self.macro_lerp(xs[k] * inv, ys[k] * inv) * 65536.0) as i32;
        }
    }

    /// The modulation at `(u, v)` in cells, bilinear ([`super::simd`]'s loop computes the same).
    #[inline(always)]
    fn macro_lerp(&self, u: f32, v: f32) -> f32 {
        let (fu, fv) = (floor_i32(u), floor_i32(v));
        let (wu, wv) = (u - fu as f32, v - fv as f32);
        let m = self.macro_side as i32 - 1;
        let (x0, y0) = (fu & m, fv & m);
        let (x1, y1) = ((x0 + 1) & m, (y0 + 1) & m);
        let s = self.macro_side as usize;
        let g = |x: i32, y: i32| self.macro_gain[y as usize * s + x as usize];
        let top = g(x0, y0) + (g(x1, y0) - g(x0, y0)) * wu;
        let bottom = g(x0, y1) + (g(x1, y1) - g(x0, y1)) * wu;
        top + (bottom - top) * wv
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn mips_average_and_noise_wraps() {
        let t = MipTexture::new(
            vec![pack([0.0, 100.0, 200.0]), pack([100.0, 100.0, 0.0]), 0, pack([100.0, 0.0, 0.0])],
            2,
        );
        assert_eq!(t.level_count(), 2);
        assert_eq!(t.texel(1, 0, 0), pack([50.0, 50.0, 50.0]));
        assert_eq!(t.texel(0, 1, 0), pack([100.0, 100.0, 0.0]));
        assert_eq!(t.texel(0, 0, 1), 0);
        assert_eq!((spread_bits(0b101), spread_bits(0b11)), (0b10001, 0b101));
        // Periodic: the same value one period apart.
        let a = value_noise(0.3, 2.7, 8, 5);
        assert!((a - value_noise(8.3, 10.7, 8, 5)).abs() < 1e-6);
        assert!(a != value_noise(0.3, 2.7, 8, 6));
    }

    #[test]
    fn farm_mask_matches_the_polygon() {
        let area = ProtectedArea::Polygon { vertices_m: vec![[0.0, 0.0], [40.0, 0.0], [0.0, 40.0]] };
        let mask = FarmMask::new(&area);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..500 {
            let p = Vec2::new(rng.random::<f32>() * 60.0 - 10.0, rng.random::<f32>() * 60.0 - 10.0);
            assert_eq!(mask.contains(p.x, p.y), area.contains(p), "{p}");
        }
    }
}
