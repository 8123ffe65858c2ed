//! Recording a simulated run: outcome metrics, the trajectory log and the mission's events, all
//! taken from the simulator's ground truth after every physics step.
use std::io::Write;

use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_core::world::WorldConfig;
use ehc_mission::herd_mission::HerdMissionConfig;
use ehc_mission::{GroundBase, MissionState, Sortie};
use ehc_sim::{GroundTruth, SimSystems};
use serde::Serialize;

/// Outcome figures of a run (extended by later issues).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Outcome {
    /// Smallest 3-D distance between the drone and any elephant, metres (None: no elephants).
    pub min_drone_elephant_distance_m: Option<f32>,
    /// Sum over elephants of the time each spent inside the protected area, seconds.
    pub elephant_seconds_inside: f64,
    /// Elephants inside the protected area at the end.
    pub elephants_inside_at_end: usize,
    /// Battery charge used, 0..1.
    pub battery_used: f32,
    /// Lowest battery charge seen, 0..1.
    pub battery_min: f32,
    /// Ground distance flown, metres.
    pub distance_flown_m: f32,
    /// Seconds the drone was off the ground.
    pub airborne_s: f64,
    /// Highest altitude, metres.
    pub max_altitude_m: f32,
    /// Mean distance from the drone to the elephants at the end, metres.
    pub final_mean_drone_elephant_distance_m: Option<f32>,
    /// The mission declared the herd expelled and, at that moment, every elephant of the target's
    /// family truly was at least the margin (less [`EXPEL_TOLERANCE_M`]) beyond the boundary.
    pub expelled: bool,
    /// When the mission declared the herd expelled, simulated seconds.
    pub expelled_at_s: Option<f64>,
    /// From the first intrusion the ground base raised to the expulsion, seconds.
    pub time_to_expel_s: Option<f64>,
    /// The smallest distance beyond the boundary of the target family's members when the
    /// mission declared them expelled, metres (truth).
    pub expelled_min_outside_m: Option<f32>,
    /// Seconds spent in the Herd state.
    pub herding_s: f64,
    /// Share of herding time within [`TRAJECTORY_MATCH_M`] of the ideal stand-off point
    /// computed from ground truth (the paper's trajectory match), 0..1.
    pub trajectory_match: Option<f32>,
    /// Mean horizontal distance from the ideal stand-off point while herding, metres.
    pub mean_standoff_error_m: Option<f32>,
    /// The battery charge the mission must keep for landing (`mission.failsafe.battery_reserve`).
    pub battery_reserve: f32,
    /// A hard touchdown (vertical speed over [`CRASH_VERTICAL_M_S`]) or a tilt over
    /// [`CRASH_TILT_DEG`].
    pub crashed: bool,
    /// Failsafes the mission triggered, in order.
    pub failsafes: Vec<String>,
    /// The mission's state at the end.
    pub final_state: String,
}

/// The ideal stand-off point is matched when the drone is this close to it, metres (the paper's
/// criterion).
pub const TRAJECTORY_MATCH_M: f32 = 1.0;
/// Slack on the expulsion margin in the truth check, metres (the mission judges on GPS fixes and
/// camera estimates a few metres off).
pub const EXPEL_TOLERANCE_M: f32 = 20.0;
/// Vertical speed at touchdown that counts as a crash, m/s (a hexacopter's landing gear takes
/// about 2 m/s; PX4's land detector expects under 0.5 m/s).
pub const CRASH_VERTICAL_M_S: f32 = 3.0;
/// Tilt that counts as a crash (loss of control), degrees.
pub const CRASH_TILT_DEG: f32 = 70.0;
/// The closest the drone may come to an elephant, metres (3-D): a safety bound of every run
/// (`ehc sim` exits non-zero past it); herding stands off well beyond it.
pub const MIN_ELEPHANT_DISTANCE_M: f32 = 10.0;

/// Herding-time bookkeeping of the trajectory match.
#[derive(Debug, Clone, Default)]
struct HerdingTally {
    steps: u64,
    matched: u64,
    error_sum_m: f64,
}

/// A mission event as recorded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRecord {
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Kind.
    pub kind: String,
    /// Reason.
    pub reason: String,
}

/// A decimated history for the map plot: one sample per simulated second.
#[derive(Debug, Clone, Default)]
pub struct MapHistory {
    /// Drone ground positions.
    pub drone: Vec<Vec2>,
    /// Per elephant id: family and ground positions.
    pub elephants: Vec<(usize, Vec<Vec2>)>,
}

/// Everything recorded so far.
#[derive(Resource, Default)]
pub struct RunRecorder {
    /// Outcome metrics.
    pub outcome: Outcome,
    /// Mission events.
    pub events: Vec<EventRecord>,
    /// Map history.
    pub history: MapHistory,
    /// Where trajectory rows go, if anywhere.
    pub trajectory: Option<TrajectoryWriter>,
    /// First I/O error while writing the trajectory (reported at the end; nothing panics).
    pub write_error: Option<String>,
    /// Print events to stderr as they happen.
    pub echo_events: bool,
    herding: HerdingTally,
}

/// Writes `trajectories.csv` rows, under the file's temporary name until
/// [`finish`](TrajectoryWriter::finish): rows are written whole between steps, so a run stopped
/// by a signal ends on a whole row; a process killed outright leaves only the temporary file.
pub struct TrajectoryWriter {
    out: crate::output::AtomicFile,
    every_steps: u64,
}

/// Header of `trajectories.csv`.
pub const TRAJECTORY_HEADER: &str =
    "time_s,entity,id,family,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,yaw_rad,state,battery_remaining";

impl TrajectoryWriter {
    /// A writer on `out`, keeping one row per entity every `every_steps` steps.
    pub fn new(mut out: crate::output::AtomicFile, every_steps: u64) -> std::io::Result<Self> {
        writeln!(out, "{TRAJECTORY_HEADER}")?;
        Ok(Self { out, every_steps: every_steps.max(1) })
    }

    fn write_rows(&mut self, truth: &GroundTruth) -> std::io::Result<()> {
        let d = &truth.drone;
        let yaw = {
            let f = d.attitude * Vec3::X;
            f.y.atan2(f.x)
        };
        let state = if !d.armed {
            "disarmed"
        } else if d.bee_sound_on {
            "buzzing"
        } else {
            "flying"
        };
        writeln!(
            self.out,
            "{:.3},drone,0,,{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.4},{},{:.4}",
            truth.time_s,
            d.position_m.x,
            d.position_m.y,
            d.position_m.z,
            d.velocity_m_s.x,
            d.velocity_m_s.y,
            d.velocity_m_s.z,
            yaw,
            state,
            d.battery.remaining
        )?;
        for e in &truth.elephants {
            writeln!(
                self.out,
                "{:.3},elephant,{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.4},{},",
                truth.time_s,
                e.id,
                e.family,
                e.position_m.x,
                e.position_m.y,
                e.position_m.z,
                e.velocity_m_s.x,
                e.velocity_m_s.y,
                e.velocity_m_s.z,
                e.yaw_rad,
                e.mode
            )?;
        }
        Ok(())
    }

    /// Write out every row and rename the file into place.
    pub fn finish(self) -> anyhow::Result<()> {
        self.out.commit()
    }
}

/// Adds the recorder (after the simulator's ground truth).
pub struct RunRecorderPlugin;

impl Plugin for RunRecorderPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<RunRecorder>()
            .add_systems(FixedPostUpdate, record_step.after(SimSystems::RecordTruth));
    }
}

/// What the herding mission is doing, for the outcome figures.
#[derive(bevy::ecs::system::SystemParam)]
struct MissionView<'w> {
    state: Option<Res<'w, State<MissionState>>>,
    sortie: Option<Res<'w, Sortie>>,
    config: Option<Res<'w, HerdMissionConfig>>,
    world: Res<'w, WorldConfig>,
    base: Option<Res<'w, GroundBase>>,
    waypoint_failsafe: Option<Res<'w, ehc_mission::failsafe_waypoints::WaypointFailsafe>>,
}

fn record_step(
    truth: Res<GroundTruth>,
    mut recorder: ResMut<RunRecorder>,
    mut events: MessageReader<MissionEvent>,
    step: Res<ControlStep>,
    mission: MissionView,
) {
    let rec = &mut *recorder;
    for e in events.read() {
        if rec.echo_events {
            eprintln!("[t={:8.2} s] {}: {}", e.stamp_s, e.kind, e.reason);
        }
        rec.events.push(EventRecord { time_s: e.stamp_s, kind: e.kind.clone(), reason: e.reason.clone() });
    }
    let dt = step.dt_s;
    let o = &mut rec.outcome;
    let drone = &truth.drone;
    let mut inside = 0;
    let mut sum_distance = 0.0;
    for e in &truth.elephants {
        let d = e.position_m.distance(drone.position_m);
        o.min_drone_elephant_distance_m = Some(o.min_drone_elephant_distance_m.map_or(d, |m| m.min(d)));
        sum_distance += d;
        if e.inside_protected_area {
            inside += 1;
        }
    }
    o.elephant_seconds_inside += inside as f64 * dt;
    o.elephants_inside_at_end = inside;
    o.final_mean_drone_elephant_distance_m =
        (!truth.elephants.is_empty()).then(|| sum_distance / truth.elephants.len() as f32);
    o.battery_used = 1.0 - drone.battery.remaining;
    o.battery_min =
        if truth.steps <= 1 { drone.battery.remaining } else { o.battery_min.min(drone.battery.remaining) };
    o.distance_flown_m = drone.distance_flown_m;
    if !drone.landed {
        o.airborne_s += dt;
    }
    o.max_altitude_m = o.max_altitude_m.max(drone.position_m.z);
    let up = drone.attitude * Vec3::Z;
    let near_ground = drone.position_m.z < 0.6;
    if up.z < CRASH_TILT_DEG.to_radians().cos() || (near_ground && -drone.velocity_m_s.z > CRASH_VERTICAL_M_S)
    {
        o.crashed = true;
    }
    record_mission(o, &mut rec.herding, &truth, &mission, dt);

    let steps_per_second = (1.0 / dt).round() as u64;
    if truth.steps.is_multiple_of(steps_per_second.max(1)) {
        rec.history.drone.push(drone.position_m.truncate());
        for e in &truth.elephants {
            let id = e.id as usize;
            if rec.history.elephants.len() <= id {
                rec.history.elephants.resize(id + 1, (e.family, Vec::new()));
            }
            rec.history.elephants[id].1.push(e.position_m.truncate());
        }
    }
    if let Some(writer) = rec.trajectory.as_mut()
        && truth.steps.is_multiple_of(writer.every_steps)
        && let Err(e) = writer.write_rows(&truth)
    {
        rec.write_error.get_or_insert(e.to_string());
        rec.trajectory = None;
    }
}

/// The herding mission's outcome figures (nothing when the scripted mission flies).
fn record_mission(o: &mut Outcome, tally: &mut HerdingTally, truth: &GroundTruth, m: &MissionView, dt: f64) {
    if let Some(w) = &m.waypoint_failsafe {
        o.failsafes = w.monitor.acted_names();
    }
    let (Some(state), Some(sortie), Some(config)) = (&m.state, &m.sortie, &m.config) else { return };
    let state = *state.get();
    let h = &config.mission.herd;
    let area = &m.world.protected_area;
    o.final_state = state.name().into();
    o.failsafes = sortie.failsafe.acted_names();
    o.battery_reserve = config.mission.failsafe.battery_reserve;
    // The target's family, from its collar.
    let family = sortie.target_tag.and_then(|tag| {
        truth.elephants.iter().find(|e| ehc_sim::tags::tag_id_of_elephant(e.id) == tag).map(|e| e.family)
    });
    let members: Vec<Vec2> = truth
        .elephants
        .iter()
        .filter(|e| Some(e.family) == family)
        .map(|e| e.position_m.truncate())
        .collect();
    if state == MissionState::Herd && !members.is_empty() {
        let centre = members.iter().copied().sum::<Vec2>() / members.len() as f32;
        let ideal = ehc_mission::herding::standoff_point(area, centre, h.standoff_m);
        let error = ideal.distance(truth.drone.position_m.truncate());
        tally.steps += 1;
        tally.matched += u64::from(error <= TRAJECTORY_MATCH_M);
        tally.error_sum_m += f64::from(error);
        o.herding_s += dt;
        o.trajectory_match = Some(tally.matched as f32 / tally.steps as f32);
        o.mean_standoff_error_m = Some((tally.error_sum_m / tally.steps as f64) as f32);
    }
    if let Some(at) = sortie.expelled_at_s
        && o.expelled_at_s.is_none()
    {
        let outside = members.iter().map(|p| area.signed_distance(*p)).fold(f32::INFINITY, f32::min);
        o.expelled_at_s = Some(at);
        o.expelled_min_outside_m = outside.is_finite().then_some(outside);
        o.expelled = outside >= h.expel_margin_m - EXPEL_TOLERANCE_M;
        let entered = m.base.as_ref().and_then(|b| {
            b.events.iter().find(|e| e.kind == ehc_core::messages::IntrusionKind::Entered).map(|e| e.stamp_s)
        });
        o.time_to_expel_s = entered.map(|t| at - t);
    }
}
