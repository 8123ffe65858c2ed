//! The herding mission end to end on the simulated world: the default sortie expels its family,
//! and each failsafe, triggered on purpose, ends with the drone on the ground, safe, and the
//! reason in the report.
use crate::common;

use ehc::config::{EhcConfig, load_scenario};
use ehc::report::RunReport;
use ehc::run::{RunOptions, run_scenario};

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

#[test]
fn the_default_sortie_expels_the_family_and_lands_home() {
    let cfg = load_scenario(None).unwrap();
    let r = run(&cfg);
    assert_safe(&r);
    // The whole sortie, in order, every transition with its reason.
    let order = ["dispatch", "transit", "acquire", "target_acquired", "expelled", "land", "landed"];
    let at: Vec<usize> = order.iter().map(|k| position_of_event(&r, k)).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{:?}", kinds(&r));
    assert!(r.mission_events.iter().all(|e| e.reason.contains(" → ")), "{:#?}", r.mission_events);
    let o = &r.outcome;
    assert!(o.expelled, "{o:?}");
    assert!(o.expelled_min_outside_m.unwrap() >= 280.0, "{o:?}");
    let t = o.time_to_expel_s.unwrap();
    assert!(t > 30.0 && t < 600.0, "{t}");
    assert!(o.herding_s > 30.0, "{o:?}");
    // Held within 1 m of the ideal stand-off point for most of the herding (94% and a mean
    // distance of 0.55 m here).
    assert!(o.trajectory_match.unwrap() >= 0.9 && o.mean_standoff_error_m.unwrap() < 1.0, "{o:?}");
    assert!(o.battery_min >= o.battery_reserve, "{o:?}");
    assert_eq!(o.final_state, "Idle");
    assert!(o.failsafes.is_empty(), "{:?}", o.failsafes);
    assert_eq!(o.elephants_inside_at_end, 0);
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
fn a_lost_target_is_reacquired_from_gps_then_given_up() {
    // The camera dies while herding: the target is lost, the drone goes back to the tag's
    // position to look for it, finds nothing, and returns.
    let cfg = default_with(
        "camera-lost",
        "[[sim.faults]]\nkind = \"camera\"\nstart_s = 150.0\n[mission.herd]\nacquire_timeout_s = 40.0\n",
    );
    let r = run(&cfg);
    assert_safe(&r);
    let lost = position_of_event(&r, "target_lost");
    let gave_up = position_of_event(&r, "target_not_found");
    assert!(lost < gave_up && r.mission_events[lost].reason.contains("re-acquire from GPS"));
    assert!(r.mission_events[lost].time_s > 150.0);
    assert_eq!(kinds(&r).last(), Some(&"landed"));
}

#[test]
fn stale_tags_leave_the_drone_on_the_visual_target() {
    // The collars' radio fails once the family is found: the drone herds on what it sees.
    let cfg = default_with("radio-lost", "[[sim.faults]]\nkind = \"collar_radio\"\nstart_s = 135.0\n");
    let r = run(&cfg);
    assert_safe(&r);
    let stale = position_of_event(&r, "tag_stale");
    assert!(stale < position_of_event(&r, "expelled"), "{:?}", kinds(&r));
    assert!(r.outcome.expelled, "{:?}", r.outcome);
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
