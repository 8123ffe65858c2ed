//! The clock: one fixed control step, advanced by simulated or wall-clock time.
//!
//! * [`ClockMode::Simulated`]: every `App::update()` advances time by exactly one step
//!   (`TimeUpdateStrategy::ManualDuration` equal to the `Time<Fixed>` period), so a run goes as
//!   fast as the CPU allows and is bit-for-bit reproducible for a seed.
//! * [`ClockMode::WallClock`]: Bevy's automatic clock; `FixedUpdate` catches up with real time, as
//!   on the drone.
use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use serde::Deserialize;

use crate::config::{Validate, Validator};
use crate::messages::register_messages;
use crate::rng::SeededRng;
use crate::schedule::configure_phases;

/// CPU time the calling thread has run, nanoseconds (`CLOCK_THREAD_CPUTIME_ID`), for benchmarks:
/// a busy shared machine disturbs it far less than wall time, and unlike the run time in
/// `/proc/thread-self/schedstat` (which advances only at scheduler ticks on some kernels, 4 ms
/// steps on this project's machines) it is precise. `None` if the clock cannot be read.
pub fn thread_cpu_ns() -> Option<u64> {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid, writable timespec; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    (rc == 0).then(|| t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64)
}

/// How time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// One fixed step per `App::update()`, as fast as possible (simulation, tests).
    #[default]
    Simulated,
    /// Real time (hardware).
    WallClock,
}

/// `[core]`: the control step and the seed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoreConfig {
    /// Control (and physics) step rate, Hz. 30 Hz matches the camera's 30 frames per second, so
    /// each step sees at most one new frame.
    pub step_hz: f64,
    /// Seed of every random stream in a simulated run.
    pub seed: u64,
    /// `simulated` or `wall_clock`.
    #[serde(default)]
    pub clock: ClockMode,
}

impl Default for CoreConfig {
    fn default() -> Self {
        Self { step_hz: 30.0, seed: 1, clock: ClockMode::Simulated }
    }
}

impl Validate for CoreConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("step_hz", self.step_hz, 1.0, 1000.0);
    }
}

/// The index of the current control step and its length; `elapsed_s` is exact (index × dt), not
/// an accumulated float.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct ControlStep {
    /// Steps completed before this one (0 during the first step).
    pub index: u64,
    /// Step length, seconds.
    pub dt_s: f64,
}

impl ControlStep {
    /// Time at the start of this step, seconds since the run began.
    pub fn elapsed_s(&self) -> f64 {
        self.index as f64 * self.dt_s
    }
}

/// Sets up phases, messages, clock and seeded randomness. Add it once, before other ehc plugins.
#[derive(Debug, Clone)]
pub struct EhcCorePlugin {
    /// Step rate, seed and clock mode.
    pub config: CoreConfig,
}

impl EhcCorePlugin {
    /// A simulated clock at `step_hz` with `seed`.
    pub fn simulated(step_hz: f64, seed: u64) -> Self {
        Self { config: CoreConfig { step_hz, seed, clock: ClockMode::Simulated } }
    }
}

impl Plugin for EhcCorePlugin {
    fn build(&self, app: &mut App) {
        let period = Duration::from_secs_f64(1.0 / self.config.step_hz);
        app.insert_resource(Time::<Fixed>::from_duration(period));
        if self.config.clock == ClockMode::Simulated {
            app.insert_resource(TimeUpdateStrategy::ManualDuration(period));
        }
        app.insert_resource(SeededRng::new(self.config.seed));
        // index starts at u64::MAX so the first FixedFirst increment makes it 0.
        app.insert_resource(ControlStep { index: u64::MAX, dt_s: period.as_secs_f64() });
        app.add_systems(FixedFirst, advance_control_step);
        configure_phases(app);
        register_messages(app);
    }
}

fn advance_control_step(mut step: ResMut<ControlStep>) {
    step.index = step.index.wrapping_add(1);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_update_runs_exactly_one_fixed_step() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)));
        for _ in 0..10 {
            app.update();
        }
        // The first update only initialises time (delta 0); each later one is one step.
        let step = app.world().resource::<ControlStep>();
        assert_eq!(step.index, 8, "ControlStep.index counts from 0");
        // dt is 1/30 s rounded to whole nanoseconds, as `Time<Fixed>` uses it.
        assert!((step.elapsed_s() - 8.0 / 30.0).abs() < 1e-6);
    }
}
