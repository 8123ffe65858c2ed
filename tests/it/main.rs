//! ehc's integration tests, one module per subject, linked into one test binary so the suite
//! links Bevy, rapier and OpenCV once (`cargo test --test it`; filter by module path, e.g.
//! `cargo test --test it herding::`).
mod common;

mod architecture;
mod autopilot_timing;
mod camera;
mod campaign;
mod campaign_shards;
mod cli;
mod closed_loop_tracking;
mod config_fuzz;
mod configs;
mod detect_cli;
mod detector_eval;
mod determinism;
mod drone_dynamics;
mod elephants;
mod failsafe_sweep;
mod ground_base;
mod hardware_run;
mod herding;
mod replay;
mod sensors;
mod sim_outputs;
mod slurm_local;
mod tracking;
mod transitions_once;
mod zoom_tiles;
