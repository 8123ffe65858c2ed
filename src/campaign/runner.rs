//! Running a campaign (or one shard of it) into its folder.
//!
//! Before the first run the folder is made and `campaign.json` written, so an unwritable folder
//! fails at once. A folder holding an earlier campaign is refused unless `--resume` is given; then
//! it must be the same campaign (scenario, configuration hash, first seed, run count, shard), and
//! the runs already in `runs.jsonl` are skipped. Each finished run is appended to `runs.jsonl` at
//! once. On a stop request (SIGINT/SIGTERM through [`CampaignOptions::stop`]) no new run starts,
//! the runs in progress end without being recorded, and the summary of the finished runs is
//! written with `complete: false`; `--resume` later runs the rest.
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use super::randomized;
use super::records::{Appender, MAP_RUNS, Manifest, RunRecord, TrackRecord, config_hash, earlier_campaign};
use super::shard::Shard;
use super::summary::{CampaignSummary, FolderSummary, RunSummary, summarise_folder, summarise_run};
use crate::config::EhcConfig;
use crate::run::{RunOptions, run_scenario};

/// How to run a campaign.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// Runs of the whole campaign.
    pub runs: usize,
    /// First seed (run `i` uses `seed + i`).
    pub seed: u64,
    /// Parallel runs.
    pub jobs: usize,
    /// The campaign folder: records, `summary.json` and the plots.
    pub out_dir: PathBuf,
    /// Show a progress bar.
    pub progress: bool,
    /// Run only this slice of the runs.
    pub shard: Option<Shard>,
    /// Continue the campaign already in `out_dir`, skipping its recorded runs.
    pub resume: bool,
    /// Draw the histograms and the map (shards that will be merged need not).
    pub plots: bool,
    /// Set to stop: no new run starts and runs in progress end unrecorded.
    pub stop: Option<Arc<AtomicBool>>,
    /// Where the configuration came from (recorded in `campaign.json` for `merge`).
    pub scenario_file: Option<PathBuf>,
    /// The base configuration file.
    pub config_file: Option<PathBuf>,
    /// The `--duration` override already applied to the configuration, seconds.
    pub duration_s: Option<f64>,
}

impl Default for CampaignOptions {
    fn default() -> Self {
        Self {
            runs: 1,
            seed: 0,
            jobs: 1,
            out_dir: PathBuf::from("out/campaign"),
            progress: false,
            shard: None,
            resume: false,
            plots: true,
            stop: None,
            scenario_file: None,
            config_file: None,
            duration_s: None,
        }
    }
}

/// What a campaign produced.
pub struct CampaignOutput {
    /// The summary of every run recorded in the folder (also `summary.json`).
    pub summary: CampaignSummary,
    /// The folder's records, summarised (read `per_run` from it).
    pub folder: FolderSummary,
    /// Runs this call ran and recorded (without those resumed from the folder).
    pub ran: usize,
    /// Runs already in the folder when this call started.
    pub resumed: usize,
    /// Whether a stop request ended it before every planned run finished.
    pub interrupted: bool,
    /// Wall-clock seconds of this call, and the threads it ran on.
    pub wall_seconds: f64,
    /// Threads used.
    pub threads: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
}

impl CampaignOutput {
    /// Every run's summary line, in seed order.
    pub fn per_run(&self) -> Result<Vec<RunSummary>> {
        self.folder.per_run()
    }

    /// Runs per core-hour of this call (threads × wall time), if it ran any.
    pub fn runs_per_core_hour(&self) -> Option<f64> {
        let core_h = self.wall_seconds * self.threads as f64 / 3600.0;
        (self.ran > 0 && core_h > 0.0).then(|| self.ran as f64 / core_h)
    }
}

/// Prepare `options.out_dir` for the campaign `manifest`: the run indices already recorded there.
fn prepare_folder(manifest: &Manifest, options: &CampaignOptions) -> Result<Vec<bool>> {
    let dir = &options.out_dir;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    let mut done = vec![false; options.runs];
    match (earlier_campaign(dir), options.resume) {
        (Some(file), false) => bail!(
            "{} holds an earlier campaign ({}): pass --resume to continue it, or choose another --out",
            dir.display(),
            file.display()
        ),
        (Some(_), true) if dir.join(super::records::MANIFEST).exists() => {
            let earlier = Manifest::read(dir)?;
            earlier.same_campaign(manifest).map_err(|why| {
                anyhow::anyhow!(
                    "--resume: {} holds another campaign: its {why} (this one's); \
                     use another --out for this one",
                    dir.join(super::records::MANIFEST).display()
                )
            })?;
            if earlier.shard != manifest.shard {
                bail!(
                    "--resume: {} holds shard {} of the campaign, not shard {}",
                    dir.display(),
                    earlier.shard.map_or("all".into(), |s| s.to_string()),
                    manifest.shard.map_or("all".into(), |s| s.to_string())
                );
            }
            // Every recorded run, checked against the manifest while summarising.
            let summary = summarise_folder(dir, &earlier, 0.0)?;
            for seed in summary.recorded_seeds() {
                done[seed.wrapping_sub(manifest.seed) as usize] = true;
            }
        }
        (Some(file), true) => bail!(
            "--resume: {} has {} but no {}: not a campaign folder this version can continue",
            dir.display(),
            file.display(),
            super::records::MANIFEST
        ),
        (None, _) => {}
    }
    // Also the proof that the folder is writable, before any run.
    manifest.write(dir).with_context(|| format!("cannot write to output directory {}", dir.display()))?;
    Ok(done)
}

/// Run the campaign's (or `options.shard`'s) runs of `base` not yet recorded, on
/// `options.jobs` threads, then summarise the folder.
pub fn run_campaign(base: &EhcConfig, options: &CampaignOptions) -> Result<CampaignOutput> {
    let started = Instant::now();
    let manifest = Manifest {
        scenario: base.scenario.name.clone(),
        config_hash: config_hash(base),
        seed: options.seed,
        runs: options.runs,
        shard: options.shard,
        scenario_file: options.scenario_file.clone(),
        config_file: options.config_file.clone(),
        duration_s: options.duration_s,
    };
    let done = prepare_folder(&manifest, options)?;
    let todo: Vec<usize> = manifest.indices().filter(|&i| !done[i]).collect();
    let resumed = manifest.indices().len() - todo.len();
    let appender = Mutex::new(Appender::open(&options.out_dir)?);
    let stop_requested = || options.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
    // Set by a worker that cannot record (a full disk): the others start no new run.
    let abort = AtomicBool::new(false);
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let next = AtomicUsize::new(0);
    let (ran, expelled) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new(todo.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs, {msg} [{elapsed_precise} / ~{eta}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let threads = options.jobs.clamp(1, todo.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                let run_options = RunOptions { stop: options.stop.clone(), ..RunOptions::default() };
                loop {
                    if stop_requested() || abort.load(Ordering::Relaxed) {
                        break;
                    }
                    let Some(&i) = todo.get(next.fetch_add(1, Ordering::Relaxed)) else { break };
                    let (cfg, draw) = randomized(base, options.seed, i as u64);
                    let run_started = Instant::now();
                    let output = run_scenario(&cfg, &run_options);
                    let cut_short = output.as_ref().is_ok_and(|o| o.report.ended_because == "interrupted");
                    if cut_short || (output.is_err() && stop_requested()) {
                        // Not a finished run: `--resume` runs it again.
                        break;
                    }
                    let (summary, track) = match &output {
                        Ok(o) => (
                            summarise_run(draw, Ok(&o.report)),
                            (i < MAP_RUNS).then(|| TrackRecord::new(o.report.seed, &o.history)),
                        ),
                        Err(e) => (summarise_run(draw, Err(format!("{e:#}"))), None),
                    };
                    let record = RunRecord {
                        scenario: manifest.scenario.clone(),
                        config_hash: manifest.config_hash.clone(),
                        index: i,
                        wall_seconds: run_started.elapsed().as_secs_f64(),
                        run: summary,
                    };
                    let appended =
                        appender.lock().unwrap_or_else(|p| p.into_inner()).append(&record, track.as_ref());
                    if let Err(e) = appended {
                        first_error.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                        abort.store(true, Ordering::Relaxed);
                        continue;
                    }
                    ran.fetch_add(1, Ordering::Relaxed);
                    if record.run.expelled {
                        expelled.fetch_add(1, Ordering::Relaxed);
                    }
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
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e.context("recording a finished run; the runs recorded before stay, --resume continues"));
    }
    appender.into_inner().unwrap_or_else(|p| p.into_inner()).sync()?;
    let folder = summarise_folder(&options.out_dir, &manifest, base.mission.failsafe.battery_reserve)?;
    let files = folder.write(&options.out_dir, base, options.plots)?;
    let summary = folder.summary.clone();
    Ok(CampaignOutput {
        interrupted: !summary.complete,
        summary,
        folder,
        ran: ran.into_inner(),
        resumed,
        wall_seconds: started.elapsed().as_secs_f64(),
        threads,
        files,
    })
}
