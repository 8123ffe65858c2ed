//! LiPo pack model: current drawn from thrust, charge counted, voltage from state of charge.
//!
//! Motor current follows ideal momentum theory, where induced power grows as thrust^1.5
//! (Leishman, *Principles of Helicopter Aerodynamics*, ch. 2), so at constant voltage
//! `I_motors(T) = I_hover · (T / T_hover)^1.5`. `I_hover` is fixed by the paper's figure that the
//! 12000 mAh pack gives about 20 minutes of hover: `I_total_hover = capacity / endurance`.
//! Avionics (Jetson, camera, radio) draw a constant current on top.
use crate::config::BatteryConfig;
use ehc_core::messages::BatteryState;

/// The pack's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Battery {
    config: BatteryConfig,
    /// Thrust at hover, N (weight of the drone).
    hover_thrust_n: f32,
    consumed_mah: f64,
    current_a: f32,
}

impl Battery {
    /// A full pack for a drone whose hover thrust is `hover_thrust_n`.
    pub fn new(config: BatteryConfig, hover_thrust_n: f32) -> Self {
        Self { config, hover_thrust_n, consumed_mah: 0.0, current_a: 0.0 }
    }

    /// Total current at hover, A (capacity / hover endurance).
    pub fn hover_current_a(&self) -> f32 {
        self.config.capacity_mah / 1000.0 / (self.config.hover_endurance_min / 60.0)
    }

    /// Current drawn when the motors produce `thrust_n` (0 when disarmed), A.
    pub fn current_for_thrust(&self, thrust_n: f32, armed: bool) -> f32 {
        let motors_hover = (self.hover_current_a() - self.config.avionics_current_a).max(0.0);
        let motors =
            if armed { motors_hover * (thrust_n.max(0.0) / self.hover_thrust_n).powf(1.5) } else { 0.0 };
        motors + self.config.avionics_current_a
    }

    /// Draw the current for `thrust_n` for `dt_s` seconds.
    pub fn step(&mut self, thrust_n: f32, armed: bool, dt_s: f64) {
        self.current_a = self.current_for_thrust(thrust_n, armed);
        self.consumed_mah += f64::from(self.current_a) * dt_s / 3.6;
        self.consumed_mah = self.consumed_mah.min(f64::from(self.config.capacity_mah));
    }

    /// Lose `share` of the capacity at once (a failed cell).
    pub fn lose_charge(&mut self, share: f32) {
        let lost = f64::from(share.clamp(0.0, 1.0)) * f64::from(self.config.capacity_mah);
        self.consumed_mah = (self.consumed_mah + lost).min(f64::from(self.config.capacity_mah));
    }

    /// Charge left, 0..1.
    pub fn remaining(&self) -> f32 {
        (1.0 - self.consumed_mah / f64::from(self.config.capacity_mah)).clamp(0.0, 1.0) as f32
    }

    /// Whether the pack is exhausted (the motors stop).
    pub fn is_empty(&self) -> bool {
        self.remaining() <= 0.0
    }

    /// Terminal voltage: linear in state of charge between the cell limits, less the I·R sag.
    pub fn voltage_v(&self) -> f32 {
        let c = &self.config;
        let open = c.cell_empty_v + (c.cell_full_v - c.cell_empty_v) * self.remaining();
        c.cells as f32 * open - self.current_a * c.internal_resistance_ohm
    }

    /// The state as a flight controller would report it.
    pub fn state(&self) -> BatteryState {
        BatteryState {
            voltage_v: self.voltage_v(),
            current_a: self.current_a,
            remaining: self.remaining(),
            consumed_mah: self.consumed_mah as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> BatteryConfig {
        BatteryConfig {
            capacity_mah: 12_000.0,
            cells: 6,
            cell_full_v: 4.2,
            cell_empty_v: 3.5,
            internal_resistance_ohm: 0.02,
            hover_endurance_min: 20.0,
            avionics_current_a: 2.0,
        }
    }

    #[test]
    fn hover_drains_the_pack_in_the_endurance_time() {
        let mut b = Battery::new(config(), 19.8);
        assert!((b.hover_current_a() - 36.0).abs() < 1e-4);
        let dt = 0.1;
        let mut t = 0.0;
        while !b.is_empty() {
            b.step(19.8, true, dt);
            t += dt;
        }
        assert!((t / 60.0 - 20.0).abs() < 0.05, "{t}");
    }

    #[test]
    fn more_thrust_draws_more_current_and_voltage_sags() {
        let b = Battery::new(config(), 19.8);
        assert!(b.current_for_thrust(30.0, true) > b.current_for_thrust(19.8, true));
        assert_eq!(b.current_for_thrust(30.0, false), 2.0);
        let mut b2 = b.clone();
        b2.step(19.8, true, 600.0);
        assert!(b2.voltage_v() < b.voltage_v());
        assert!((b2.remaining() - 0.5).abs() < 1e-3);
    }
}
