//! Wind: a steady vector plus horizontal gusts, each axis a first-order Gauss–Markov process
//! (the discrete Ornstein–Uhlenbeck update, exact for any step), drawn from the `sim.wind` stream.
use bevy::math::Vec3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::WindConfig;

/// The wind field (uniform in space).
#[derive(Debug, Clone)]
pub struct Wind {
    steady: Vec3,
    gust: Vec3,
    std_m_s: f32,
    tau_s: f32,
    rng: ChaCha8Rng,
}

impl Wind {
    /// Wind from `config`, gusts drawn from `rng`.
    pub fn new(config: &WindConfig, rng: ChaCha8Rng) -> Self {
        Self {
            steady: Vec3::from_array(config.steady_m_s),
            gust: Vec3::ZERO,
            std_m_s: config.gust_std_m_s,
            tau_s: config.gust_time_constant_s,
            rng,
        }
    }

    /// Advance the gusts by `dt_s`.
    pub fn step(&mut self, dt_s: f32) {
        if self.std_m_s == 0.0 {
            return;
        }
        let a = (-dt_s / self.tau_s).exp();
        let b = self.std_m_s * (1.0 - a * a).sqrt();
        let mut draw = || -> f32 { self.rng.sample(StandardNormal) };
        let (nx, ny) = (draw(), draw());
        self.gust.x = a * self.gust.x + b * nx;
        self.gust.y = a * self.gust.y + b * ny;
    }

    /// Wind velocity now, ENU m/s.
    pub fn velocity(&self) -> Vec3 {
        self.steady + self.gust
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gusts_have_the_configured_spread_and_mean() {
        let cfg = WindConfig { steady_m_s: [3.0, 0.0, 0.0], gust_std_m_s: 2.0, gust_time_constant_s: 5.0 };
        let mut w = Wind::new(&cfg, ChaCha8Rng::seed_from_u64(1));
        let (mut sum, mut sum2, n) = (0.0f64, 0.0f64, 200_000);
        for _ in 0..n {
            w.step(0.1);
            let g = f64::from(w.velocity().x - 3.0);
            sum += g;
            sum2 += g * g;
        }
        let mean = sum / n as f64;
        let std = (sum2 / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 0.2, "{mean}");
        assert!((std - 2.0).abs() < 0.2, "{std}");
    }
}
