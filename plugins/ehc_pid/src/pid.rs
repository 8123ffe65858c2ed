//! One PID loop, as a flight controller needs it.
//!
//! `u = k_p·e + k_i·∫e − k_d·d(y_f)/dt`, with
//! * **derivative on the measurement** (not the error), through a first-order low-pass filter of
//!   time constant `derivative_filter_s`, so a setpoint step gives no derivative kick and pixel
//!   noise is not amplified (Åström & Hägglund, *Advanced PID Control*, 2006, §3.3);
//! * **anti-windup by conditional integration (clamping)**: the integrator stops while the output
//!   is saturated in the direction the error would push it, and is bounded by `integral_limit`;
//!   with `integral_band` > 0 it also stops while the error is larger than that (integral
//!   separation: a large step, such as an approach from tens of metres, is the proportional
//!   term's job, and an integral wound up on it overshoots the setpoint afterwards; Åström &
//!   Hägglund 2006, §3.5);
//! * optionally a **square-root proportional term** beyond a linear region ([`proportional`],
//!   `sqrt_accel`), so a large error is closed at the speed the vehicle can still brake from;
//! * **output limits** and a **rate limit** on how fast the output may change;
//! * **bumpless transfer**: a loop that takes over from another controller starts from the
//!   output the vehicle already flies ([`Pid::start_from`]), so the hand-over is not a step;
//! * **reset** on mode change, and **coasting** when the measurement is missing: the output decays
//!   toward zero with the filter time constant instead of jumping, and the integrator freezes.
use ehc_core::config::{Validate, Validator};
use serde::Deserialize;

/// Gains and limits of one loop.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f32,
    /// Integral gain, per second.
    pub ki: f32,
    /// Derivative gain, seconds.
    pub kd: f32,
    /// Low-pass time constant of the derivative, seconds.
    pub derivative_filter_s: f32,
    /// Bound on the integral term's contribution (absolute, output units).
    pub integral_limit: f32,
    /// Output bound (absolute, output units).
    pub output_limit: f32,
    /// Largest output change per second (output units per second).
    pub rate_limit_per_s: f32,
    /// The integrator runs only while |error| is at most this (error units; 0: always).
    #[serde(default)]
    pub integral_band: f32,
    /// Square-root proportional term beyond the linear region (output units per second; 0:
    /// linear everywhere): see [`proportional`].
    #[serde(default)]
    pub sqrt_accel: f32,
}

impl Validate for PidGains {
    fn validate(&self, v: &mut Validator) {
        v.range("kp", self.kp.into(), 0.0, 100.0);
        v.range("ki", self.ki.into(), 0.0, 100.0);
        v.range("kd", self.kd.into(), 0.0, 100.0);
        v.range("derivative_filter_s", self.derivative_filter_s.into(), 0.001, 10.0);
        v.range("integral_limit", self.integral_limit.into(), 0.0, 1000.0);
        v.range("output_limit", self.output_limit.into(), 0.0, 1000.0);
        v.range("rate_limit_per_s", self.rate_limit_per_s.into(), 0.001, 10_000.0);
        v.range("integral_band", self.integral_band.into(), 0.0, 1.0e6);
        v.range("sqrt_accel", self.sqrt_accel.into(), 0.0, 1.0e6);
    }
}

/// One loop's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    gains: PidGains,
    integral: f32,
    filtered_measurement: Option<f32>,
    derivative: f32,
    output: f32,
}

impl Pid {
    /// A loop at rest.
    pub fn new(gains: PidGains) -> Self {
        Self { gains, integral: 0.0, filtered_measurement: None, derivative: 0.0, output: 0.0 }
    }

    /// Forget all state (on a mode change).
    pub fn reset(&mut self) {
        *self = Self::new(self.gains);
    }

    /// Bumpless transfer: take `output` (clamped to the output limit) as the loop's last output,
    /// so the rate limit leads from what the vehicle flies now to what the loop asks for.
    pub fn start_from(&mut self, output: f32) {
        if output.is_finite() {
            self.output = output.clamp(-self.gains.output_limit, self.gains.output_limit);
        }
    }

    /// The last output.
    pub fn output(&self) -> f32 {
        self.output
    }

    /// The integral term now.
    pub fn integral_term(&self) -> f32 {
        self.gains.ki * self.integral
    }

    /// One step with a measurement: returns the new output.
    pub fn update(&mut self, setpoint: f32, measurement: f32, dt_s: f32) -> f32 {
        if !(setpoint.is_finite() && measurement.is_finite()) || dt_s <= 0.0 {
            return self.coast(dt_s.max(0.0));
        }
        let g = self.gains;
        let error = setpoint - measurement;
        // Filtered derivative of the measurement.
        let alpha = dt_s / (g.derivative_filter_s + dt_s);
        match self.filtered_measurement {
            None => {
                self.filtered_measurement = Some(measurement);
                self.derivative = 0.0;
            }
            Some(previous) => {
                let filtered = previous + alpha * (measurement - previous);
                self.derivative = (filtered - previous) / dt_s;
                self.filtered_measurement = Some(filtered);
            }
        }
        let p = proportional(error, g.kp, g.sqrt_accel);
        let unsaturated_without_new_integral = p + g.ki * self.integral - g.kd * self.derivative;
        // Conditional integration: not while saturated and pushing further into saturation.
        let saturated_high = unsaturated_without_new_integral >= g.output_limit && error > 0.0;
        let saturated_low = unsaturated_without_new_integral <= -g.output_limit && error < 0.0;
        let outside_band = g.integral_band > 0.0 && error.abs() > g.integral_band;
        if !(saturated_high || saturated_low || outside_band) && g.ki != 0.0 {
            let bound = g.integral_limit / g.ki.abs();
            self.integral = (self.integral + error * dt_s).clamp(-bound, bound);
        }
        let raw = p + g.ki * self.integral - g.kd * self.derivative;
        self.apply(raw, dt_s)
    }

    /// One step without a measurement (target lost this frame): decay toward zero.
    pub fn coast(&mut self, dt_s: f32) -> f32 {
        let decay = (-dt_s / self.gains.derivative_filter_s.max(1e-3)).exp();
        let target = self.output * decay;
        self.apply(target, dt_s)
    }

    fn apply(&mut self, raw: f32, dt_s: f32) -> f32 {
        let g = self.gains;
        let limited = raw.clamp(-g.output_limit, g.output_limit);
        let max_step = g.rate_limit_per_s * dt_s;
        self.output += (limited - self.output).clamp(-max_step, max_step);
        self.output
    }
}

/// The proportional term: `k_p·e`, or with `accel` > 0 ArduPilot's square-root controller
/// (`AP_Math/control.cpp`, `sqrt_controller`): linear while `|e| ≤ a/k_p²`, beyond that
/// `sign(e)·√(2a(|e| − a/(2k_p²)))` — the speed from which a vehicle braking at `a` stops at the
/// setpoint — so a large error (an approach from tens of metres) is closed at the speed the
/// braking allows instead of `k_p·e` clamped, and the last metres are the linear loop's. The two
/// parts meet with equal value and slope.
pub fn proportional(error: f32, kp: f32, accel: f32) -> f32 {
    if accel <= 0.0 || kp <= 0.0 {
        return kp * error;
    }
    let linear_dist = accel / (kp * kp);
    if error.abs() <= linear_dist {
        kp * error
    } else {
        error.signum() * (2.0 * accel * (error.abs() - 0.5 * linear_dist)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> PidGains {
        PidGains {
            kp: 2.0,
            ki: 0.5,
            kd: 0.1,
            derivative_filter_s: 0.1,
            integral_limit: 1.0,
            output_limit: 3.0,
            rate_limit_per_s: 100.0,
            integral_band: 0.0,
            sqrt_accel: 0.0,
        }
    }

    const DT: f32 = 1.0 / 30.0;

    #[test]
    fn proportional_and_integral_by_hand() {
        let mut pid = Pid::new(PidGains { kd: 0.0, ..gains() });
        // e = 1: u = 2·1 + 0.5·(1·dt).
        let u = pid.update(1.0, 0.0, DT);
        assert!((u - (2.0 + 0.5 * DT)).abs() < 1e-5, "{u}");
        let u = pid.update(1.0, 0.0, DT);
        assert!((u - (2.0 + 0.5 * 2.0 * DT)).abs() < 1e-5, "{u}");
    }

    #[test]
    fn no_derivative_kick_on_a_setpoint_step() {
        let mut pid = Pid::new(PidGains { ki: 0.0, ..gains() });
        pid.update(0.0, 0.0, DT);
        let u = pid.update(1.0, 0.0, DT);
        assert!((u - 2.0).abs() < 1e-5, "only the P term: {u}");
        // A measurement step does produce a (filtered, bounded) derivative response.
        let mut pid = Pid::new(PidGains { ki: 0.0, ..gains() });
        pid.update(0.0, 0.0, DT);
        let u = pid.update(0.0, 1.0, DT);
        assert!(u < -2.0 && u > -4.0, "{u}");
    }

    #[test]
    fn integrator_does_not_wind_up_in_saturation() {
        let mut pid = Pid::new(PidGains { kd: 0.0, integral_limit: 100.0, ..gains() });
        for _ in 0..30 * 60 {
            assert!(pid.update(10.0, 0.0, DT) <= 3.0);
        }
        // Saturated by P alone for a minute: the integrator did not grow.
        assert!(pid.integral_term().abs() < 0.1, "{}", pid.integral_term());
        // So when the error reverses, the output follows at once.
        let u = pid.update(-1.0, 0.0, DT);
        assert!(u < 0.0, "{u}");
    }

    #[test]
    fn a_loop_taking_over_starts_from_the_current_output() {
        let mut pid = Pid::new(PidGains { ki: 0.0, kd: 0.0, rate_limit_per_s: 4.0, ..gains() });
        pid.start_from(2.5);
        // The loop wants 0 (no error): it leads there at the rate limit, not in one step.
        let u = pid.update(0.0, 0.0, 0.1);
        assert!((u - 2.1).abs() < 1e-5, "{u}");
        pid.start_from(50.0);
        assert_eq!(pid.output(), gains().output_limit);
    }

    #[test]
    fn square_root_region_meets_the_linear_one_and_follows_the_braking_curve() {
        let (kp, a) = (0.9, 3.0);
        let edge = a / (kp * kp);
        // Continuous in value and slope at the edge of the linear region.
        let (below, above) = (proportional(edge - 1e-3, kp, a), proportional(edge + 1e-3, kp, a));
        assert!((below - above).abs() < 3e-3, "{below} {above}");
        let slope = (proportional(edge + 0.01, kp, a) - proportional(edge, kp, a)) / 0.01;
        assert!((slope - kp).abs() < 0.01, "{slope}");
        // Far out: braking at `a` from that speed stops within the error (v² / 2a ≤ e).
        for e in [10.0f32, 30.0, 100.0] {
            let v = proportional(e, kp, a);
            assert!(v > kp * edge && v * v / (2.0 * a) <= e, "{e}: {v}");
            assert!((proportional(-e, kp, a) + v).abs() < 1e-6, "odd");
        }
        assert_eq!(proportional(2.0, kp, 0.0), kp * 2.0, "off: linear");
        // The loop uses it.
        let mut pid = Pid::new(PidGains {
            ki: 0.0,
            kd: 0.0,
            output_limit: 100.0,
            rate_limit_per_s: 1e4,
            sqrt_accel: a,
            kp,
            ..gains()
        });
        assert!((pid.update(30.0, 0.0, DT) - proportional(30.0, kp, a)).abs() < 1e-5);
    }

    #[test]
    fn integral_runs_only_within_its_band() {
        let mut pid =
            Pid::new(PidGains { kp: 0.0, kd: 0.0, integral_band: 2.0, output_limit: 100.0, ..gains() });
        // An error of 5 (outside the band): no integral, however long.
        for _ in 0..100 {
            pid.update(5.0, 0.0, 0.1);
        }
        assert_eq!(pid.integral_term(), 0.0);
        // Within it, the integral grows.
        pid.update(1.0, 0.0, 0.1);
        assert!(pid.integral_term() > 0.0);
    }

    #[test]
    fn integral_is_bounded_and_reset_clears_it() {
        let mut pid = Pid::new(PidGains { kp: 0.0, kd: 0.0, output_limit: 10.0, ..gains() });
        for _ in 0..30 * 60 {
            pid.update(1.0, 0.0, DT);
        }
        assert!((pid.integral_term() - 1.0).abs() < 1e-4);
        pid.reset();
        assert_eq!(pid.integral_term(), 0.0);
        assert_eq!(pid.output(), 0.0);
    }

    #[test]
    fn rate_limit_and_coasting() {
        let mut pid = Pid::new(PidGains { rate_limit_per_s: 3.0, ki: 0.0, kd: 0.0, ..gains() });
        let u = pid.update(1.0, 0.0, DT);
        assert!((u - 3.0 * DT).abs() < 1e-5, "rate-limited: {u}");
        for _ in 0..60 {
            pid.update(1.0, 0.0, DT);
        }
        assert!((pid.output() - 2.0).abs() < 1e-4);
        // Lost for a frame: the output eases off instead of jumping to zero or holding forever.
        let lost = pid.coast(DT);
        assert!(lost < 2.0 && lost > 1.5, "{lost}");
        for _ in 0..60 {
            pid.coast(DT);
        }
        assert!(pid.output().abs() < 0.01);
        // NaN measurements coast too.
        assert!(pid.update(1.0, f32::NAN, DT).is_finite());
    }
}
