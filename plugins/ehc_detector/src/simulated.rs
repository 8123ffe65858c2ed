//! The simulated detector: the shipped SSD's measured behaviour on real elephants, applied to
//! what the simulated camera really sees.
//!
//! It lives here, behind the same [`TileInference`] trait as the ONNX network, and not in
//! `ehc_sim`, because what it models is *this detector*: the same tile layout, resize to 300×300
//! and scheduler decide which objects it can see and how large they are in network pixels, so
//! only the per-tile inference differs between simulation and hardware. It reads
//! [`TruthObject`]s and the camera's pose (from `CameraTruth`, which the simulator writes beside
//! each frame) and needs no rendered pixels.
//!
//! # The law
//! For each truth object whose visible box meets the processed tile, the part inside the tile is
//! measured in network pixels, `s = √(w·h)` after the tile → 300×300 resize, and its *view* is
//! read from the depression angle `δ` of the line of sight through the box's centre (degrees
//! below the horizon): `δ < oblique_min_depression_deg` is a `ground_photo` view,
//! `δ ≥ nadir_min_depression_deg` a `nadir_survey` view, anything between `oblique_aerial` —
//! the three views the calibration measured (level photographs; helicopter/drone photographs
//! looking down 20–70°; near-vertical survey frames). Without a camera pose the view is
//! `view_without_camera`. With that view's parameters:
//!
//! ```text
//! found:   p(s) = p_max · σ(ln(s / size_50_px) / size_log_width) · clamp((v − v_min) / (1 − v_min), 0, 1)
//! loose:   ℓ(s) = clamp(loose_share_at_64px + loose_share_per_doubling · log2(s / 64), 0, 1)
//! score:   x ~ N(score_logit_at_64px + score_logit_per_doubling · log2(s / 64), score_logit_std),
//!          kept if x ≥ −q/2, level k = round(x / q), score = round(256 · σ(k·q)) / 256
//! ```
//!
//! (`σ` the logistic function, `v` the visible fraction, `q = score_logit_step`.) A found object
//! gives one box: with probability `ℓ(s)` a loose one whose IoU with the truth is uniform in
//! 0.3–0.5 (half too large, half too small, as on dense herds), otherwise the truth plus
//! Gaussian corner noise (`box_jitter_std` of a side). A missed object of at least
//! `wrong_label_min_size_px` is, with the view's `wrong_label_share`, reported as another class
//! (`wrong_labels`: sheep, cow, dog, person). Each tile also yields Poisson(`false_positives_per_tile`)
//! boxes on nothing. At most `max_detections_per_inference` boxes, the best scoring, come out
//! of one inference: the network's fixed number of output slots.
//!
//! # Persistent misses
//! Whether an object is found is decided by a latent standard normal `u` against `Φ⁻¹(p)`, so
//! the per-frame recall is exactly `p(s)` whatever `u`'s correlation. `u` mixes a per-draw part
//! with a persistent *difficulty*, `u = √ρ·D + √(1 − ρ)·ε` (`ρ = difficulty_share`), where
//! `D = (T + V)/√2` is keyed by the truth object's id and the seed:
//! - `T`: an Ornstein–Uhlenbeck process in the frame's time, correlation `e^(−Δt/τ)`
//!   (`τ = difficulty_time_constant_s`), its innovations drawn from a hash of (seed, id, stamp),
//!   so a hard elephant stays hard for seconds;
//! - `V`: smooth value noise over the line of sight's world bearing and depression, nodes every
//!   `difficulty_view_change_deg` (interpolated, unit variance): a view that is hard stays hard
//!   until the drone has moved round it.
//!
//! Both are deterministic per seed and independent of the order objects are processed in.
//!
//! # Sources
//! The per-view parameters (`[detector.simulated.ground_photo]`, `.oblique_aerial`,
//! `.nadir_survey`) and `score_logit_step` are fitted by `scripts/fit_simulated_detector.py` to
//! the shipped SSD's measurements on real elephants; `calibration/ssd_mobilenet_v2_coco_quant.toml`
//! holds the fit, `calibration/ssd_mobilenet_v2_coco_quant_bins.csv` the measured counts it was
//! made on, and the `calibration` test checks this code against them. `configs/default.toml`
//! cites the source of every other parameter.
use std::collections::HashMap;

use bevy::math::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use serde::{Deserialize, Serialize};

use ehc_core::messages::{Detection, PixelBox, TruthCamera, TruthObject};
use ehc_core::{Validate, Validator};

use crate::detector::{FrameInput, TileInference};
use crate::error::DetectorError;
use crate::model::INPUT_SIDE;
use crate::tiles::TileRect;

/// The viewing geometries the calibration measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum View {
    /// Camera roughly level.
    GroundPhoto,
    /// Looking down 20–70°: the herding drone's view.
    ObliqueAerial,
    /// Near-vertical.
    NadirSurvey,
}

impl View {
    /// Every view, in the calibration's order.
    pub const ALL: [View; 3] = [View::GroundPhoto, View::ObliqueAerial, View::NadirSurvey];

    /// The calibration's name of the view.
    pub fn name(self) -> &'static str {
        match self {
            View::GroundPhoto => "ground_photo",
            View::ObliqueAerial => "oblique_aerial",
            View::NadirSurvey => "nadir_survey",
        }
    }
}

/// The network's measured behaviour in one view (see the module docs for the law).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewModel {
    /// Share of large, fully visible objects found (IoU ≥ 0.3).
    pub p_max: f32,
    /// Size (`√area`, network pixels) found with half of `p_max`.
    pub size_50_px: f32,
    /// Width of the recall curve in `ln(size)`.
    pub size_log_width: f32,
    /// Share of found objects whose box is loose (IoU 0.3–0.5) at 64 network pixels.
    pub loose_share_at_64px: f32,
    /// Change of that share per doubling of the size.
    pub loose_share_per_doubling: f32,
    /// Mean score logit of a found object at 64 network pixels (before truncation at 0.5).
    pub score_logit_at_64px: f32,
    /// Change of the mean score logit per doubling of the size.
    pub score_logit_per_doubling: f32,
    /// Spread of the score logit.
    pub score_logit_std: f32,
    /// Share of missed objects (at least `wrong_label_min_size_px`) reported as another class.
    pub wrong_label_share: f32,
}

impl ViewModel {
    /// The share of fully visible objects of `size_px` found at IoU ≥ 0.3.
    pub fn found_probability(&self, size_px: f32) -> f32 {
        if size_px.is_nan() || size_px <= 0.0 {
            return 0.0;
        }
        self.p_max * logistic((size_px / self.size_50_px).ln() / self.size_log_width)
    }

    /// The share of found objects of `size_px` whose box is loose (IoU 0.3–0.5).
    pub fn loose_share(&self, size_px: f32) -> f32 {
        (self.loose_share_at_64px + self.loose_share_per_doubling * (size_px.max(1.0) / 64.0).log2())
            .clamp(0.0, 1.0)
    }

    /// The mean score logit of a found object of `size_px` (before truncation).
    pub fn score_logit_mean(&self, size_px: f32) -> f32 {
        self.score_logit_at_64px + self.score_logit_per_doubling * (size_px.max(1.0) / 64.0).log2()
    }
}

impl Validate for ViewModel {
    fn validate(&self, v: &mut Validator) {
        v.range("p_max", self.p_max.into(), 0.0, 1.0);
        v.above("size_50_px", self.size_50_px.into(), 0.0);
        v.above("size_log_width", self.size_log_width.into(), 0.0);
        v.range("loose_share_at_64px", self.loose_share_at_64px.into(), 0.0, 1.0);
        v.range("loose_share_per_doubling", self.loose_share_per_doubling.into(), -1.0, 1.0);
        v.range("score_logit_at_64px", self.score_logit_at_64px.into(), -10.0, 10.0);
        v.range("score_logit_per_doubling", self.score_logit_per_doubling.into(), -10.0, 10.0);
        v.above("score_logit_std", self.score_logit_std.into(), 0.0);
        v.range("wrong_label_share", self.wrong_label_share.into(), 0.0, 1.0);
    }
}

/// A class the network calls an elephant it missed, and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrongLabel {
    /// The class reported (labels-file id).
    pub class_id: u16,
    /// Relative weight among the wrong labels.
    pub weight: f32,
    /// Lowest and highest score level it comes with (level k scores `σ(k·q)`).
    pub score_levels: [u8; 2],
}

/// `[detector.simulated]` (see the module docs for the model and `configs/default.toml` for
/// each parameter's source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulatedDetectorConfig {
    /// Lines of sight at least this far below the horizon (degrees) are oblique views.
    pub oblique_min_depression_deg: f32,
    /// Lines of sight at least this far below the horizon (degrees) are nadir views.
    pub nadir_min_depression_deg: f32,
    /// The view assumed when the frame has no camera pose.
    pub view_without_camera: View,
    /// Logit step between the quantised network's score levels.
    pub score_logit_step: f32,
    /// Output slots of one inference.
    pub max_detections_per_inference: usize,
    /// Below this visible fraction an object is never detected.
    pub min_visible_fraction: f32,
    /// Corner noise of a tight box, fraction of its width (x) or height (y).
    pub box_jitter_std: f32,
    /// Mean false detections (on nothing) per processed tile.
    pub false_positives_per_tile: f32,
    /// Class of those.
    pub false_positive_class_id: u16,
    /// Missed objects smaller than this (network pixels) get no wrong label either.
    pub wrong_label_min_size_px: f32,
    /// The classes a missed elephant is called.
    pub wrong_labels: Vec<WrongLabel>,
    /// Share of the found/missed latent's variance that persists over frames and views.
    pub difficulty_share: f32,
    /// Correlation time of the persistent difficulty, seconds.
    pub difficulty_time_constant_s: f32,
    /// Change of view (bearing or depression, degrees) over which a view's difficulty changes.
    pub difficulty_view_change_deg: f32,
    /// `[detector.simulated.ground_photo]`.
    pub ground_photo: ViewModel,
    /// `[detector.simulated.oblique_aerial]`.
    pub oblique_aerial: ViewModel,
    /// `[detector.simulated.nadir_survey]`.
    pub nadir_survey: ViewModel,
}

impl Default for SimulatedDetectorConfig {
    /// The values of `configs/default.toml` (a test keeps them equal) and of the fit in
    /// `calibration/ssd_mobilenet_v2_coco_quant.toml`.
    fn default() -> Self {
        let oblique = ViewModel {
            p_max: 0.7381,
            size_50_px: 82.3370,
            size_log_width: 0.1783,
            loose_share_at_64px: 0.2145,
            loose_share_per_doubling: -0.2007,
            score_logit_at_64px: -0.4182,
            score_logit_per_doubling: 1.6312,
            score_logit_std: 1.2986,
            wrong_label_share: 0.03,
        };
        Self {
            oblique_min_depression_deg: 20.0,
            nadir_min_depression_deg: 70.0,
            view_without_camera: View::ObliqueAerial,
            score_logit_step: 0.3316,
            max_detections_per_inference: 20,
            min_visible_fraction: 0.2,
            box_jitter_std: 0.04,
            false_positives_per_tile: 0.0025,
            false_positive_class_id: crate::labels::ELEPHANT_CLASS_ID,
            wrong_label_min_size_px: 24.0,
            wrong_labels: vec![
                WrongLabel { class_id: 19, weight: 0.35, score_levels: [0, 1] },
                WrongLabel { class_id: 20, weight: 0.35, score_levels: [0, 1] },
                WrongLabel { class_id: 17, weight: 0.15, score_levels: [0, 1] },
                WrongLabel { class_id: 0, weight: 0.15, score_levels: [2, 2] },
            ],
            difficulty_share: 0.6,
            difficulty_time_constant_s: 5.0,
            difficulty_view_change_deg: 30.0,
            ground_photo: ViewModel {
                p_max: 1.0000,
                size_50_px: 77.7787,
                size_log_width: 0.4136,
                loose_share_at_64px: 0.1299,
                loose_share_per_doubling: -0.0143,
                score_logit_at_64px: 0.8651,
                score_logit_per_doubling: 1.0209,
                score_logit_std: 1.1234,
                wrong_label_share: 0.0,
            },
            nadir_survey: oblique.clone(),
            oblique_aerial: oblique,
        }
    }
}

impl Validate for SimulatedDetectorConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("oblique_min_depression_deg", self.oblique_min_depression_deg.into(), -90.0, 90.0);
        v.range(
            "nadir_min_depression_deg",
            self.nadir_min_depression_deg.into(),
            self.oblique_min_depression_deg.into(),
            90.0,
        );
        v.range("score_logit_step", self.score_logit_step.into(), 0.01, 5.0);
        v.range("max_detections_per_inference", self.max_detections_per_inference as f64, 1.0, 10_000.0);
        v.range("min_visible_fraction", self.min_visible_fraction.into(), 0.0, 0.99);
        v.range("box_jitter_std", self.box_jitter_std.into(), 0.0, 1.0);
        v.range("false_positives_per_tile", self.false_positives_per_tile.into(), 0.0, 100.0);
        v.range("wrong_label_min_size_px", self.wrong_label_min_size_px.into(), 0.0, 10_000.0);
        for (i, w) in self.wrong_labels.iter().enumerate() {
            v.range(&format!("wrong_labels[{i}].weight"), w.weight.into(), 0.0, 1e6);
            if w.score_levels[0] > w.score_levels[1] {
                v.fail(&format!("wrong_labels[{i}].score_levels"), "must be [lowest, highest]");
            }
        }
        let with_wrong = [&self.ground_photo, &self.oblique_aerial, &self.nadir_survey]
            .iter()
            .any(|m| m.wrong_label_share > 0.0);
        if with_wrong && self.wrong_labels.iter().all(|w| w.weight.is_nan() || w.weight <= 0.0) {
            v.fail(
                "wrong_labels",
                "a view has wrong_label_share > 0 but no wrong label has a positive weight",
            );
        }
        v.range("difficulty_share", self.difficulty_share.into(), 0.0, 1.0);
        v.above("difficulty_time_constant_s", self.difficulty_time_constant_s.into(), 0.0);
        v.above("difficulty_view_change_deg", self.difficulty_view_change_deg.into(), 0.0);
        v.section("ground_photo", &self.ground_photo);
        v.section("oblique_aerial", &self.oblique_aerial);
        v.section("nadir_survey", &self.nadir_survey);
    }
}

impl SimulatedDetectorConfig {
    /// The parameters of `view`.
    pub fn view_model(&self, view: View) -> &ViewModel {
        match view {
            View::GroundPhoto => &self.ground_photo,
            View::ObliqueAerial => &self.oblique_aerial,
            View::NadirSurvey => &self.nadir_survey,
        }
    }

    /// The view of a line of sight `depression_deg` below the horizon.
    pub fn view_at(&self, depression_deg: f32) -> View {
        if depression_deg >= self.nadir_min_depression_deg {
            View::NadirSurvey
        } else if depression_deg >= self.oblique_min_depression_deg {
            View::ObliqueAerial
        } else {
            View::GroundPhoto
        }
    }

    /// The score of level `k`: what the quantised network outputs.
    pub fn score_of_level(&self, k: u32) -> f32 {
        ((256.0 * logistic(k as f32 * self.score_logit_step)).round() / 256.0).min(255.0 / 256.0)
    }

    /// The level of `score` (the nearest; 0 for 0.5 and below).
    pub fn level_of_score(&self, score: f32) -> u32 {
        let s = score.clamp(1e-6, 1.0 - 1e-6);
        ((s / (1.0 - s)).ln() / self.score_logit_step).round().max(0.0) as u32
    }
}

/// The line of sight through a frame point: world bearing (radians, from east, counter-clockwise)
/// and depression below the horizon (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineOfSight {
    /// Bearing of the ray's horizontal part, radians.
    pub bearing_rad: f32,
    /// Depression below the horizon, degrees (90 = straight down).
    pub depression_deg: f32,
}

impl LineOfSight {
    /// The ray through frame pixel `(u, v)` of a `width × height` frame taken by `camera`.
    pub fn through(camera: &TruthCamera, width: u32, height: u32, u: f32, v: f32) -> Self {
        let f = camera.focal_px.max(f32::MIN_POSITIVE);
        let ray = Vec3::new((u - 0.5 * width as f32) / f, (v - 0.5 * height as f32) / f, 1.0);
        let world = (camera.rotation * ray).normalize_or_zero();
        Self {
            bearing_rad: world.y.atan2(world.x),
            depression_deg: (-world.z).clamp(-1.0, 1.0).asin().to_degrees(),
        }
    }
}

fn logistic(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The standard normal CDF (Abramowitz & Stegun 26.2.17, error < 7.5e-8).
fn normal_cdf(x: f32) -> f32 {
    let x = x as f64;
    let t = 1.0 / (1.0 + 0.231_641_9 * x.abs());
    let poly = t
        * (0.319_381_530
            + t * (-0.356_563_782 + t * (1.781_477_937 + t * (-1.821_255_978 + t * 1.330_274_429))));
    let tail = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt() * poly;
    (if x >= 0.0 { 1.0 - tail } else { tail }) as f32
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// A standard normal draw determined by `key` (Box–Muller on two hashed uniforms).
fn hashed_normal(key: u64) -> f32 {
    let a = mix(key);
    let b = mix(a ^ 0x5851_F42D_4C95_7F2D);
    let u1 = ((a >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = ((b >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
}

fn key(parts: &[u64]) -> u64 {
    parts.iter().fold(0x243F_6A88_85A3_08D3, |h, &p| mix(h ^ p))
}

/// The time part `T` of one object's difficulty: an Ornstein–Uhlenbeck state.
#[derive(Debug, Clone, Copy)]
struct TimeDifficulty {
    stamp_s: f64,
    value: f32,
}

/// The simulated network (see the module docs).
#[derive(Debug, Clone)]
pub struct SimulatedSsd {
    config: SimulatedDetectorConfig,
    seed: u64,
    rng: ChaCha8Rng,
    time_difficulty: HashMap<u64, TimeDifficulty>,
}

/// An object's box inside a tile, as the network would see it.
struct TilePart {
    part: PixelBox,
    size_px: f32,
    visible: f32,
}

impl SimulatedSsd {
    /// A simulated detector drawing from `seed`.
    pub fn new(config: SimulatedDetectorConfig, seed: u64) -> Self {
        Self { config, seed, rng: ChaCha8Rng::seed_from_u64(seed), time_difficulty: HashMap::new() }
    }

    /// The configuration.
    pub fn config(&self) -> &SimulatedDetectorConfig {
        &self.config
    }

    /// The probability of finding (IoU ≥ 0.3) an object of `size_px` (√area, network pixels)
    /// that is `visible_fraction` visible, in `view`.
    pub fn found_probability(&self, view: View, size_px: f32, visible_fraction: f32) -> f32 {
        let c = &self.config;
        let visibility =
            ((visible_fraction - c.min_visible_fraction) / (1.0 - c.min_visible_fraction)).clamp(0.0, 1.0);
        c.view_model(view).found_probability(size_px) * visibility
    }

    /// The view and line of sight of `bbox` in `frame` (`None` without a camera pose).
    pub fn line_of_sight(frame: &FrameInput<'_>, bbox: &PixelBox) -> Option<LineOfSight> {
        let c = bbox.center();
        frame.camera.as_ref().map(|cam| LineOfSight::through(cam, frame.width, frame.height, c.x, c.y))
    }

    /// The persistent difficulty `D` of object `id` at `stamp_s` seen along `sight`.
    fn difficulty(&mut self, id: u64, stamp_s: f64, sight: Option<LineOfSight>) -> f32 {
        let tau = self.config.difficulty_time_constant_s as f64;
        let seed = self.seed;
        let innovation = |stamp_s: f64| hashed_normal(key(&[seed, id, 1, stamp_s.to_bits()]));
        if self.time_difficulty.len() > 4096 {
            // Objects not seen for many correlation times have forgotten their state anyway.
            self.time_difficulty.retain(|_, d| stamp_s - d.stamp_s < 20.0 * tau);
        }
        let state = self
            .time_difficulty
            .entry(id)
            .or_insert_with(|| TimeDifficulty { stamp_s, value: hashed_normal(key(&[seed, id, 0])) });
        let dt = stamp_s - state.stamp_s;
        if dt > 0.0 {
            let keep = (-dt / tau).exp();
            state.value = (keep * state.value as f64
                + (1.0 - keep * keep).max(0.0).sqrt() * innovation(stamp_s) as f64)
                as f32;
            state.stamp_s = stamp_s;
        }
        let time = state.value;
        let view = match sight {
            Some(s) => self.view_difficulty(id, s),
            // No pose: the view part is the object's own constant.
            None => hashed_normal(key(&[seed, id, 2])),
        };
        (time + view) * std::f32::consts::FRAC_1_SQRT_2
    }

    /// `V`: bilinear value noise over (bearing, depression), unit variance, periodic in bearing.
    fn view_difficulty(&self, id: u64, sight: LineOfSight) -> f32 {
        let step = self.config.difficulty_view_change_deg;
        let nodes_around = (360.0 / step).round().max(1.0) as i64;
        let b = sight.bearing_rad.to_degrees().rem_euclid(360.0) / step;
        let e = (sight.depression_deg + 90.0) / step;
        let (b0, e0) = (b.floor(), e.floor());
        let (fb, fe) = (b - b0, e - e0);
        let node = |i: i64, j: i64| {
            let i = i.rem_euclid(nodes_around) as u64;
            hashed_normal(key(&[self.seed, id, 3, i, j as u64]))
        };
        let (b0, e0) = (b0 as i64, e0 as i64);
        let w = [(1.0 - fb) * (1.0 - fe), fb * (1.0 - fe), (1.0 - fb) * fe, fb * fe];
        let g = [node(b0, e0), node(b0 + 1, e0), node(b0, e0 + 1), node(b0 + 1, e0 + 1)];
        let sum: f32 = w.iter().zip(g).map(|(w, g)| w * g).sum();
        let norm = w.iter().map(|w| w * w).sum::<f32>().sqrt();
        sum / norm.max(f32::MIN_POSITIVE)
    }

    fn standard_normal(&mut self) -> f32 {
        Normal::new(0.0f32, 1.0).expect("unit normal").sample(&mut self.rng)
    }

    /// A score level for a found object of `size_px` in `view` (truncated at level 0).
    fn score_level(&mut self, view: View, size_px: f32) -> u32 {
        let m = self.config.view_model(view);
        let (mean, std) = (m.score_logit_mean(size_px), m.score_logit_std);
        let q = self.config.score_logit_step;
        for _ in 0..256 {
            let x = mean + std * self.standard_normal();
            if x >= -0.5 * q {
                return (x / q).round().max(0.0) as u32;
            }
        }
        0
    }

    fn tile_part(tile: TileRect, object: &TruthObject) -> Option<TilePart> {
        let b = &object.bbox;
        let part = PixelBox {
            x_min: b.x_min.max(tile.x as f32),
            y_min: b.y_min.max(tile.y as f32),
            x_max: b.x_max.min(tile.x_end() as f32),
            y_max: b.y_max.min(tile.y_end() as f32),
        };
        if part.area().is_nan() || part.area() <= 0.0 {
            return None;
        }
        let sx = INPUT_SIDE as f32 / tile.width as f32;
        let sy = INPUT_SIDE as f32 / tile.height as f32;
        let size_px = (part.width() * sx * part.height() * sy).sqrt();
        // Seen only in part inside this tile: what the tile shows of it counts.
        let visible =
            object.visible_fraction * (part.area() / b.area().max(f32::MIN_POSITIVE)).min(1.0).sqrt();
        Some(TilePart { part, size_px, visible })
    }

    fn detect_object(
        &mut self,
        frame: &FrameInput<'_>,
        tile: TileRect,
        object: &TruthObject,
        out: &mut Vec<Detection>,
    ) {
        let Some(TilePart { part, size_px, visible }) = Self::tile_part(tile, object) else { return };
        let sight = Self::line_of_sight(frame, &object.bbox);
        let view = sight.map_or(self.config.view_without_camera, |s| self.config.view_at(s.depression_deg));
        let p = self.found_probability(view, size_px, visible);
        let rho = self.config.difficulty_share;
        let persistent = if rho > 0.0 { self.difficulty(object.id, frame.stamp_s, sight) } else { 0.0 };
        let latent = rho.sqrt() * persistent + (1.0 - rho).sqrt() * self.standard_normal();
        let found = normal_cdf(latent) < p;
        if found {
            let loose = self.rng.random::<f32>() < self.config.view_model(view).loose_share(size_px);
            let bbox = if loose { self.loose_box(&part) } else { self.tight_box(&part) };
            let level = self.score_level(view, size_px);
            let score = self.config.score_of_level(level);
            push_in_tile(out, tile, bbox, object.class_id, score);
            return;
        }
        let share = self.config.view_model(view).wrong_label_share;
        if share > 0.0 && size_px >= self.config.wrong_label_min_size_px && self.rng.random::<f32>() < share {
            let Some(label) = self.wrong_label() else { return };
            let level = self.rng.random_range(label.score_levels[0] as u32..=label.score_levels[1] as u32);
            let score = self.config.score_of_level(level);
            let bbox = self.tight_box(&part);
            push_in_tile(out, tile, bbox, label.class_id, score);
        }
    }

    fn wrong_label(&mut self) -> Option<WrongLabel> {
        let total: f32 = self.config.wrong_labels.iter().map(|w| w.weight.max(0.0)).sum();
        if total.is_nan() || total <= 0.0 {
            return None;
        }
        let mut pick = self.rng.random::<f32>() * total;
        for w in &self.config.wrong_labels {
            pick -= w.weight.max(0.0);
            if pick < 0.0 {
                return Some(w.clone());
            }
        }
        self.config.wrong_labels.last().cloned()
    }

    /// The truth plus Gaussian corner noise.
    fn tight_box(&mut self, part: &PixelBox) -> PixelBox {
        let s = self.config.box_jitter_std;
        let (w, h) = (part.width(), part.height());
        let mut j = |extent: f32| self.standard_normal() * s * extent;
        PixelBox {
            x_min: part.x_min + j(w),
            y_min: part.y_min + j(h),
            x_max: part.x_max + j(w),
            y_max: part.y_max + j(h),
        }
    }

    /// A box whose IoU with `part` is uniform in 0.3–0.5: half of them enclose it (too large),
    /// half lie inside it (too small), with a random aspect change and placement.
    fn loose_box(&mut self, part: &PixelBox) -> PixelBox {
        let iou: f32 = self.rng.random_range(0.3..0.5);
        let split: f32 = self.rng.random_range(0.25..0.75);
        let (w, h) = (part.width(), part.height());
        let (fx, fy): (f32, f32) = (self.rng.random(), self.rng.random());
        if self.rng.random::<bool>() {
            let (nw, nh) = (w * iou.powf(-split), h * iou.powf(split - 1.0));
            let x = part.x_min - fx * (nw - w);
            let y = part.y_min - fy * (nh - h);
            PixelBox { x_min: x, y_min: y, x_max: x + nw, y_max: y + nh }
        } else {
            let (nw, nh) = (w * iou.powf(split), h * iou.powf(1.0 - split));
            let x = part.x_min + fx * (w - nw);
            let y = part.y_min + fy * (h - nh);
            PixelBox { x_min: x, y_min: y, x_max: x + nw, y_max: y + nh }
        }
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
            // 20..100 network pixels, anywhere in the tile, at the lowest levels.
            let w = self.rng.random_range(20.0..100.0) * tile.width as f32 / INPUT_SIDE as f32;
            let h = self.rng.random_range(20.0..100.0) * tile.height as f32 / INPUT_SIDE as f32;
            let x = tile.x as f32 + self.rng.random::<f32>() * (tile.width as f32 - w).max(0.0);
            let y = tile.y as f32 + self.rng.random::<f32>() * (tile.height as f32 - h).max(0.0);
            let level = self.rng.random_range(0..=2);
            let score = self.config.score_of_level(level);
            let class_id = self.config.false_positive_class_id;
            push_in_tile(
                out,
                tile,
                PixelBox { x_min: x, y_min: y, x_max: x + w, y_max: y + h },
                class_id,
                score,
            );
        }
    }
}

/// Pushes `bbox` clipped to the tile (the network's boxes never leave its input), if not empty.
fn push_in_tile(out: &mut Vec<Detection>, tile: TileRect, bbox: PixelBox, class_id: u16, score: f32) {
    let clipped = PixelBox {
        x_min: bbox.x_min.clamp(tile.x as f32, tile.x_end() as f32),
        y_min: bbox.y_min.clamp(tile.y as f32, tile.y_end() as f32),
        x_max: bbox.x_max.clamp(tile.x as f32, tile.x_end() as f32),
        y_max: bbox.y_max.clamp(tile.y as f32, tile.y_end() as f32),
    };
    if clipped.area() > 0.0 {
        out.push(Detection { bbox: clipped, class_id, score });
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
            self.detect_object(frame, tile, object, out);
        }
        self.false_positives(tile, out);
        // The network's fixed output slots keep the best-scoring boxes.
        if out.len() > self.config.max_detections_per_inference {
            out.sort_by(|a, b| b.score.total_cmp(&a.score));
            out.truncate(self.config.max_detections_per_inference);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::{Mat3, Quat};

    fn object(id: u64, x: f32, y: f32, side: f32, visible_fraction: f32) -> TruthObject {
        TruthObject {
            id,
            class_id: 21,
            bbox: PixelBox { x_min: x, y_min: y, x_max: x + side, y_max: y + side },
            visible_fraction,
        }
    }

    /// A camera looking north, `pitch_down_deg` below the horizon, 20 m up.
    fn camera(pitch_down_deg: f32) -> TruthCamera {
        let t = pitch_down_deg.to_radians();
        let forward = Vec3::new(0.0, t.cos(), -t.sin());
        let right = Vec3::X;
        let down = forward.cross(right);
        TruthCamera {
            position_m: Vec3::new(0.0, 0.0, 20.0),
            rotation: Quat::from_mat3(&Mat3::from_cols(right, down, forward)),
            focal_px: 830.0,
        }
    }

    fn frame<'a>(truth: &'a [TruthObject], cam: Option<TruthCamera>, stamp_s: f64) -> FrameInput<'a> {
        FrameInput { frame_id: 0, stamp_s, width: 1280, height: 720, rgb: &[], truth, camera: cam }
    }

    const TILE: TileRect = TileRect { x: 384, y: 154, width: 512, height: 412 };

    #[test]
    fn the_line_of_sight_gives_the_view() {
        let config = SimulatedDetectorConfig::default();
        for (pitch, view) in
            [(5.0, View::GroundPhoto), (53.0, View::ObliqueAerial), (85.0, View::NadirSurvey)]
        {
            let sight = LineOfSight::through(&camera(pitch), 1280, 720, 640.0, 360.0);
            assert!((sight.depression_deg - pitch).abs() < 0.01, "{sight:?}");
            assert_eq!(config.view_at(sight.depression_deg), view);
        }
        // Lower in the frame is steeper.
        let low = LineOfSight::through(&camera(53.0), 1280, 720, 640.0, 700.0);
        assert!(low.depression_deg > 60.0, "{low:?}");
        assert!(
            (LineOfSight::through(&camera(30.0), 1280, 720, 640.0, 360.0).bearing_rad
                - std::f32::consts::FRAC_PI_2)
                .abs()
                < 1e-4
        );
    }

    #[test]
    fn score_levels_are_the_networks() {
        let c = SimulatedDetectorConfig::default();
        let levels: Vec<f32> = (0..10).map(|k| c.score_of_level(k)).collect();
        // The quantised SSD's outputs seen on real elephants.
        let seen = [0.5, 0.582, 0.6602, 0.7305, 0.7891, 0.8398, 0.8789, 0.9102, 0.9336, 0.9531];
        for (l, s) in levels.iter().zip(seen) {
            assert!((l - s).abs() < 0.002, "{levels:?}");
        }
        for k in 0..10 {
            assert_eq!(c.level_of_score(c.score_of_level(k)), k);
        }
    }

    fn run(
        config: SimulatedDetectorConfig,
        truth: &[TruthObject],
        cam: Option<TruthCamera>,
        n: usize,
    ) -> Vec<Vec<Detection>> {
        let mut sim = SimulatedSsd::new(config, 3);
        let mut out = Vec::new();
        (0..n)
            .map(|i| {
                sim.infer_tile(&frame(truth, cam, i as f64 / 10.0), TILE, &mut out).unwrap();
                out.clone()
            })
            .collect()
    }

    #[test]
    fn the_view_and_the_size_set_the_recall() {
        let quiet = SimulatedDetectorConfig { false_positives_per_tile: 0.0, ..Default::default() };
        // Many objects, each seen once: the per-frame recall is the law's.
        let rate = |side: f32, pitch: f32| {
            let truth: Vec<TruthObject> =
                (0..400).map(|i| object(i, 500.0 + (i % 4) as f32, 200.0, side, 1.0)).collect();
            let mut sim = SimulatedSsd::new(quiet.clone(), 11);
            let mut found = 0;
            let mut out = Vec::new();
            for (k, o) in truth.iter().enumerate() {
                sim.infer_tile(
                    &frame(std::slice::from_ref(o), Some(camera(pitch)), k as f64),
                    TILE,
                    &mut out,
                )
                .unwrap();
                found += out.iter().filter(|d| d.class_id == 21).count();
            }
            found as f32 / truth.len() as f32
        };
        // 512 px → 300: a 170 px box is ~110 network px, a 100 px one ~65.
        let oblique_large = rate(170.0, 45.0);
        let oblique_small = rate(100.0, 45.0);
        let ground_small = rate(100.0, 5.0);
        let m = &quiet.oblique_aerial;
        assert!((oblique_large - m.found_probability(110.0)).abs() < 0.08, "{oblique_large}");
        assert!(oblique_small < 0.3, "{oblique_small}");
        assert!(ground_small > oblique_small + 0.15, "{ground_small} vs {oblique_small}");
    }

    #[test]
    fn a_hard_view_stays_hard() {
        // One elephant, ~80 network px in an oblique view: found about a third of the frames, but
        // in runs: a miss is followed by another miss more often than the rate says.
        let quiet = SimulatedDetectorConfig { false_positives_per_tile: 0.0, ..Default::default() };
        let truth = [object(7, 500.0, 200.0, 130.0, 1.0)];
        let hits: Vec<bool> = run(quiet.clone(), &truth, Some(camera(45.0)), 4000)
            .iter()
            .map(|d| d.iter().any(|d| d.class_id == 21))
            .collect();
        let rate = hits.iter().filter(|&&h| h).count() as f32 / hits.len() as f32;
        let miss_after_miss = hits.windows(2).filter(|w| !w[0] && !w[1]).count() as f32
            / hits.windows(2).filter(|w| !w[0]).count() as f32;
        assert!(miss_after_miss > (1.0 - rate) + 0.05, "rate {rate}, P(miss | miss) {miss_after_miss}");
        // Without persistence, consecutive frames are independent.
        let independent = SimulatedDetectorConfig { difficulty_share: 0.0, ..quiet };
        let hits: Vec<bool> = run(independent, &truth, Some(camera(45.0)), 4000)
            .iter()
            .map(|d| d.iter().any(|d| d.class_id == 21))
            .collect();
        let rate = hits.iter().filter(|&&h| h).count() as f32 / hits.len() as f32;
        let miss_after_miss = hits.windows(2).filter(|w| !w[0] && !w[1]).count() as f32
            / hits.windows(2).filter(|w| !w[0]).count() as f32;
        assert!(
            (miss_after_miss - (1.0 - rate)).abs() < 0.04,
            "rate {rate}, P(miss | miss) {miss_after_miss}"
        );
    }

    #[test]
    fn loose_boxes_overlap_the_truth_0_3_to_0_5() {
        let all_loose = SimulatedDetectorConfig {
            false_positives_per_tile: 0.0,
            oblique_aerial: ViewModel {
                p_max: 1.0,
                size_50_px: 1.0,
                loose_share_at_64px: 1.0,
                loose_share_per_doubling: 0.0,
                ..SimulatedDetectorConfig::default().oblique_aerial
            },
            ..Default::default()
        };
        let truth = [object(1, 550.0, 250.0, 120.0, 1.0)];
        let mut n = 0;
        for d in run(all_loose, &truth, Some(camera(45.0)), 500).iter().flatten() {
            let iou = d.bbox.iou(&truth[0].bbox);
            assert!((0.29..0.51).contains(&iou), "{iou}");
            n += 1;
        }
        assert!(n > 450, "{n}");
    }

    #[test]
    fn the_output_slots_cap_a_herd() {
        let config = SimulatedDetectorConfig {
            oblique_aerial: ViewModel {
                p_max: 1.0,
                size_50_px: 1.0,
                ..SimulatedDetectorConfig::default().oblique_aerial
            },
            ..Default::default()
        };
        let truth: Vec<TruthObject> = (0..30)
            .map(|i| object(i, 390.0 + (i % 6) as f32 * 80.0, 160.0 + (i / 6) as f32 * 80.0, 70.0, 1.0))
            .collect();
        for d in run(config, &truth, Some(camera(45.0)), 50) {
            assert_eq!(d.len(), 20);
        }
    }

    #[test]
    fn missed_aerial_elephants_are_sometimes_other_animals() {
        let config = SimulatedDetectorConfig {
            false_positives_per_tile: 0.0,
            oblique_aerial: ViewModel {
                p_max: 0.0,
                wrong_label_share: 0.5,
                ..SimulatedDetectorConfig::default().oblique_aerial
            },
            ..Default::default()
        };
        let truth = [object(1, 550.0, 250.0, 120.0, 1.0)];
        let all: Vec<Detection> =
            run(config, &truth, Some(camera(45.0)), 2000).into_iter().flatten().collect();
        let share = all.len() as f32 / 2000.0;
        assert!((share - 0.5).abs() < 0.05, "{share}");
        assert!(all.iter().all(|d| [19, 20, 17, 0].contains(&d.class_id)));
        assert!(all.iter().filter(|d| d.class_id == 0).all(|d| (d.score - 0.6602).abs() < 0.002));
        assert!(all.iter().filter(|d| d.class_id != 0).all(|d| d.score < 0.59));
    }

    #[test]
    fn false_positives_follow_their_rate_and_draws_repeat_for_a_seed() {
        let config = SimulatedDetectorConfig { false_positives_per_tile: 0.5, ..Default::default() };
        let go = |seed, truth: &[TruthObject]| {
            let mut sim = SimulatedSsd::new(config.clone(), seed);
            let tile = TileRect { x: 0, y: 308, width: 512, height: 412 };
            let mut out = Vec::new();
            let mut all = Vec::new();
            for i in 0..1000 {
                sim.infer_tile(&frame(truth, Some(camera(40.0)), i as f64 * 0.1), tile, &mut out).unwrap();
                assert!(out.iter().all(|d| d.bbox.y_min >= 308.0 && d.bbox.x_max <= 512.0));
                all.extend(out.iter().copied());
            }
            all
        };
        let nothing = go(1, &[]);
        assert!((nothing.len() as f32 / 1000.0 - 0.5).abs() < 0.08, "{}", nothing.len());
        assert!(nothing.iter().all(|d| d.class_id == 21 && d.score <= 0.67));
        let truth = [object(1, 100.0, 400.0, 150.0, 1.0)];
        let a = go(1, &truth);
        assert_eq!(a, go(1, &truth));
        assert_ne!(a, go(2, &truth));
    }
}
