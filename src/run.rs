//! Running a simulated scenario to its end and writing what it produced.
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use bevy::prelude::*;
use ehc_core::messages::IntrusionKind;
use ehc_gps::GpsStats;
use ehc_mission::ground_base::{write_geojson, write_movebank_csv};
use ehc_mission::{GroundBase, MissionState, ScriptedMission, Sortie};
use ehc_sim::{Families, GroundTruth, SimTags};
use ehc_tag_radio::RadioLinkStats;

use crate::app::sim_app;
use crate::config::EhcConfig;
use crate::plot::draw_map;
use crate::record::{RunRecorder, TrajectoryWriter};
use crate::report::{FamilyReport, IntrusionRecord, RadioReport, RunReport};

/// A simulated run in progress: the app plus what is needed to stop it.
pub struct Simulation {
    /// The Bevy app (one `update()` = one control step).
    pub app: App,
    config: EhcConfig,
    started: Instant,
    started_cpu_ns: Option<u64>,
}

impl Simulation {
    /// A fresh simulation of `config` (runs Startup). Ground truth is empty until the first
    /// [`step`](Self::step).
    pub fn new(config: &EhcConfig) -> Self {
        Self::from_app(sim_app(config), config)
    }

    /// A simulation of an app built by the caller (e.g. [`crate::app::sim_world_app`] plus a
    /// controller of its own).
    pub fn from_app(mut app: App, config: &EhcConfig) -> Self {
        // The first update only starts the clock and runs Startup: no fixed step yet.
        app.update();
        drop_empty_schedules(&mut app);
        let started_cpu_ns = ehc_core::time::thread_cpu_ns();
        Self { app, config: config.clone(), started: Instant::now(), started_cpu_ns }
    }

    /// CPU time the calling thread has spent since the first step began, seconds (`None` where
    /// the thread's clock cannot be read). A run steps on the calling thread alone, so on a busy
    /// machine this is its cost, where wall time also counts the other programs' turns.
    pub fn cpu_seconds(&self) -> Option<f64> {
        let now = ehc_core::time::thread_cpu_ns()?;
        Some(now.saturating_sub(self.started_cpu_ns?) as f64 * 1e-9)
    }

    /// Advance one control step.
    pub fn step(&mut self) {
        self.app.update();
    }

    /// Advance `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let steps = (seconds * self.config.core.step_hz).round() as u64;
        for _ in 0..steps {
            self.step();
        }
    }

    /// The world's truth at the end of the latest step.
    pub fn truth(&self) -> &GroundTruth {
        self.app.world().resource::<GroundTruth>()
    }

    /// Simulated seconds so far.
    pub fn time_s(&self) -> f64 {
        self.truth().time_s
    }

    /// The configuration.
    pub fn config(&self) -> &EhcConfig {
        &self.config
    }

    /// Whether the mission is over (scripted: complete; herding: a sortie flown back to Idle, or
    /// the flight controller's link lost) and the drone disarmed on the ground.
    pub fn mission_done(&self) -> bool {
        let world = self.app.world();
        let scripted = world.get_resource::<ScriptedMission>().is_some_and(|m| m.complete);
        let herding = match (world.get_resource::<Sortie>(), world.get_resource::<State<MissionState>>()) {
            (Some(sortie), Some(state)) => sortie.over(*state.get()),
            _ => false,
        };
        let truth = self.truth();
        (scripted || herding) && truth.drone.landed && !truth.drone.armed
    }

    /// The report of the run so far.
    pub fn report(&self, ended_because: &str) -> RunReport {
        let world = self.app.world();
        let recorder = world.resource::<RunRecorder>();
        let truth = self.truth();
        let wall = self.started.elapsed().as_secs_f64();
        let families = world
            .resource::<Families>()
            .0
            .iter()
            .enumerate()
            .map(|(i, f)| FamilyReport {
                family: i,
                size: truth.elephants.iter().filter(|e| e.family == i).count(),
                flights: f.reaction.flights,
                last_flight_s: f.last_flight_s,
            })
            .collect();
        let link = world.resource::<RadioLinkStats>();
        let tags = world.resource::<SimTags>();
        let radio = RadioReport {
            packets_sent: tags.sent,
            packets_delivered: tags.delivered,
            tag_reports: link.tag_reports,
            bytes_dropped: link.decoder.bytes_dropped,
            packets_rejected: link.rejected.total(),
            drone_gps_fixes: world.resource::<GpsStats>().fixes_published,
        };
        let intrusions = world
            .resource::<GroundBase>()
            .events
            .iter()
            .map(|e| IntrusionRecord {
                time_s: e.stamp_s,
                event: match e.kind {
                    IntrusionKind::Entered => "entered".into(),
                    IntrusionKind::Left => "left".into(),
                },
                tag_id: e.tag_id,
                herd: e.herd.clone(),
                position_m: [e.position_m.x, e.position_m.y],
            })
            .collect();
        RunReport {
            scenario: self.config.scenario.name.clone(),
            description: self.config.scenario.description.clone(),
            seed: self.config.core.seed,
            steps: truth.steps,
            sim_seconds: truth.time_s,
            wall_seconds: wall,
            real_time_factor: if wall > 0.0 { truth.time_s / wall } else { f64::INFINITY },
            ended_because: ended_because.into(),
            safety_violations: crate::report::safety_violations(&recorder.outcome),
            outcome: recorder.outcome.clone(),
            families,
            radio,
            intrusions,
            mission_events: recorder.events.clone(),
        }
    }
}

/// Remove the schedules that have no systems (Startup's once they have run, and the frame
/// schedules a headless run leaves empty), so that a step does not move each of them out of
/// `Schedules` and back to run nothing: the main loop skips a label it does not find. A system
/// added to such a schedule later makes it anew (with the default executor and no set
/// configuration), and it runs from then on.
fn drop_empty_schedules(app: &mut App) {
    let mut schedules = app.world_mut().resource_mut::<Schedules>();
    let empty: Vec<_> =
        schedules.iter().filter(|(_, s)| s.systems_len() == 0).map(|(_, s)| s.label()).collect();
    for label in empty {
        schedules.remove(label);
    }
}

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Write `report.json`, `trajectories.csv` and `map.png` here.
    pub out_dir: Option<PathBuf>,
    /// Override the scenario's duration, seconds.
    pub duration_s: Option<f64>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Print mission events to stderr as they happen.
    pub echo_events: bool,
    /// Set (by a SIGINT/SIGTERM handler) to end the run after the current step: the outputs are
    /// written as usual, and the report says `ended_because: "interrupted"`.
    pub stop: Option<Arc<AtomicBool>>,
}

/// What a run produced.
pub struct RunOutput {
    /// The report (also written to `report.json`).
    pub report: RunReport,
    /// The decimated tracks of the map plot.
    pub history: crate::record::MapHistory,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// CPU time of the simulation's steps on the calling thread, seconds (see
    /// [`Simulation::cpu_seconds`]; not in the report, which is the same for a seed on any machine
    /// but for its wall-clock fields).
    pub cpu_seconds: Option<f64>,
}

/// Every file a run writes into its folder, the report last (a report names a finished run).
pub const RUN_OUTPUTS: [&str; 6] =
    ["trajectories.csv", "map.png", "alerts.jsonl", "tags.geojson", "tags_movebank.csv", "report.json"];

/// Make `dir`, clear out an earlier run's outputs (so none of them sits beside this run's), and
/// open `trajectories.csv` under its temporary name (which proves the folder writable).
fn prepare_out_dir(dir: &Path) -> Result<crate::output::AtomicFile> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    let earlier: Vec<&str> = RUN_OUTPUTS.iter().rev().copied().filter(|n| dir.join(n).exists()).collect();
    if !earlier.is_empty() {
        log::warn!("replacing the earlier run in {}: {}", dir.display(), earlier.join(", "));
        for name in earlier {
            let path = dir.join(name);
            std::fs::remove_file(&path).with_context(|| {
                format!("cannot replace the earlier run in {} ({})", dir.display(), path.display())
            })?;
        }
    }
    let path = dir.join("trajectories.csv");
    crate::output::AtomicFile::create(&path)
        .with_context(|| format!("cannot write to output directory {} ({})", dir.display(), path.display()))
}

/// Run `config` to its end (duration, or mission complete) and write the outputs.
pub fn run_scenario(config: &EhcConfig, options: &RunOptions) -> Result<RunOutput> {
    // Fail on an unwritable directory before simulating anything.
    let trajectory_file = options.out_dir.as_deref().map(prepare_out_dir).transpose()?;
    let mut sim = Simulation::new(config);
    // And on a detector that could not be made (missing model, labels or runtime library).
    if let Some(missing) = sim.app.world().get_resource::<crate::app::DetectorUnavailable>() {
        anyhow::bail!("{}", missing.0);
    }
    let every_steps = (config.core.step_hz / config.output.trajectory_rate_hz).round().max(1.0) as u64;
    // The alert log streams into its temporary name, renamed into place when the run ends.
    let alerts = options.out_dir.as_ref().map(|dir| dir.join("alerts.jsonl"));
    if let Some(path) = &alerts {
        let temp = crate::output::temp_path(path);
        let _ = std::fs::remove_file(&temp);
        let mut base = sim.app.world_mut().resource_mut::<GroundBase>();
        base.open_alert_log(&temp).with_context(|| format!("cannot create {}", path.display()))?;
    }
    {
        let mut recorder = sim.app.world_mut().resource_mut::<RunRecorder>();
        recorder.echo_events = options.echo_events;
        if let Some(file) = trajectory_file {
            recorder.trajectory =
                Some(TrajectoryWriter::new(file, every_steps).context("writing trajectories.csv")?);
        }
    }
    let duration_s = options.duration_s.unwrap_or(config.scenario.duration_s);
    let total_steps = (duration_s * config.core.step_hz).round() as u64;
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new(total_steps);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% sim {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut ended_because = "duration";
    for i in 0..total_steps {
        if options.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            ended_because = "interrupted";
            break;
        }
        sim.step();
        if config.scenario.stop_when_landed && sim.mission_done() {
            ended_because = "mission_complete";
            break;
        }
        if let Some(bar) = &bar
            && i.is_multiple_of(300)
        {
            bar.set_position(i);
            bar.set_message(format!("{:.0} s", sim.time_s()));
        }
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let cpu_seconds = sim.cpu_seconds();
    let report = sim.report(ended_because);
    let mut files = Vec::new();
    if let Some(dir) = &options.out_dir {
        let mut recorder = sim.app.world_mut().resource_mut::<RunRecorder>();
        if let Some(err) = recorder.write_error.take() {
            anyhow::bail!("writing {}: {err}", dir.join("trajectories.csv").display());
        }
        if let Some(w) = recorder.trajectory.take() {
            w.finish()?;
        }
        files.push(dir.join("trajectories.csv"));
        let map_path = dir.join("map.png");
        let history = &sim.app.world().resource::<RunRecorder>().history;
        let title = format!("ehc sim: {} (seed {})", config.scenario.name, config.core.seed);
        crate::output::write_with(&map_path, |temp| {
            draw_map(temp, &config.world, history, &title, config.output.map_size_px)
        })?;
        files.push(map_path);
        let base = sim.app.world().resource::<GroundBase>();
        if let Some(err) = &base.alert_log_error {
            anyhow::bail!("{err}");
        }
        if let Some(path) = &alerts {
            let temp = crate::output::temp_path(path);
            // A run that raised no alert still writes the (empty) log.
            if !temp.exists() {
                std::fs::File::create(&temp).with_context(|| format!("cannot create {}", path.display()))?;
            }
            crate::output::write_with(path, |_| Ok(()))?;
            files.push(path.clone());
        }
        for (name, write) in [
            ("tags.geojson", write_geojson as fn(&Path, &[_]) -> std::io::Result<()>),
            ("tags_movebank.csv", write_movebank_csv),
        ] {
            let path = dir.join(name);
            crate::output::write_with(&path, |temp| {
                write(temp, &base.track).with_context(|| format!("writing {}", path.display()))
            })?;
            files.push(path);
        }
        let report_path = dir.join("report.json");
        let json = serde_json::to_string_pretty(&report).context("serialising the report")?;
        crate::output::write_atomic(&report_path, (json + "\n").as_bytes())?;
        files.push(report_path);
    }
    let history = sim.app.world().resource::<RunRecorder>().history.clone();
    Ok(RunOutput { report, history, files, cpu_seconds })
}

/// Peak resident memory of this process, bytes (Linux `VmHWM`), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
