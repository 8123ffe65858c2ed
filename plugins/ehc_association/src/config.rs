//! `[association]`: the tracker's parameters, their defaults and their checks.
use bevy::prelude::Resource;
use ehc_core::{Validate, Validator};
use serde::{Deserialize, Serialize};

use crate::kalman::CornerNoise;

/// χ² quantile 0.95 for 4 degrees of freedom: the Mahalanobis gate of a 4-corner measurement
/// (as DeepSORT's `chi2inv95[4]`).
pub const CHI2_095_4DOF: f64 = 9.4877;

/// `[association]`: Kalman noise, gating and track lifecycle. Defaults tuned on six MOT15 train
/// sequences with a pedestrian detector (see the crate docs for what was tried); the score
/// thresholds in particular depend on the detector's calibration and should be re-checked for
/// the elephant detector.
#[derive(Resource, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssociationConfig {
    /// λ, weight of a corner's own velocity in its motion (0..1). Paper: 0.6.
    pub coupling_lambda: f64,
    /// Detections scoring below this are ignored (0..1).
    pub min_detection_score: f32,
    /// Detections scoring at least this are *strong*: matched first, and may start a track; the
    /// others (*weak*) only extend tracks left unmatched by strong ones (0..1, ByteTrack).
    pub min_birth_score: f32,
    /// Matched detections (the first included) for a track to be confirmed; a tentative track
    /// that misses a frame is deleted.
    pub confirm_hits: u32,
    /// A confirmed track is deleted after this many frames without a matched detection.
    pub max_age_frames: u32,
    /// When the detector reports which regions it looked at (one tile per run), a confirmed track
    /// is deleted after this many looks at its region without a match instead.
    pub max_missed_looks: u32,
    /// Mahalanobis gate: largest squared distance for a pair to be matched.
    pub gate_mahalanobis_sq: f64,
    /// IoU gate: smallest IoU between predicted and detected box for a pair to be matched (0..1).
    pub gate_min_iou: f32,
    /// Measurement standard deviation per pixel of box extent (width for x, height for y).
    pub measurement_std_per_extent: f64,
    /// Corner random walk: standard deviation after 1 s, per pixel of extent.
    pub position_std_per_extent_sqrt_s: f64,
    /// White-noise acceleration density as a standard deviation per pixel of extent, 1/s^1.5.
    pub acceleration_std_per_extent: f64,
    /// Velocity standard deviation of a new track, per pixel of extent, 1/s.
    pub initial_velocity_std_per_extent: f64,
    /// Measurement standard deviation of an optical-flow box, per pixel of box extent (width for
    /// x, height for y). A flow box is the track's own previous box moved by a RANSAC fit of
    /// dozens of tracked corners, so it is far more precise frame to frame than a detector's box
    /// (on the synthetic tests the fit is within 0.1 px of the truth); its error is slow drift
    /// on objects that are not rigid. 0.05 is DeepSORT's position std (h/20, Wojke et al. 2017),
    /// a quarter of `measurement_std_per_extent`. Only used when flow measurements arrive.
    pub flow_measurement_std_per_extent: f64,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            coupling_lambda: 0.6,
            min_detection_score: 0.5,
            min_birth_score: 0.9,
            confirm_hits: 3,
            max_age_frames: 12,
            max_missed_looks: 4,
            gate_mahalanobis_sq: CHI2_095_4DOF,
            gate_min_iou: 0.3,
            measurement_std_per_extent: 0.2,
            position_std_per_extent_sqrt_s: 0.3,
            acceleration_std_per_extent: 4.5,
            initial_velocity_std_per_extent: 2.0,
            flow_measurement_std_per_extent: 0.05,
        }
    }
}

impl AssociationConfig {
    /// The filter's share of the parameters.
    pub fn corner_noise(&self) -> CornerNoise {
        CornerNoise {
            coupling_lambda: self.coupling_lambda,
            measurement_std_per_extent: self.measurement_std_per_extent,
            position_std_per_extent_sqrt_s: self.position_std_per_extent_sqrt_s,
            acceleration_std_per_extent: self.acceleration_std_per_extent,
            initial_velocity_std_per_extent: self.initial_velocity_std_per_extent,
        }
    }

    /// The filter's parameters for an optical-flow update: [`corner_noise`](Self::corner_noise)
    /// with `flow_measurement_std_per_extent` as the measurement noise.
    pub fn flow_corner_noise(&self) -> CornerNoise {
        CornerNoise {
            measurement_std_per_extent: self.flow_measurement_std_per_extent,
            ..self.corner_noise()
        }
    }
}

impl Validate for AssociationConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("coupling_lambda", self.coupling_lambda, 0.0, 1.0);
        v.range("min_detection_score", f64::from(self.min_detection_score), 0.0, 1.0);
        v.range("min_birth_score", f64::from(self.min_birth_score), 0.0, 1.0);
        if self.min_birth_score < self.min_detection_score {
            v.fail("min_birth_score", "must not be below min_detection_score");
        }
        v.range("confirm_hits", f64::from(self.confirm_hits), 1.0, 1000.0);
        v.range("max_age_frames", f64::from(self.max_age_frames), 1.0, 100_000.0);
        v.range("max_missed_looks", f64::from(self.max_missed_looks), 1.0, 100_000.0);
        v.above("gate_mahalanobis_sq", self.gate_mahalanobis_sq, 0.0);
        v.range("gate_min_iou", f64::from(self.gate_min_iou), 0.0, 1.0);
        v.above("measurement_std_per_extent", self.measurement_std_per_extent, 0.0);
        v.range("position_std_per_extent_sqrt_s", self.position_std_per_extent_sqrt_s, 0.0, 1e3);
        v.range("acceleration_std_per_extent", self.acceleration_std_per_extent, 0.0, 1e3);
        v.above("initial_velocity_std_per_extent", self.initial_velocity_std_per_extent, 0.0);
        v.above("flow_measurement_std_per_extent", self.flow_measurement_std_per_extent, 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        let mut v = Validator::new();
        AssociationConfig::default().validate(&mut v);
        assert!(v.into_issues().is_empty());

        let bad = AssociationConfig {
            coupling_lambda: 1.5,
            confirm_hits: 0,
            gate_min_iou: f32::NAN,
            measurement_std_per_extent: 0.0,
            ..AssociationConfig::default()
        };
        let mut v = Validator::new();
        v.section("association", &bad);
        let keys: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert_eq!(
            keys,
            [
                "association.coupling_lambda",
                "association.confirm_hits",
                "association.gate_min_iou",
                "association.measurement_std_per_extent"
            ]
        );
    }

    #[test]
    fn parses_from_toml_and_rejects_unknown_keys() {
        let text = String::from(
            "coupling_lambda = 0.5\nmin_detection_score = 0.2\nmin_birth_score = 0.5\nconfirm_hits = 2\nmax_age_frames = 9\nmax_missed_looks = 4\n\
               gate_mahalanobis_sq = 9.4877\ngate_min_iou = 0.3\nmeasurement_std_per_extent = 0.1\n\
               position_std_per_extent_sqrt_s = 0.2\nacceleration_std_per_extent = 1.0\n\
               initial_velocity_std_per_extent = 2.0\nflow_measurement_std_per_extent = 0.05\n",
        );
        let cfg: AssociationConfig = toml::from_str(&text).expect("valid config");
        assert_eq!(cfg.max_age_frames, 9);
        assert_eq!(cfg.coupling_lambda, 0.5);
        let err = toml::from_str::<AssociationConfig>(&(text + "max_age = 3\n")).unwrap_err();
        assert!(err.to_string().contains("max_age"), "{err}");
    }
}
