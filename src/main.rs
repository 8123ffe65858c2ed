//! `ehc`: the command line.
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ehc::config::{default_config_path, default_scenario_path, load};
use ehc::run::{RunOptions, peak_rss_bytes, run_scenario};

/// Autonomy and simulation for drones that keep wild elephants out of farms.
#[derive(Parser)]
#[command(name = "ehc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a simulated scenario headless and write report.json, trajectories.csv and map.png.
    Sim {
        /// Scenario file, overlaid on the base configuration [default: configs/scenarios/default.toml]
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Base configuration with every parameter [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Seed of every random stream (overrides the scenario's `core.seed`)
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Output directory (created if missing)
        #[arg(long, value_name = "DIR", default_value = "out")]
        out: PathBuf,
        /// Simulated duration limit in seconds (overrides the scenario's `scenario.duration_s`)
        #[arg(long, value_name = "S", value_parser = sim_seconds, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Benchmark: run without writing files, print the real-time factor and peak memory
        #[arg(long)]
        bench: bool,
        /// With --bench: how many runs to time
        #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
        repeat: u32,
        /// Exit 0 even when the vehicle crashed or a safety bound broke (research sweeps); the
        /// report still lists the violations
        #[arg(long)]
        allow_unsafe: bool,
    },
    /// Run the autonomy on the drone against real devices: the MAVLink flight controller, the
    /// serial XBee, the camera and the sound player (configs/jetson.toml). Writes events.jsonl
    /// as it goes and run.json at the end; stops on Ctrl-C / SIGTERM.
    Run {
        /// Configuration overlaid on the base configuration (e.g. configs/jetson.toml)
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Base configuration with every parameter [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        base: Option<PathBuf>,
        /// Output directory (created if missing)
        #[arg(long, value_name = "DIR", default_value = "out/run")]
        out: PathBuf,
        /// Stop after this many seconds
        #[arg(long, value_name = "S", value_parser = run_seconds, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Stop when the mission is over (a sortie flown, aborted, or handed to the autopilot)
        /// and the vehicle is on the ground, disarmed; otherwise wait for the next dispatch
        #[arg(long)]
        once: bool,
    },
    /// Run many randomized intrusions of a scenario in parallel and summarise them
    /// (summary.json, histograms, a map of all tracks). Each finished run is appended to
    /// DIR/runs.jsonl at once; Ctrl-C / SIGTERM stops cleanly (finished runs kept, their summary
    /// written) and --resume continues. `ehc campaign merge` joins shards.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Campaign {
        #[command(subcommand)]
        action: Option<CampaignAction>,
        /// Scenario file, overlaid on the base configuration; its `[campaign]` gives the ranges
        /// [default: configs/scenarios/default.toml]
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Base configuration with every parameter [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Number of runs of the whole campaign (every shard is given the same number)
        #[arg(long, value_name = "N", required = true, value_parser = campaign_runs)]
        runs: Option<usize>,
        /// Seed of the first run (run i uses seed + i) [default: the scenario's `core.seed`]
        #[arg(long, value_name = "S")]
        seed: Option<u64>,
        /// Runs in parallel [default: the number of cores]
        #[arg(long, value_name = "J", value_parser = campaign_jobs)]
        jobs: Option<usize>,
        /// Output directory (created if missing; one holding an earlier campaign is refused
        /// unless --resume)
        #[arg(long, value_name = "DIR", default_value = "out/campaign")]
        out: PathBuf,
        /// Simulated duration limit of each run in seconds (overrides `scenario.duration_s`)
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Run only shard K of N (K from 0): runs K*R/N to (K+1)*R/N-1. `auto`: from a Slurm
        /// array (SLURM_ARRAY_TASK_ID/COUNT) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX
        /// and EHC_SHARD_COUNT)
        #[arg(long, value_name = "K/N|auto")]
        shard: Option<String>,
        /// Continue the campaign in DIR: skip the runs already recorded (it must be the same
        /// scenario, configuration, seed, run count and shard); an empty DIR just starts
        #[arg(long)]
        resume: bool,
        /// Write summary.json only, no plots (shards that will be merged)
        #[arg(long)]
        no_plots: bool,
    },
    /// Track MOTChallenge detections and write MOTChallenge results: Kalman + association on the
    /// detections alone, or, with --images, the full optical-flow pipeline on the frames.
    Track {
        /// Detections, MOTChallenge format (`frame,id,x,y,w,h,conf,...`, 1-based frames)
        #[arg(long, value_name = "DET.txt")]
        det: PathBuf,
        /// The sequence's seqinfo.ini (frame rate, length)
        #[arg(long, value_name = "seqinfo.ini")]
        seqinfo: PathBuf,
        /// Frames of the sequence for the optical-flow pipeline: its `img1/` folder, or the
        /// sequence folder holding it (files `000001.jpg`, or seqinfo.ini's `imExt`)
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
        /// With --images: use the detections on every N-th frame only (1, 1+N, ...), flow in
        /// between. 1 keeps MOT scores comparable; the drone's pipeline runs at 3
        #[arg(long, value_name = "N", default_value_t = 1, requires = "images", value_parser = clap::value_parser!(u32).range(1..=10_000))]
        detect_every: u32,
        /// Configuration to read `[association]` and `[tracker]` from [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Result file to write (`frame,id,x,y,w,h,conf,-1,-1,-1`)
        #[arg(long, value_name = "RESULT.txt")]
        out: PathBuf,
    },
    /// Measure the real detector on labelled images (CSV image,x,y,w,h): recall and precision by
    /// box size at IoU 0.5 and 0.3, the score histogram, plots, and a fitted [detector.simulated]
    /// overlay (eval.csv, recall_by_size.png, scores.png, simulated_overlay.toml in --out).
    DetectorEval {
        /// Folder of the images
        #[arg(long, value_name = "DIR")]
        images: PathBuf,
        /// Ground-truth boxes, one `image,x,y,w,h` line each (image pixels)
        #[arg(long, value_name = "CSV")]
        boxes: PathBuf,
        /// How each image is covered
        #[arg(long, value_enum, default_value_t = ehc::detect::DetectPass::AllTiles)]
        pass: ehc::detect::DetectPass,
        /// With --pass grid: the tiles' side, pixels
        #[arg(long, value_name = "PX", default_value_t = 300)]
        grid_tile_px: u32,
        /// Resize every image to WIDTHxHEIGHT first (e.g. 1280x720)
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// The view the overlay is for: ground_photo | oblique_aerial | nadir_survey
        #[arg(long, default_value = "oblique_aerial")]
        view: String,
        /// Output directory (created if missing)
        #[arg(long, value_name = "DIR", default_value = "out/detector-eval")]
        out: PathBuf,
        /// Configuration to read `[detector]` from [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Run the real detector (SSD on ONNX Runtime) on an image or a video; write the annotated
    /// image/video and the detections in MOTChallenge det format.
    Detect {
        /// An image file (PNG, JPEG, ...)
        #[arg(long, value_name = "FILE", conflicts_with = "video", required_unless_present = "video")]
        image: Option<PathBuf>,
        /// A video file (any format OpenCV reads)
        #[arg(long, value_name = "FILE")]
        video: Option<PathBuf>,
        /// Output directory (created if missing)
        #[arg(long, value_name = "DIR", default_value = "out/detect")]
        out: PathBuf,
        /// How each frame is covered
        #[arg(long, value_enum, default_value_t = ehc::detect::DetectPass::AllTiles)]
        pass: ehc::detect::DetectPass,
        /// With --pass grid: the tiles' side, pixels (300 = the network's native scale)
        #[arg(long, value_name = "PX", default_value_t = 300)]
        grid_tile_px: u32,
        /// With --video: stop after this many frames
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1_000_000_000))]
        max_frames: Option<u64>,
        /// Configuration to read `[detector]` from [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Replay recorded footage through the drone's perception stack at full speed: the real
    /// detector and the optical-flow tracker; write the annotated video (tracks.avi) and
    /// MOTChallenge results (results.txt), and print the FPS reached.
    Replay {
        /// A video file (any format OpenCV reads)
        #[arg(long, value_name = "FILE")]
        video: PathBuf,
        /// Output directory (created if missing)
        #[arg(long, value_name = "DIR", default_value = "out/replay")]
        out: PathBuf,
        /// Configuration to read `[detector]`, `[tracker]` and `[association]` from
        /// [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Run the detector on every N-th frame [default: `detector.detect_every_n_frames`]
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
        detect_every: Option<u32>,
        /// Stop after this many frames
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1_000_000_000))]
        frames: Option<u64>,
        /// Resize the footage first, e.g. 1280x720 (the drone camera's resolution)
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
    },
    /// Benchmarks that print figures.
    Bench {
        #[command(subcommand)]
        what: BenchTarget,
    },
    /// Render what the drone's camera sees: PNG frames and ground truth in MOTChallenge layout
    /// (DIR/img1/000001.png..., DIR/gt/gt.txt, DIR/seqinfo.ini).
    Render {
        /// Scenario file, overlaid on the base configuration [default: configs/scenarios/camera.toml]
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Base configuration with every parameter [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Seed of every random stream (overrides the scenario's `core.seed`)
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Frames to render, at `sim.camera.frame_rate_hz`
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
        frames: u32,
        /// Simulated seconds to fly before the first frame
        #[arg(long, value_name = "S", default_value_t = 0.0, value_parser = skip_seconds, allow_negative_numbers = true)]
        skip: f64,
        /// Output directory (created if missing); not needed with --bench
        #[arg(long, value_name = "DIR", required_unless_present = "bench")]
        out: Option<PathBuf>,
        /// Also write the frames with ground-truth boxes drawn, in DIR/overlay/
        #[arg(long)]
        overlay: bool,
        /// Benchmark: render without writing files, print milliseconds per frame (one core)
        #[arg(long)]
        bench: bool,
    },
    /// Print what the system costs a year against human-piloted drones (configs/cost.toml) and,
    /// with --campaign, what the simulated operations cost per night and per expelled intrusion.
    Cost {
        /// Overlay on configs/cost.toml (name only the keys you change)
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// A campaign's output folder (its summary.json): each run one night with one intrusion
        #[arg(long, value_name = "DIR")]
        campaign: Option<PathBuf>,
    },
    /// Print the elephant collar's power budget and battery life for a duty cycle.
    TagBudget {
        /// Configuration to read `[sim.tags]` from [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Scenario overlaid on the configuration
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Hours per day the collar is awake (overrides `sim.tags.power.awake_hours_per_day`)
        #[arg(long, value_name = "H", value_parser = hours_per_day)]
        awake_hours: Option<f32>,
        /// Reports per second while awake (overrides `sim.tags.report_rate_hz`)
        #[arg(long, value_name = "HZ", value_parser = report_rate_hz)]
        report_rate: Option<f32>,
    },
}

#[derive(Subcommand)]
enum CampaignAction {
    /// Join the shards of one campaign (checked: same configuration, seeds disjoint and
    /// complete) into DIR with the summary.json and plots one machine would have written.
    Merge {
        /// The shards' output folders
        #[arg(value_name = "SHARD_DIR", required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged campaign goes (created; must not hold an earlier campaign)
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Scenario file [default: the one the shards recorded in campaign.json]
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Base configuration [default: the one the shards recorded]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Write summary.json only, no plots
        #[arg(long)]
        no_plots: bool,
    },
}

#[derive(Subcommand)]
enum BenchTarget {
    /// The detector: per-tile latency, tiles per second, pre/post-processing and scheduler cost.
    Detector {
        /// Frame to run on [default: a synthetic 1280x720 frame]
        #[arg(long, value_name = "FILE")]
        image: Option<PathBuf>,
        /// Scheduled tiles to time
        #[arg(long, value_name = "N", default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
        tiles: u32,
        /// Configuration to read `[detector]` from [default: configs/default.toml]
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// `ehc campaign merge` at scale: synthetic per-run records in shard folders, merged (time,
    /// peak memory); nothing is simulated.
    CampaignMerge {
        /// Synthetic runs
        #[arg(long, value_name = "N", default_value_t = 100_000)]
        runs: usize,
        /// Shard folders they are spread over
        #[arg(long, value_name = "N", default_value_t = 50)]
        shards: usize,
        /// Where the shards and the merged folder go (emptied first)
        #[arg(long, value_name = "DIR", default_value = "out/bench-campaign-merge")]
        out: PathBuf,
        /// Merge without the plots
        #[arg(long)]
        no_plots: bool,
    },
}

fn main() -> ExitCode {
    ehc::logging::init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<Interrupted>().is_some() => {
            eprintln!("{}", error_chain(&e));
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// A command stopped by SIGINT/SIGTERM after writing what it had (exit status 130).
#[derive(Debug)]
struct Interrupted(String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

/// A flag set by the first SIGINT/SIGTERM; a second one exits at once (status 130).
fn stop_on_signals() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use std::sync::atomic::Ordering;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("stopping: finishing the outputs (a second Ctrl-C exits at once)");
    })
    .context("cannot install the SIGINT/SIGTERM handler")?;
    Ok(stop)
}

/// `WxH`, both 16..=8192.
/// A number in `[lo, hi]` (finite), or why not.
fn bounded(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is out of range [{lo}, {hi}]"))
    }
}

/// `sim --duration`: the range of `scenario.duration_s`.
fn sim_seconds(s: &str) -> Result<f64, String> {
    bounded(s, 1.0, 7.0 * 86_400.0)
}

/// `run --duration`: up to a year.
fn run_seconds(s: &str) -> Result<f64, String> {
    bounded(s, 1.0, 366.0 * 86_400.0)
}

/// `render --skip`: up to a day of simulated flight before the first frame.
fn skip_seconds(s: &str) -> Result<f64, String> {
    bounded(s, 0.0, 86_400.0)
}

fn campaign_runs(s: &str) -> Result<usize, String> {
    bounded(s, 1.0, 1_000_000.0).and_then(whole).map(|v| v as usize)
}

fn campaign_jobs(s: &str) -> Result<usize, String> {
    bounded(s, 1.0, 1024.0).and_then(whole).map(|v| v as usize)
}

fn whole(v: f64) -> Result<f64, String> {
    if v.fract() == 0.0 { Ok(v) } else { Err(format!("{v} is not a whole number")) }
}

fn hours_per_day(s: &str) -> Result<f32, String> {
    bounded(s, 0.0, 24.0).map(|v| v as f32)
}

fn report_rate_hz(s: &str) -> Result<f32, String> {
    bounded(s, 0.001, 50.0).map(|v| v as f32)
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) =
        s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let side = |v: &str| v.parse::<u32>().ok().filter(|v| (16..=8192).contains(v));
    match (side(w), side(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!("`{s}`: width and height must be whole numbers from 16 to 8192")),
    }
}

/// The error and its causes, `: `-separated, leaving out a cause whose text the message
/// already holds (many errors quote their source in their own message).
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Sim { scenario, config, seed, out, duration, bench, repeat, allow_unsafe } => {
            let base = config.unwrap_or_else(default_config_path);
            let scenario = scenario.unwrap_or_else(default_scenario_path);
            let mut cfg = load(&base, Some(&scenario))?;
            if let Some(seed) = seed {
                cfg.core.seed = seed;
            }
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "--duration must be a positive number of seconds, got {d}"
                );
            }
            if bench {
                if std::env::var_os("EHC_LOG").is_none() {
                    log::set_max_level(log::LevelFilter::Warn);
                }
                return bench_sim(&cfg, duration, repeat);
            }
            let options = RunOptions {
                out_dir: Some(out.clone()),
                duration_s: duration,
                progress: std::io::stderr().is_terminal(),
                echo_events: true,
                stop: Some(stop_on_signals()?),
            };
            let output = run_scenario(&cfg, &options)?;
            let r = &output.report;
            println!(
                "{}: seed {}, {:.0} s simulated in {:.2} s ({:.0}x real time), ended by {}",
                r.scenario, r.seed, r.sim_seconds, r.wall_seconds, r.real_time_factor, r.ended_because
            );
            if let Some(d) = r.outcome.min_drone_elephant_distance_m {
                println!(
                    "min drone-elephant distance {d:.1} m, elephant-seconds inside {:.0}",
                    r.outcome.elephant_seconds_inside
                );
            }
            println!(
                "battery used {:.1}%, distance flown {:.0} m",
                100.0 * r.outcome.battery_used,
                r.outcome.distance_flown_m
            );
            for f in &output.files {
                println!("wrote {}", f.display());
            }
            if r.ended_because == "interrupted" {
                return Err(Interrupted(format!(
                    "interrupted at {:.1} s simulated; the outputs in {} end there",
                    r.sim_seconds,
                    out.display()
                ))
                .into());
            }
            if !r.safety_violations.is_empty() {
                let what = r.safety_violations.join("; ");
                if !allow_unsafe {
                    anyhow::bail!("the run was unsafe: {what} (--allow-unsafe exits 0 all the same)");
                }
                eprintln!("unsafe run (allowed by --allow-unsafe): {what}");
            }
            Ok(())
        }
        Command::Run { config, base, out, duration, once } => {
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "--duration must be a positive number of seconds, got {d}"
                );
            }
            let cfg = load(&base.unwrap_or_else(default_config_path), Some(&config))?;
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let flag = stop.clone();
            ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
                .context("cannot install the SIGINT/SIGTERM handler")?;
            let options = ehc::hardware::HardwareOptions {
                out_dir: out.clone(),
                duration_s: duration,
                once,
                echo_events: true,
                stop,
            };
            let s = ehc::hardware::run_hardware(&cfg, &options)?;
            println!(
                "ran {:.1} s ({} steps), ended by {}: mission {}, {} sorties flown, {} aborted, failsafes {:?}",
                s.wall_seconds,
                s.steps,
                s.ended_because,
                s.final_state,
                s.sorties_completed,
                s.sorties_aborted,
                s.failsafes
            );
            let d = &s.devices;
            println!(
                "camera {} frames ({} published, {} reconnects), detector {} runs, tags {} reports, flight controller {} ({} setpoints), peak memory {}",
                d.camera_frames_captured,
                d.camera_frames_published,
                d.camera_reconnects,
                d.detector_runs,
                d.tag_reports,
                if d.fc_connected { d.fc_firmware.as_str() } else { "not connected" },
                d.fc_setpoints_sent,
                s.peak_memory_mb.map_or("unknown".into(), |m| format!("{m:.0} MB"))
            );
            println!("wrote {} and {}", out.join("events.jsonl").display(), out.join("run.json").display());
            Ok(())
        }
        Command::Campaign {
            action: Some(CampaignAction::Merge { dirs, out, scenario, config, no_plots }),
            ..
        } => merge_command(&dirs, &out, scenario, config, !no_plots),
        Command::Campaign {
            action: None,
            scenario,
            config,
            runs,
            seed,
            jobs,
            out,
            duration,
            shard,
            resume,
            no_plots,
        } => {
            let runs = runs.unwrap_or(0);
            anyhow::ensure!(runs >= 1, "--runs must be at least 1");
            // Hundreds of runs: each run's routine news (ground-base alerts) would bury the
            // progress bar; warnings and errors still show (EHC_LOG overrides).
            if std::env::var_os("EHC_LOG").is_none() {
                log::set_max_level(log::LevelFilter::Warn);
            }
            let base = config.unwrap_or_else(default_config_path);
            let scenario = scenario.unwrap_or_else(default_scenario_path);
            let mut cfg = load(&base, Some(&scenario))?;
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && (1.0..=7.0 * 86_400.0).contains(&d),
                    "--duration must be 1 s to 7 days, got {d}"
                );
                cfg.scenario.duration_s = d;
            }
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
            let shard = match shard.as_deref() {
                None => None,
                Some("auto") => Some(ehc::campaign::Shard::from_env(|k| std::env::var(k).ok())?),
                Some(text) => Some(ehc::campaign::Shard::parse(text)?),
            };
            let options = ehc::campaign::CampaignOptions {
                runs,
                seed: seed.unwrap_or(cfg.core.seed),
                jobs,
                out_dir: out.clone(),
                progress: std::io::stderr().is_terminal(),
                shard,
                resume,
                plots: !no_plots,
                stop: Some(stop_on_signals()?),
                scenario_file: Some(scenario),
                config_file: Some(base),
                duration_s: duration,
            };
            let output = ehc::campaign::run_campaign(&cfg, &options)?;
            let s = &output.summary;
            print_campaign_summary(s);
            println!(
                "ran {} runs ({} already recorded) in {:.0} s on {} threads: {}",
                output.ran,
                output.resumed,
                output.wall_seconds,
                output.threads,
                output.runs_per_core_hour().map_or("-".into(), |r| format!("{r:.0} runs per core-hour"))
            );
            for f in &output.files {
                println!("wrote {}", f.display());
            }
            if output.interrupted {
                return Err(Interrupted(format!(
                    "interrupted: {} of {} runs recorded in {}; `--resume` (same arguments) runs the rest",
                    s.runs,
                    s.planned_runs,
                    out.display()
                ))
                .into());
            }
            Ok(())
        }
        Command::Track { det, seqinfo, images, detect_every, config, out } => {
            use ehc_association::mot;
            let cfg = load(&config.unwrap_or_else(default_config_path), None)?;
            let info = mot::read_seqinfo(&seqinfo)?;
            let detections = mot::read_detections(&det)?;
            let results = match images {
                None => mot::track_sequence(&detections, &info, &cfg.association),
                Some(dir) => {
                    anyhow::ensure!(detect_every >= 1, "--detect-every must be at least 1, got 0");
                    let mut sequence = ehc::track::open_sequence(&dir, &info)?;
                    let (results, stats) = ehc::track::track_image_sequence(
                        &mut sequence,
                        &info,
                        &detections,
                        &cfg.association,
                        &cfg.tracker,
                        detect_every,
                    )?;
                    println!(
                        "{} frames from {} (detections on {}, background homography on {}): {} boxes from detections, {} from flow",
                        stats.frames,
                        sequence.frames_dir().display(),
                        stats.detection_frames,
                        stats.homographies,
                        stats.rows_from_detections,
                        stats.rows_from_flow
                    );
                    results
                }
            };
            ehc::output::write_with(&out, |temp| Ok(mot::write_results(temp, &results)?))?;
            println!(
                "{} frames, {} detections -> {} track boxes, {} tracks; wrote {}",
                info.seq_length,
                detections.len(),
                results.len(),
                results.iter().map(|r| r.id).collect::<std::collections::BTreeSet<_>>().len(),
                out.display()
            );
            Ok(())
        }
        Command::DetectorEval { images, boxes, pass, grid_tile_px, size, view, out, config } => {
            let cfg = load(&config.unwrap_or_else(default_config_path), None)?;
            let view = ehc_detector::simulated::View::from_name(&view).ok_or_else(|| {
                anyhow::anyhow!("--view {view}: expected ground_photo, oblique_aerial or nadir_survey")
            })?;
            let options =
                ehc::detector_eval::EvalOptions { images, boxes, pass, grid_tile_px, size, view, out };
            let summary = ehc::detector_eval::detector_eval(&cfg.detector, &options)?;
            ehc::detector_eval::print_summary(&summary, &options);
            Ok(())
        }
        Command::Detect { image, video, out, pass, grid_tile_px, max_frames, config } => {
            let cfg = load(&config.unwrap_or_else(default_config_path), None)?;
            ehc::detect::detect_command(
                &cfg.detector,
                image.as_deref(),
                video.as_deref(),
                &out,
                pass,
                grid_tile_px,
                max_frames,
            )
        }
        Command::Replay { video, out, config, detect_every, frames, size } => {
            let cfg = load(&config.unwrap_or_else(default_config_path), None)?;
            let options =
                ehc::replay::ReplayOptions { video, out_dir: out, detect_every, max_frames: frames, size };
            let summary = ehc::replay::replay_video(&cfg.detector, &cfg.association, &cfg.tracker, &options)?;
            ehc::replay::print_summary(&summary, &options.video);
            Ok(())
        }
        Command::Bench { what: BenchTarget::Detector { image, tiles, config } } => {
            anyhow::ensure!(tiles > 0, "--tiles must be at least 1");
            let cfg = load(&config.unwrap_or_else(default_config_path), None)?;
            ehc::detect::bench_detector(&cfg.detector, image.as_deref(), tiles)
        }
        Command::Bench { what: BenchTarget::CampaignMerge { runs, shards, out, no_plots } } => {
            anyhow::ensure!(runs >= 1 && shards >= 1, "--runs and --shards must be at least 1");
            let cfg = load(&default_config_path(), Some(&default_scenario_path()))?;
            if out.exists() {
                std::fs::remove_dir_all(&out).with_context(|| format!("cannot empty {}", out.display()))?;
            }
            let started = std::time::Instant::now();
            ehc::campaign::bench::write_synthetic_shards(&out, &cfg, runs, shards, 1)?;
            let written = started.elapsed().as_secs_f64();
            let dirs: Vec<PathBuf> = (0..shards).map(|k| out.join(format!("shard-{k}"))).collect();
            let started = std::time::Instant::now();
            let merged = ehc::campaign::merge_campaigns(&dirs, &cfg, &out.join("merged"), !no_plots)?;
            let merge_s = started.elapsed().as_secs_f64();
            println!(
                "{runs} synthetic records in {shards} shards written in {written:.1} s; merged ({}) in {merge_s:.2} s: {:.0} records/s",
                if no_plots { "summary only" } else { "summary and plots" },
                merged.folder.summary.runs as f64 / merge_s
            );
            match peak_rss_bytes() {
                Some(b) => println!("peak memory (VmHWM) {:.1} MB", b as f64 / 1e6),
                None => println!("peak memory: unknown on this platform"),
            }
            Ok(())
        }
        Command::Render { scenario, config, seed, frames, skip, out, overlay, bench } => {
            let base = config.unwrap_or_else(default_config_path);
            let scenario =
                scenario.unwrap_or_else(|| ehc::config::project_root().join("configs/scenarios/camera.toml"));
            let mut cfg = load(&base, Some(&scenario))?;
            if let Some(seed) = seed {
                cfg.core.seed = seed;
            }
            let options = ehc::render::RenderOptions {
                frames,
                skip_s: skip,
                out_dir: if bench { None } else { out },
                overlay: overlay && !bench,
            };
            let s = ehc::render::render_sequence(&cfg, &options)?;
            println!(
                "{} frames {}x{}, {} ground-truth boxes; ground baked in {:.2} s",
                s.frames, cfg.sim.camera.width_px, cfg.sim.camera.height_px, s.boxes, s.bake_s
            );
            for (what, times) in
                [("wall", &s.render_ms), ("CPU time of the one rendering thread", &s.render_cpu_ms)]
            {
                if times.is_empty() {
                    continue;
                }
                let mut ms = times.clone();
                ms.sort_by(f64::total_cmp);
                println!(
                    "render ms/frame ({what}): median {:.2}, mean {:.2}, min {:.2}, max {:.2}",
                    ms[ms.len() / 2],
                    ms.iter().sum::<f64>() / ms.len() as f64,
                    ms[0],
                    ms[ms.len() - 1]
                );
            }
            for f in &s.files {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Cost { config, campaign } => run_cost(config.as_deref(), campaign.as_deref()),
        Command::TagBudget { config, scenario, awake_hours, report_rate } => {
            let base = config.unwrap_or_else(default_config_path);
            let cfg = load(&base, scenario.as_deref())?;
            let mut tags = cfg.sim.tags.clone();
            if let Some(h) = awake_hours {
                anyhow::ensure!((0.0..=24.0).contains(&h), "--awake-hours must be within 0..24, got {h}");
                tags.power.awake_hours_per_day = h;
            }
            if let Some(r) = report_rate {
                anyhow::ensure!(r > 0.0 && r <= 50.0, "--report-rate must be within (0, 50] Hz, got {r}");
                tags.report_rate_hz = r;
            }
            print_tag_budget(&tags);
            Ok(())
        }
    }
}

fn run_cost(overlay: Option<&std::path::Path>, campaign: Option<&std::path::Path>) -> anyhow::Result<()> {
    use ehc::cost;
    let c = cost::load(&ehc::config::default_cost_path(), overlay)?;
    let annual = cost::annual_cost(&c);
    print!("{}", cost::format_annual(&c, &annual));
    if let Some(dir) = campaign {
        let ops = cost::operations_from_campaign(dir)?;
        let o = cost::operations_cost(&c, &annual, &ops);
        let cur = &c.currency;
        println!(
            "simulated operations ({}): {} nights, {} intrusions, {} expelled, {:.2} flight hours, {:.2} pack cycles",
            dir.display(),
            ops.nights,
            ops.intrusions,
            ops.expelled,
            ops.flight_hours,
            ops.pack_cycles
        );
        println!(
            "cost: {cur} {:.2} fixed share + {:.2} battery wear + {:.2} motor wear; {cur} {:.2} per night",
            o.fixed, o.battery_wear, o.motor_wear, o.per_night
        );
        match o.per_expelled_intrusion {
            Some(x) => println!("per expelled intrusion: {cur} {x:.2}"),
            None => println!("per expelled intrusion: undefined (none expelled)"),
        }
    }
    Ok(())
}

fn print_campaign_summary(s: &ehc::campaign::CampaignSummary) {
    let secs = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.0} s"));
    println!(
        "{}: {} runs from seed {}{}: {} expelled ({:.1}%, 95% CI {:.1}-{:.1}%), median time to expel {}, p90 {}",
        s.scenario,
        s.runs,
        s.seed,
        s.shard.map_or(String::new(), |k| format!(" (shard {k})")),
        s.expelled,
        100.0 * s.success_rate,
        100.0 * s.success_rate_95[0],
        100.0 * s.success_rate_95[1],
        secs(s.median_time_to_expel_s),
        secs(s.p90_time_to_expel_s)
    );
    println!(
        "min drone-elephant distance {}, lowest battery {}, below reserve {}, crashes {}, errors {}, failsafes {:?}, median trajectory match {} (mean stand-off error {})",
        s.min_distance_m.map_or("-".into(), |d| format!("{d:.1} m")),
        s.battery_min.map_or("-".into(), |b| format!("{:.0}%", 100.0 * b)),
        s.below_reserve,
        s.crashes,
        s.errors,
        s.failsafes,
        s.median_trajectory_match.map_or("-".into(), |m| format!("{:.0}%", 100.0 * m)),
        s.median_standoff_error_m.map_or("-".into(), |m| format!("{m:.2} m"))
    );
}

/// `ehc campaign merge`: the configuration is the one given, else the one the first shard
/// recorded (its files, reloaded; the hash check catches a file changed since).
fn merge_command(
    dirs: &[PathBuf],
    out: &std::path::Path,
    scenario: Option<PathBuf>,
    config: Option<PathBuf>,
    plots: bool,
) -> Result<()> {
    if std::env::var_os("EHC_LOG").is_none() {
        log::set_max_level(log::LevelFilter::Warn);
    }
    let first = dirs.first().context("merge: give at least one shard folder")?;
    let manifest = ehc::campaign::records::Manifest::read(first)?;
    let base = config.or(manifest.config_file.clone()).unwrap_or_else(default_config_path);
    let scenario = scenario.or(manifest.scenario_file.clone()).unwrap_or_else(default_scenario_path);
    let mut cfg = load(&base, Some(&scenario))?;
    if let Some(d) = manifest.duration_s {
        cfg.scenario.duration_s = d;
    }
    let started = std::time::Instant::now();
    let merged = ehc::campaign::merge_campaigns(dirs, &cfg, out, plots)?;
    print_campaign_summary(&merged.folder.summary);
    let runs = merged.folder.summary.runs;
    println!(
        "merged {} shards in {:.1} s; the runs took {:.0} core-seconds: {:.0} runs per core-hour",
        merged.shards,
        started.elapsed().as_secs_f64(),
        merged.run_seconds,
        if merged.run_seconds > 0.0 { runs as f64 * 3600.0 / merged.run_seconds } else { 0.0 }
    );
    for f in &merged.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn print_tag_budget(tags: &ehc_sim::tag_device::TagsConfig) {
    let p = &tags.power;
    let duty = tags.duty_cycle();
    let b = p.budget(&duty);
    println!(
        "collar duty cycle: awake {:.2} h/day, {:.2} reports/s awake, beacon listen every {:.1} s asleep",
        p.awake_hours_per_day, tags.report_rate_hz, tags.listen_period_s
    );
    println!("  asleep  {:8.3} mA  ({:.3} mW at {:.1} V)", b.asleep_ma, b.asleep_ma * p.rail_v, p.rail_v);
    println!("  awake   {:8.3} mA  ({:.1} mW)", b.awake_ma, b.awake_ma * p.rail_v);
    println!("  average {:8.3} mA  = {:.2} mW", b.average_ma, b.average_mw);
    println!(
        "bank {:.0} mAh at {:.1} V ({:.1} Wh): {:.0} days",
        p.bank_capacity_mah,
        p.bank_voltage_v,
        p.bank_capacity_mah * p.bank_voltage_v / 1000.0,
        b.life_days
    );
    for v in [5.0f32, 3.7] {
        if (v - p.bank_voltage_v).abs() > 1e-3 {
            let mut other = p.clone();
            other.bank_voltage_v = v;
            println!(
                "  (if the {:.0} mAh are counted at {v:.1} V: {:.0} days)",
                p.bank_capacity_mah,
                other.budget(&duty).life_days
            );
        }
    }
}

fn bench_sim(cfg: &ehc::config::EhcConfig, duration: Option<f64>, repeat: u32) -> Result<()> {
    let options = RunOptions { out_dir: None, duration_s: duration, ..RunOptions::default() };
    let mut factors = Vec::new();
    let mut cpu_factors = Vec::new();
    for i in 0..repeat.max(1) {
        let output = run_scenario(cfg, &options).context("benchmark run")?;
        let r = output.report;
        let steps = r.steps.max(1) as f64;
        println!(
            "run {}: {} steps, {:.0} s simulated in {:.3} s wall: {:.0}x real time, {:.2} us/step",
            i + 1,
            r.steps,
            r.sim_seconds,
            r.wall_seconds,
            r.real_time_factor,
            r.wall_seconds * 1e6 / steps
        );
        // The thread's CPU time: what the run cost, whatever else the machine was doing.
        if let Some(cpu) = output.cpu_seconds.filter(|c| *c > 0.0) {
            println!(
                "       thread CPU {:.3} s: {:.0}x real time, {:.0} steps/s, {:.2} us/step",
                cpu,
                r.sim_seconds / cpu,
                steps / cpu,
                cpu * 1e6 / steps
            );
            cpu_factors.push(r.sim_seconds / cpu);
        }
        factors.push(r.real_time_factor);
    }
    factors.sort_by(f64::total_cmp);
    cpu_factors.sort_by(f64::total_cmp);
    println!(
        "scenario {}: median real-time factor {:.0}x wall{} (camera: {})",
        cfg.scenario.name,
        factors[factors.len() / 2],
        cpu_factors.get(cpu_factors.len() / 2).map_or(String::new(), |f| format!(", {f:.0}x thread CPU")),
        match (cfg.sim.camera.enabled, cfg.sim.camera.output) {
            (false, _) => "off",
            (true, ehc_sim::camera::CameraOutput::Truth) => "truth only, no pixels",
            (true, ehc_sim::camera::CameraOutput::Pixels) => "rendering pixels",
        }
    );
    match peak_rss_bytes() {
        Some(b) => println!("peak memory (VmHWM) {:.1} MB", b as f64 / 1e6),
        None => println!("peak memory: unknown on this platform"),
    }
    Ok(())
}
