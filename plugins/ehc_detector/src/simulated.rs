//! The simulated detector: SSD-like detections made from what the simulated camera really sees.
//!
//! It lives here, behind the same [`TileInference`] trait as the
//! ONNX network, and not in `ehc_sim`, because what it models is *this detector*: the same tile
//! layout, resize to 300×300 and scheduler decide which objects it can see and how large they are
//! in network pixels, so only the per-tile inference differs between simulation and hardware. It
//! reads [`TruthObject`]s (from `CameraTruth`, which the simulator writes beside each frame) and
//! needs no rendered pixels, so a campaign can run the detector without the renderer.
//!
//! For each truth object whose visible box meets the processed tile, the part inside the tile is
//! measured in network pixels (`s = √(w·h)` after the tile → 300×300 resize) and detected with
//! probability
//!
//! ```text
//! p = p_max · σ((s − s₅₀) / s_width) · clamp((v − v_min) / (1 − v_min), 0, 1)
//! ```
//!
//! where `σ` is the logistic function and `v` the visible fraction. A detection's corners are
//! the truth's plus Gaussian jitter (`box_jitter_std` of the box's width or height) and its score
//! is `0.5 + (score_max − 0.5)·σ(...)` plus noise, so small objects score lower, as SSD's do. Each
//! processed tile also yields Poisson(`false_positives_per_tile`) false boxes of a configured
//! class. Defaults and why:
//! - `s₅₀ = 16` px, `s_width = 4` px, `p_max = 0.95`: SSD misses small objects (Liu et al. 2016,
//!   §3.6); for SSD MobileNet v2 on COCO the small-object AP (objects under 32² px in ~640 px
//!   images, i.e. under ~15 px at 300×300) is a few points against ~50 for large ones (TF object
//!   detection model zoo), so detection is even odds near 16 px and near-certain from ~30 px.
//! - `v_min = 0.2`: an object less than a fifth visible is not detected; detection falls linearly
//!   to that point (occluded objects are SSD's other known failure).
//! - `box_jitter_std = 0.04`: SSD's boxes typically overlap the truth with IoU ≈ 0.8 (COCO AP₇₅
//!   is well below AP₅₀), about 4% of a side per corner.
//! - `score_max = 0.97`: the model scores clear, large objects 0.9–0.99 (vtest's persons 0.93–0.95,
//!   `tests/real_model.rs`), so most large elephants pass the association's 0.9 birth threshold.
//! - `false_positives_per_tile = 0.01`, class `elephant`: about one false elephant every 100 tiles
//!   (3 s of flight at the default schedule) above the 0.5 threshold; the association's
//!   confirmation rule has to reject them.
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use serde::{Deserialize, Serialize};

use ehc_core::messages::{Detection, PixelBox, TruthObject};
use ehc_core::{Validate, Validator};

use crate::detector::{FrameInput, TileInference};
use crate::error::DetectorError;
use crate::model::INPUT_SIDE;
use crate::tiles::TileRect;

/// `[detector.simulated]` (see the module docs for the model and the defaults' sources).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulatedDetectorConfig {
    /// Detection probability of a large, fully visible object.
    pub p_max: f32,
    /// Size (√area in network pixels) detected with half of `p_max`.
    pub size_50_px: f32,
    /// Width of the logistic size curve, network pixels.
    pub size_width_px: f32,
    /// Below this visible fraction an object is never detected.
    pub min_visible_fraction: f32,
    /// Corner jitter standard deviation, fraction of the box's width (x) or height (y).
    pub box_jitter_std: f32,
    /// Score of a large, fully visible object.
    pub score_max: f32,
    /// Score noise standard deviation.
    pub score_noise_std: f32,
    /// Mean false detections per processed tile.
    pub false_positives_per_tile: f32,
    /// Class of the false detections.
    pub false_positive_class_id: u16,
}

impl Default for SimulatedDetectorConfig {
    fn default() -> Self {
        Self {
            p_max: 0.95,
            size_50_px: 16.0,
            size_width_px: 4.0,
            min_visible_fraction: 0.2,
            box_jitter_std: 0.04,
            score_max: 0.97,
            score_noise_std: 0.05,
            false_positives_per_tile: 0.01,
            false_positive_class_id: crate::labels::ELEPHANT_CLASS_ID,
        }
    }
}

impl Validate for SimulatedDetectorConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("p_max", self.p_max.into(), 0.0, 1.0);
        v.above("size_50_px", self.size_50_px.into(), 0.0);
        v.above("size_width_px", self.size_width_px.into(), 0.0);
        v.range("min_visible_fraction", self.min_visible_fraction.into(), 0.0, 0.99);
        v.range("box_jitter_std", self.box_jitter_std.into(), 0.0, 1.0);
        v.range("score_max", self.score_max.into(), 0.5, 1.0);
        v.range("score_noise_std", self.score_noise_std.into(), 0.0, 1.0);
        v.range("false_positives_per_tile", self.false_positives_per_tile.into(), 0.0, 100.0);
    }
}

fn logistic(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The simulated network (see the module docs).
#[derive(Debug, Clone)]
pub struct SimulatedSsd {
    config: SimulatedDetectorConfig,
    rng: ChaCha8Rng,
}

impl SimulatedSsd {
    /// A simulated detector drawing from `seed`.
    pub fn new(config: SimulatedDetectorConfig, seed: u64) -> Self {
        Self { config, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// The probability of detecting an object of `size_px` (√area, network pixels) that is
    /// `visible_fraction` visible.
    pub fn detection_probability(&self, size_px: f32, visible_fraction: f32) -> f32 {
        let c = &self.config;
        let size = logistic((size_px - c.size_50_px) / c.size_width_px);
        let visibility =
            ((visible_fraction - c.min_visible_fraction) / (1.0 - c.min_visible_fraction)).clamp(0.0, 1.0);
        c.p_max * size * visibility
    }

    fn detect_object(&mut self, tile: TileRect, object: &TruthObject, out: &mut Vec<Detection>) {
        let b = &object.bbox;
        let part = PixelBox {
            x_min: b.x_min.max(tile.x as f32),
            y_min: b.y_min.max(tile.y as f32),
            x_max: b.x_max.min(tile.x_end() as f32),
            y_max: b.y_max.min(tile.y_end() as f32),
        };
        if !(part.area() > 0.0) {
            return;
        }
        let sx = INPUT_SIDE as f32 / tile.width as f32;
        let sy = INPUT_SIDE as f32 / tile.height as f32;
        let size_px = (part.width() * sx * part.height() * sy).sqrt();
        // Seen only in part inside this tile: what the tile shows of it counts.
        let visible =
            object.visible_fraction * (part.area() / b.area().max(f32::MIN_POSITIVE)).min(1.0).sqrt();
        let p = self.detection_probability(size_px, visible);
        if self.rng.random::<f32>() >= p {
            return;
        }
        let c = &self.config;
        let jitter = Normal::new(0.0f32, 1.0).expect("unit normal");
        let (w, h) = (part.width(), part.height());
        let mut j = |extent: f32| jitter.sample(&mut self.rng) * c.box_jitter_std * extent;
        let jittered = PixelBox {
            x_min: (part.x_min + j(w)).clamp(tile.x as f32, tile.x_end() as f32),
            y_min: (part.y_min + j(h)).clamp(tile.y as f32, tile.y_end() as f32),
            x_max: (part.x_max + j(w)).clamp(tile.x as f32, tile.x_end() as f32),
            y_max: (part.y_max + j(h)).clamp(tile.y as f32, tile.y_end() as f32),
        };
        if !(jittered.area() > 0.0) {
            return;
        }
        let quality = logistic((size_px - c.size_50_px) / c.size_width_px) * visible.min(1.0);
        let noise = jitter.sample(&mut self.rng) * c.score_noise_std;
        let score = (0.5 + (c.score_max - 0.5) * quality + noise).clamp(0.0, 1.0);
        out.push(Detection { bbox: jittered, class_id: object.class_id, score });
    }

    fn false_positives(&mut self, tile: TileRect, out: &mut Vec<Detection>) {
        let c = &self.config;
        if c.false_positives_per_tile <= 0.0 {
            return;
        }
        let n = Poisson::new(c.false_positives_per_tile as f64)
            .map(|d| d.sample(&mut self.rng) as u32)
            .unwrap_or(0);
        for _ in 0..n {
            // 20..100 network pixels, anywhere in the tile.
            let w = self.rng.random_range(20.0..100.0) * tile.width as f32 / INPUT_SIDE as f32;
            let h = self.rng.random_range(20.0..100.0) * tile.height as f32 / INPUT_SIDE as f32;
            let x = tile.x as f32 + self.rng.random::<f32>() * (tile.width as f32 - w).max(0.0);
            let y = tile.y as f32 + self.rng.random::<f32>() * (tile.height as f32 - h).max(0.0);
            let score = self.rng.random_range(0.5..0.7);
            out.push(Detection {
                bbox: PixelBox { x_min: x, y_min: y, x_max: x + w, y_max: y + h },
                class_id: c.false_positive_class_id,
                score,
            });
        }
    }
}

impl TileInference for SimulatedSsd {
    fn infer_tile(
        &mut self,
        frame: &FrameInput<'_>,
        tile: TileRect,
        out: &mut Vec<Detection>,
    ) -> Result<(), DetectorError> {
        out.clear();
        for object in frame.truth {
            self.detect_object(tile, object, out);
        }
        self.false_positives(tile, out);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(id: u64, x: f32, y: f32, side: f32, visible_fraction: f32) -> TruthObject {
        TruthObject {
            id,
            class_id: 21,
            bbox: PixelBox { x_min: x, y_min: y, x_max: x + side, y_max: y + side },
            visible_fraction,
        }
    }

    fn detection_rate(side_px: f32, visible: f32) -> f32 {
        let config = SimulatedDetectorConfig { false_positives_per_tile: 0.0, ..Default::default() };
        let mut sim = SimulatedSsd::new(config, 3);
        let truth = [object(1, 600.0, 100.0, side_px, visible)];
        let frame =
            FrameInput { frame_id: 0, stamp_s: 0.0, width: 1280, height: 720, rgb: &[], truth: &truth };
        let tile = TileRect { x: 384, y: 0, width: 512, height: 412 };
        let mut out = Vec::new();
        let mut hits = 0;
        for _ in 0..2000 {
            sim.infer_tile(&frame, tile, &mut out).unwrap();
            hits += out.len();
        }
        hits as f32 / 2000.0
    }

    #[test]
    fn small_and_occluded_objects_are_missed_more() {
        // 512 px tile → 300: a 20 px object is ~13 network px, an 80 px one ~53.
        let small = detection_rate(20.0, 1.0);
        let large = detection_rate(80.0, 1.0);
        let hidden = detection_rate(80.0, 0.3);
        assert!(small < 0.35, "small {small}");
        assert!((large - 0.95).abs() < 0.03, "large {large}");
        assert!(hidden < 0.3 && hidden > 0.05, "hidden {hidden}");
        assert_eq!(detection_rate(80.0, 0.1), 0.0);
    }

    #[test]
    fn boxes_jitter_around_the_truth_and_stay_in_the_tile() {
        let config =
            SimulatedDetectorConfig { false_positives_per_tile: 0.0, p_max: 1.0, ..Default::default() };
        let mut sim = SimulatedSsd::new(config, 9);
        let truth = [object(1, 500.0, 100.0, 100.0, 1.0), object(2, 0.0, 0.0, 10.0, 1.0)];
        let frame =
            FrameInput { frame_id: 0, stamp_s: 0.0, width: 1280, height: 720, rgb: &[], truth: &truth };
        let tile = TileRect { x: 0, y: 0, width: 512, height: 412 };
        let mut out = Vec::new();
        let (mut n, mut iou_sum) = (0, 0.0);
        for _ in 0..500 {
            sim.infer_tile(&frame, tile, &mut out).unwrap();
            for d in out.iter().filter(|d| d.bbox.x_min > 100.0) {
                assert!(d.bbox.x_max <= 512.0, "left the tile: {:?}", d.bbox);
                // The part inside the tile: x 500..512.
                let part = PixelBox { x_min: 500.0, y_min: 100.0, x_max: 512.0, y_max: 200.0 };
                iou_sum += d.bbox.iou(&part);
                n += 1;
                assert!(d.score >= 0.0 && d.score <= 1.0);
            }
        }
        // 12 × 100 px inside the tile is ~7 × 73 network px showing 12% of the object: detected
        // now and then (p ≈ 0.84 · (√0.12 − 0.2)/0.8 ≈ 0.15), and then as the part it is.
        assert!((40..120).contains(&n), "{n}");
        assert!(iou_sum / n as f32 > 0.6, "{}", iou_sum / n as f32);
    }

    #[test]
    fn false_positives_follow_their_rate_and_draws_repeat_for_a_seed() {
        let config = SimulatedDetectorConfig { false_positives_per_tile: 0.5, ..Default::default() };
        let run = |seed| {
            let mut sim = SimulatedSsd::new(config.clone(), seed);
            let frame =
                FrameInput { frame_id: 0, stamp_s: 0.0, width: 1280, height: 720, rgb: &[], truth: &[] };
            let tile = TileRect { x: 0, y: 308, width: 512, height: 412 };
            let mut out = Vec::new();
            let mut all = Vec::new();
            for _ in 0..1000 {
                sim.infer_tile(&frame, tile, &mut out).unwrap();
                assert!(
                    out.iter().all(|d| d.bbox.y_min >= 308.0 && d.bbox.x_max <= 512.0 && d.class_id == 21)
                );
                all.extend(out.iter().copied());
            }
            all
        };
        let a = run(1);
        assert!((a.len() as f32 / 1000.0 - 0.5).abs() < 0.08, "{}", a.len());
        assert_eq!(a, run(1));
        assert_ne!(a, run(2));
    }
}
