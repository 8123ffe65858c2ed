//! The herding mission end to end on the simulated world: the default sortie expels its family,
//! and each failsafe, triggered on purpose, ends with the drone on the ground, safe, and the
//! reason in the report.
use crate::common;

use ehc::config::{EhcConfig, load_scenario};
use ehc::report::RunReport;
use ehc::run::{RunOptions, Simulation, run_scenario};
use ehc_mission::sensing::Sensing;
use ehc_mission::{MissionState, Sortie};

use bevy::prelude::*;

/// The default scenario with `extra` TOML overlaid on it (the default scenario's own text first).
fn default_with(tag: &str, extra: &str) -> EhcConfig {
    let base =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/default.toml"))
            .unwrap();
    common::config_from(tag, &format!("{base}\n{extra}"))
}

fn run(cfg: &EhcConfig) -> RunReport {
    run_scenario(cfg, &RunOptions::default()).unwrap().report
}

fn kinds(r: &RunReport) -> Vec<&str> {
    r.mission_events.iter().map(|e| e.kind.as_str()).collect()
}

/// On the ground, disarmed, not crashed, never near an elephant.
fn assert_safe(r: &RunReport) {
    assert_eq!(r.ended_because, "mission_complete", "{:#?}", r.mission_events);
    assert!(!r.outcome.crashed, "{:?}", r.outcome);
    let d = r.outcome.min_drone_elephant_distance_m.unwrap();
    assert!(d >= 10.0, "the drone came within {d} m of an elephant");
    assert!(r.outcome.battery_min > 0.05, "{:?}", r.outcome);
}

fn position_of_event(r: &RunReport, kind: &str) -> usize {
    kinds(r).iter().position(|k| *k == kind).unwrap_or_else(|| panic!("no {kind} in {:?}", kinds(r)))
}

/// Checks of a sortie that expelled its family and landed home; `found` is how Acquire ended.
fn assert_expelled_sortie(r: &RunReport, found: &str) {
    assert_safe(r);
    // The whole sortie, in order, every transition with its reason.
    // `found` may name alternatives, `a|b`: the first that happened.
    let found = found.split('|').find(|k| kinds(r).contains(k)).unwrap_or(found);
    let order = ["dispatch", "transit", "acquire", found, "expelled", "land", "landed"];
    let at: Vec<usize> = order.iter().map(|k| position_of_event(r, k)).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{:?}", kinds(r));
    assert!(r.mission_events.iter().all(|e| e.reason.contains(" → ")), "{:#?}", r.mission_events);
    let o = &r.outcome;
    assert!(o.expelled, "{o:?}");
    assert!(o.expelled_min_outside_m.unwrap() >= 280.0, "{o:?}");
    let t = o.time_to_expel_s.unwrap();
    assert!(t > 30.0 && t < 600.0, "{t}");
    assert!(o.herding_s > 30.0, "{o:?}");
    assert!(o.battery_min >= o.battery_reserve, "{o:?}");
    assert_eq!(o.final_state, "Idle");
    assert!(o.failsafes.is_empty(), "{:?}", o.failsafes);
    assert_eq!(o.elephants_inside_at_end, 0);
}

#[test]
fn the_default_sortie_expels_the_family_and_lands_home() {
    // The detector as measured on real elephants: the camera confirms a track now and then, and
    // loses it; the drone herds on the collar in between (`sensing_tag_only`) and expels the
    // family all the same.
    let r = run(&load_scenario(None).unwrap());
    assert_expelled_sortie(&r, "target_acquired|herd_on_tag");
    assert!(kinds(&r).contains(&"sensing_tag_only"), "{:?}", kinds(&r));
    // Held metres from the ideal stand-off point (a mean of 13 m here): the matriarch's collar
    // is not the family's centre and the camera sees too little of the family to say where that
    // is. A regression bound.
    assert!(r.outcome.mean_standoff_error_m.unwrap() < 16.0, "{:?}", r.outcome);
}

#[test]
fn with_a_clear_camera_the_drone_holds_the_ideal_standoff_point() {
    let r = run(&default_with("clear-camera", CLEAR_CAMERA));
    assert_expelled_sortie(&r, "target_acquired");
    // Held near the ideal stand-off point (a mean of 1.26 m here, within 1 m 72% of the time:
    // the fitted detector's loose boxes remain). A regression bound.
    let o = &r.outcome;
    assert!(o.trajectory_match.unwrap() >= 0.6 && o.mean_standoff_error_m.unwrap() < 1.5, "{o:?}");
}

#[test]
fn low_battery_returns_home_with_the_reserve() {
    // A pack good for six minutes of hover: the reserve runs out while herding.
    let cfg = default_with("low-battery", "[sim.battery]\nhover_endurance_min = 6.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let i = position_of_event(&r, "return_low_battery");
    assert!(i > position_of_event(&r, "dispatch"));
    assert_eq!(kinds(&r)[kinds(&r).len() - 2..], ["land", "landed"], "{:?}", kinds(&r));
    assert!(r.outcome.failsafes.contains(&"return_low_battery".to_string()));
    // Home with (about) the reserve left, not empty.
    assert!(r.outcome.battery_min >= r.outcome.battery_reserve - 0.05, "{:?}", r.outcome);
    assert!(!r.outcome.expelled);
}

#[test]
fn a_lost_camera_leaves_the_drone_herding_on_the_collar() {
    // The camera dies while herding: the drone holds the stand-off from the fused estimate (the
    // collar less the offset the camera taught it), the sound on, and still expels the family.
    let cfg = default_with(
        "camera-lost",
        &format!("{CLEAR_CAMERA}[[sim.faults]]\nkind = \"camera\"\nstart_s = 150.0\n"),
    );
    let r = run(&cfg);
    assert_safe(&r);
    let i = position_of_event(&r, "sensing_tag_only");
    let e = &r.mission_events[i];
    assert!(e.time_s > 150.0 && e.time_s < 150.0 + 9.5, "{e:?}");
    assert!(e.reason.contains("camera_and_tag → tag_only") && e.reason.contains("herd unseen"), "{e:?}");
    assert!(i < position_of_event(&r, "expelled"), "{:?}", kinds(&r));
    assert!(!kinds(&r).contains(&"target_lost"), "{:?}", kinds(&r));
    assert!(r.outcome.expelled && r.outcome.expelled_min_outside_m.unwrap() >= 280.0, "{:?}", r.outcome);
}

#[test]
fn stale_tags_leave_the_drone_on_the_visual_target() {
    // The collars' radio fails once the family is found: the drone herds on what it sees.
    let cfg = default_with(
        "radio-lost",
        &format!("{CLEAR_CAMERA}[[sim.faults]]\nkind = \"collar_radio\"\nstart_s = 135.0\n"),
    );
    let r = run(&cfg);
    assert_safe(&r);
    let stale = position_of_event(&r, "tag_stale");
    let camera_only = position_of_event(&r, "sensing_camera_only");
    let e = &r.mission_events[camera_only];
    assert!(e.reason.contains("collar: no fix for"), "{e:?}");
    assert!(stale < position_of_event(&r, "expelled"), "{:?}", kinds(&r));
    assert!(camera_only < position_of_event(&r, "expelled"), "{:?}", kinds(&r));
    assert!(r.outcome.expelled, "{:?}", r.outcome);
}

#[test]
fn with_neither_camera_nor_collar_the_drone_holds_climbs_to_search_then_returns() {
    // The collars' radio fails, then the camera: nothing is sensed of the herd. The drone holds,
    // goes back to search from the last estimate (higher, for a wider view), finds nothing, and
    // returns.
    let cfg = default_with(
        "both-lost",
        &format!(
            "{CLEAR_CAMERA}[[sim.faults]]\nkind = \"collar_radio\"\nstart_s = 135.0\n[[sim.faults]]\nkind = \"camera\"\nstart_s = 160.0\n[mission.herd]\nacquire_timeout_s = 40.0\nsearch_altitude_m = 40.0\n"
        ),
    );
    let r = run(&cfg);
    assert_safe(&r);
    let k = kinds(&r);
    let order =
        ["sensing_camera_only", "sensing_neither", "target_lost", "target_not_found", "land", "landed"];
    let at: Vec<usize> = order.iter().map(|o| position_of_event(&r, o)).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{k:?}");
    let neither = &r.mission_events[at[1]];
    let lost = &r.mission_events[at[2]];
    assert!(neither.time_s > 160.0, "{neither:?}");
    // Held for `neither_hold_s` (5 s) first.
    let held = lost.time_s - neither.time_s;
    assert!((5.0..5.5).contains(&held), "{neither:?} {lost:?}");
    assert!(lost.reason.contains("climb to search"), "{lost:?}");
    let gave_up = &r.mission_events[at[3]];
    assert!(gave_up.reason.contains("collar is silent"), "{gave_up:?}");
    // The search climbs to its 40 m (transit is at 30 m).
    assert!(r.outcome.max_altitude_m > 38.0, "{:?}", r.outcome);
    assert!(!r.outcome.expelled);
}

#[test]
fn a_geofence_breach_holds_then_returns() {
    // Home is only 600 m from the farm's edge region the family is pushed through.
    let cfg = default_with("geofence", "[mission.failsafe]\nmax_distance_from_home_m = 700.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let i = position_of_event(&r, "geofence_distance");
    let e = &r.mission_events[i];
    assert!(e.reason.contains("hold, then return"), "{e:?}");
    assert!(r.outcome.failsafes.contains(&"geofence_distance".to_string()));
    assert_eq!(kinds(&r).last(), Some(&"landed"));
}

#[test]
fn a_no_fly_zone_is_a_geofence_too() {
    let cfg = default_with(
        "no-fly",
        "[[mission.failsafe.no_fly_zones]]\nname = \"village\"\nvertices_m = [[100.0, 100.0], [300.0, 100.0], [300.0, 300.0], [100.0, 300.0]]\n",
    );
    let r = run(&cfg);
    assert_safe(&r);
    let i = position_of_event(&r, "geofence_no_fly");
    assert!(r.mission_events[i].reason.contains("village"), "{:?}", r.mission_events[i]);
}

#[test]
fn a_lost_flight_controller_link_lands_in_place() {
    // The companion link breaks mid-sortie: the mission says so and stops commanding; the
    // autopilot holds, then lands where it is.
    let cfg = default_with("fc-link", "[[sim.faults]]\nkind = \"fc_link\"\nstart_s = 150.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let i = position_of_event(&r, "fc_link_lost");
    assert!(r.mission_events[i].time_s > 150.0 && r.mission_events[i].time_s < 150.0 + 3.5);
    assert_eq!(r.outcome.final_state, "LinkLost");
    assert!(r.outcome.failsafes.contains(&"fc_link_lost".to_string()));
    assert!(r.outcome.max_altitude_m > 15.0);
}

#[test]
fn a_pilot_taking_the_mode_away_stops_the_mission_commanding() {
    // The autopilot leaves the companion mode mid-sortie (a pilot's switch): the mission yields
    // at once and commands nothing more; the autopilot holds, then lands where it is.
    let cfg = default_with("fc-mode", "[[sim.faults]]\nkind = \"mode_switch\"\nstart_s = 150.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let lost = position_of_event(&r, "fc_mode_lost");
    let e = &r.mission_events[lost];
    assert!((150.0..150.2).contains(&e.time_s), "{e:?}");
    // The backend's own event, then the mission's transition with its reason, in the same step.
    let yielded = &r.mission_events[lost + 1];
    assert!(yielded.reason.contains("→ Yielded") && yielded.reason.contains("pilot"), "{yielded:?}");
    assert!(yielded.time_s - e.time_s < 0.1, "{yielded:?}");
    assert_eq!(r.outcome.final_state, "Yielded");
    assert!(r.outcome.failsafes.contains(&"fc_mode_lost".to_string()), "{:?}", r.outcome.failsafes);
    assert!(r.outcome.max_altitude_m > 15.0);
}

#[test]
fn an_autopilot_that_will_not_arm_aborts_the_sortie_on_the_pad() {
    let cfg = default_with("fc-arm", "[[sim.faults]]\nkind = \"arming_refused\"\nstart_s = 0.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let k = kinds(&r);
    let refusals = k.iter().filter(|k| **k == "fc_arming_failed").count();
    assert_eq!(refusals, 3, "{k:?}");
    let i = position_of_event(&r, "takeoff_aborted");
    let e = &r.mission_events[i];
    assert!(e.reason.starts_with("Takeoff → Idle") && e.reason.contains("preflight"), "{e:?}");
    assert!(k[..i].contains(&"dispatch"), "{k:?}");
    assert_eq!(r.outcome.final_state, "Idle");
    assert!(r.outcome.failsafes.contains(&"takeoff_aborted".to_string()));
    assert!(r.outcome.max_altitude_m < 0.5, "{:?}", r.outcome);
    assert!(!r.outcome.expelled);
}

#[test]
fn sortie_heights_outside_the_geofence_are_a_config_error() {
    let dir = common::temp_dir("herd-heights");
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[mission.failsafe]\nmax_altitude_m = 25.0\n").unwrap();
    let err = ehc::config::load(&ehc::config::default_config_path(), Some(&path)).unwrap_err().to_string();
    assert!(err.contains("mission.herd.cruise_altitude_m") && err.contains("bad.toml"), "{err}");
}

/// A camera that sees the whole family at the herding geometry (recall 98% from 20 network px,
/// scores ~0.95): what the detector would need to confirm tracks every few frames. The forced
/// camera and collar losses below need the camera to have had the herd first.
const CLEAR_CAMERA: &str = "[detector.simulated.oblique_aerial]\np_max = 0.98\nsize_50_px = 20.0\nscore_logit_at_64px = 3.0\nscore_logit_std = 0.3\n";

#[test]
fn a_dead_matriarch_collar_is_herded_on_another_members_collar() {
    // The matriarch's collar never reports; the family's other collars do: the drone is sent to
    // one of them, wherever it walks in the family, and learns where the family is from it.
    let cfg = default_with("collar-dead", "[sim.tags]\ncollared = \"all\"\nmatriarch_collars_dead = true\n");
    let r = run(&cfg);
    assert_safe(&r);
    assert!(r.outcome.expelled && r.outcome.expelled_min_outside_m.unwrap() >= 280.0, "{:?}", r.outcome);
}

/// Per herding step where the fused estimate and each sensor's own estimate of the target's
/// family were available: squared errors of the herd's centre against the truth (fused, camera,
/// collar), with the sensing mode at that step.
fn estimate_errors(cfg: &EhcConfig) -> Vec<(Sensing, f32, Option<f32>, Option<f32>)> {
    let mut sim = Simulation::new(cfg);
    let mut out = Vec::new();
    while !sim.mission_done() && sim.time_s() < cfg.scenario.duration_s {
        sim.step();
        let world = sim.app.world();
        if *world.resource::<State<MissionState>>().get() != MissionState::Herd {
            continue;
        }
        let sortie = world.resource::<Sortie>();
        let truth = sim.truth();
        let now = truth.time_s;
        let (Some(tag), Some(estimate), Some(sensing)) =
            (sortie.target_tag, &sortie.estimate, sortie.sensing)
        else {
            continue;
        };
        let family =
            truth.elephants.iter().find(|e| ehc_sim::tags::tag_id_of_elephant(e.id) == tag).unwrap().family;
        let members: Vec<Vec2> =
            truth.elephants.iter().filter(|e| e.family == family).map(|e| e.position_m.truncate()).collect();
        let centre = members.iter().copied().sum::<Vec2>() / members.len() as f32;
        let fused = estimate.centre_at(now).distance_squared(centre);
        let camera =
            sortie.herd.filter(|e| now - e.stamp_s < 0.5).map(|e| e.position_m.distance_squared(centre));
        let collar = sortie
            .target_estimate()
            .filter(|e| now - e.stamp_s < 2.0)
            .map(|e| e.predict(now, 2.0).distance_squared(centre));
        out.push((sensing, fused, camera, collar));
    }
    out
}

fn rms(v: impl Iterator<Item = f32>) -> f32 {
    let (s, n) = v.fold((0.0f64, 0u32), |(s, n), x| (s + f64::from(x), n + 1));
    assert!(n > 100, "too few samples: {n}");
    (s / f64::from(n)).sqrt() as f32
}

#[test]
fn the_fused_estimate_is_no_worse_than_the_better_sensor_over_a_sortie() {
    // Camera and collar: over the steps where both measured the herd.
    let both = estimate_errors(&default_with("estimate-both", CLEAR_CAMERA));
    let steps = || both.iter().filter(|s| s.0 == Sensing::CameraAndTag && s.2.is_some() && s.3.is_some());
    let (fused, camera, collar) =
        (rms(steps().map(|s| s.1)), rms(steps().filter_map(|s| s.2)), rms(steps().filter_map(|s| s.3)));
    assert!(fused <= camera.min(collar) * 1.05, "fused {fused} m, camera {camera} m, collar {collar} m");
    // Collar only (the camera lost): the collar less the offset learnt beats the collar itself.
    let tag_only = estimate_errors(&default_with(
        "estimate-camera-lost",
        &format!("{CLEAR_CAMERA}[[sim.faults]]\nkind = \"camera\"\nstart_s = 150.0\n"),
    ));
    let steps = || tag_only.iter().filter(|s| s.0 == Sensing::TagOnly && s.3.is_some());
    let (fused, collar) = (rms(steps().map(|s| s.1)), rms(steps().filter_map(|s| s.3)));
    assert!(fused <= collar, "tag only: fused {fused} m, collar {collar} m");
    // Camera only (the collars' radio lost): no worse than the camera's own.
    let camera_only = estimate_errors(&default_with(
        "estimate-radio-lost",
        &format!("{CLEAR_CAMERA}[[sim.faults]]\nkind = \"collar_radio\"\nstart_s = 135.0\n"),
    ));
    let steps = || camera_only.iter().filter(|s| s.0 == Sensing::CameraOnly && s.2.is_some());
    let (fused, camera) = (rms(steps().map(|s| s.1)), rms(steps().filter_map(|s| s.2)));
    assert!(fused <= camera * 1.05, "camera only: fused {fused} m, camera {camera} m");
}
