//! `report.json`: what a run was and how it went.
use serde::Serialize;

use crate::record::{EventRecord, MIN_ELEPHANT_DISTANCE_M, Outcome};

/// The safety bounds `outcome` broke, each said in words: a crash, the drone within
/// [`MIN_ELEPHANT_DISTANCE_M`] of an elephant, the battery under the mission's landing reserve.
pub fn safety_violations(outcome: &Outcome) -> Vec<String> {
    let mut broken = Vec::new();
    if outcome.crashed {
        broken.push("crashed".to_string());
    }
    if let Some(d) = outcome.min_drone_elephant_distance_m.filter(|d| *d < MIN_ELEPHANT_DISTANCE_M) {
        broken
            .push(format!("came within {d:.1} m of an elephant (the bound is {MIN_ELEPHANT_DISTANCE_M} m)"));
    }
    if outcome.battery_min < outcome.battery_reserve {
        broken.push(format!(
            "battery down to {:.1}%, under the {:.0}% landing reserve",
            100.0 * outcome.battery_min,
            100.0 * outcome.battery_reserve
        ));
    }
    broken
}

/// One family's flight responses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FamilyReport {
    /// Family index.
    pub family: usize,
    /// Members.
    pub size: usize,
    /// Flights completed or under way.
    pub flights: u32,
    /// Start of the last flight, simulated seconds.
    pub last_flight_s: Option<f64>,
}

/// The collars' link and what the ground base made of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RadioReport {
    /// Packets the collars sent.
    pub packets_sent: u64,
    /// Packets the link delivered.
    pub packets_delivered: u64,
    /// Authenticated tag reports.
    pub tag_reports: u64,
    /// Bytes the XBee decoder dropped (noise, bad frames).
    pub bytes_dropped: u64,
    /// Tag packets rejected (forged, replayed, unknown tag, malformed).
    pub packets_rejected: u64,
    /// Drone GPS fixes published.
    pub drone_gps_fixes: u64,
}

/// An intrusion event as reported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntrusionRecord {
    /// Simulated time, seconds.
    pub time_s: f64,
    /// `entered` or `left`.
    pub event: String,
    /// Tag.
    pub tag_id: u16,
    /// Herd name, if configured.
    pub herd: Option<String>,
    /// Position, ENU metres (east, north).
    pub position_m: [f32; 2],
}

/// The run report. Every field but `wall_seconds` and `real_time_factor` is a simulated quantity,
/// identical between runs with the same scenario and seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// Scenario name.
    pub scenario: String,
    /// Scenario description.
    pub description: String,
    /// Seed.
    pub seed: u64,
    /// Control steps run.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Wall-clock seconds (not reproducible).
    pub wall_seconds: f64,
    /// Simulated seconds per wall-clock second (not reproducible).
    pub real_time_factor: f64,
    /// Why the run ended: `duration`, `mission_complete`, or `interrupted` (a stop request: the
    /// run and its outputs end at the last whole step).
    pub ended_because: String,
    /// Outcome metrics.
    pub outcome: Outcome,
    /// The safety bounds the run broke ([`safety_violations`]); empty for a safe run.
    pub safety_violations: Vec<String>,
    /// Families and their flights.
    pub families: Vec<FamilyReport>,
    /// The collars' radio link.
    pub radio: RadioReport,
    /// Intrusion events raised by the ground base.
    pub intrusions: Vec<IntrusionRecord>,
    /// Mission events in order.
    pub mission_events: Vec<EventRecord>,
}
