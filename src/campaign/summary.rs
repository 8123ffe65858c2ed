//! `summary.json` and the campaign's plots, computed from `runs.jsonl` in one streaming pass.
//!
//! The pass keeps, per run, its seed and place in the file plus the few numbers the quantiles and
//! histograms need (under 100 bytes); the records themselves are read again one at a time, in
//! seed order, while `per_run` is written. The result depends only on the set of records, not on
//! the order runs finished in or on which machine ran them: a merged campaign's summary is the
//! single-machine one, byte for byte.
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::ser::{Error as _, SerializeSeq};
use serde::{Deserialize, Serialize};

use super::RunDraw;
use super::records::{self, LineAt, MAP_RUNS, Manifest, RunRecord, TrackRecord};
use super::shard::Shard;
use crate::config::EhcConfig;
use crate::record::MapHistory;
use crate::report::RunReport;

/// One run's line in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Battery charge used, 0..1 of a full pack (what `ehc cost` counts as pack wear).
    pub charge_used: f32,
    /// Seconds the drone was off the ground (what `ehc cost` counts as motor wear).
    pub airborne_s: f64,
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

/// `summary.json`, less its `per_run` list (streamed from the records when written).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignSummary {
    /// Scenario name.
    pub scenario: String,
    /// First seed.
    pub seed: u64,
    /// The slice of the campaign this summary covers (`None`: all of it).
    pub shard: Option<Shard>,
    /// Runs planned (of the shard, or of the whole campaign).
    pub planned_runs: usize,
    /// Whether every planned run finished (false: the campaign was interrupted; `--resume`).
    pub complete: bool,
    /// Runs finished and summarised here.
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

pub fn summarise_run(draw: RunDraw, report: Result<&RunReport, String>) -> RunSummary {
    match report {
        Ok(r) => RunSummary {
            draw,
            expelled: r.outcome.expelled,
            time_to_expel_s: r.outcome.time_to_expel_s,
            min_distance_m: r.outcome.min_drone_elephant_distance_m,
            battery_min: r.outcome.battery_min,
            charge_used: r.outcome.battery_used,
            airborne_s: r.outcome.airborne_s,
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
            charge_used: 0.0,
            airborne_s: 0.0,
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

/// The streaming pass: every record's place, and what the aggregate figures need.
#[derive(Default)]
struct Aggregate {
    /// (seed, line) of every record.
    index: Vec<(u64, LineAt)>,
    expelled: usize,
    times_expelled: Vec<f64>,
    /// Every run's time to expel (the histogram's), distances and matches.
    times: Vec<f64>,
    distances: Vec<f64>,
    matches: Vec<f64>,
    standoff: Vec<f64>,
    min_distance: Option<f32>,
    battery_min: Option<f32>,
    below_reserve: usize,
    crashes: usize,
    errors: usize,
    failsafes: BTreeMap<String, usize>,
}

fn fmin(m: Option<f32>, x: f32) -> Option<f32> {
    Some(m.map_or(x, |m| m.min(x)))
}

impl Aggregate {
    fn add(&mut self, r: &RunSummary, reserve: f32) {
        if r.expelled {
            self.expelled += 1;
            self.times_expelled.extend(r.time_to_expel_s);
        }
        self.times.extend(r.time_to_expel_s);
        if let Some(d) = r.min_distance_m {
            self.distances.push(f64::from(d));
            self.min_distance = fmin(self.min_distance, d);
        }
        self.matches.extend(r.trajectory_match.map(f64::from));
        self.standoff.extend(r.mean_standoff_error_m.map(f64::from));
        if r.error.is_none() {
            self.battery_min = fmin(self.battery_min, r.battery_min);
            self.below_reserve += usize::from(r.battery_min < reserve);
        }
        self.crashes += usize::from(r.crashed);
        self.errors += usize::from(r.error.is_some());
        let mut kinds = r.failsafes.clone();
        kinds.dedup();
        for k in kinds {
            *self.failsafes.entry(k).or_insert(0) += 1;
        }
    }
}

/// A campaign folder's records, summarised.
pub struct FolderSummary {
    /// The figures.
    pub summary: CampaignSummary,
    runs_file: PathBuf,
    index: Vec<(u64, LineAt)>,
    times: Vec<f64>,
    distances: Vec<f64>,
    matches: Vec<f64>,
}

/// Summarise the records of the campaign folder `dir` (described by `manifest`), checking each
/// belongs to it; `reserve` is the mission's battery reserve.
pub fn summarise_folder(dir: &Path, manifest: &Manifest, reserve: f32) -> Result<FolderSummary> {
    let path = dir.join(records::RUNS);
    let mut agg = Aggregate::default();
    let indices = manifest.indices();
    records::for_each_line(&path, |at, text| {
        let r: RunRecord = records::parse_line(&path, at, text)?;
        if r.config_hash != manifest.config_hash || r.scenario != manifest.scenario {
            bail!(
                "{}:{}: a run of another campaign (scenario {:?}, config hash {}; this folder's is {:?}, {})",
                path.display(),
                at.line,
                r.scenario,
                r.config_hash,
                manifest.scenario,
                manifest.config_hash
            );
        }
        let expected = manifest.seed.wrapping_add(r.index as u64);
        if !indices.contains(&r.index) || r.run.draw.seed != expected {
            bail!(
                "{}:{}: run {} (seed {}) is not one of this folder's runs {}..{} from seed {}",
                path.display(),
                at.line,
                r.index,
                r.run.draw.seed,
                indices.start,
                indices.end,
                manifest.seed
            );
        }
        agg.add(&r.run, reserve);
        agg.index.push((r.run.draw.seed, at));
        Ok(())
    })?;
    agg.index.sort_by_key(|(seed, _)| *seed);
    if let Some(w) = agg.index.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!(
            "{}: seed {} is recorded twice (lines {} and {})",
            path.display(),
            w[0].0,
            w[0].1.line,
            w[1].1.line
        );
    }
    let n = agg.index.len();
    let summary = CampaignSummary {
        scenario: manifest.scenario.clone(),
        seed: manifest.seed,
        shard: manifest.shard,
        planned_runs: indices.len(),
        complete: n == indices.len(),
        runs: n,
        expelled: agg.expelled,
        success_rate: if n == 0 { 0.0 } else { agg.expelled as f64 / n as f64 },
        success_rate_95: wilson_95(agg.expelled, n),
        median_time_to_expel_s: quantile(&agg.times_expelled, 0.5),
        p90_time_to_expel_s: quantile(&agg.times_expelled, 0.9),
        min_distance_m: agg.min_distance,
        battery_min: agg.battery_min,
        below_reserve: agg.below_reserve,
        crashes: agg.crashes,
        errors: agg.errors,
        failsafes: agg.failsafes,
        median_trajectory_match: quantile(&agg.matches, 0.5).map(|v| v as f32),
        median_standoff_error_m: quantile(&agg.standoff, 0.5).map(|v| v as f32),
    };
    Ok(FolderSummary {
        summary,
        runs_file: path,
        index: agg.index,
        times: agg.times,
        distances: agg.distances,
        matches: agg.matches,
    })
}

/// `per_run`: the records read back one at a time, in seed order, while serialising.
struct PerRun<'a> {
    file: &'a File,
    path: &'a Path,
    index: &'a [(u64, LineAt)],
}

impl Serialize for PerRun<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.index.len()))?;
        for (_, at) in self.index {
            let text = records::read_line_at(self.file, *at)
                .map_err(|e| S::Error::custom(format!("{}:{}: {e}", self.path.display(), at.line)))?;
            let record: RunRecord = serde_json::from_str(&text)
                .map_err(|e| S::Error::custom(format!("{}:{}: {e}", self.path.display(), at.line)))?;
            seq.serialize_element(&record.run)?;
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct SummaryFile<'a> {
    #[serde(flatten)]
    summary: &'a CampaignSummary,
    per_run: PerRun<'a>,
}

impl FolderSummary {
    /// The seeds recorded, ascending.
    pub fn recorded_seeds(&self) -> impl Iterator<Item = u64> + '_ {
        self.index.iter().map(|(s, _)| *s)
    }

    /// Every run's summary line, in seed order (loads them all: for tests and small campaigns).
    pub fn per_run(&self) -> Result<Vec<RunSummary>> {
        let file =
            File::open(&self.runs_file).with_context(|| format!("reading {}", self.runs_file.display()))?;
        self.index
            .iter()
            .map(|(_, at)| {
                let text = records::read_line_at(&file, *at)
                    .with_context(|| format!("reading {}", self.runs_file.display()))?;
                Ok(records::parse_line::<RunRecord>(&self.runs_file, *at, &text)?.run)
            })
            .collect()
    }

    /// Write `dir/summary.json` and, with `plots`, the histograms and the map (each atomically).
    pub fn write(&self, dir: &Path, base: &EhcConfig, plots: bool) -> Result<Vec<PathBuf>> {
        let path = dir.join(records::SUMMARY);
        let runs =
            File::open(&self.runs_file).with_context(|| format!("reading {}", self.runs_file.display()))?;
        let mut out = crate::output::AtomicFile::create(&path)?;
        let file = SummaryFile {
            summary: &self.summary,
            per_run: PerRun { file: &runs, path: &self.runs_file, index: &self.index },
        };
        serde_json::to_writer_pretty(&mut out, &file)
            .with_context(|| format!("writing {}", path.display()))?;
        std::io::Write::write_all(&mut out, b"\n").with_context(|| format!("writing {}", path.display()))?;
        out.commit()?;
        let mut files = vec![path];
        if !plots {
            return Ok(files);
        }
        let matches: Vec<f64> = self.matches.iter().map(|m| m * 100.0).collect();
        for (name, title, values) in [
            ("time_to_expel.png", "time from intrusion to expulsion (s)", &self.times),
            ("min_distance.png", "minimum drone-elephant distance (m)", &self.distances),
            ("trajectory_match.png", "trajectory match (% of herding time within 1 m)", &matches),
        ] {
            let p = dir.join(name);
            crate::output::write_with(&p, |temp| crate::plot::draw_histogram(temp, title, values))?;
            files.push(p);
        }
        let p = dir.join("map.png");
        let histories = self.map_histories(dir)?;
        let s = &self.summary;
        let title = if histories.len() < s.runs {
            format!(
                "ehc campaign: {} (first {} of {} runs from seed {})",
                s.scenario,
                histories.len(),
                s.runs,
                s.seed
            )
        } else {
            format!("ehc campaign: {} ({} runs from seed {})", s.scenario, s.runs, s.seed)
        };
        crate::output::write_with(&p, |temp| {
            crate::plot::draw_campaign_map(temp, &base.world, &histories, &title, base.output.map_size_px)
        })?;
        files.push(p);
        Ok(files)
    }

    /// The tracks of the recorded runs among the campaign's first [`MAP_RUNS`], in seed order.
    fn map_histories(&self, dir: &Path) -> Result<Vec<MapHistory>> {
        let path = dir.join(records::TRACKS);
        let first = self.summary.seed;
        let recorded: std::collections::BTreeSet<u64> =
            self.index.iter().map(|(s, _)| *s).filter(|s| s.wrapping_sub(first) < MAP_RUNS as u64).collect();
        // The latest track of a seed wins (a run redone after a kill between its two lines).
        let mut tracks = BTreeMap::new();
        records::for_each_line(&path, |at, text| {
            let t: TrackRecord = records::parse_line(&path, at, text)?;
            if recorded.contains(&t.seed) {
                tracks.insert(t.seed, t.history());
            }
            Ok(())
        })?;
        Ok(tracks.into_values().collect())
    }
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
