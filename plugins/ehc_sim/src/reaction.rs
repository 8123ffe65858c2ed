//! A family's flight response to the bee sound (King, Douglas-Hamilton & Vollrath 2007,
//! *Current Biology* 17: R832: African elephant families exposed to the sound of disturbed bees).
//!
//! **Hearing.** The emitter's level falls by spherical spreading, `L(d) = L₁ − 20·log10(d)` dB.
//! Its effect, the *strength* `s(d)`, is 1 within the close range, falls linearly in dB to 0 at the
//! threshold level, and is scaled by the family's sensitivity (habituation).
//!
//! **Reaction time.** Each family draws a threshold `T` from a Weibull distribution and accumulates
//! exposure `∫ s dt` while the sound is on; it flees when the exposure reaches `T`. At close range
//! (s = 1) the reaction time *is* `T`, so its distribution is the Weibull's. Shape k = 0.612 and
//! scale λ = 14.8 s solve `F(20 s) = 0.70` and `F(80 s) = 0.94`: about 70% of families move within
//! 20 s and 94% (16 of 17 in the paper) within 80 s. Farther away, the same threshold takes longer
//! to reach, so reaction slows smoothly with distance and stops beyond earshot.
//!
//! **Habituation.** Each completed flight multiplies the family's sensitivity by
//! `1 − habituation_per_exposure` (0 by default: the paper saw no habituation within its trials).
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::BeeSoundConfig;

/// How strongly a family at `slant_range_m` from the emitter is affected (0..1), before
/// habituation.
pub fn response_strength(config: &BeeSoundConfig, slant_range_m: f32) -> f32 {
    let level = |d: f32| config.level_at_1m_db - 20.0 * d.max(1.0).log10();
    let close_db = level(config.close_range_m);
    ((level(slant_range_m) - config.threshold_db) / (close_db - config.threshold_db)).clamp(0.0, 1.0)
}

/// Draw a reaction threshold, seconds of full-strength exposure (inverse Weibull CDF).
pub fn draw_threshold_s(config: &BeeSoundConfig, rng: &mut ChaCha8Rng) -> f32 {
    // 1 - U in (0, 1] so the log is finite.
    let u: f64 = 1.0 - rng.random::<f64>();
    let k = f64::from(config.reaction_weibull_shape);
    (f64::from(config.reaction_weibull_scale_s) * (-u.ln()).powf(1.0 / k)) as f32
}

/// One family's state of alarm.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyReaction {
    /// Exposure needed to flee, seconds at full strength.
    pub threshold_s: f32,
    /// Exposure accumulated so far, seconds at full strength.
    pub exposure_s: f32,
    /// 1 for a naive family, lower after habituation.
    pub sensitivity: f32,
    /// Flights completed.
    pub flights: u32,
}

impl FamilyReaction {
    /// A naive family with a fresh threshold.
    pub fn new(config: &BeeSoundConfig, rng: &mut ChaCha8Rng) -> Self {
        Self { threshold_s: draw_threshold_s(config, rng), exposure_s: 0.0, sensitivity: 1.0, flights: 0 }
    }

    /// Accumulate `dt_s` of exposure at `strength`; returns true when the family starts to flee
    /// (then its exposure restarts with a new threshold and lower sensitivity).
    pub fn expose(
        &mut self,
        config: &BeeSoundConfig,
        strength: f32,
        dt_s: f32,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        self.exposure_s += strength * self.sensitivity * dt_s;
        if self.exposure_s < self.threshold_s {
            return false;
        }
        self.flights += 1;
        self.sensitivity *= 1.0 - config.habituation_per_exposure;
        self.exposure_s = 0.0;
        self.threshold_s = draw_threshold_s(config, rng);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    pub(crate) fn config() -> BeeSoundConfig {
        BeeSoundConfig {
            level_at_1m_db: 100.0,
            close_range_m: 30.0,
            threshold_db: 56.0,
            reaction_weibull_shape: 0.612,
            reaction_weibull_scale_s: 14.8,
            habituation_per_exposure: 0.0,
        }
    }

    #[test]
    fn weibull_parameters_reproduce_king_2007() {
        let c = config();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 100_000;
        let draws: Vec<f32> = (0..n).map(|_| draw_threshold_s(&c, &mut rng)).collect();
        let within = |t: f32| draws.iter().filter(|&&d| d <= t).count() as f64 / n as f64;
        assert!((within(20.0) - 0.70).abs() < 0.01, "{}", within(20.0));
        assert!((within(80.0) - 0.94).abs() < 0.01, "{}", within(80.0));
    }

    #[test]
    fn strength_falls_with_distance() {
        let c = config();
        assert_eq!(response_strength(&c, 10.0), 1.0);
        assert_eq!(response_strength(&c, 30.0), 1.0);
        let mid = response_strength(&c, 80.0);
        assert!(mid > 0.0 && mid < 1.0, "{mid}");
        assert_eq!(response_strength(&c, 400.0), 0.0);
    }

    #[test]
    fn habituation_lowers_sensitivity() {
        let mut c = config();
        c.habituation_per_exposure = 0.5;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut f = FamilyReaction::new(&c, &mut rng);
        let mut fled = false;
        for _ in 0..100_000 {
            if f.expose(&c, 1.0, 0.1, &mut rng) {
                fled = true;
                break;
            }
        }
        assert!(fled);
        assert_eq!(f.flights, 1);
        assert_eq!(f.sensitivity, 0.5);
    }
}
