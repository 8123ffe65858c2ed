//! A mission transition applies once, however many fixed steps one frame runs: on the wall
//! clock (`ehc run`) a slow frame runs two control steps before Bevy applies the state
//! decided in the first, and the second must not decide, log and count it again.

use std::time::Duration;

use bevy::time::TimeUpdateStrategy;
use ehc::config::load_scenario;
use ehc::record::RunRecorder;
use ehc::run::Simulation;
use ehc_mission::Sortie;

#[test]
fn two_fixed_steps_in_one_frame_log_each_transition_once() {
    let cfg = load_scenario(None).unwrap();
    let mut sim = Simulation::new(&cfg);
    // Every frame now owes two control steps.
    let period = Duration::from_secs_f64(2.0 / cfg.core.step_hz);
    sim.app.insert_resource(TimeUpdateStrategy::ManualDuration(period));
    let landed = |sim: &Simulation| {
        sim.app.world().resource::<RunRecorder>().events.iter().any(|e| e.kind == "landed")
    };
    while sim.time_s() < 1500.0 && !landed(&sim) {
        sim.step();
    }
    let events = &sim.app.world().resource::<RunRecorder>().events;
    let kinds: Vec<&str> = events.iter().map(|e| e.kind.as_str()).collect();
    assert!(kinds.contains(&"landed"), "the sortie did not end: {kinds:?}");
    for kind in ["dispatch", "transit", "acquire", "land", "landed"] {
        assert_eq!(kinds.iter().filter(|k| **k == kind).count(), 1, "{kind}: {kinds:?}");
    }
    let twice: Vec<_> = events
        .windows(2)
        .filter(|w| w[0].kind == w[1].kind && w[0].reason == w[1].reason && w[1].time_s - w[0].time_s < 0.1)
        .map(|w| (&w[0].kind, w[0].time_s, w[1].time_s))
        .collect();
    assert!(twice.is_empty(), "logged twice: {twice:?}");
    assert_eq!(sim.app.world().resource::<Sortie>().completed, 1);
}
