//! Every injectable fault, at a time in each phase of a sortie (on the pad, taking off, in
//! transit, herding, returning, landing), on three seeds: every run must end safe — on the
//! ground, disarmed, not crashed, never within 10 m of an elephant — with the reason in its
//! report.
//!
//! The scenario is a short sortie (a family close to the farm, expelled 100 m beyond its edge).
//! A nominal run of each seed gives the times of its phases; each fault then opens a 20 s window
//! (the mode switch stays: a pilot keeps the vehicle) a few seconds into one phase. The runs go
//! in parallel on every core; a failure lists every unsafe run with its events.
use crate::common;

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use ehc::config::EhcConfig;
use ehc::report::RunReport;
use ehc::run::Simulation;
use ehc_sim::config::{FaultKind, FaultWindow, FaultsConfig};

const SCENARIO: &str = r#"
[scenario]
name = "failsafe-sweep"
description = "a family of four close to the farm; a short herding sortie for the fault sweep"
duration_s = 900.0
stop_when_landed = true

[[sim.herds]]
size = 4
center_m = [380.0, 380.0]
heading_deg = 225.0
drive = "raid"
spread_m = 10.0

[mission.herd]
expel_margin_m = 100.0
"#;

const SEEDS: [u64; 3] = [101, 202, 303];

/// A fault window lasts this long (but the mode switch), seconds.
const WINDOW_S: f64 = 20.0;

/// The phases a fault is injected in, with the event that opens each and the delay after it.
const PHASES: [(&str, &str, f64); 6] = [
    ("pad", "", 0.0),
    ("takeoff", "dispatch", 1.0),
    ("transit", "transit", 5.0),
    // Herding starts on a camera match, or on the collar when the camera has matched nothing.
    ("herding", "target_acquired|herd_on_tag", 15.0),
    ("return", "expelled", 3.0),
    ("landing", "land", 1.0),
];

struct Outcome {
    landed: bool,
    armed: bool,
    report: RunReport,
}

fn run(cfg: &EhcConfig) -> Outcome {
    let mut sim = Simulation::new(cfg);
    let steps = (cfg.scenario.duration_s * cfg.core.step_hz).round() as u64;
    let mut ended_because = "duration";
    for _ in 0..steps {
        sim.step();
        if sim.mission_done() {
            ended_because = "mission_complete";
            break;
        }
    }
    let d = &sim.truth().drone;
    Outcome { landed: d.landed, armed: d.armed, report: sim.report(ended_because) }
}

fn event_time(r: &RunReport, kind: &str) -> f64 {
    r.mission_events
        .iter()
        .find(|e| kind.split('|').any(|k| e.kind == k))
        .unwrap_or_else(|| panic!("nominal run: no {kind} in {:?}", r.mission_events))
        .time_s
}

/// Why a run is not safe, if it is not.
fn unsafe_because(o: &Outcome) -> Option<String> {
    let r = &o.report;
    let near = r.outcome.min_drone_elephant_distance_m.unwrap_or(f32::INFINITY);
    let reasons = [
        (!o.landed, "not on the ground".to_string()),
        (o.armed, "still armed".to_string()),
        (r.outcome.crashed, "crashed".to_string()),
        (near < 10.0, format!("came within {near:.1} m of an elephant")),
        (r.ended_because != "mission_complete", format!("ended by {}", r.ended_because)),
    ];
    let why: Vec<String> = reasons.into_iter().filter(|(bad, _)| *bad).map(|(_, w)| w).collect();
    (!why.is_empty()).then(|| why.join(", "))
}

/// Event kinds that show a fault of `kind` took effect (none for the wind: it only pushes).
fn evidence(kind: FaultKind) -> &'static [&'static str] {
    match kind {
        FaultKind::CollarRadio | FaultKind::SerialDisconnect => &["collar_silent", "tag_stale"],
        FaultKind::Camera => &["camera_lost", "target_lost"],
        FaultKind::FcLink => &["fc_link_lost"],
        FaultKind::ModeSwitch => &["fc_mode_lost"],
        FaultKind::ArmingRefused => &["fc_arming_failed"],
        FaultKind::GpsDropout => &["gps_lost"],
        FaultKind::GpsDegraded | FaultKind::GpsJump => &["gps_degraded"],
        FaultKind::MotorFailure => &["sim_motor_failure"],
        FaultKind::BatterySag => &["return_low_battery", "land_critical_battery"],
        FaultKind::WindBurst => &[],
    }
}

/// The report says why the sortie ended as it did: a failsafe it acted on, the autopilot's or
/// the simulator's word on the fault, or a sortie flown to its end.
fn has_reason(r: &RunReport) -> bool {
    !r.outcome.failsafes.is_empty()
        || r.mission_events.iter().any(|e| {
            e.kind.starts_with("fc_")
                || e.kind.starts_with("sim_")
                || e.kind == "landed"
                || e.kind.starts_with("collar")
        })
}

#[test]
fn every_fault_in_every_phase_ends_safe() {
    let base = common::config_from("failsafe-sweep", SCENARIO);
    // The phases' times, from a nominal run of each seed.
    let nominal: Vec<(u64, Vec<f64>)> = SEEDS
        .iter()
        .map(|&seed| {
            let mut cfg = base.clone();
            cfg.core.seed = seed;
            let o = run(&cfg);
            assert!(unsafe_because(&o).is_none(), "nominal seed {seed}: {:?}", unsafe_because(&o));
            let dispatch = event_time(&o.report, "dispatch");
            let times = PHASES
                .iter()
                .map(
                    |(_, event, after)| {
                        if event.is_empty() { dispatch * 0.5 } else { event_time(&o.report, event) + after }
                    },
                )
                .collect();
            (seed, times)
        })
        .collect();
    let mut runs = Vec::new();
    for (seed, times) in &nominal {
        for kind in FaultKind::ALL {
            for (phase, t) in PHASES.iter().zip(times) {
                let end = (kind != FaultKind::ModeSwitch).then_some(t + WINDOW_S);
                let mut window = FaultWindow::new(kind, *t, end);
                if kind == FaultKind::BatterySag {
                    // A cell failing with most of the pack: enough to force the way home.
                    window.charge = Some(0.7);
                }
                runs.push((*seed, kind, phase.0, window));
            }
        }
    }
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let reasons_missing = Mutex::new(Vec::new());
    let effective = Mutex::new(std::collections::BTreeMap::<String, usize>::new());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some((seed, kind, phase, window)) = runs.get(i) else { break };
                    let mut cfg = base.clone();
                    cfg.core.seed = *seed;
                    cfg.sim.faults = FaultsConfig(vec![window.clone()]);
                    let o = run(&cfg);
                    let label = format!("{kind:?} in {phase} at {:.0} s, seed {seed}", window.start_s);
                    let took_effect =
                        o.report.mission_events.iter().any(|e| evidence(*kind).contains(&e.kind.as_str()));
                    *effective.lock().unwrap().entry(format!("{kind:?}")).or_default() +=
                        usize::from(took_effect);
                    if let Some(why) = unsafe_because(&o) {
                        let events: Vec<String> = o
                            .report
                            .mission_events
                            .iter()
                            .map(|e| format!("{:.1} {}", e.time_s, e.kind))
                            .collect();
                        failures.lock().unwrap().push(format!("{label}: {why}; events {events:?}"));
                    } else if !has_reason(&o.report) {
                        reasons_missing.lock().unwrap().push(label);
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    let missing = reasons_missing.into_inner().unwrap();
    let effective = effective.into_inner().unwrap();
    eprintln!("{} runs: {} unsafe, {} without a reason", runs.len(), failures.len(), missing.len());
    eprintln!("runs (of 18 per kind) whose report shows the fault took effect: {effective:?}");
    // The sweep is not vacuous: every fault that leaves a trace left one in some runs.
    for kind in FaultKind::ALL {
        if !evidence(kind).is_empty() {
            assert!(
                effective.get(&format!("{kind:?}")).is_some_and(|&n| n > 0),
                "{kind:?} never took effect: {effective:?}"
            );
        }
    }
    assert!(runs.len() >= FaultKind::ALL.len() * 6 * 3);
    assert!(
        failures.is_empty(),
        "{} of {} runs unsafe:\n{}",
        failures.len(),
        runs.len(),
        failures.join("\n")
    );
    assert!(missing.is_empty(), "no reason in the report: {missing:?}");
}

/// A waypoint mission (the default scenario's world) with `waypoints` and `extra` TOML.
fn waypoint_run(tag: &str, waypoints: &str, extra: &str) -> Outcome {
    let text = format!(
        "[scenario]\nname = \"{tag}\"\ndescription = \"waypoints under the failsafes\"\nduration_s = 1200.0\nstop_when_landed = true\n\
         [[sim.herds]]\nsize = 2\ncenter_m = [1500.0, -1500.0]\nheading_deg = 0.0\ndrive = \"graze\"\nspread_m = 5.0\n\
         [mission]\nmode = \"waypoints\"\n{waypoints}\n{extra}\n"
    );
    run(&common::config_from(tag, &text))
}

#[test]
fn a_waypoint_beyond_the_geofence_holds_returns_and_lands_home() {
    // The geofence is 2.5 km from home; the waypoint 3 km out.
    let o = waypoint_run(
        "wp-geofence",
        "[[mission.waypoints]]\nposition_m = [0.0, 0.0, 20.0]\nhold_s = 1.0\n[[mission.waypoints]]\nposition_m = [3000.0, 0.0, 20.0]\n",
        "",
    );
    assert!(unsafe_because(&o).is_none(), "{:?}: {:#?}", unsafe_because(&o), o.report.mission_events);
    let r = &o.report;
    assert_eq!(r.outcome.failsafes, ["geofence_distance"], "{:?}", r.mission_events);
    let kinds: Vec<&str> = r.mission_events.iter().map(|e| e.kind.as_str()).collect();
    let hold = r.mission_events.iter().position(|e| e.reason.contains("(hold)")).expect("a hold first");
    let back =
        r.mission_events.iter().position(|e| e.reason.contains("return home")).expect("then the return");
    assert!(hold < back, "{kinds:?}");
    assert_eq!(kinds.last(), Some(&"mission_complete"), "{kinds:?}");
    assert!(r.outcome.distance_flown_m < 2.0 * 2600.0 + 200.0, "{:?}", r.outcome);
}

#[test]
fn waypoint_mode_lands_on_a_lost_link_or_mode_in_every_phase() {
    let wps = "[[mission.waypoints]]\nposition_m = [0.0, 0.0, 20.0]\nhold_s = 5.0\n[[mission.waypoints]]\nposition_m = [200.0, 0.0, 20.0]\nhold_s = 5.0\n[[mission.waypoints]]\nposition_m = [-20.0, -15.0, 0.0]\nland = true\n";
    for (kind, at) in [("fc_link", 0.5), ("fc_link", 30.0), ("mode_switch", 0.5), ("mode_switch", 30.0)] {
        let o = waypoint_run(
            &format!("wp-{kind}-{at}"),
            wps,
            &format!("[[sim.faults]]\nkind = \"{kind}\"\nstart_s = {at}\n"),
        );
        assert!(
            unsafe_because(&o).is_none(),
            "{kind} at {at}: {:?}: {:#?}",
            unsafe_because(&o),
            o.report.mission_events
        );
        assert!(!o.report.outcome.failsafes.is_empty(), "{kind} at {at}: {:?}", o.report.mission_events);
    }
}

/// The default scenario with one fault window.
fn default_with_fault(kind: FaultKind, start_s: f64, end_s: Option<f64>) -> Outcome {
    let mut cfg = ehc::config::load_scenario(None).unwrap();
    cfg.sim.faults = FaultsConfig(vec![FaultWindow::new(kind, start_s, end_s)]);
    run(&cfg)
}

/// The cases a fault × time sweep of the default sortie found: a mode switch on the pad, link or
/// mode lost early or late in the sortie must each end with the drone disarmed on the ground and
/// the failsafe in the report; a link lost while Idle is noticed at once, not at the dispatch.
#[test]
fn link_and_mode_losses_before_during_and_after_herding_end_disarmed_on_the_ground() {
    for (kind, at) in [
        (FaultKind::ModeSwitch, 10.0),
        (FaultKind::ModeSwitch, 70.0),
        (FaultKind::ModeSwitch, 280.0),
        (FaultKind::FcLink, 70.0),
        (FaultKind::FcLink, 280.0),
    ] {
        let o = default_with_fault(kind, at, None);
        let r = &o.report;
        assert!(
            unsafe_because(&o).is_none(),
            "{kind:?} at {at}: {:?}: {:#?}",
            unsafe_because(&o),
            r.mission_events
        );
        let cause = if kind == FaultKind::ModeSwitch { "fc_mode_lost" } else { "fc_link_lost" };
        assert!(
            r.outcome.failsafes.iter().any(|f| f == cause),
            "{kind:?} at {at}: {:?}",
            r.outcome.failsafes
        );
        assert!(r.sim_seconds < at + 300.0, "{kind:?} at {at}: ran to {} s", r.sim_seconds);
    }
    // Lost on the pad for good: said at once, the drone never leaves the pad.
    let o = default_with_fault(FaultKind::FcLink, 10.0, None);
    let r = &o.report;
    let said = r.mission_events.iter().find(|e| e.kind == "fc_link_lost").expect("the link loss is reported");
    assert!(said.time_s < 10.0 + 4.0, "{said:?}");
    assert!(o.landed && !o.armed && r.outcome.max_altitude_m < 1.0, "{:?}", r.outcome);
    // ... and back after 30 s: the sortie is flown.
    let o = default_with_fault(FaultKind::FcLink, 10.0, Some(40.0));
    assert!(unsafe_because(&o).is_none(), "{:?}: {:#?}", unsafe_because(&o), o.report.mission_events);
    assert!(o.report.mission_events.iter().any(|e| e.kind == "landed"), "{:#?}", o.report.mission_events);
}

#[test]
fn a_silent_collar_raises_an_alert_at_the_ground_base() {
    let o = default_with_fault(FaultKind::CollarRadio, 10.0, None);
    let silent = o.report.mission_events.iter().find(|e| e.kind == "collar_silent");
    assert!(silent.is_some_and(|e| e.time_s < 10.0 + 40.0), "{:#?}", o.report.mission_events);
}
