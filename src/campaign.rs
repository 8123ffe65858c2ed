//! `ehc campaign`: many randomized intrusions of one scenario, run in parallel, summarised.
//!
//! Each run `i` takes the scenario with seed `S + i` and draws, from that seed's `campaign`
//! stream, the ranges of `[campaign]`: the herd's size, the bearing it comes from and its
//! distance from the protected area's centre (it walks in, raiding), the time of day, the wind
//! (speed, direction, gusts) and the radio's loss. Everything else is the scenario's. A run's
//! report is the same `report.json` `ehc sim` writes; `summary.json` aggregates them.
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use bevy::math::Vec2;
use ehc_core::SeededRng;
use ehc_core::config::{Validate, Validator};
use ehc_sim::config::{HerdDrive, HerdSpawn};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::EhcConfig;
use crate::record::MapHistory;
use crate::report::RunReport;
use crate::run::{RunOptions, run_scenario};

/// `[campaign]`: the ranges runs are drawn from (inclusive).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignConfig {
    /// Elephants in the herd.
    pub herd_size: [u32; 2],
    /// Bearing of the herd's start from the area's centre, degrees clockwise from north.
    pub entry_bearing_deg: [f32; 2],
    /// Distance of the herd's start from the area's centre, metres.
    pub entry_distance_m: [f32; 2],
    /// Initial scatter of the herd, metres.
    pub spread_m: [f32; 2],
    /// Start of the run after the scenario's `sim.start_unix_s`, hours (time of day).
    pub start_offset_h: [f32; 2],
    /// Steady wind speed, m/s (its direction is uniform).
    pub wind_speed_m_s: [f32; 2],
    /// Gust standard deviation, m/s.
    pub gust_std_m_s: [f32; 2],
    /// Packet loss of the collars' link at short range (`sim.radio.base_loss`).
    pub radio_base_loss: [f32; 2],
    /// Share of runs whose matriarch's collar is dead from the start: the family then wears a
    /// collar on every other member (`sim.tags.collared = "all"`), and the drone is sent to one
    /// of those, wherever it walks in the family. Lone elephants (herd size 1) keep theirs.
    #[serde(default)]
    pub collar_loss_share: f32,
}

impl Validate for CampaignConfig {
    fn validate(&self, v: &mut Validator) {
        let mut range = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
            v.range(&format!("{name}[0]"), r[0], lo, hi);
            v.range(&format!("{name}[1]"), r[1], lo, hi);
            if r[0] > r[1] {
                v.fail(name, format!("[{}, {}] is empty", r[0], r[1]));
            }
        };
        let f = |r: [f32; 2]| [f64::from(r[0]), f64::from(r[1])];
        range("herd_size", [f64::from(self.herd_size[0]), f64::from(self.herd_size[1])], 1.0, 12.0);
        range("entry_bearing_deg", f(self.entry_bearing_deg), -360.0, 720.0);
        range("entry_distance_m", f(self.entry_distance_m), 0.0, 10_000.0);
        range("spread_m", f(self.spread_m), 0.0, 200.0);
        range("start_offset_h", f(self.start_offset_h), -48.0, 48.0);
        range("wind_speed_m_s", f(self.wind_speed_m_s), 0.0, 20.0);
        range("gust_std_m_s", f(self.gust_std_m_s), 0.0, 10.0);
        range("radio_base_loss", f(self.radio_base_loss), 0.0, 0.9);
        v.range("collar_loss_share", self.collar_loss_share.into(), 0.0, 1.0);
    }
}

/// What was drawn for one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunDraw {
    /// The run's seed.
    pub seed: u64,
    /// Herd size.
    pub herd_size: u32,
    /// Entry bearing, degrees.
    pub entry_bearing_deg: f32,
    /// Start distance from the centre, metres.
    pub entry_distance_m: f32,
    /// Hours after the scenario's start time.
    pub start_offset_h: f32,
    /// Steady wind, m/s (east, north).
    pub wind_m_s: [f32; 2],
    /// Gusts, m/s.
    pub gust_std_m_s: f32,
    /// Radio base loss.
    pub radio_base_loss: f32,
    /// The matriarch's collar is dead from the start.
    pub matriarch_collar_dead: bool,
}

fn draw(rng: &mut impl Rng, r: [f32; 2]) -> f32 {
    if r[1] > r[0] { rng.random_range(r[0]..=r[1]) } else { r[0] }
}

/// The configuration of run `index` of a campaign on `base` from `seed`, and what was drawn.
pub fn randomized(base: &EhcConfig, seed: u64, index: u64) -> (EhcConfig, RunDraw) {
    let c = &base.campaign;
    let run_seed = seed.wrapping_add(index);
    let mut rng = SeededRng::new(run_seed).stream("campaign");
    let size = rng.random_range(c.herd_size[0]..=c.herd_size[1]);
    let bearing = draw(&mut rng, c.entry_bearing_deg);
    let distance = draw(&mut rng, c.entry_distance_m);
    let spread = draw(&mut rng, c.spread_m);
    let offset_h = draw(&mut rng, c.start_offset_h);
    let wind_speed = draw(&mut rng, c.wind_speed_m_s);
    let wind_dir = rng.random_range(0.0..std::f32::consts::TAU);
    let gust = draw(&mut rng, c.gust_std_m_s);
    let loss = draw(&mut rng, c.radio_base_loss);
    // A lone elephant whose only collar is dead raises no intrusion at all: nothing to herd.
    let collar_dead = c.collar_loss_share > 0.0 && rng.random::<f32>() < c.collar_loss_share && size >= 2;
    let mut cfg = base.clone();
    cfg.core.seed = run_seed;
    let centre = base.world.protected_area.centroid();
    let b = bearing.to_radians();
    let start = centre + Vec2::new(b.sin(), b.cos()) * distance;
    cfg.sim.herds = vec![HerdSpawn {
        size,
        center_m: start.to_array(),
        heading_deg: (bearing + 180.0).rem_euclid(360.0),
        drive: HerdDrive::Raid,
        spread_m: spread,
    }];
    cfg.sim.start_unix_s = (base.sim.start_unix_s as i64 + (offset_h * 3600.0) as i64).max(0) as u64;
    let wind = Vec2::from_angle(wind_dir) * wind_speed;
    cfg.sim.wind.steady_m_s = [wind.x, wind.y, 0.0];
    cfg.sim.wind.gust_std_m_s = gust;
    cfg.sim.radio.base_loss = loss;
    if collar_dead {
        cfg.sim.tags.collared = ehc_sim::tag_device::Collared::All;
        cfg.sim.tags.matriarch_collars_dead = true;
    }
    let d = RunDraw {
        seed: run_seed,
        herd_size: size,
        entry_bearing_deg: bearing,
        entry_distance_m: distance,
        start_offset_h: offset_h,
        wind_m_s: wind.to_array(),
        gust_std_m_s: gust,
        radio_base_loss: loss,
        matriarch_collar_dead: collar_dead,
    };
    (cfg, d)
}

/// One run's line in the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// What was drawn.
    pub draw: RunDraw,
    /// Expelled (truth-checked).
    pub expelled: bool,
    /// Seconds from intrusion to expulsion.
    pub time_to_expel_s: Option<f64>,
    /// Smallest drone–elephant distance, metres.
    pub min_distance_m: Option<f32>,
    /// Lowest battery charge.
    pub battery_min: f32,
    /// Crashed.
    pub crashed: bool,
    /// Failsafes triggered.
    pub failsafes: Vec<String>,
    /// Trajectory match, 0..1.
    pub trajectory_match: Option<f32>,
    /// Mean distance from the ideal stand-off point while herding, metres.
    pub mean_standoff_error_m: Option<f32>,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Why it ended.
    pub ended_because: String,
    /// An error that stopped the run, if any.
    pub error: Option<String>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignSummary {
    /// Scenario name.
    pub scenario: String,
    /// First seed.
    pub seed: u64,
    /// Runs.
    pub runs: usize,
    /// Runs expelled.
    pub expelled: usize,
    /// Share expelled.
    pub success_rate: f64,
    /// Wilson score 95% interval of the success rate.
    pub success_rate_95: [f64; 2],
    /// Median time from intrusion to expulsion over expelled runs, seconds.
    pub median_time_to_expel_s: Option<f64>,
    /// 90th percentile of it, seconds.
    pub p90_time_to_expel_s: Option<f64>,
    /// Smallest drone–elephant distance over all runs, metres.
    pub min_distance_m: Option<f32>,
    /// Lowest battery charge over all runs.
    pub battery_min: Option<f32>,
    /// Runs whose battery went below the mission's reserve.
    pub below_reserve: usize,
    /// Runs that crashed.
    pub crashes: usize,
    /// Runs that failed with an error.
    pub errors: usize,
    /// Failsafes by kind: how many runs triggered each.
    pub failsafes: std::collections::BTreeMap<String, usize>,
    /// Median trajectory match over runs that herded.
    pub median_trajectory_match: Option<f32>,
    /// Median of the runs' mean distance from the ideal stand-off point, metres.
    pub median_standoff_error_m: Option<f32>,
    /// Every run.
    pub per_run: Vec<RunSummary>,
}

/// The Wilson score interval for `k` successes in `n` trials at 95%.
pub fn wilson_95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959_964, n as f64, k as f64 / n as f64);
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// The `q`-quantile (0..1) of `values` by linear interpolation; `None` if empty.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    Some(if i + 1 < v.len() { v[i] * (1.0 - frac) + v[i + 1] * frac } else { v[i] })
}

fn summarise_run(draw: RunDraw, report: Result<&RunReport, String>) -> RunSummary {
    match report {
        Ok(r) => RunSummary {
            draw,
            expelled: r.outcome.expelled,
            time_to_expel_s: r.outcome.time_to_expel_s,
            min_distance_m: r.outcome.min_drone_elephant_distance_m,
            battery_min: r.outcome.battery_min,
            crashed: r.outcome.crashed,
            failsafes: r.outcome.failsafes.clone(),
            trajectory_match: r.outcome.trajectory_match,
            mean_standoff_error_m: r.outcome.mean_standoff_error_m,
            sim_seconds: r.sim_seconds,
            ended_because: r.ended_because.clone(),
            error: None,
        },
        Err(e) => RunSummary {
            draw,
            expelled: false,
            time_to_expel_s: None,
            min_distance_m: None,
            battery_min: 1.0,
            crashed: false,
            failsafes: Vec::new(),
            trajectory_match: None,
            mean_standoff_error_m: None,
            sim_seconds: 0.0,
            ended_because: "error".into(),
            error: Some(e),
        },
    }
}

/// Aggregate run summaries.
pub fn summarise(scenario: &str, seed: u64, reserve: f32, mut runs: Vec<RunSummary>) -> CampaignSummary {
    runs.sort_by_key(|r| r.draw.seed);
    let n = runs.len();
    let expelled = runs.iter().filter(|r| r.expelled).count();
    let times: Vec<f64> = runs.iter().filter(|r| r.expelled).filter_map(|r| r.time_to_expel_s).collect();
    let matches: Vec<f64> = runs.iter().filter_map(|r| r.trajectory_match.map(f64::from)).collect();
    let mut failsafes = std::collections::BTreeMap::new();
    for r in &runs {
        let mut kinds = r.failsafes.clone();
        kinds.dedup();
        for k in kinds {
            *failsafes.entry(k).or_insert(0) += 1;
        }
    }
    let fmin = |it: &mut dyn Iterator<Item = f32>| {
        it.fold(None, |m: Option<f32>, x| Some(m.map_or(x, |m| m.min(x))))
    };
    CampaignSummary {
        scenario: scenario.into(),
        seed,
        runs: n,
        expelled,
        success_rate: if n == 0 { 0.0 } else { expelled as f64 / n as f64 },
        success_rate_95: wilson_95(expelled, n),
        median_time_to_expel_s: quantile(&times, 0.5),
        p90_time_to_expel_s: quantile(&times, 0.9),
        min_distance_m: fmin(&mut runs.iter().filter_map(|r| r.min_distance_m)),
        battery_min: fmin(&mut runs.iter().filter(|r| r.error.is_none()).map(|r| r.battery_min)),
        below_reserve: runs.iter().filter(|r| r.error.is_none() && r.battery_min < reserve).count(),
        crashes: runs.iter().filter(|r| r.crashed).count(),
        errors: runs.iter().filter(|r| r.error.is_some()).count(),
        failsafes,
        median_trajectory_match: quantile(&matches, 0.5).map(|v| v as f32),
        median_standoff_error_m: quantile(
            &runs.iter().filter_map(|r| r.mean_standoff_error_m.map(f64::from)).collect::<Vec<_>>(),
            0.5,
        )
        .map(|v| v as f32),
        per_run: runs,
    }
}

/// How to run a campaign.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// Runs.
    pub runs: usize,
    /// First seed (run `i` uses `seed + i`).
    pub seed: u64,
    /// Parallel runs.
    pub jobs: usize,
    /// Where `summary.json` and the plots go (`None`: nowhere).
    pub out_dir: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
}

/// What a campaign produced.
pub struct CampaignOutput {
    /// The summary (also `summary.json`).
    pub summary: CampaignSummary,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Run `options.runs` randomized runs of `base` on `options.jobs` threads.
pub fn run_campaign(base: &EhcConfig, options: &CampaignOptions) -> Result<CampaignOutput> {
    if let Some(dir) = &options.out_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    }
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(RunSummary, MapHistory)>> = Mutex::new(Vec::with_capacity(options.runs));
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new(options.runs as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs, {msg} [{elapsed_precise} / ~{eta}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let expelled = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..options.jobs.clamp(1, options.runs.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= options.runs {
                        break;
                    }
                    let (cfg, draw) = randomized(base, options.seed, i as u64);
                    let output = run_scenario(&cfg, &RunOptions::default());
                    let (summary, history) = match &output {
                        Ok(o) => (summarise_run(draw, Ok(&o.report)), o.history.clone()),
                        Err(e) => (summarise_run(draw, Err(format!("{e:#}"))), MapHistory::default()),
                    };
                    if summary.expelled {
                        expelled.fetch_add(1, Ordering::Relaxed);
                    }
                    results.lock().unwrap_or_else(|p| p.into_inner()).push((summary, history));
                    if let Some(bar) = &bar {
                        bar.inc(1);
                        bar.set_message(format!("{} expelled", expelled.load(Ordering::Relaxed)));
                    }
                }
            });
        }
    });
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|(r, _)| r.draw.seed);
    let histories: Vec<MapHistory> = results.iter().map(|(_, h)| h.clone()).collect();
    let runs: Vec<RunSummary> = results.into_iter().map(|(r, _)| r).collect();
    let summary = summarise(&base.scenario.name, options.seed, base.mission.failsafe.battery_reserve, runs);
    let mut files = Vec::new();
    if let Some(dir) = &options.out_dir {
        files = write_outputs(dir, base, &summary, &histories)?;
    }
    Ok(CampaignOutput { summary, files })
}

fn write_outputs(
    dir: &Path,
    base: &EhcConfig,
    summary: &CampaignSummary,
    histories: &[MapHistory],
) -> Result<Vec<PathBuf>> {
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(summary).context("serialising the summary")?;
    std::fs::write(&path, json + "\n").with_context(|| format!("writing {}", path.display()))?;
    let mut files = vec![path];
    let times: Vec<f64> = summary.per_run.iter().filter_map(|r| r.time_to_expel_s).collect();
    let distances: Vec<f64> =
        summary.per_run.iter().filter_map(|r| r.min_distance_m.map(f64::from)).collect();
    let matches: Vec<f64> =
        summary.per_run.iter().filter_map(|r| r.trajectory_match.map(|m| f64::from(m) * 100.0)).collect();
    for (name, title, values) in [
        ("time_to_expel.png", "time from intrusion to expulsion (s)", &times),
        ("min_distance.png", "minimum drone-elephant distance (m)", &distances),
        ("trajectory_match.png", "trajectory match (% of herding time within 1 m)", &matches),
    ] {
        let p = dir.join(name);
        crate::plot::draw_histogram(&p, title, values)?;
        files.push(p);
    }
    let p = dir.join("map.png");
    let title =
        format!("ehc campaign: {} ({} runs from seed {})", summary.scenario, summary.runs, summary.seed);
    crate::plot::draw_campaign_map(&p, &base.world, histories, &title, base.output.map_size_px)?;
    files.push(p);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_by_hand() {
        // 19 of 20: p = 0.95, Wilson 95% ≈ [0.764, 0.991].
        let [lo, hi] = wilson_95(19, 20);
        assert!((lo - 0.7639).abs() < 1e-3 && (hi - 0.9911).abs() < 1e-3, "{lo} {hi}");
        assert_eq!(wilson_95(0, 0), [0.0, 1.0]);
        let [lo, hi] = wilson_95(10, 10);
        // All successes: the lower bound is n / (n + z²).
        assert!(
            (hi - 1.0).abs() < 1e-9 && (lo - 10.0 / (10.0 + 1.959_964f64.powi(2))).abs() < 1e-6,
            "{lo} {hi}"
        );
    }

    #[test]
    fn quantiles_interpolate() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&v, 0.5), Some(3.0));
        assert_eq!(quantile(&v, 0.9), Some(4.6));
        assert_eq!(quantile(&[], 0.5), None);
    }
}
