//! # ehc — drones that keep wild elephants out of farms
//!
//! The application crate: it composes the plugins under `plugins/` into one Bevy app, loads the
//! layered configuration, runs simulated scenarios and writes their report, trajectory log and
//! map. The CLI (`src/main.rs`) is a thin layer over [`run::run_scenario`].
//!
//! * [`config`] — the whole configuration, `configs/default.toml` + a scenario overlay.
//! * [`cost`] — `ehc cost`: the annual cost table and the cost of simulated operations.
//! * [`app`] — the autonomy plugins (shared by every backend) plus the simulated backend.
//! * [`campaign`] — `ehc campaign`: randomized runs in parallel, sharded, resumable and merged;
//!   `summary.json` and plots.
//! * [`record`] — outcome metrics and `trajectories.csv` from the simulator's ground truth.
//! * [`report`] — `report.json`.
//! * [`plot`] — `map.png`.
//! * [`hardware`] — `ehc run`: the same autonomy against MAVLink, the serial XBee, a camera and
//!   a sound player.
//! * [`logging`] — the CLI's `log` backend (stderr, `EHC_LOG`).
//! * [`output`] — every output file written under a temporary name and renamed into place.
//! * [`detect`] — `ehc detect` and `ehc bench detector`: the real network on an image or video.
//! * [`render`] — `ehc render`: the simulated camera's frames and ground truth, MOTChallenge layout.
//! * [`detector_eval`] — `ehc detector-eval`: the real detector on labelled images, by box size,
//!   and the `[detector.simulated]` overlay fitted to it.
//! * [`replay`] — `ehc replay`: the real detector and the tracker on recorded footage, at full speed.
//! * [`run`] — [`run::Simulation`] (step it yourself, as tests do) and [`run::run_scenario`].
//! * [`track`] — `ehc track --images`: the flow + association pipeline on an image sequence
//!   ([`track::TrackingPipeline`], shared with [`replay`]).
pub mod app;
pub mod campaign;
pub mod config;
pub mod cost;
pub mod detect;
pub mod detector_eval;
pub mod hardware;
pub mod logging;
pub mod output;
pub mod plot;
pub mod record;
pub mod render;
pub mod replay;
pub mod report;
pub mod run;
pub mod track;
