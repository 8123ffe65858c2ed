//! The failsafe policy over the scripted waypoint mission: the same rules as the herding
//! sortie ([`crate::failsafe_policy`]), in every phase from the pad to the landing.
//!
//! Home is where the vehicle was first heard (PX4 sets home where it arms). Once the policy
//! selects `Return`, `Land` or `Yield`, the waypoints are over: the drone flies home at cruise
//! height and lands there, lands where it is, or is left to the flight controller; a `Hold`
//! hovers for as long as it is selected; a `Disarm` on the pad ends the mission before it
//! starts. The mission is complete once a taken-over flight is disarmed on the ground.
use bevy::prelude::*;
use ehc_core::prelude::*;

use crate::failsafe_monitor::{FailsafeMonitor, StepContext};
use crate::failsafe_policy::{FailsafeAction, FailsafeCause, MissionPhase};
use crate::guidance::{Facing, fly_to};
use crate::waypoints::{MissionConfigRes, ScriptedMission};

/// What a failsafe made of the waypoint mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Takeover {
    /// Flying home (then landing there).
    Return,
    /// Landing at this ground point.
    Land(Vec2),
    /// The flight controller flies.
    Yield,
}

/// The waypoint mission's failsafe state.
#[derive(Resource, Debug, Clone, Default)]
pub struct WaypointFailsafe {
    /// The policy's inputs and memory; the causes acted on.
    pub monitor: FailsafeMonitor,
    /// The failsafe that ended the waypoints, if one did.
    pub takeover: Option<Takeover>,
    /// A hold is selected now.
    pub hold: bool,
    /// Where the vehicle was first heard, ENU metres.
    pub home: Option<Vec2>,
    /// The latest vehicle state.
    pub vehicle: Option<VehicleState>,
    /// The drone's filtered current, A.
    pub current_a: f32,
    /// On the way home, over it: descending.
    pub landing_home: bool,
}

impl WaypointFailsafe {
    /// Whether the waypoints are suspended (a hold) or over (a take-over).
    pub fn overrides_waypoints(&self) -> bool {
        self.hold || self.takeover.is_some()
    }

    fn phase(&self, vs: &VehicleState, mission: &ScriptedMission) -> MissionPhase {
        match self.takeover {
            Some(Takeover::Yield) => MissionPhase::FlightControllerFlies,
            Some(Takeover::Land(_)) => MissionPhase::Landing,
            Some(Takeover::Return) if self.landing_home => MissionPhase::Landing,
            Some(Takeover::Return) => MissionPhase::Returning,
            None if vs.landed && (!vs.armed || mission.complete) => MissionPhase::OnPad,
            None if vs.landed && mission.current == 0 => MissionPhase::OnPad,
            None => MissionPhase::Mission,
        }
    }
}

/// `Decide`, before the waypoints advance: the policy's selection, applied.
#[allow(clippy::too_many_arguments)]
pub fn guard_waypoints(
    mut states: MessageReader<VehicleState>,
    mut fc_events: MessageReader<FlightControllerEvent>,
    mut gps: MessageReader<GpsFix>,
    config: Res<MissionConfigRes>,
    mut guard: ResMut<WaypointFailsafe>,
    mut mission: ResMut<ScriptedMission>,
    step: Res<ControlStep>,
    mut events: MessageWriter<MissionEvent>,
) {
    let c = &config.0;
    let f = &c.failsafe;
    let now = step.elapsed_s();
    let dt = step.dt_s as f32;
    let g = &mut *guard;
    if let Some(v) = states.read().last() {
        g.vehicle = Some(*v);
        g.home.get_or_insert(v.position_m.truncate());
        g.current_a += (v.battery.current_a - g.current_a) * dt / (2.0 + dt);
    }
    let fc: Vec<FlightControllerEvent> = fc_events.read().cloned().collect();
    g.monitor.observe_flight_controller(&fc);
    g.monitor.observe_gps(gps.read());
    let (Some(vs), Some(home)) = (g.vehicle, g.home) else { return };
    if mission.complete && g.takeover.is_none() && vs.landed && !vs.armed {
        return;
    }
    let phase = g.phase(&vs, &mission);
    let cx = StepContext {
        config: f,
        now_s: now,
        home,
        cruise_m_s: c.cruise_speed_m_s,
        landing_m_s: c.landing_speed_m_s,
        current_a: g.current_a,
        phase,
        above_floor: false,
        judge_battery: phase != MissionPhase::OnPad || !mission.complete,
        camera_expected_since_s: None,
        arming_refused: None,
    };
    let on_ground = vs.landed && !vs.armed;
    let conditions = g.monitor.conditions(&vs, &cx);
    let selection = g.monitor.decide(f, phase, on_ground, conditions, now);
    g.hold = selection.action == FailsafeAction::Hold;
    if let Some(cause) = selection.cause {
        let why = g.monitor.detail(cause).to_string();
        let report = |events: &mut MessageWriter<MissionEvent>, what: &str| {
            events.write(MissionEvent {
                stamp_s: now,
                kind: cause.name().into(),
                reason: format!("waypoint {} ({what}): {why}", mission.current),
            });
        };
        let taken = match (selection.action, g.takeover) {
            (FailsafeAction::Return, None) => Some(Takeover::Return),
            (FailsafeAction::Land, None | Some(Takeover::Return)) => {
                Some(Takeover::Land(vs.position_m.truncate()))
            }
            (FailsafeAction::Yield, t) if t != Some(Takeover::Yield) => Some(Takeover::Yield),
            _ => None,
        };
        if let Some(t) = taken {
            g.takeover = Some(t);
            let what = match t {
                Takeover::Return => "return home, then land",
                Takeover::Land(_) => "land here",
                Takeover::Yield => "the flight controller flies; the mission stops commanding",
            };
            report(&mut events, what);
        } else if selection.changed {
            let what = match selection.action {
                FailsafeAction::Hold => "hold",
                FailsafeAction::Disarm => "stays on the pad: mission ended",
                _ => "warning",
            };
            report(&mut events, what);
        }
        if selection.action == FailsafeAction::Disarm && !mission.complete {
            mission.complete = true;
        }
        if cause == FailsafeCause::FcModeLost || selection.action == FailsafeAction::Yield {
            mission.complete = true;
        }
    }
    // A taken-over flight: over home, descend; disarmed on the ground, done.
    if g.takeover == Some(Takeover::Return)
        && !g.landing_home
        && vs.position_m.truncate().distance(home) < c.herd.home_radius_m.max(c.acceptance_radius_m)
        && vs.velocity_m_s.truncate().length() < 0.5
    {
        g.landing_home = true;
    }
    if matches!(g.takeover, Some(Takeover::Return | Takeover::Land(_))) && on_ground && !mission.complete {
        mission.complete = true;
        events.write(MissionEvent {
            stamp_s: now,
            kind: "mission_complete".into(),
            reason: "a failsafe ended the waypoints: landed and disarmed".into(),
        });
    }
}

/// `Control`: the take-over's command (a hold, the flight home, a landing); nothing otherwise.
pub fn command_takeover(
    config: Res<MissionConfigRes>,
    guard: Res<WaypointFailsafe>,
    mut velocity_out: MessageWriter<VelocityCommand>,
    mut sound_out: MessageWriter<SoundCommand>,
) {
    let c = &config.0;
    let (Some(vs), Some(home)) = (guard.vehicle, guard.home) else { return };
    if !guard.overrides_waypoints() {
        return;
    }
    sound_out.write(SoundCommand { on: false });
    let cmd = match guard.takeover {
        Some(Takeover::Yield) => return,
        _ if guard.hold => VelocityCommand::HOLD,
        Some(Takeover::Land(at)) => fly_to(c, &vs, at.extend(0.0), true, Facing::Keep),
        Some(Takeover::Return) if guard.landing_home => fly_to(c, &vs, home.extend(0.0), true, Facing::Keep),
        Some(Takeover::Return) => {
            fly_to(c, &vs, home.extend(c.herd.cruise_altitude_m), false, Facing::Travel)
        }
        None => return,
    };
    if vs.landed && !vs.armed {
        return;
    }
    velocity_out.write(cmd);
}
