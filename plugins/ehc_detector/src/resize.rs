//! Crop a tile out of an RGB8 frame and resize it to the network input (area interpolation).
//!
//! Each output pixel is the average of the source rectangle it covers, with fractional weights at
//! the rectangle's borders (OpenCV's `INTER_AREA` for downscaling): no aliasing when a 512×412
//! tile or a 1280×720 frame shrinks to 300×300, and exact copies at scale 1. The per-axis weight
//! tables are computed once per (tile size, output size) and reused; the two passes use
//! fixed-point (16.16) arithmetic and allocate nothing after the first call.
use crate::tiles::TileRect;

/// Source pixel index and its weight (sum 1.0 per output pixel in 16.16 fixed point).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    src: u32,
    weight: u32,
}

/// Weights of one axis: `taps[start[o]..start[o + 1]]` feed output pixel `o`.
#[derive(Debug, Clone, PartialEq, Default)]
struct AxisWeights {
    start: Vec<u32>,
    taps: Vec<Tap>,
}

const ONE: u32 = 1 << 16;

impl AxisWeights {
    fn new(src_len: u32, dst_len: u32) -> Self {
        let scale = src_len as f64 / dst_len as f64;
        let mut start = Vec::with_capacity(dst_len as usize + 1);
        let mut taps = Vec::new();
        for o in 0..dst_len {
            start.push(taps.len() as u32);
            let (lo, hi) = if scale >= 1.0 {
                (o as f64 * scale, (o as f64 + 1.0) * scale)
            } else {
                // Upscaling: a one-pixel window centred on the output pixel's centre (linear).
                let c = (o as f64 + 0.5) * scale - 0.5;
                let c = c.clamp(0.0, src_len as f64 - 1.0);
                (c, c + 1.0)
            };
            let first = lo.floor() as u32;
            let last = (hi.ceil() as u32).min(src_len).max(first + 1);
            let mut total = 0u32;
            let span = hi - lo;
            for s in first..last {
                let overlap = (hi.min(s as f64 + 1.0) - lo.max(s as f64)).max(0.0) / span;
                let w = (overlap * ONE as f64).round() as u32;
                if w > 0 {
                    taps.push(Tap { src: s.min(src_len - 1), weight: w });
                    total += w;
                }
            }
            // Put the rounding residue on the largest tap so weights sum to exactly ONE.
            let first_tap = start[o as usize] as usize;
            if let Some(best) = (first_tap..taps.len()).max_by_key(|&t| taps[t].weight) {
                taps[best].weight = (taps[best].weight as i64 + ONE as i64 - total as i64) as u32;
            }
        }
        start.push(taps.len() as u32);
        Self { start, taps }
    }

    fn taps(&self, o: usize) -> &[Tap] {
        &self.taps[self.start[o] as usize..self.start[o + 1] as usize]
    }
}

/// Crops and resizes tiles to a fixed output size, caching the weights of the last tile size.
#[derive(Debug, Clone, Default)]
pub struct TileResizer {
    key: Option<(u32, u32, u32, u32)>,
    x_weights: AxisWeights,
    y_weights: AxisWeights,
    /// Horizontal pass output: `tile.height × out_width × 3`, 16.16 fixed point.
    rows: Vec<u32>,
}

impl TileResizer {
    /// A resizer (weights are made on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `tile` of the `frame_width`-wide RGB8 `frame` resized to `out_width × out_height`
    /// RGB8 into `out` (resized to fit). The tile must lie inside the frame.
    pub fn resize(
        &mut self,
        frame: &[u8],
        frame_width: u32,
        tile: TileRect,
        out_width: u32,
        out_height: u32,
        out: &mut Vec<u8>,
    ) {
        debug_assert!(frame.len() >= (frame_width * (tile.y_end())) as usize * 3);
        let key = (tile.width, tile.height, out_width, out_height);
        if self.key != Some(key) {
            self.x_weights = AxisWeights::new(tile.width, out_width);
            self.y_weights = AxisWeights::new(tile.height, out_height);
            self.key = Some(key);
        }
        let (ow, oh) = (out_width as usize, out_height as usize);
        self.rows.resize(tile.height as usize * ow * 3, 0);
        // Horizontal pass, tile row by tile row.
        let stride = frame_width as usize * 3;
        for ty in 0..tile.height as usize {
            let src_row = &frame[(tile.y as usize + ty) * stride + tile.x as usize * 3..];
            let dst_row = &mut self.rows[ty * ow * 3..(ty + 1) * ow * 3];
            for ox in 0..ow {
                let (mut r, mut g, mut b) = (0u32, 0u32, 0u32);
                for tap in self.x_weights.taps(ox) {
                    let p = tap.src as usize * 3;
                    r += src_row[p] as u32 * tap.weight;
                    g += src_row[p + 1] as u32 * tap.weight;
                    b += src_row[p + 2] as u32 * tap.weight;
                }
                // Stored with 8 fractional bits to keep the vertical pass in u32 range.
                dst_row[ox * 3] = r >> 8;
                dst_row[ox * 3 + 1] = g >> 8;
                dst_row[ox * 3 + 2] = b >> 8;
            }
        }
        // Vertical pass.
        out.resize(ow * oh * 3, 0);
        for oy in 0..oh {
            let dst = &mut out[oy * ow * 3..(oy + 1) * ow * 3];
            let taps = self.y_weights.taps(oy);
            for (i, d) in dst.iter_mut().enumerate() {
                let mut acc = 0u64;
                for tap in taps {
                    acc += self.rows[tap.src as usize * ow * 3 + i] as u64 * tap.weight as u64;
                }
                // 8 + 16 fractional bits; round to nearest.
                *d = ((acc + (1 << 23)) >> 24).min(255) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> Vec<u8> {
        let mut v = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                v.extend_from_slice(&f(x, y));
            }
        }
        v
    }

    #[test]
    fn weights_sum_to_one_for_every_output_pixel() {
        for &(s, d) in &[(512u32, 300u32), (412, 300), (1280, 300), (300, 300), (200, 300), (7, 3)] {
            let w = AxisWeights::new(s, d);
            for o in 0..d as usize {
                let sum: u32 = w.taps(o).iter().map(|t| t.weight).sum();
                assert_eq!(sum, ONE, "{s}->{d} pixel {o}");
                assert!(w.taps(o).iter().all(|t| t.src < s));
            }
        }
    }

    #[test]
    fn same_size_is_an_exact_crop() {
        let f = frame(40, 30, |x, y| [x as u8, y as u8, (x * y) as u8]);
        let tile = TileRect { x: 5, y: 7, width: 20, height: 10 };
        let mut out = Vec::new();
        TileResizer::new().resize(&f, 40, tile, 20, 10, &mut out);
        let expected = frame(20, 10, |x, y| [(x + 5) as u8, (y + 7) as u8, ((x + 5) * (y + 7)) as u8]);
        assert_eq!(out, expected);
    }

    #[test]
    fn halving_averages_two_by_two_blocks_and_constant_stays_constant() {
        let f = frame(8, 4, |x, y| [(x * 10 + y) as u8, 200, 0]);
        let mut out = Vec::new();
        let mut r = TileResizer::new();
        r.resize(&f, 8, TileRect::full(8, 4), 4, 2, &mut out);
        // Block (0,0): x 0,1 y 0,1 → (0+1+10+11)/4 = 5.5 → 6 (round half up).
        assert_eq!(out[0], 6);
        assert_eq!(out[1], 200);
        // A 512×412 constant tile stays exactly constant at 300×300.
        let c = frame(1280, 720, |_, _| [17, 99, 250]);
        r.resize(&c, 1280, TileRect { x: 768, y: 308, width: 512, height: 412 }, 300, 300, &mut out);
        assert_eq!(out.len(), 300 * 300 * 3);
        assert!(out.chunks(3).all(|p| p == [17, 99, 250]));
    }

    #[test]
    fn a_gradient_keeps_its_mean_and_monotonicity() {
        let f = frame(512, 412, |x, _| [(x / 2) as u8, 0, 0]);
        let mut out = Vec::new();
        TileResizer::new().resize(&f, 512, TileRect::full(512, 412), 300, 300, &mut out);
        let row: Vec<u8> = out[..300 * 3].chunks(3).map(|p| p[0]).collect();
        assert!(row.windows(2).all(|w| w[1] >= w[0]));
        let mean_in = (0..512).map(|x| (x / 2) as f64).sum::<f64>() / 512.0;
        let mean_out = row.iter().map(|&v| v as f64).sum::<f64>() / 300.0;
        assert!((mean_in - mean_out).abs() < 0.6, "{mean_in} vs {mean_out}");
    }
}
