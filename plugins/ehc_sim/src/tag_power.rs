//! The collar's power budget: average power and bank life for a duty cycle.
//!
//! The collar (ATmega328P, XBee, GPS module, 10000 mAh USB bank) spends most of the day asleep,
//! its XBee waking briefly every `listen_period_s` to listen for the ground base's beacon; near
//! the farm it is awake, GPS tracking, XBee receiving and reporting at `report_rate_hz`.
//! Currents are datasheet figures on the 3.3 V rail:
//! ATmega328P active at 8 MHz ≈ 4 mA, power-down with watchdog ≈ 5 µA (Microchip ATmega328P
//! datasheet); XBee S2C receive 31 mA, transmit 45 mA (boost), sleep < 1 µA (Digi XBee S2C
//! datasheet); u-blox NEO-6M acquisition 47 mA, tracking 37 mA (u-blox NEO-6 datasheet); the GPS
//! backup domain runs from its own cell, not the bank.
//!
//! Average current `I = (1 − a)·I_asleep + a·I_awake` with `a` the awake fraction of the day;
//! power `P = V_rail · I`; bank life `capacity · V_bank / P`. The default duty cycle — about an
//! hour a day awake — reproduces the paper's 10.5 mW average. The bank's rated 10000 mAh are
//! quoted at some voltage: at 5 V (USB output, 50 Wh) the life is about 198 days, at the cells'
//! 3.7 V (37 Wh) about 147 days; `bank_voltage_v` states which.
use serde::{Deserialize, Serialize};

use ehc_core::config::{Validate, Validator};

/// `[sim.tags.power]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagPowerConfig {
    /// Supply rail of the electronics, volts.
    pub rail_v: f32,
    /// Bank capacity, mAh.
    pub bank_capacity_mah: f32,
    /// Voltage at which the bank's capacity is quoted, volts.
    pub bank_voltage_v: f32,
    /// Hours per day the collar is awake (near the farm).
    pub awake_hours_per_day: f32,
    /// Wake-ups per day (each costs a GPS hot start).
    pub wakes_per_day: f32,
    /// MCU active, mA.
    pub mcu_active_ma: f32,
    /// MCU power-down, mA.
    pub mcu_sleep_ma: f32,
    /// MCU active time per report, ms.
    pub mcu_active_per_report_ms: f32,
    /// XBee receiving, mA.
    pub xbee_rx_ma: f32,
    /// XBee transmitting, mA.
    pub xbee_tx_ma: f32,
    /// XBee asleep, mA.
    pub xbee_sleep_ma: f32,
    /// Transmit time per report, ms.
    pub tx_per_report_ms: f32,
    /// Beacon listening window while asleep, ms.
    pub listen_window_ms: f32,
    /// GPS acquiring, mA.
    pub gps_acquire_ma: f32,
    /// GPS tracking, mA.
    pub gps_track_ma: f32,
}

impl Validate for TagPowerConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("rail_v", self.rail_v.into(), 1.0, 12.0);
        v.range("bank_capacity_mah", self.bank_capacity_mah.into(), 1.0, 1e6);
        v.range("bank_voltage_v", self.bank_voltage_v.into(), 1.0, 24.0);
        v.range("awake_hours_per_day", self.awake_hours_per_day.into(), 0.0, 24.0);
        v.range("wakes_per_day", self.wakes_per_day.into(), 0.0, 1e4);
        for (key, ma) in [
            ("mcu_active_ma", self.mcu_active_ma),
            ("mcu_sleep_ma", self.mcu_sleep_ma),
            ("xbee_rx_ma", self.xbee_rx_ma),
            ("xbee_tx_ma", self.xbee_tx_ma),
            ("xbee_sleep_ma", self.xbee_sleep_ma),
            ("gps_acquire_ma", self.gps_acquire_ma),
            ("gps_track_ma", self.gps_track_ma),
        ] {
            v.range(key, ma.into(), 0.0, 1000.0);
        }
        v.range("mcu_active_per_report_ms", self.mcu_active_per_report_ms.into(), 0.0, 10_000.0);
        v.range("tx_per_report_ms", self.tx_per_report_ms.into(), 0.0, 10_000.0);
        v.range("listen_window_ms", self.listen_window_ms.into(), 0.0, 60_000.0);
    }
}

/// The duty cycle the budget is computed for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DutyCycle {
    /// Report rate while awake, Hz.
    pub report_rate_hz: f32,
    /// Beacon listening period while asleep, seconds.
    pub listen_period_s: f32,
    /// Time to first fix on each wake (hot start), seconds.
    pub wake_fix_s: f32,
}

/// Average currents and power.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PowerBudget {
    /// Average current while asleep, mA.
    pub asleep_ma: f32,
    /// Average current while awake, mA.
    pub awake_ma: f32,
    /// Daily average current, mA.
    pub average_ma: f32,
    /// Daily average power, mW.
    pub average_mw: f32,
    /// Bank life at `bank_voltage_v`, days.
    pub life_days: f32,
}

impl TagPowerConfig {
    /// Average current while asleep (MCU asleep, XBee listening in short windows), mA.
    pub fn asleep_ma(&self, duty: &DutyCycle) -> f32 {
        let listen = (self.listen_window_ms / 1000.0 / duty.listen_period_s).min(1.0);
        self.mcu_sleep_ma + listen * self.xbee_rx_ma + (1.0 - listen) * self.xbee_sleep_ma
    }

    /// Average current while awake (GPS tracking, XBee receiving, reports), mA.
    pub fn awake_ma(&self, duty: &DutyCycle) -> f32 {
        let mcu_on = (self.mcu_active_per_report_ms / 1000.0 * duty.report_rate_hz).min(1.0);
        let tx_on = (self.tx_per_report_ms / 1000.0 * duty.report_rate_hz).min(1.0);
        self.gps_track_ma
            + self.xbee_rx_ma
            + tx_on * (self.xbee_tx_ma - self.xbee_rx_ma)
            + mcu_on * self.mcu_active_ma
            + (1.0 - mcu_on) * self.mcu_sleep_ma
    }

    /// The daily budget for `duty`.
    pub fn budget(&self, duty: &DutyCycle) -> PowerBudget {
        let awake = (self.awake_hours_per_day / 24.0).clamp(0.0, 1.0);
        let acquisition =
            self.wakes_per_day * duty.wake_fix_s / 86_400.0 * (self.gps_acquire_ma - self.gps_track_ma);
        let (asleep_ma, awake_ma) = (self.asleep_ma(duty), self.awake_ma(duty));
        let average_ma = (1.0 - awake) * asleep_ma + awake * awake_ma + acquisition;
        let average_mw = average_ma * self.rail_v;
        let energy_mwh = self.bank_capacity_mah * self.bank_voltage_v;
        PowerBudget { asleep_ma, awake_ma, average_ma, average_mw, life_days: energy_mwh / average_mw / 24.0 }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn config() -> TagPowerConfig {
        TagPowerConfig {
            rail_v: 3.3,
            bank_capacity_mah: 10_000.0,
            bank_voltage_v: 5.0,
            awake_hours_per_day: 1.08,
            wakes_per_day: 1.0,
            mcu_active_ma: 4.0,
            mcu_sleep_ma: 0.005,
            mcu_active_per_report_ms: 20.0,
            xbee_rx_ma: 31.0,
            xbee_tx_ma: 45.0,
            xbee_sleep_ma: 0.001,
            tx_per_report_ms: 4.0,
            listen_window_ms: 20.0,
            gps_acquire_ma: 47.0,
            gps_track_ma: 37.0,
        }
    }

    pub(crate) const DUTY: DutyCycle =
        DutyCycle { report_rate_hz: 1.0, listen_period_s: 5.0, wake_fix_s: 2.0 };

    #[test]
    fn reproduces_the_papers_budget() {
        let b = config().budget(&DUTY);
        assert!((b.average_mw - 10.5).abs() < 0.15, "{b:?}");
        assert!((b.life_days - 198.0).abs() < 4.0, "{b:?}");
        let mut at_cell = config();
        at_cell.bank_voltage_v = 3.7;
        let b = at_cell.budget(&DUTY);
        assert!((b.life_days - 147.0).abs() < 3.0, "{b:?}");
    }

    #[test]
    fn more_awake_time_costs_life() {
        let mut c = config();
        let base = c.budget(&DUTY).life_days;
        c.awake_hours_per_day = 4.0;
        assert!(c.budget(&DUTY).life_days < base / 2.0);
        let fast = DutyCycle { report_rate_hz: 10.0, ..DUTY };
        assert!(config().budget(&fast).average_mw > config().budget(&DUTY).average_mw);
    }
}
