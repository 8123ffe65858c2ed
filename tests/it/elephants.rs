//! Elephant families: cohesion, flight from a buzzing drone, King 2007 reaction statistics.

use crate::common::config_from;
use bevy::prelude::*;
use ehc::run::Simulation;

fn centroid(sim: &Simulation) -> Vec2 {
    let e = &sim.truth().elephants;
    e.iter().map(|e| e.position_m.truncate()).sum::<Vec2>() / e.len() as f32
}

#[test]
fn a_family_keeps_together_for_ten_minutes() {
    let cfg = config_from(
        "cohesion",
        "
[scenario]
name = 'cohesion'
description = 'a wandering family of eight, no drone activity'
duration_s = 700.0
[[sim.herds]]
size = 8
center_m = [2000.0, 0.0]
heading_deg = 0.0
drive = 'wander'
spread_m = 15.0
",
    );
    let mut sim = Simulation::new(&cfg);
    sim.step();
    let start = centroid(&sim);
    let mut worst_spread = 0.0f32;
    for _ in 0..600 {
        sim.run_for(1.0);
        let c = centroid(&sim);
        for e in &sim.truth().elephants {
            worst_spread = worst_spread.max(e.position_m.truncate().distance(c));
        }
    }
    let travelled = centroid(&sim).distance(start);
    eprintln!("worst spread {worst_spread:.1} m, family travelled {travelled:.1} m");
    assert_eq!(sim.truth().elephants.len(), 8);
    // Cohesion radius 15 m: nobody strays far beyond it.
    assert!(worst_spread < 25.0, "an elephant was {worst_spread:.1} m from the family centroid");
    // They did wander (0.6 m/s for 10 min, with turns), so cohesion is not standing still.
    assert!(travelled > 50.0, "family moved only {travelled:.1} m");
    // No two elephants overlap (rigid bodies + separation).
    let e = &sim.truth().elephants;
    for i in 0..e.len() {
        for j in i + 1..e.len() {
            assert!(e[i].position_m.distance(e[j].position_m) > 1.4, "elephants {i} and {j} overlap");
        }
    }
}

fn hover_scenario(bee_sound: bool) -> String {
    format!(
        "
[scenario]
name = 'hover30'
description = 'drone hovering 30 m from a grazing family'
duration_s = 400.0
[world]
home_m = [1970.0, 0.0]
[[sim.herds]]
size = 5
center_m = [2000.0, 0.0]
heading_deg = 0.0
drive = 'graze'
spread_m = 8.0
[mission]
mode = 'waypoints'
[[mission.waypoints]]
position_m = [1970.0, 0.0, 10.0]
hold_s = 400.0
bee_sound = {bee_sound}
"
    )
}

fn mean_distance_from(sim: &Simulation, p: Vec3) -> f32 {
    let e = &sim.truth().elephants;
    e.iter().map(|e| e.position_m.distance(p)).sum::<f32>() / e.len() as f32
}

#[test]
fn a_buzzing_drone_hovering_thirty_metres_away_drives_the_family_off() {
    let drone = Vec3::new(1970.0, 0.0, 10.0);
    let mut buzz = Simulation::new(&config_from("buzz", &hover_scenario(true)));
    let mut quiet = Simulation::new(&config_from("quiet", &hover_scenario(false)));
    buzz.step();
    quiet.step();
    let d0 = mean_distance_from(&buzz, drone);
    assert!((d0 - 30.0).abs() < 8.0, "starts about 30 m away: {d0:.1}");
    buzz.run_for(180.0);
    quiet.run_for(180.0);
    let d_buzz = mean_distance_from(&buzz, drone);
    let d_quiet = mean_distance_from(&quiet, drone);
    eprintln!("mean distance from the drone: start {d0:.1} m, buzzing {d_buzz:.1} m, quiet {d_quiet:.1} m");
    assert!(buzz.truth().drone.position_m.distance(drone) < 2.0, "drone hovers at its post");
    assert!(d_buzz > d0 + 60.0, "with the bee sound the family went from {d0:.0} m to only {d_buzz:.0} m");
    assert!(
        d_quiet < d0 + 20.0,
        "without the sound the family should mostly stay: {d0:.0} -> {d_quiet:.0} m"
    );
}

/// Reaction time of one family at close range, seconds (None if it did not react within 80 s).
fn reaction_time(seed: u64) -> Option<f64> {
    let mut cfg = config_from(
        &format!("king-{seed}"),
        "
[scenario]
name = 'king2007'
description = 'bee sound at close range from the start'
duration_s = 100.0
[world]
home_m = [2015.0, 0.0]
[[sim.herds]]
size = 3
center_m = [2000.0, 0.0]
heading_deg = 0.0
drive = 'graze'
spread_m = 5.0
[mission]
mode = 'waypoints'
[[mission.waypoints]]
position_m = [2015.0, 0.0, 0.0]
hold_s = 100.0
bee_sound = true
",
    );
    cfg.core.seed = seed;
    let mut sim = Simulation::new(&cfg);
    let mut sound_on_at = None;
    while sim.time_s() < 100.0 {
        sim.step();
        let t = sim.truth();
        if sound_on_at.is_none() && t.drone.bee_sound_on {
            sound_on_at = Some(t.time_s);
        }
        if t.elephants.iter().any(|e| e.mode == "flee") {
            return Some(t.time_s - sound_on_at.expect("fled before the sound"));
        }
        if sound_on_at.is_some_and(|s| t.time_s - s > 80.0) {
            return None;
        }
    }
    None
}

#[test]
fn reaction_times_match_king_2007() {
    // 200 families: the standard error of a fraction near 0.7 is 0.032, near 0.94 it is 0.017;
    // the tolerances below are about three of them.
    let n = 200;
    let times: Vec<Option<f64>> = (0..n).map(reaction_time).collect();
    let within =
        |limit: f64| times.iter().filter(|t| t.is_some_and(|t| t <= limit)).count() as f64 / n as f64;
    let (f20, f80) = (within(20.0), within(80.0));
    eprintln!("moved within 20 s: {:.1}%, within 80 s: {:.1}%", 100.0 * f20, 100.0 * f80);
    assert!((f20 - 0.70).abs() <= 0.10, "{:.0}% moved within 20 s (King 2007: 70%)", 100.0 * f20);
    assert!((f80 - 0.94).abs() <= 0.05, "{:.0}% moved within 80 s (King 2007: 94%)", 100.0 * f80);
    // Reaction takes time: not everybody at once.
    assert!(within(1.0) < 0.35, "{:.0}% within 1 s", 100.0 * within(1.0));
}
