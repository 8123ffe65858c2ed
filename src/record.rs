//! Recording a simulated run: outcome metrics, the trajectory log and the mission's events, all
//! taken from the simulator's ground truth after every physics step.
use std::fs::File;
use std::io::{BufWriter, Write};

use bevy::prelude::*;
use ehc_core::prelude::*;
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
    /// Highest altitude, metres.
    pub max_altitude_m: f32,
    /// Mean distance from the drone to the elephants at the end, metres.
    pub final_mean_drone_elephant_distance_m: Option<f32>,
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
}

/// Writes `trajectories.csv` rows.
pub struct TrajectoryWriter {
    out: BufWriter<File>,
    every_steps: u64,
}

/// Header of `trajectories.csv`.
pub const TRAJECTORY_HEADER: &str =
    "time_s,entity,id,family,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,yaw_rad,state,battery_remaining";

impl TrajectoryWriter {
    /// A writer on `file`, keeping one row per entity every `every_steps` steps.
    pub fn new(file: File, every_steps: u64) -> std::io::Result<Self> {
        let mut out = BufWriter::new(file);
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

    /// Flush to disk.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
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

fn record_step(
    truth: Res<GroundTruth>,
    mut recorder: ResMut<RunRecorder>,
    mut events: MessageReader<MissionEvent>,
    step: Res<ControlStep>,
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
    o.max_altitude_m = o.max_altitude_m.max(drone.position_m.z);

    let steps_per_second = (1.0 / dt).round() as u64;
    if truth.steps % steps_per_second.max(1) == 0 {
        rec.history.drone.push(drone.position_m.truncate());
        for e in &truth.elephants {
            let id = e.id as usize;
            if rec.history.elephants.len() <= id {
                rec.history.elephants.resize(id + 1, (e.family, Vec::new()));
            }
            rec.history.elephants[id].1.push(e.position_m.truncate());
        }
    }
    if let Some(writer) = rec.trajectory.as_mut() {
        if truth.steps % writer.every_steps == 0 {
            if let Err(e) = writer.write_rows(&truth) {
                rec.write_error.get_or_insert(e.to_string());
                rec.trajectory = None;
            }
        }
    }
}
