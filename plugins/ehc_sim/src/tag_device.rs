//! The collar's firmware as the simulator runs it: asleep until the beacon is heard, awake and
//! reporting while it is, asleep again after a silence.
//!
//! **Beacon**: received power by the log-distance path-loss model with log-normal shadowing
//! (Rappaport, *Wireless Communications*, §4.9): `RSSI = P_tx − PL(1 m) − 10·n·log10(d) + X_σ`.
//! The collar wakes when a listen hears `RSSI ≥ wake_threshold_dbm`; the defaults put the median
//! wake range at the protected perimeter (500 m). Asleep, it listens once per `listen_period_s`;
//! awake, it checks each beacon (`beacon_interval_s`) and sleeps after `sleep_after_silence_s`
//! without one.
use bevy::math::Vec3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Deserialize;

use ehc_core::config::{Validate, Validator};

use crate::gps_receiver::{GpsReceiver, GpsReceiverConfig};
use crate::tag_power::{DutyCycle, TagPowerConfig};

/// Which elephants wear a collar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Collared {
    /// One collar per family, on the matriarch (the usual practice).
    Matriarchs,
    /// Every elephant.
    All,
    /// None.
    None,
}

/// `[sim.tags.beacon]`: the ground base's beacon as a collar receives it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconConfig {
    /// Beacon transmit power, dBm.
    pub tx_power_dbm: f32,
    /// Path loss at 1 m, dB.
    pub loss_at_1m_db: f32,
    /// Path-loss exponent.
    pub path_loss_exponent: f32,
    /// Shadowing standard deviation, dB.
    pub shadowing_std_db: f32,
    /// A listen that hears at least this wakes the collar, dBm.
    pub wake_threshold_dbm: f32,
}

/// `[sim.tags]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagsConfig {
    /// Who wears a collar.
    pub collared: Collared,
    /// The matriarchs' collars are dead from the start (flat bank, broken strap): they never
    /// report, whoever else is collared.
    #[serde(default)]
    pub matriarch_collars_dead: bool,
    /// Reports per second while awake, Hz.
    pub report_rate_hz: f32,
    /// Asleep: one beacon listen per this period, seconds.
    pub listen_period_s: f32,
    /// Age of the collars' last GPS fix when the run starts, seconds (within the hot-start
    /// window, their first wake is a hot start; beyond it, cold).
    pub last_fix_age_at_start_s: f32,
    /// Awake: the beacon is checked at this interval, seconds.
    pub beacon_interval_s: f32,
    /// Back to sleep after this long without hearing the beacon, seconds.
    pub sleep_after_silence_s: f32,
    /// The beacon.
    pub beacon: BeaconConfig,
    /// The collar's GPS receiver.
    pub gps: GpsReceiverConfig,
    /// The power budget.
    pub power: TagPowerConfig,
}

impl TagsConfig {
    /// The duty cycle the budget describes.
    pub fn duty_cycle(&self) -> DutyCycle {
        DutyCycle {
            report_rate_hz: self.report_rate_hz,
            listen_period_s: self.listen_period_s,
            wake_fix_s: self.gps.hot_start_s,
        }
    }

    /// Median beacon range (no shadowing), metres.
    pub fn median_wake_range_m(&self) -> f32 {
        let b = &self.beacon;
        10f32.powf((b.tx_power_dbm - b.loss_at_1m_db - b.wake_threshold_dbm) / (10.0 * b.path_loss_exponent))
    }
}

impl Validate for TagsConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("report_rate_hz", self.report_rate_hz.into(), 0.001, 50.0);
        v.range("listen_period_s", self.listen_period_s.into(), 0.01, 3600.0);
        v.range("beacon_interval_s", self.beacon_interval_s.into(), 0.01, 3600.0);
        v.range("last_fix_age_at_start_s", self.last_fix_age_at_start_s.into(), 0.0, 1e9);
        v.range("sleep_after_silence_s", self.sleep_after_silence_s.into(), 0.1, 86_400.0);
        v.range("beacon.tx_power_dbm", self.beacon.tx_power_dbm.into(), -30.0, 40.0);
        v.range("beacon.loss_at_1m_db", self.beacon.loss_at_1m_db.into(), 0.0, 100.0);
        v.range("beacon.path_loss_exponent", self.beacon.path_loss_exponent.into(), 1.5, 6.0);
        v.range("beacon.shadowing_std_db", self.beacon.shadowing_std_db.into(), 0.0, 20.0);
        v.range("beacon.wake_threshold_dbm", self.beacon.wake_threshold_dbm.into(), -140.0, 0.0);
        v.section("gps", &self.gps);
        v.section("power", &self.power);
    }
}

/// What a collar sends in one report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagFixReport {
    /// Sequence number.
    pub sequence: u32,
    /// Measured position (None: no fix yet), ENU metres.
    pub position_m: Option<Vec3>,
    /// Time of the fix, seconds since the run began.
    pub time_s: f64,
    /// HDOP.
    pub hdop: f32,
    /// Satellites.
    pub satellites: u8,
    /// Bank voltage as the collar measures it, mV.
    pub battery_mv: u16,
    /// The latest beacon check heard the ground base (the report's wake state).
    pub hears_beacon: bool,
}

/// One collar.
#[derive(Debug, Clone)]
pub struct TagDevice {
    awake: bool,
    next_listen_s: f64,
    last_beacon_s: f64,
    next_beacon_check_s: f64,
    next_report_s: f64,
    sequence: u32,
    gps: GpsReceiver,
    used_mah: f64,
    /// Wake-ups so far.
    pub wakes: u32,
}

impl TagDevice {
    /// An asleep collar whose first listen is at `first_listen_s` (collars are not in phase).
    pub fn new(config: &TagsConfig, first_listen_s: f64) -> Self {
        Self {
            awake: false,
            next_listen_s: first_listen_s,
            last_beacon_s: f64::NEG_INFINITY,
            next_beacon_check_s: 0.0,
            next_report_s: 0.0,
            sequence: 0,
            gps: GpsReceiver::new(config.gps.clone())
                .with_last_fix_at(-f64::from(config.last_fix_age_at_start_s)),
            used_mah: 0.0,
            wakes: 0,
        }
    }

    /// Whether it is awake.
    pub fn is_awake(&self) -> bool {
        self.awake
    }

    /// Beacon power received at `distance_m` with one shadowing draw, dBm.
    pub fn beacon_rssi_dbm(config: &BeaconConfig, distance_m: f32, rng: &mut ChaCha8Rng) -> f32 {
        let shadow: f32 = rng.sample(StandardNormal);
        config.tx_power_dbm
            - config.loss_at_1m_db
            - 10.0 * config.path_loss_exponent * distance_m.max(1.0).log10()
            + config.shadowing_std_db * shadow
    }

    /// Advance to `now_s` (one control step of `dt_s`) with the collar at `true_position_m`,
    /// `beacon_distance_m` from the ground base. Returns a report when one is due.
    pub fn step(
        &mut self,
        config: &TagsConfig,
        now_s: f64,
        dt_s: f64,
        true_position_m: Vec3,
        beacon_distance_m: f32,
        rng: &mut ChaCha8Rng,
    ) -> Option<TagFixReport> {
        let duty = config.duty_cycle();
        let current_ma =
            if self.awake { config.power.awake_ma(&duty) } else { config.power.asleep_ma(&duty) };
        self.used_mah += f64::from(current_ma) * dt_s / 3600.0;

        if !self.awake {
            if now_s < self.next_listen_s {
                return None;
            }
            self.next_listen_s += f64::from(config.listen_period_s);
            if Self::beacon_rssi_dbm(&config.beacon, beacon_distance_m, rng)
                < config.beacon.wake_threshold_dbm
            {
                return None;
            }
            self.awake = true;
            self.wakes += 1;
            self.last_beacon_s = now_s;
            self.next_beacon_check_s = now_s + f64::from(config.beacon_interval_s);
            self.next_report_s = now_s;
            self.gps.power_on(now_s);
        }
        while now_s >= self.next_beacon_check_s {
            self.next_beacon_check_s += f64::from(config.beacon_interval_s);
            if Self::beacon_rssi_dbm(&config.beacon, beacon_distance_m, rng)
                >= config.beacon.wake_threshold_dbm
            {
                self.last_beacon_s = now_s;
            }
        }
        if now_s - self.last_beacon_s > f64::from(config.sleep_after_silence_s) {
            self.awake = false;
            self.gps.power_off();
            self.next_listen_s = now_s + f64::from(config.listen_period_s);
            return None;
        }
        if now_s < self.next_report_s {
            return None;
        }
        self.next_report_s += 1.0 / f64::from(config.report_rate_hz);
        self.sequence += 1;
        Some(TagFixReport {
            sequence: self.sequence,
            position_m: self.gps.measure(true_position_m, now_s, rng),
            time_s: now_s,
            hdop: self.gps.hdop(),
            satellites: self.gps.satellites(),
            battery_mv: self.battery_mv(&config.power),
            hears_beacon: now_s - self.last_beacon_s <= f64::from(config.beacon_interval_s),
        })
    }

    /// Bank voltage: one Li-ion cell behind a 5 V boost, measured at the cell (4.2 V full,
    /// 3.3 V empty), linear in charge.
    pub fn battery_mv(&self, power: &TagPowerConfig) -> u16 {
        let left = (1.0 - self.used_mah / f64::from(power.bank_capacity_mah)).clamp(0.0, 1.0);
        (3300.0 + 900.0 * left) as u16
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    pub(crate) fn config() -> TagsConfig {
        TagsConfig {
            collared: Collared::Matriarchs,
            matriarch_collars_dead: false,
            report_rate_hz: 1.0,
            listen_period_s: 5.0,
            last_fix_age_at_start_s: 1e6,
            beacon_interval_s: 1.0,
            sleep_after_silence_s: 60.0,
            beacon: BeaconConfig {
                tx_power_dbm: 20.0,
                loss_at_1m_db: 40.0,
                path_loss_exponent: 2.8,
                shadowing_std_db: 4.0,
                wake_threshold_dbm: -95.6,
            },
            gps: crate::gps_receiver::tests::config(),
            power: crate::tag_power::tests::config(),
        }
    }

    #[test]
    fn median_range_is_the_perimeter() {
        assert!((config().median_wake_range_m() - 500.0).abs() < 10.0, "{}", config().median_wake_range_m());
    }

    #[test]
    fn wakes_near_sleeps_far_reports_at_rate() {
        let c = config();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut tag = TagDevice::new(&c, 0.0);
        let dt = 1.0 / 30.0;
        let mut t = 0.0;
        let mut reports = Vec::new();
        // Far away: never wakes.
        while t < 300.0 {
            assert!(tag.step(&c, t, dt, Vec3::ZERO, 2000.0, &mut rng).is_none());
            t += dt;
        }
        assert!(!tag.is_awake());
        // Close: wakes within a few listen periods, reports at 1 Hz (first fix after cold start).
        while t < 400.0 {
            if let Some(r) = tag.step(&c, t, dt, Vec3::new(5.0, 6.0, 0.0), 200.0, &mut rng) {
                reports.push(r);
            }
            t += dt;
        }
        assert!(tag.is_awake());
        assert!(reports.len() >= 85 && reports.len() <= 101, "{}", reports.len());
        assert!(reports.windows(2).all(|w| w[1].sequence == w[0].sequence + 1));
        assert!(reports.iter().all(|r| r.position_m.is_none()), "cold start: no fix within 100 s");
        // Far again: sleeps after the silence timeout.
        let left_at = t;
        while tag.is_awake() {
            tag.step(&c, t, dt, Vec3::ZERO, 3000.0, &mut rng);
            t += dt;
            assert!(t < left_at + 70.0);
        }
        assert!(t - left_at >= 59.0);
    }
}
