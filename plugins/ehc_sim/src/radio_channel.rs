//! The XBee link from a tag to the ground base: loss that grows with distance, burst loss, and
//! latency.
//!
//! * **Loss with distance**: `p(d) = p₀ + (1 − p₀)·(d / range)⁴`, 1 beyond the range. The fourth
//!   power keeps the link clean well inside the range and falls off sharply near its edge, the
//!   shape of a packet-error curve as SNR drops through the receiver's sensitivity.
//! * **Burst loss**: a Gilbert–Elliott two-state Markov chain (Gilbert 1960; Elliott 1963): in the
//!   *bad* state packets are lost with `bad_state_loss`; the state changes per packet with
//!   `p_good_to_bad` and `p_bad_to_good` (mean burst `1 / p_bad_to_good` packets).
//! * **Latency**: a fixed part (the XBee's processing and the serial hop) plus airtime at 250 kb/s
//!   (IEEE 802.15.4 at 2.4 GHz) plus uniform jitter.
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use ehc_core::config::{Validate, Validator};

/// `[sim.radio]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioChannelConfig {
    /// Range beyond which nothing gets through, metres.
    pub range_m: f32,
    /// Loss at short range, 0..1.
    pub base_loss: f32,
    /// Burst model: probability per packet of going from good to bad.
    pub p_good_to_bad: f32,
    /// Burst model: probability per packet of going from bad to good.
    pub p_bad_to_good: f32,
    /// Loss in the bad state, 0..1.
    pub bad_state_loss: f32,
    /// Fixed latency, milliseconds.
    pub latency_ms: f32,
    /// Uniform jitter added to the latency, milliseconds.
    pub jitter_ms: f32,
    /// Air data rate, bits per second.
    pub air_rate_bps: f32,
}

impl Validate for RadioChannelConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("range_m", self.range_m.into(), 1.0, 100_000.0);
        v.range("base_loss", self.base_loss.into(), 0.0, 1.0);
        v.range("p_good_to_bad", self.p_good_to_bad.into(), 0.0, 1.0);
        v.range("p_bad_to_good", self.p_bad_to_good.into(), 0.0, 1.0);
        v.range("bad_state_loss", self.bad_state_loss.into(), 0.0, 1.0);
        v.range("latency_ms", self.latency_ms.into(), 0.0, 10_000.0);
        v.range("jitter_ms", self.jitter_ms.into(), 0.0, 10_000.0);
        v.range("air_rate_bps", self.air_rate_bps.into(), 1_000.0, 10_000_000.0);
    }
}

/// One link's state (the burst chain).
#[derive(Debug, Clone)]
pub struct RadioChannel {
    config: RadioChannelConfig,
    bad_state: bool,
    rng: ChaCha8Rng,
}

impl RadioChannel {
    /// A link in the good state.
    pub fn new(config: RadioChannelConfig, rng: ChaCha8Rng) -> Self {
        Self { config, bad_state: false, rng }
    }

    /// Loss probability at `distance_m`, without bursts.
    pub fn distance_loss(&self, distance_m: f32) -> f32 {
        let c = &self.config;
        if distance_m >= c.range_m {
            return 1.0;
        }
        c.base_loss + (1.0 - c.base_loss) * (distance_m / c.range_m).powi(4)
    }

    /// Send a packet of `bytes` over `distance_m`: `Some(latency_s)` if it arrives.
    pub fn transmit(&mut self, bytes: usize, distance_m: f32) -> Option<f64> {
        let c = &self.config;
        let flip = if self.bad_state { c.p_bad_to_good } else { c.p_good_to_bad };
        if self.rng.random::<f32>() < flip {
            self.bad_state = !self.bad_state;
        }
        let mut p_loss = self.distance_loss(distance_m);
        if self.bad_state {
            p_loss = 1.0 - (1.0 - p_loss) * (1.0 - c.bad_state_loss);
        }
        let lost = self.rng.random::<f32>() < p_loss;
        let jitter = self.rng.random::<f32>() * c.jitter_ms;
        if lost {
            return None;
        }
        let airtime_ms = bytes as f32 * 8.0 / c.air_rate_bps * 1000.0;
        Some(f64::from(c.latency_ms + airtime_ms + jitter) / 1000.0)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    pub(crate) fn config() -> RadioChannelConfig {
        RadioChannelConfig {
            range_m: 1500.0,
            base_loss: 0.02,
            p_good_to_bad: 0.01,
            p_bad_to_good: 0.25,
            bad_state_loss: 0.9,
            latency_ms: 20.0,
            jitter_ms: 10.0,
            air_rate_bps: 250_000.0,
        }
    }

    fn loss_rate(c: RadioChannelConfig, d: f32) -> f64 {
        let mut ch = RadioChannel::new(c, ChaCha8Rng::seed_from_u64(4));
        let n = 100_000;
        (0..n).filter(|_| ch.transmit(50, d).is_none()).count() as f64 / n as f64
    }

    #[test]
    fn loss_grows_with_distance_and_bursts_add_to_it() {
        let mut c = config();
        c.p_good_to_bad = 0.0;
        assert!((loss_rate(c.clone(), 10.0) - 0.02).abs() < 0.005);
        let edge = loss_rate(c.clone(), 1350.0);
        assert!(edge > 0.6 && edge < 0.7, "{edge}");
        assert_eq!(loss_rate(c, 1600.0), 1.0);
        // Stationary bad-state share 0.01 / (0.01 + 0.25) ≈ 3.8%, lost at 90%: +3.5%.
        let bursty = loss_rate(config(), 10.0);
        assert!((bursty - (0.02 + 0.98 * 0.9 * 0.01 / 0.26)).abs() < 0.01, "{bursty}");
    }

    #[test]
    fn latency_includes_airtime_and_jitter() {
        let mut c = config();
        c.base_loss = 0.0;
        c.p_good_to_bad = 0.0;
        let mut ch = RadioChannel::new(c, ChaCha8Rng::seed_from_u64(1));
        for _ in 0..1000 {
            let l = ch.transmit(100, 10.0).unwrap();
            // 20 ms + 3.2 ms airtime + up to 10 ms jitter.
            assert!((0.0232..=0.0332).contains(&l), "{l}");
        }
    }
}
