//! The simulated hexacopter: velocity-step settling, hover endurance, a 1 km waypoint leg.

use crate::common::{TestCommand, config_from, send_test_command};
use bevy::prelude::*;
use ehc::app::sim_world_app;
use ehc::config::EhcConfig;
use ehc::run::Simulation;
use ehc_core::prelude::*;

const CALM: &str = "
[scenario]
name = 'dynamics'
description = 'drone alone, calm air'
duration_s = 600.0
[sim.wind]
steady_m_s = [0.0, 0.0, 0.0]
gust_std_m_s = 0.0
";

fn commanded_sim(cfg: &EhcConfig) -> Simulation {
    let mut app = sim_world_app(cfg);
    app.init_resource::<TestCommand>().add_systems(FixedUpdate, send_test_command.in_set(EhcPhase::Control));
    Simulation::from_app(app, cfg)
}

fn command(sim: &mut Simulation, cmd: VelocityCommand) {
    sim.app.world_mut().resource_mut::<TestCommand>().0 = Some(cmd);
}

/// Climb to `height_m` and settle there.
fn take_off(sim: &mut Simulation, height_m: f32) {
    command(sim, VelocityCommand { up_m_s: 3.0, ..Default::default() });
    while sim.truth().drone.position_m.z < height_m {
        sim.step();
        assert!(sim.time_s() < 60.0, "no take-off");
    }
    command(sim, VelocityCommand::HOLD);
    sim.run_for(10.0);
}

/// Forward speed along the nose, m/s.
fn forward_speed(sim: &Simulation) -> f32 {
    let d = &sim.truth().drone;
    let nose = d.attitude * Vec3::X;
    Vec2::new(nose.x, nose.y).normalize().dot(d.velocity_m_s.truncate())
}

/// Documented in `ehc_sim::inner_loop`: a velocity step settles within 5% in under 4 s.
const SETTLING_LIMIT_S: f64 = 4.0;

#[test]
fn velocity_step_settles_within_documented_time() {
    let cfg = config_from("step", CALM);
    let mut sim = commanded_sim(&cfg);
    take_off(&mut sim, 20.0);
    assert!(sim.truth().drone.velocity_m_s.length() < 0.1, "settled hover");

    let target = 8.0;
    command(&mut sim, VelocityCommand { forward_m_s: target, ..Default::default() });
    let start = sim.time_s();
    let start_height = sim.truth().drone.position_m.z;
    let mut last_outside = start;
    let mut max_tilt_deg: f32 = 0.0;
    let mut max_speed: f32 = 0.0;
    while sim.time_s() - start < 15.0 {
        sim.step();
        let v = forward_speed(&sim);
        max_speed = max_speed.max(v);
        if (v - target).abs() > 0.05 * target {
            last_outside = sim.time_s();
        }
        let up = sim.truth().drone.attitude * Vec3::Z;
        max_tilt_deg = max_tilt_deg.max(up.z.clamp(-1.0, 1.0).acos().to_degrees());
    }
    let settling = last_outside - start;
    assert!(settling < SETTLING_LIMIT_S, "settling time {settling:.2} s");
    assert!(settling > 0.5, "a physical response takes time ({settling:.2} s)");
    assert!(max_speed < target * 1.05, "overshoot: {max_speed}");
    assert!(max_tilt_deg <= 35.5, "tilt limit exceeded: {max_tilt_deg}");
    assert!(max_tilt_deg > 5.0, "the drone tilts to accelerate: {max_tilt_deg}");
    // Altitude held while accelerating.
    let height = sim.truth().drone.position_m.z;
    assert!((height - start_height).abs() < 1.0, "{start_height} -> {height}");
}

#[test]
fn hover_current_matches_twenty_minute_endurance() {
    let cfg = config_from("hover", CALM);
    let mut sim = commanded_sim(&cfg);
    take_off(&mut sim, 10.0);
    let before = sim.truth().drone.battery;
    let seconds = 120.0;
    let mut current_sum = 0.0;
    let steps = (seconds * cfg.core.step_hz) as usize;
    for _ in 0..steps {
        sim.step();
        current_sum += sim.truth().drone.battery.current_a;
    }
    let after = sim.truth().drone.battery;
    let mean_current = current_sum / steps as f32;
    // 12000 mAh over 20 minutes is 36 A.
    let expected_a = cfg.sim.battery.capacity_mah / 1000.0 / (20.0 / 60.0);
    assert!((mean_current - expected_a).abs() < 0.1 * expected_a, "hover current {mean_current:.1} A");
    let used_fraction = before.remaining - after.remaining;
    let endurance_min = seconds as f32 / 60.0 / used_fraction;
    assert!((endurance_min - 20.0).abs() < 2.0, "hover endurance {endurance_min:.1} min");
    assert!(after.voltage_v < before.voltage_v);
}

#[test]
fn flies_a_one_kilometre_leg_and_arrives_within_two_metres() {
    // Default wind and gusts on: arrival must hold against them.
    let cfg = config_from(
        "leg",
        "
[scenario]
name = 'leg'
description = '1 km leg'
duration_s = 600.0
[mission]
mode = 'waypoints'
[[mission.waypoints]]
position_m = [0.0, 0.0, 20.0]
hold_s = 1.0
[[mission.waypoints]]
position_m = [1000.0, 0.0, 20.0]
hold_s = 10.0
",
    );
    let mut sim = Simulation::new(&cfg);
    let target = Vec3::new(1000.0, 0.0, 20.0);
    let mut reached_at = None;
    let mut worst_after = 0.0f32;
    while sim.time_s() < 400.0 {
        sim.step();
        let events = &sim.app.world().resource::<ehc::record::RunRecorder>().events;
        if reached_at.is_none() && events.iter().filter(|e| e.kind == "waypoint_reached").count() == 2 {
            reached_at = Some(sim.time_s());
        }
        if let Some(t) = reached_at {
            worst_after = worst_after.max(sim.truth().drone.position_m.distance(target));
            if sim.time_s() > t + 9.0 {
                break;
            }
        }
    }
    let t = reached_at.expect("the 1 km waypoint was never reached");
    // 1 km at 10 m/s cruise is 100 s plus acceleration and braking.
    assert!(t < 160.0, "took {t:.0} s");
    assert!(worst_after < 2.0, "drifted {worst_after:.2} m from the waypoint while holding");
    assert!(sim.truth().drone.distance_flown_m > 990.0);
}

/// The paper: a 4-mile (6.4 km) round trip is about the limit of the 12000 mAh pack. Forward
/// flight costs about what hover does (drag is small at 5 m/s), so at a 5 m/s cruise the
/// round trip (about 21 minutes) takes the whole pack. Flown by direct velocity commands: the
/// pack's physics is the subject, not the mission's battery failsafe (which turns the drone
/// home before the pack is empty).
#[test]
fn a_four_mile_round_trip_is_about_the_battery_limit() {
    let cfg = config_from("roundtrip", CALM);
    let mut sim = commanded_sim(&cfg);
    take_off(&mut sim, 30.0);
    let start = sim.truth().drone.position_m.truncate();
    let out_m = 3218.0;
    let from_start = |sim: &Simulation| sim.truth().drone.position_m.truncate().distance(start);
    let mut remaining_at_3km = None;
    command(&mut sim, VelocityCommand { forward_m_s: 5.0, ..Default::default() });
    while from_start(&sim) < out_m && sim.truth().drone.battery.remaining > 0.0 {
        sim.step();
        if remaining_at_3km.is_none() && from_start(&sim) > 3000.0 {
            remaining_at_3km = Some(sim.truth().drone.battery.remaining);
        }
        assert!(sim.time_s() < 2000.0, "still flying out");
    }
    command(&mut sim, VelocityCommand { forward_m_s: -5.0, ..Default::default() });
    while from_start(&sim) > 20.0 && sim.truth().drone.battery.remaining > 0.0 {
        sim.step();
        assert!(sim.time_s() < 3000.0, "still flying back");
    }
    let d = &sim.truth().drone;
    let flown_km = d.distance_flown_m / 1000.0;
    let used = 1.0 - d.battery.remaining;
    // Half-way, a little over half the pack is gone ...
    let half = 1.0 - remaining_at_3km.expect("reached 3 km");
    assert!((0.4..0.6).contains(&half), "used {:.0}% by 3 km", 100.0 * half);
    // ... and the full 6.4 km round trip takes (nearly) all of it.
    assert!(used > 0.9, "used only {:.0}% for {flown_km:.1} km", 100.0 * used);
    // About the limit: the pack empties within the last tenth of the trip, or just makes it.
    assert!((5.7..6.6).contains(&flown_km), "flew {flown_km:.2} km");
}

/// In a strong steady wind the drone still settles on its waypoints, downwind and upwind: the
/// inner loop's integrator must not stop short of the velocity error holding station takes
/// (campaign runs at 7.5 m/s once hovered 2 m from home until the battery ran out).
#[test]
fn settles_on_waypoints_in_an_eight_metre_per_second_wind() {
    for (tag, wind) in [("east", "[8.0, 0.0, 0.0]"), ("north", "[0.0, -8.0, 0.0]")] {
        let cfg = config_from(
            &format!("wind-{tag}"),
            &format!(
                "
[scenario]
name = 'wind'
description = 'hold in a strong wind'
duration_s = 300.0
[sim.wind]
steady_m_s = {wind}
gust_std_m_s = 0.0
[mission]
mode = 'waypoints'
[[mission.waypoints]]
position_m = [-20.0, -15.0, 20.0]
hold_s = 1.0
[[mission.waypoints]]
position_m = [150.0, 100.0, 20.0]
hold_s = 1.0
[[mission.waypoints]]
position_m = [-20.0, -15.0, 20.0]
hold_s = 1.0
"
            ),
        );
        let mut sim = Simulation::new(&cfg);
        while sim.time_s() < 200.0 && !sim.app.world().resource::<ehc_mission::ScriptedMission>().complete {
            sim.step();
        }
        let m = sim.app.world().resource::<ehc_mission::ScriptedMission>();
        assert!(
            m.complete,
            "{tag} wind: stuck at waypoint {} at {:?}",
            m.current,
            sim.truth().drone.position_m
        );
    }
}
