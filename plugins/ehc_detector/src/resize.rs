//! Crop a tile out of an RGB8 frame and resize it to the network input (area interpolation).
//!
//! Each output pixel is the average of the source rectangle it covers, with fractional weights at
//! the rectangle's borders (OpenCV's `INTER_AREA` for downscaling): no aliasing when a 512×412
//! tile or a 1280×720 frame shrinks to 300×300, and exact copies at scale 1. The per-axis weight
//! tables are computed once per (tile size, output size) and reused. The vertical pass runs first
//! (whole source rows, multiply-adds the compiler vectorises), then the horizontal pass on the
//! already-shortened rows; both in fixed point, allocating nothing after the first call.
use crate::tiles::TileRect;

/// Source pixel index and its fixed-point weight.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    src: u32,
    weight: u32,
}

/// Weights of one axis: `taps[start[o]..start[o + 1]]` feed output pixel `o`; they sum to
/// exactly `1 << bits`.
#[derive(Debug, Clone, PartialEq, Default)]
struct AxisWeights {
    start: Vec<u32>,
    taps: Vec<Tap>,
}

/// Vertical weights: 16 fractional bits (255 · 2¹⁶ fits a u32 accumulator).
const Y_BITS: u32 = 16;
/// Horizontal weights: 14 bits (the vertical pass leaves 8 fractional bits: 2¹⁶ · 2¹⁴ < 2³²).
const X_BITS: u32 = 14;

impl AxisWeights {
    fn new(src_len: u32, dst_len: u32, bits: u32) -> Self {
        let one = 1u32 << bits;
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
                let w = (overlap * one as f64).round() as u32;
                if w > 0 {
                    taps.push(Tap { src: s.min(src_len - 1), weight: w });
                    total += w;
                }
            }
            // Put the rounding residue on the largest tap so weights sum to exactly `one`.
            let first_tap = start[o as usize] as usize;
            if let Some(best) = (first_tap..taps.len()).max_by_key(|&t| taps[t].weight) {
                taps[best].weight = (taps[best].weight as i64 + one as i64 - total as i64) as u32;
            }
        }
        start.push(taps.len() as u32);
        Self { start, taps }
    }

    fn taps(&self, o: usize) -> &[Tap] {
        &self.taps[self.start[o] as usize..self.start[o + 1] as usize]
    }

    /// The same weights with exactly `k` taps per output (zero-weight padding), as byte offsets
    /// of RGB pixels: the horizontal pass's inner loop then has a fixed trip count.
    fn dense(&self) -> (usize, Vec<u32>, Vec<u32>) {
        let outputs = self.start.len().saturating_sub(1);
        let k = (0..outputs).map(|o| self.taps(o).len()).max().unwrap_or(1).max(1);
        let mut offsets = Vec::with_capacity(outputs * k);
        let mut weights = Vec::with_capacity(outputs * k);
        for o in 0..outputs {
            let taps = self.taps(o);
            for j in 0..k {
                let tap = taps.get(j).copied().unwrap_or(Tap { src: taps[0].src, weight: 0 });
                offsets.push(tap.src * 3);
                weights.push(tap.weight);
            }
        }
        (k, offsets, weights)
    }
}

/// Crops and resizes tiles to a fixed output size, caching the weights of the last tile size.
#[derive(Debug, Clone, Default)]
pub struct TileResizer {
    key: Option<(u32, u32, u32, u32)>,
    x_taps: usize,
    x_offsets: Vec<u32>,
    x_weights: Vec<u32>,
    y_weights: AxisWeights,
    /// Vertical pass output: `out_height × tile.width × 3`, 8 fractional bits.
    rows: Vec<u16>,
    /// One row's accumulator.
    acc: Vec<u32>,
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
            (self.x_taps, self.x_offsets, self.x_weights) =
                AxisWeights::new(tile.width, out_width, X_BITS).dense();
            self.y_weights = AxisWeights::new(tile.height, out_height, Y_BITS);
            self.key = Some(key);
        }
        let (ow, oh) = (out_width as usize, out_height as usize);
        let tw3 = tile.width as usize * 3;
        let stride = frame_width as usize * 3;
        let x0 = tile.x as usize * 3;
        // Vertical pass: each output row is a weighted sum of whole tile rows.
        self.rows.resize(oh * tw3, 0);
        self.acc.resize(tw3, 0);
        for oy in 0..oh {
            self.acc.fill(0);
            for tap in self.y_weights.taps(oy) {
                let row_start = (tile.y as usize + tap.src as usize) * stride + x0;
                let src = &frame[row_start..row_start + tw3];
                let w = tap.weight;
                for (a, &p) in self.acc.iter_mut().zip(src) {
                    *a += p as u32 * w;
                }
            }
            let dst = &mut self.rows[oy * tw3..(oy + 1) * tw3];
            for (d, &a) in dst.iter_mut().zip(&self.acc) {
                *d = ((a + (1 << (Y_BITS - 9))) >> (Y_BITS - 8)) as u16;
            }
        }
        // Horizontal pass on the shortened rows.
        out.resize(ow * oh * 3, 0);
        match self.x_taps {
            1 => horizontal::<1>(&self.rows, tw3, &self.x_offsets, &self.x_weights, out),
            2 => horizontal::<2>(&self.rows, tw3, &self.x_offsets, &self.x_weights, out),
            3 => horizontal::<3>(&self.rows, tw3, &self.x_offsets, &self.x_weights, out),
            4 => horizontal::<4>(&self.rows, tw3, &self.x_offsets, &self.x_weights, out),
            k => horizontal_any(&self.rows, tw3, k, &self.x_offsets, &self.x_weights, out),
        }
    }
}

const SHIFT: u32 = 8 + X_BITS;
const ROUND: u32 = 1 << (SHIFT - 1);

/// The horizontal pass with exactly `K` taps per output pixel (the common case: a fixed trip
/// count the compiler unrolls). Offsets were made from the tile width, so every read is in range;
/// the slices are bounds-checked once per row, not per tap.
fn horizontal<const K: usize>(rows: &[u16], tw3: usize, offsets: &[u32], weights: &[u32], out: &mut [u8]) {
    let ow3 = offsets.len() / K * 3;
    for (src, dst) in rows.chunks_exact(tw3).zip(out.chunks_exact_mut(ow3)) {
        for ((px, o), w) in dst.chunks_exact_mut(3).zip(offsets.chunks_exact(K)).zip(weights.chunks_exact(K))
        {
            let (mut r, mut g, mut b) = (ROUND, ROUND, ROUND);
            for j in 0..K {
                let at = o[j] as usize;
                let p: &[u16; 3] = src[at..at + 3].try_into().expect("three channels");
                r += p[0] as u32 * w[j];
                g += p[1] as u32 * w[j];
                b += p[2] as u32 * w[j];
            }
            px[0] = (r >> SHIFT).min(255) as u8;
            px[1] = (g >> SHIFT).min(255) as u8;
            px[2] = (b >> SHIFT).min(255) as u8;
        }
    }
}

/// The horizontal pass for any tap count (strong downscales).
fn horizontal_any(rows: &[u16], tw3: usize, k: usize, offsets: &[u32], weights: &[u32], out: &mut [u8]) {
    let ow3 = offsets.len() / k * 3;
    for (src, dst) in rows.chunks_exact(tw3).zip(out.chunks_exact_mut(ow3)) {
        for ((px, o), w) in dst.chunks_exact_mut(3).zip(offsets.chunks_exact(k)).zip(weights.chunks_exact(k))
        {
            let (mut r, mut g, mut b) = (ROUND, ROUND, ROUND);
            for (&at, &w) in o.iter().zip(w) {
                let at = at as usize;
                r += src[at] as u32 * w;
                g += src[at + 1] as u32 * w;
                b += src[at + 2] as u32 * w;
            }
            px[0] = (r >> SHIFT).min(255) as u8;
            px[1] = (g >> SHIFT).min(255) as u8;
            px[2] = (b >> SHIFT).min(255) as u8;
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
            let w = AxisWeights::new(s, d, Y_BITS);
            for o in 0..d as usize {
                let sum: u32 = w.taps(o).iter().map(|t| t.weight).sum();
                assert_eq!(sum, 1 << Y_BITS, "{s}->{d} pixel {o}");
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
