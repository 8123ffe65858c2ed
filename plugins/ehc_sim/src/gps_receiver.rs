//! A GPS receiver as a tag or the drone carries it: time to first fix and position noise.
//!
//! * **Time to first fix**: *hot* when the receiver's backup cell kept ephemeris and time and the
//!   last fix is recent (u-blox NEO-6 datasheet: hot start 1 s), otherwise *cold* — more than ten
//!   minutes in the paper's field conditions under canopy, far above the datasheet's 27 s open-sky
//!   figure.
//! * **Noise**: horizontal error per axis ~ N(0, (HDOP·UERE)²/2), vertical N(0, (1.5·HDOP·UERE)²):
//!   the standard DOP error model, UERE the user-equivalent range error.
use bevy::math::Vec3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Deserialize;

use ehc_core::config::{Validate, Validator};

/// `[sim.gps]`: receiver parameters.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsReceiverConfig {
    /// Time to first fix with a warm backup (hot start), seconds.
    pub hot_start_s: f32,
    /// Time to first fix from cold, seconds.
    pub cold_start_s: f32,
    /// Ephemeris kept by the backup cell stays usable for this long after the last fix, seconds.
    pub hot_start_within_s: f32,
    /// User-equivalent range error, metres (1σ).
    pub uere_m: f32,
    /// Horizontal dilution of precision.
    pub hdop: f32,
    /// Satellites in use.
    pub satellites: u8,
}

impl Validate for GpsReceiverConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("hot_start_s", self.hot_start_s.into(), 0.0, 600.0);
        v.range("cold_start_s", self.cold_start_s.into(), 0.0, 7200.0);
        v.range("hot_start_within_s", self.hot_start_within_s.into(), 0.0, 1e6);
        v.range("uere_m", self.uere_m.into(), 0.0, 100.0);
        v.range("hdop", self.hdop.into(), 0.5, 50.0);
        v.range("satellites", self.satellites.into(), 0.0, 64.0);
    }
}

/// One receiver.
#[derive(Debug, Clone)]
pub struct GpsReceiver {
    config: GpsReceiverConfig,
    /// Seconds since the run began when the receiver will have a fix (None: off).
    fix_at_s: Option<f64>,
    last_fix_s: Option<f64>,
}

impl GpsReceiver {
    /// A receiver that is off and has never had a fix (its first start is cold).
    pub fn new(config: GpsReceiverConfig) -> Self {
        Self { config, fix_at_s: None, last_fix_s: None }
    }

    /// The same receiver, its backup cell holding a fix from `at_s` (seconds since the run
    /// began; negative: before it).
    pub fn with_last_fix_at(mut self, at_s: f64) -> Self {
        self.last_fix_s = Some(at_s);
        self
    }

    /// Power on at `now_s`: hot if the last fix is recent enough, cold otherwise.
    pub fn power_on(&mut self, now_s: f64) {
        if self.fix_at_s.is_some() {
            return;
        }
        let hot = self.last_fix_s.is_some_and(|t| now_s - t <= f64::from(self.config.hot_start_within_s));
        let ttff = if hot { self.config.hot_start_s } else { self.config.cold_start_s };
        self.fix_at_s = Some(now_s + f64::from(ttff));
    }

    /// Power off (the backup cell keeps the ephemeris).
    pub fn power_off(&mut self) {
        self.fix_at_s = None;
    }

    /// Whether it is on.
    pub fn is_on(&self) -> bool {
        self.fix_at_s.is_some()
    }

    /// A measurement of `true_enu_m` at `now_s`, or None if there is no fix yet.
    pub fn measure(&mut self, true_enu_m: Vec3, now_s: f64, rng: &mut ChaCha8Rng) -> Option<Vec3> {
        if self.fix_at_s.is_none_or(|t| now_s < t) {
            return None;
        }
        self.last_fix_s = Some(now_s);
        let c = &self.config;
        let sigma_h = c.hdop * c.uere_m / std::f32::consts::SQRT_2;
        let sigma_v = 1.5 * c.hdop * c.uere_m;
        let n = |rng: &mut ChaCha8Rng| -> f32 { rng.sample(StandardNormal) };
        Some(true_enu_m + Vec3::new(sigma_h * n(rng), sigma_h * n(rng), sigma_v * n(rng)))
    }

    /// Its HDOP.
    pub fn hdop(&self) -> f32 {
        self.config.hdop
    }

    /// Satellites in use.
    pub fn satellites(&self) -> u8 {
        self.config.satellites
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    pub(crate) fn config() -> GpsReceiverConfig {
        GpsReceiverConfig {
            hot_start_s: 2.0,
            cold_start_s: 660.0,
            hot_start_within_s: 7200.0,
            uere_m: 3.0,
            hdop: 1.2,
            satellites: 8,
        }
    }

    #[test]
    fn cold_then_hot_start() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut gps = GpsReceiver::new(config());
        gps.power_on(0.0);
        assert!(gps.measure(Vec3::ZERO, 659.0, &mut rng).is_none(), "cold start takes > 10 min");
        assert!(gps.measure(Vec3::ZERO, 661.0, &mut rng).is_some());
        gps.power_off();
        gps.power_on(1000.0);
        assert!(gps.measure(Vec3::ZERO, 1001.0, &mut rng).is_none());
        assert!(gps.measure(Vec3::ZERO, 1002.5, &mut rng).is_some(), "hot start within seconds");
        gps.power_off();
        gps.power_on(1002.5 + 7300.0);
        assert!(gps.measure(Vec3::ZERO, 1002.5 + 7310.0, &mut rng).is_none(), "stale ephemeris: cold");
    }

    #[test]
    fn noise_scales_with_hdop() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut gps = GpsReceiver::new(config());
        gps.power_on(0.0);
        let n = 20_000;
        let var_x: f32 =
            (0..n).map(|_| gps.measure(Vec3::ZERO, 1e4, &mut rng).unwrap().x.powi(2)).sum::<f32>() / n as f32;
        let expected = (1.2f32 * 3.0).powi(2) / 2.0;
        assert!((var_x / expected - 1.0).abs() < 0.05, "{var_x} vs {expected}");
    }
}
