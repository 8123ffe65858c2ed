//! `ehc cost`: what the system costs a year, and what simulated operations cost per intrusion.
//!
//! **Annual cost.** Every hardware item costs `unit_price / service_life_years` a year, times the
//! fleet's count of the kit it belongs to (`drones` drone kits, `collars` collar kits); yearly
//! expenses (collaring) add as they are. The saving is `1 − annual / alternative_annual` against
//! human-piloted drones. With the paper's table (`configs/cost.toml`) this is US$3,484.5 for three
//! drones, US$695 for ten collars, US$500 of anaesthesia: US$4,679.5 a year against US$15,000
//! (Hahn et al. 2017), 68.8% saved.
//!
//! **Operations.** From a campaign's per-run records: each run is one guarded night with one
//! intrusion. A night costs its share of the annual cost (`annual / nights_per_year`) plus the
//! wear it caused — the pack's charge used as a share of its cycle life
//! (`charge_used · pack_price / pack_cycle_life`) and the flight time as a share of the motors'
//! and propellers' life. The cost per expelled intrusion is all nights' cost over the intrusions
//! expelled; it is undefined (reported as such) when none was.
//!
//! Invariants: every price, count, life and rate is finite and positive (checked when the file
//! loads, errors name the file and key); totals are sums of the items as listed, in order.
use std::path::Path;

use anyhow::Context;
use ehc_core::config::{Validate, Validator, load_layered};
use serde::{Deserialize, Serialize};

/// One hardware item of a kit.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KitItem {
    /// What it is.
    pub item: String,
    /// Price of one, in the file's currency.
    pub unit_price: f64,
    /// Years before it is replaced.
    pub service_life_years: f64,
}

/// A yearly expense that is not hardware.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YearlyItem {
    /// What it is.
    pub item: String,
    /// Price per year.
    pub price: f64,
}

/// `[cost.wear]`: what flying wears out.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WearConfig {
    /// Price of one battery pack.
    pub pack_price: f64,
    /// Full charge cycles a pack lasts.
    pub pack_cycle_life: f64,
    /// Price of a drone's motors and propellers.
    pub motors_and_propellers_price: f64,
    /// Flight hours before motors and propellers are replaced.
    pub motors_and_propellers_life_h: f64,
}

/// `[cost]` (see `configs/cost.toml` for the sources).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostConfig {
    /// Currency of every price.
    pub currency: String,
    /// Drone kits in the fleet.
    pub drones: u32,
    /// Collars in use.
    pub collars: u32,
    /// Annual cost of the alternative (human-piloted drones).
    pub alternative_annual: f64,
    /// Nights a year the farm is guarded.
    pub nights_per_year: u32,
    /// One drone kit.
    pub drone_kit: Vec<KitItem>,
    /// One collar.
    pub collar_kit: Vec<KitItem>,
    /// Yearly expenses.
    pub yearly: Vec<YearlyItem>,
    /// Wear from flying.
    pub wear: WearConfig,
}

/// The file `configs/cost.toml` holds: one `[cost]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostFile {
    /// `[cost]`.
    pub cost: CostConfig,
}

impl Validate for CostFile {
    fn validate(&self, v: &mut Validator) {
        let c = &self.cost;
        v.above("cost.alternative_annual", c.alternative_annual, 0.0);
        v.above("cost.drones", c.drones.into(), 0.0);
        v.above("cost.nights_per_year", c.nights_per_year.into(), 0.0);
        for (kit, items) in [("drone_kit", &c.drone_kit), ("collar_kit", &c.collar_kit)] {
            for (i, it) in items.iter().enumerate() {
                v.range(&format!("cost.{kit}[{i}].unit_price"), it.unit_price, 0.0, 1e9);
                v.range(&format!("cost.{kit}[{i}].service_life_years"), it.service_life_years, 0.01, 100.0);
            }
        }
        for (i, it) in c.yearly.iter().enumerate() {
            v.range(&format!("cost.yearly[{i}].price"), it.price, 0.0, 1e9);
        }
        v.range("cost.wear.pack_price", c.wear.pack_price, 0.0, 1e9);
        v.range("cost.wear.pack_cycle_life", c.wear.pack_cycle_life, 1.0, 1e6);
        v.range("cost.wear.motors_and_propellers_price", c.wear.motors_and_propellers_price, 0.0, 1e9);
        v.range("cost.wear.motors_and_propellers_life_h", c.wear.motors_and_propellers_life_h, 0.1, 1e6);
    }
}

/// Loads `base` (normally `configs/cost.toml`) overlaid by `overlay`.
pub fn load(base: &Path, overlay: Option<&Path>) -> anyhow::Result<CostConfig> {
    Ok(load_layered::<CostFile>(base, overlay)?.cost)
}

/// One line of the annual table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnnualLine {
    /// Kit or group ("drone", "collar", "yearly").
    pub group: &'static str,
    /// What it is.
    pub item: String,
    /// Cost of one per year.
    pub per_unit_annual: f64,
    /// How many the fleet has.
    pub count: u32,
    /// `per_unit_annual · count`.
    pub annual: f64,
}

/// The annual cost of the system, item by item.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnnualCost {
    /// Every item.
    pub lines: Vec<AnnualLine>,
    /// All drone kits, per year.
    pub drones_annual: f64,
    /// All collars, per year.
    pub collars_annual: f64,
    /// Yearly expenses.
    pub yearly_annual: f64,
    /// Everything, per year.
    pub total_annual: f64,
    /// The alternative's annual cost.
    pub alternative_annual: f64,
    /// `1 − total / alternative`.
    pub saving_share: f64,
}

/// The annual cost of `c` (see the module docs).
pub fn annual_cost(c: &CostConfig) -> AnnualCost {
    let mut lines = Vec::new();
    let mut kit = |group: &'static str, items: &[KitItem], count: u32| -> f64 {
        let mut sum = 0.0;
        for it in items {
            let per_unit_annual = it.unit_price / it.service_life_years;
            let annual = per_unit_annual * f64::from(count);
            sum += annual;
            lines.push(AnnualLine { group, item: it.item.clone(), per_unit_annual, count, annual });
        }
        sum
    };
    let drones_annual = kit("drone", &c.drone_kit, c.drones);
    let collars_annual = kit("collar", &c.collar_kit, c.collars);
    let mut yearly_annual = 0.0;
    for it in &c.yearly {
        yearly_annual += it.price;
        lines.push(AnnualLine {
            group: "yearly",
            item: it.item.clone(),
            per_unit_annual: it.price,
            count: 1,
            annual: it.price,
        });
    }
    let total_annual = drones_annual + collars_annual + yearly_annual;
    AnnualCost {
        lines,
        drones_annual,
        collars_annual,
        yearly_annual,
        total_annual,
        alternative_annual: c.alternative_annual,
        saving_share: 1.0 - total_annual / c.alternative_annual,
    }
}

/// What a set of simulated nights did, from a campaign's per-run records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Operations {
    /// Nights simulated (one per run).
    pub nights: usize,
    /// Intrusions in them.
    pub intrusions: usize,
    /// Intrusions expelled.
    pub expelled: usize,
    /// Hours in the air, all nights.
    pub flight_hours: f64,
    /// Full packs' worth of charge used, all nights.
    pub pack_cycles: f64,
}

/// What operations cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OperationsCost {
    /// The annual cost's share of the nights simulated.
    pub fixed: f64,
    /// Battery wear.
    pub battery_wear: f64,
    /// Motor and propeller wear.
    pub motor_wear: f64,
    /// Everything per night.
    pub per_night: f64,
    /// Everything per expelled intrusion; `None` when none was expelled.
    pub per_expelled_intrusion: Option<f64>,
}

/// The cost of `ops` under `c` (see the module docs).
pub fn operations_cost(c: &CostConfig, annual: &AnnualCost, ops: &Operations) -> OperationsCost {
    let fixed = annual.total_annual / f64::from(c.nights_per_year) * ops.nights as f64;
    let battery_wear = ops.pack_cycles * c.wear.pack_price / c.wear.pack_cycle_life;
    let motor_wear =
        ops.flight_hours * c.wear.motors_and_propellers_price / c.wear.motors_and_propellers_life_h;
    let total = fixed + battery_wear + motor_wear;
    OperationsCost {
        fixed,
        battery_wear,
        motor_wear,
        per_night: if ops.nights > 0 { total / ops.nights as f64 } else { 0.0 },
        per_expelled_intrusion: (ops.expelled > 0).then(|| total / ops.expelled as f64),
    }
}

/// One run of a campaign as `ehc cost` reads it from `summary.json`'s `per_run`.
#[derive(Debug, Deserialize)]
struct RunRecord {
    expelled: bool,
    airborne_s: f64,
    charge_used: f64,
}

#[derive(Debug, Deserialize)]
struct SummaryRecords {
    per_run: Vec<RunRecord>,
}

/// The operations of the campaign in `dir` (its `summary.json`; each run one night, one intrusion).
pub fn operations_from_campaign(dir: &Path) -> anyhow::Result<Operations> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let records: SummaryRecords = serde_json::from_str(&text).with_context(|| {
        format!("{}: not a campaign summary with per-run airborne_s and charge_used", path.display())
    })?;
    let mut ops = Operations { nights: 0, intrusions: 0, expelled: 0, flight_hours: 0.0, pack_cycles: 0.0 };
    for (i, r) in records.per_run.iter().enumerate() {
        anyhow::ensure!(
            r.airborne_s.is_finite()
                && r.airborne_s >= 0.0
                && r.charge_used.is_finite()
                && r.charge_used >= 0.0,
            "{}: per_run[{i}] has airborne_s {} and charge_used {}: both must be finite and ≥ 0",
            path.display(),
            r.airborne_s,
            r.charge_used
        );
        ops.nights += 1;
        ops.intrusions += 1;
        ops.expelled += usize::from(r.expelled);
        ops.flight_hours += r.airborne_s / 3600.0;
        ops.pack_cycles += r.charge_used;
    }
    Ok(ops)
}

/// The printed table.
pub fn format_annual(c: &CostConfig, a: &AnnualCost) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let cur = &c.currency;
    let _ =
        writeln!(s, "{:<8} {:<36} {:>12} {:>6} {:>12}", "group", "item", "per unit/yr", "count", "per year");
    for l in &a.lines {
        let _ = writeln!(
            s,
            "{:<8} {:<36} {:>12.2} {:>6} {:>12.2}",
            l.group, l.item, l.per_unit_annual, l.count, l.annual
        );
    }
    let _ = writeln!(s, "drones ({} kits): {cur} {:.1} a year", c.drones, a.drones_annual);
    let _ = writeln!(s, "collars ({}): {cur} {:.1} a year", c.collars, a.collars_annual);
    let _ = writeln!(s, "yearly expenses: {cur} {:.1} a year", a.yearly_annual);
    let _ = writeln!(s, "total: {cur} {:.1} a year", a.total_annual);
    let _ = writeln!(
        s,
        "against {cur} {:.1} a year for human-piloted drones: {:.1}% saved",
        a.alternative_annual,
        100.0 * a.saving_share
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> CostConfig {
        load(&crate::config::default_cost_path(), None).unwrap()
    }

    #[test]
    fn the_papers_table_is_reproduced() {
        let c = paper();
        let a = annual_cost(&c);
        assert!((a.drones_annual - 3484.5).abs() < 1e-9, "{}", a.drones_annual);
        assert!((a.collars_annual - 695.0).abs() < 1e-9, "{}", a.collars_annual);
        assert!((a.yearly_annual - 500.0).abs() < 1e-9);
        assert!((a.total_annual - 4679.5).abs() < 1e-9, "{}", a.total_annual);
        assert!((100.0 * a.saving_share - 68.80).abs() < 0.005, "{}", a.saving_share);
        let text = format_annual(&c, &a);
        assert!(text.contains("total: USD 4679.5 a year"), "{text}");
        assert!(text.contains("68.8% saved"), "{text}");
    }

    #[test]
    fn a_longer_service_life_lowers_the_annual_cost_in_proportion() {
        let mut c = paper();
        c.drone_kit[1].service_life_years = 2.0; // flight controller 419 → 209.5 a year
        let a = annual_cost(&c);
        assert!((a.drones_annual - (3484.5 - 3.0 * 209.5)).abs() < 1e-9);
    }

    #[test]
    fn operations_cost_adds_the_nights_share_and_the_wear() {
        let c = paper();
        let a = annual_cost(&c);
        let ops = Operations {
            nights: 365,
            intrusions: 365,
            expelled: 365,
            flight_hours: 100.0,
            pack_cycles: 300.0,
        };
        let o = operations_cost(&c, &a, &ops);
        assert!((o.fixed - 4679.5).abs() < 1e-9);
        assert!((o.battery_wear - 83.0).abs() < 1e-9);
        assert!((o.motor_wear - 240.0).abs() < 1e-9);
        assert!((o.per_expelled_intrusion.unwrap() - (4679.5 + 83.0 + 240.0) / 365.0).abs() < 1e-9);
        let none = Operations { expelled: 0, ..ops };
        assert_eq!(operations_cost(&c, &a, &none).per_expelled_intrusion, None);
    }

    #[test]
    fn a_bad_price_names_the_file_and_key() {
        let dir = std::env::temp_dir().join(format!("ehc-cost-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let overlay = dir.join("bad.toml");
        std::fs::write(&overlay, "[cost.wear]\npack_cycle_life = 0.0\n").unwrap();
        let err = format!("{:#}", load(&crate::config::default_cost_path(), Some(&overlay)).unwrap_err());
        assert!(err.contains("bad.toml") && err.contains("cost.wear.pack_cycle_life"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
