//! Scripted waypoint mission: fly to each waypoint, hold there, optionally with the bee sound,
//! optionally land.
//!
//! Guidance is [`crate::guidance::fly_to`]. A waypoint is reached when the drone is within the acceptance radius
//! (horizontal and vertical) and nearly stopped. Holds are timed by the vehicle states' stamps,
//! so a hold lasts its seconds whatever rate the flight controller's telemetry comes at.
use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use serde::Deserialize;

use crate::failsafe_waypoints::{WaypointFailsafe, command_takeover, guard_waypoints};
use crate::guidance::{Facing, fly_to};

/// One waypoint.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Position, ENU metres (east, north, height above ground).
    pub position_m: [f32; 3],
    /// Time to hold once reached, seconds.
    #[serde(default)]
    pub hold_s: f32,
    /// Bee sound on while travelling to and holding at this waypoint.
    #[serde(default)]
    pub bee_sound: bool,
    /// Land here (descend until on the ground) instead of holding.
    #[serde(default)]
    pub land: bool,
}

/// `[mission]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// Cruise speed, m/s.
    pub cruise_speed_m_s: f32,
    /// Acceptance radius, metres.
    pub acceptance_radius_m: f32,
    /// Speed under which a drone at a waypoint counts as stopped, m/s.
    pub arrival_speed_m_s: f32,
    /// Horizontal position gain, 1/s.
    pub position_gain: f32,
    /// Braking deceleration used to plan arrival, m/s².
    pub braking_m_s2: f32,
    /// Vertical position gain, 1/s.
    pub altitude_gain: f32,
    /// Climb/descent speed limit used by guidance, m/s.
    pub vertical_speed_m_s: f32,
    /// Landing descent speed, m/s.
    pub landing_speed_m_s: f32,
    /// Heading gain, 1/s.
    pub heading_gain: f32,
    /// Turn toward the travel direction on legs longer than this, metres.
    pub face_travel_beyond_m: f32,
    /// The waypoints, flown in order (`mode = "waypoints"`).
    #[serde(default)]
    pub waypoints: Vec<Waypoint>,
    /// Which mission flies.
    #[serde(default)]
    pub mode: crate::herd_config::MissionMode,
    /// `[mission.herd]`.
    #[serde(default)]
    pub herd: crate::herd_config::HerdConfig,
    /// `[mission.failsafe]`.
    #[serde(default)]
    pub failsafe: crate::herd_config::FailsafeConfig,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            cruise_speed_m_s: 10.0,
            acceptance_radius_m: 1.0,
            arrival_speed_m_s: 0.5,
            position_gain: 0.5,
            braking_m_s2: 1.5,
            altitude_gain: 0.8,
            vertical_speed_m_s: 3.0,
            landing_speed_m_s: 1.0,
            heading_gain: 1.5,
            face_travel_beyond_m: 10.0,
            waypoints: Vec::new(),
            mode: Default::default(),
            herd: Default::default(),
            failsafe: Default::default(),
        }
    }
}

impl Validate for MissionConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("cruise_speed_m_s", self.cruise_speed_m_s.into(), 0.1, 40.0);
        v.range("acceptance_radius_m", self.acceptance_radius_m.into(), 0.1, 100.0);
        v.range("arrival_speed_m_s", self.arrival_speed_m_s.into(), 0.01, 10.0);
        v.range("position_gain", self.position_gain.into(), 0.01, 10.0);
        v.range("braking_m_s2", self.braking_m_s2.into(), 0.1, 10.0);
        v.range("altitude_gain", self.altitude_gain.into(), 0.01, 10.0);
        v.range("vertical_speed_m_s", self.vertical_speed_m_s.into(), 0.1, 20.0);
        v.range("landing_speed_m_s", self.landing_speed_m_s.into(), 0.1, 5.0);
        v.range("heading_gain", self.heading_gain.into(), 0.0, 10.0);
        v.range("face_travel_beyond_m", self.face_travel_beyond_m.into(), 0.0, 10_000.0);
        v.section("herd", &self.herd);
        v.section("failsafe", &self.failsafe);
        // The sortie's own heights must lie inside the geofence's altitude band.
        for (name, h) in [
            ("herd.cruise_altitude_m", self.herd.cruise_altitude_m),
            ("herd.herd_altitude_m", self.herd.herd_altitude_m),
        ] {
            if h < self.failsafe.min_altitude_m || h > self.failsafe.max_altitude_m {
                v.fail(
                    name,
                    format!(
                        "{h} m is outside the geofence's altitude band [{}, {}] m (failsafe.min_altitude_m, failsafe.max_altitude_m)",
                        self.failsafe.min_altitude_m, self.failsafe.max_altitude_m
                    ),
                );
            }
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            v.range(&format!("waypoints[{i}].hold_s"), w.hold_s.into(), 0.0, 86_400.0);
            ehc_core::world::check_point(
                v,
                &format!("waypoints[{i}].position_m"),
                [w.position_m[0], w.position_m[1]],
            );
            v.range(&format!("waypoints[{i}].position_m[2]"), w.position_m[2].into(), 0.0, 500.0);
        }
    }
}

/// Progress through the waypoints.
#[derive(Resource, Debug, Clone, PartialEq, Default)]
pub struct ScriptedMission {
    /// Index of the current waypoint (== len when complete).
    pub current: usize,
    /// Seconds held at the current waypoint so far, once reached.
    pub held_s: Option<f32>,
    /// When the current waypoint was reached (its vehicle state's stamp), seconds.
    pub reached_at_s: Option<f64>,
    /// All waypoints done.
    pub complete: bool,
}

/// Public sets of the mission.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionSystems {
    /// Decide which waypoint is active (`Decide`).
    Advance,
    /// Produce the velocity and sound commands (`Control`).
    Command,
}

/// Flies `[mission.waypoints]`.
pub struct ScriptedMissionPlugin(pub MissionConfig);

/// The mission's configuration as a resource.
#[derive(Resource, Debug, Clone)]
pub struct MissionConfigRes(pub MissionConfig);

impl Plugin for ScriptedMissionPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(MissionConfigRes(self.0.clone()))
            .init_resource::<ScriptedMission>()
            .init_resource::<WaypointFailsafe>()
            .configure_sets(FixedUpdate, MissionSystems::Advance.in_set(EhcPhase::Decide))
            .configure_sets(FixedUpdate, MissionSystems::Command.in_set(EhcPhase::Control))
            .add_systems(
                FixedUpdate,
                (guard_waypoints, advance_waypoints).chain().in_set(MissionSystems::Advance),
            )
            .add_systems(
                FixedUpdate,
                (command_waypoint, command_takeover).chain().in_set(MissionSystems::Command),
            );
    }
}

fn advance_waypoints(
    mut states: MessageReader<VehicleState>,
    config: Res<MissionConfigRes>,
    mut mission: ResMut<ScriptedMission>,
    step: Res<ControlStep>,
    mut events: MessageWriter<MissionEvent>,
    failsafe: Res<WaypointFailsafe>,
) {
    let Some(state) = states.read().last() else {
        return;
    };
    let c = &config.0;
    if mission.complete || failsafe.overrides_waypoints() {
        return;
    }
    let Some(wp) = c.waypoints.get(mission.current) else {
        mission.complete = true;
        events.write(MissionEvent {
            stamp_s: step.elapsed_s(),
            kind: "mission_complete".into(),
            reason: "no waypoints left".into(),
        });
        return;
    };
    let target = Vec3::from_array(wp.position_m);
    let d = target - state.position_m;
    let arrived = if wp.land {
        state.landed && Vec2::new(d.x, d.y).length() < 5.0 * c.acceptance_radius_m && state.stamp_s > 1.0
    } else {
        Vec2::new(d.x, d.y).length() < c.acceptance_radius_m
            && d.z.abs() < c.acceptance_radius_m
            && state.velocity_m_s.length() < c.arrival_speed_m_s
    };
    // Held time is the vehicle state's own clock, whatever rate its telemetry comes at.
    match (mission.reached_at_s, arrived) {
        (None, true) => {
            mission.reached_at_s = Some(state.stamp_s);
            mission.held_s = Some(0.0);
            let kind = if wp.land { "landed" } else { "waypoint_reached" };
            events.write(MissionEvent {
                stamp_s: step.elapsed_s(),
                kind: kind.into(),
                reason: format!("waypoint {} at {:?} reached", mission.current, wp.position_m),
            });
        }
        (Some(at), _) => mission.held_s = Some((state.stamp_s - at) as f32),
        (None, false) => {}
    }
    if let Some(held) = mission.held_s.filter(|h| *h >= wp.hold_s) {
        if wp.hold_s > 0.0 {
            events.write(MissionEvent {
                stamp_s: step.elapsed_s(),
                kind: "hold_done".into(),
                reason: format!("waypoint {} held {held:.1} s", mission.current),
            });
        }
        mission.current += 1;
        mission.held_s = None;
        mission.reached_at_s = None;
    }
}

fn command_waypoint(
    mut states: MessageReader<VehicleState>,
    config: Res<MissionConfigRes>,
    mission: Res<ScriptedMission>,
    mut velocity_out: MessageWriter<VelocityCommand>,
    mut sound_out: MessageWriter<SoundCommand>,
    failsafe: Res<WaypointFailsafe>,
) {
    let Some(state) = states.read().last() else {
        return;
    };
    if failsafe.overrides_waypoints() {
        return;
    }
    let c = &config.0;
    let Some(wp) = c.waypoints.get(mission.current) else {
        sound_out.write(SoundCommand { on: false });
        if !state.landed {
            velocity_out.write(VelocityCommand::HOLD);
        }
        return;
    };
    sound_out.write(SoundCommand { on: wp.bee_sound });
    velocity_out.write(fly_to(c, state, Vec3::from_array(wp.position_m), wp.land, Facing::Travel));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An armed, airborne vehicle at rest at `position_m`, its pack full (the failsafes watch
    /// the battery too).
    fn flying(stamp_s: f64, position_m: Vec3, heading_rad: f32) -> VehicleState {
        VehicleState {
            stamp_s,
            position_m,
            velocity_m_s: Vec3::ZERO,
            attitude: Quat::IDENTITY,
            heading_rad,
            battery: BatteryState { voltage_v: 25.0, current_a: 0.0, remaining: 1.0, consumed_mah: 0.0 },
            armed: true,
            landed: false,
        }
    }

    /// A flight controller whose telemetry comes at 10 Hz (ArduPilot's default stream rate) while
    /// the mission steps at 30 Hz: a 3 s hold lasts 3 s, not three times as long.
    #[test]
    fn a_hold_lasts_its_seconds_at_any_telemetry_rate() {
        let config = MissionConfig {
            waypoints: vec![
                Waypoint { position_m: [0.0, 0.0, 10.0], hold_s: 3.0, bee_sound: false, land: false },
                Waypoint { position_m: [0.0, 0.0, 10.0], hold_s: 0.0, bee_sound: false, land: false },
            ],
            ..Default::default()
        };
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(ScriptedMissionPlugin(config));
        #[derive(Resource, Default)]
        struct Seen(Vec<(f64, String)>);
        app.init_resource::<Seen>();
        app.add_systems(
            FixedUpdate,
            (|step: Res<ControlStep>, mut out: MessageWriter<VehicleState>| {
                // Every third step: 10 Hz.
                if step.index.is_multiple_of(3) {
                    out.write(flying(step.elapsed_s(), Vec3::new(0.0, 0.0, 10.0), 0.0));
                }
            })
            .in_set(EhcPhase::Sense),
        );
        app.add_systems(
            FixedUpdate,
            (|mut ev: MessageReader<MissionEvent>, mut seen: ResMut<Seen>| {
                seen.0.extend(ev.read().map(|e| (e.stamp_s, e.kind.clone())));
            })
            .in_set(EhcPhase::Act),
        );
        for _ in 0..30 * 12 {
            app.update();
        }
        let seen = &app.world().resource::<Seen>().0;
        let at = |k: &str| seen.iter().find(|e| e.1 == k).unwrap_or_else(|| panic!("no {k} in {seen:?}")).0;
        // The next waypoint is where the drone holds: reached as the hold ends.
        let reached: Vec<f64> = seen.iter().filter(|e| e.1 == "waypoint_reached").map(|e| e.0).collect();
        assert_eq!(reached.len(), 2, "{seen:?}");
        let held = reached[1] - reached[0];
        assert!((held - 3.0).abs() <= 0.11, "a 3 s hold lasted {held:.2} s");
        assert!((at("hold_done") - reached[1]).abs() < 0.2, "{seen:?}");
    }

    /// A point-mass "vehicle" that flies the commands exactly: the guidance alone must converge.
    #[test]
    fn guidance_reaches_waypoints_in_order_on_an_ideal_vehicle() {
        let mut config = MissionConfig::default();
        config.waypoints = vec![
            Waypoint { position_m: [0.0, 0.0, 20.0], hold_s: 1.0, bee_sound: false, land: false },
            Waypoint { position_m: [300.0, 400.0, 20.0], hold_s: 2.0, bee_sound: true, land: false },
        ];
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(ScriptedMissionPlugin(config));
        #[derive(Resource, Default)]
        struct Ideal {
            p: Vec3,
            heading: f32,
            reached: Vec<String>,
            sound: bool,
        }
        app.init_resource::<Ideal>();
        app.add_systems(
            FixedUpdate,
            (|ideal: Res<Ideal>, step: Res<ControlStep>, mut out: MessageWriter<VehicleState>| {
                out.write(flying(step.elapsed_s(), ideal.p, ideal.heading));
            })
            .in_set(EhcPhase::Sense),
        );
        app.add_systems(
            FixedUpdate,
            (|mut ideal: ResMut<Ideal>,
              mut cmds: MessageReader<VelocityCommand>,
              mut snd: MessageReader<SoundCommand>,
              mut ev: MessageReader<MissionEvent>,
              step: Res<ControlStep>| {
                let dt = step.dt_s as f32;
                for c in cmds.read() {
                    let h = ideal.heading;
                    let fwd = Vec2::new(h.sin(), h.cos());
                    let right = Vec2::new(h.cos(), -h.sin());
                    let v = fwd * c.forward_m_s + right * c.right_m_s;
                    ideal.p += Vec3::new(v.x, v.y, c.up_m_s) * dt;
                    ideal.heading += c.yaw_rate_rad_s * dt;
                }
                if let Some(s) = snd.read().last() {
                    ideal.sound = s.on;
                }
                let kinds: Vec<String> = ev.read().map(|e| e.kind.clone()).collect();
                ideal.reached.extend(kinds);
            })
            .in_set(EhcPhase::Act),
        );
        let mut sound_seen = false;
        for _ in 0..30 * 200 {
            app.update();
            sound_seen |= app.world().resource::<Ideal>().sound;
        }
        let ideal = app.world().resource::<Ideal>();
        assert_eq!(
            ideal.reached,
            vec!["waypoint_reached", "hold_done", "waypoint_reached", "hold_done", "mission_complete"]
        );
        assert!((ideal.p - Vec3::new(300.0, 400.0, 20.0)).length() < 1.0, "{}", ideal.p);
        assert!(sound_seen);
        assert!(!ideal.sound, "sound off once the mission is complete");
        assert!(app.world().resource::<ScriptedMission>().complete);
    }
}
