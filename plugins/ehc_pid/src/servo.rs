//! The visual servo (the paper's Control): the tracked target's box becomes yaw-rate, lateral and
//! forward velocity commands.
//!
//! Errors. The target is one track or a herd of them; its image point is the mean of the boxes'
//! centres, its size the mean box area. Both are read through the camera's geometry and the
//! drone's attitude, so the drone's own tilt while it accelerates is not mistaken for target
//! motion:
//! * **Δx → bearing** `β`: the horizontal angle from the nose to the ray through the target point
//!   (positive right). It drives the yaw rate and, as a lateral offset `R·sin β`, the roll loop.
//! * **Δy → range**: the ray's depression angle `δ` gives the horizontal range to the target's
//!   centre height `h_t`, `R_y = (z_cam − h_t) / tan δ`.
//! * **ΔA → range**: a target of apparent area `a` m² at slant range `s` covers `f²·a/s²` pixels,
//!   so the box area gives `s_A = f·√(a / A)` and a horizontal range `R_A`.
//!
//! The forward loop drives the fused range `R = (1 − w)·R_y + w·R_A` (`w = area_weight`) to the
//! stand-off distance: range from the box's row is precise when the ground is flat, range from
//! its area is independent of the ground but changes by about two with the elephant's pose
//! (side-on vs head-on), hence its small weight. Each loop is a [`Pid`] with derivative on the measurement, clamping anti-windup, output and rate
//! limits; when the target is missing from a frame the loops coast (decay to zero) and the
//! command says so.
//!
//! Tuning (on the simulator, `tests/herding.rs` and `ehc sim`): the loops act on metres and
//! radians, so gains are physical. Forward and lateral: a proportional gain `k_p` gives a
//! first-order approach with time constant `1/k_p`; it must be slower than the drone's velocity
//! response (0.8 s in `[sim.drone]`) to avoid oscillation, so `k_p = 0.6 /s` (τ ≈ 1.7 s), with a
//! small integral (0.05 /s²) against a steadily walking target that feed-forward misses, and a
//! derivative of 0.2 s filtered at 0.3 s to damp the approach. Yaw: `k_p = 1.5 /s` (τ ≈ 0.7 s,
//! faster than the lateral loop so the target stays in view while the drone moves). Gains were
//! raised until the step response (a target appearing 30° off the nose, 10 m beyond stand-off)
//! overshot, then halved (the Ziegler–Nichols-style margin of Åström & Hägglund 2006, §6).
use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use serde::Deserialize;

use crate::pid::{Pid, PidGains};

/// `[servo]`: the three loops and the target model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// Bearing (rad) → yaw rate (rad/s).
    pub yaw: PidGains,
    /// Lateral offset (m) → right velocity (m/s).
    pub lateral: PidGains,
    /// Range error (m) → forward velocity (m/s).
    pub forward: PidGains,
    /// Height of the target's centre above the ground, metres (an elephant: 1.3).
    pub target_height_m: f32,
    /// Apparent area of one target, m² (box area times slant range² over focal²).
    pub target_area_m2: f32,
    /// Weight of the range from the box area in the fused range, 0..1.
    pub area_weight: f32,
    /// Without a fresh sighting for this long the loops coast, seconds.
    pub hold_last_s: f32,
}

impl Validate for ServoConfig {
    fn validate(&self, v: &mut Validator) {
        for (name, g) in [("yaw", &self.yaw), ("lateral", &self.lateral), ("forward", &self.forward)] {
            v.section(name, g);
        }
        v.range("target_height_m", self.target_height_m.into(), 0.0, 10.0);
        v.range("target_area_m2", self.target_area_m2.into(), 0.1, 100.0);
        v.range("area_weight", self.area_weight.into(), 0.0, 1.0);
        v.range("hold_last_s", self.hold_last_s.into(), 0.0, 10.0);
    }
}

/// What to servo on, set by whoever owns the vehicle (the mission). `None`: the servo is idle
/// and its loops are reset.
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct ServoTarget(pub Option<ServoGoal>);

/// A target and where to hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoGoal {
    /// The tracks that make up the target (one elephant or a herd).
    pub track_ids: Vec<u64>,
    /// Horizontal stand-off distance from the target, metres.
    pub standoff_m: f32,
}

/// The errors the loops act on, from one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoErrors {
    /// Δx as a bearing from the nose, radians, positive right.
    pub bearing_rad: f32,
    /// Horizontal range to the target from its row (Δy), metres.
    pub range_from_row_m: f32,
    /// Horizontal range from its box area (ΔA), metres.
    pub range_from_area_m: f32,
    /// The fused range, metres.
    pub range_m: f32,
    /// The target's centre on the ground plane at `target_height_m`, ENU metres.
    pub target_m: Vec3,
}

/// The servo's output, every control step while it has a goal. `Control`.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct ServoCommand {
    /// When.
    pub stamp_s: f64,
    /// Errors of the latest sighting (`None` before the first).
    pub errors: Option<ServoErrors>,
    /// Seconds since the target was last seen in a frame.
    pub seen_age_s: f64,
    /// The goal's tracks that were in the latest frame.
    pub tracks_seen: usize,
    /// Yaw rate, rad/s, positive clockwise.
    pub yaw_rate_rad_s: f32,
    /// Right velocity, m/s.
    pub right_m_s: f32,
    /// Forward velocity, m/s.
    pub forward_m_s: f32,
}

/// The loops' state.
#[derive(Resource, Debug, Clone)]
pub struct VisualServo {
    config: ServoConfig,
    yaw: Pid,
    lateral: Pid,
    forward: Pid,
    last_errors: Option<ServoErrors>,
    last_seen_s: Option<f64>,
    last_update_s: Option<f64>,
    tracks_seen: usize,
}

impl VisualServo {
    /// Loops at rest.
    pub fn new(config: ServoConfig) -> Self {
        Self {
            yaw: Pid::new(config.yaw),
            lateral: Pid::new(config.lateral),
            forward: Pid::new(config.forward),
            config,
            last_errors: None,
            last_seen_s: None,
            last_update_s: None,
            tracks_seen: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ServoConfig {
        &self.config
    }

    /// Forget everything (new goal, or no goal).
    pub fn reset(&mut self) {
        *self = Self::new(self.config.clone());
    }

    /// The errors of a target made of `boxes`, seen by `camera` from the vehicle in `state`, or
    /// `None` if its point does not look down to the target's height.
    pub fn errors(&self, boxes: &[PixelBox], camera: &CameraGeometry, state: &VehicleState) -> Option<ServoErrors> {
        if boxes.is_empty() {
            return None;
        }
        let n = boxes.len() as f32;
        let centre = boxes.iter().map(|b| Vec2::new(b.x_min + b.x_max, b.y_min + b.y_max) * 0.5).sum::<Vec2>() / n;
        let area = boxes.iter().map(|b| (b.x_max - b.x_min) * (b.y_max - b.y_min)).sum::<f32>() / n;
        let c = &self.config;
        let target = camera.intersect_height(centre, state.position_m, state.attitude, c.target_height_m)?;
        let eye = camera.centre_world(state.position_m, state.attitude);
        let offset = (target - eye).truncate();
        let range_from_row = offset.length();
        // Bearing from the nose (compass heading, clockwise), positive right.
        let compass = offset.x.atan2(offset.y);
        let bearing = wrap(compass - state.heading_rad);
        let drop = eye.z - c.target_height_m;
        let slant = camera.focal_px * (c.target_area_m2 / area.max(1.0)).sqrt();
        let range_from_area = (slant * slant - drop * drop).max(0.0).sqrt();
        let range = (1.0 - c.area_weight) * range_from_row + c.area_weight * range_from_area;
        let all_finite = [bearing, range_from_row, range_from_area].iter().all(|v| v.is_finite());
        all_finite.then_some(ServoErrors {
            bearing_rad: bearing,
            range_from_row_m: range_from_row,
            range_from_area_m: range_from_area,
            range_m: range,
            target_m: target,
        })
    }

    /// One step at `now_s` with this frame's `errors` (`None`: the target was not in a frame
    /// this step) toward `standoff_m`.
    pub fn step(&mut self, now_s: f64, errors: Option<ServoErrors>, standoff_m: f32) -> (f32, f32, f32) {
        let dt = self.last_update_s.map_or(0.0, |t| (now_s - t) as f32);
        self.last_update_s = Some(now_s);
        if let Some(e) = errors {
            self.last_errors = Some(e);
            self.last_seen_s = Some(now_s);
        }
        let fresh = self.last_seen_s.is_some_and(|t| now_s - t <= f64::from(self.config.hold_last_s));
        match (fresh, self.last_errors) {
            (true, Some(e)) if dt > 0.0 => {
                // Measurements are chosen so that `setpoint − measurement` is the wanted sign.
                let yaw = self.yaw.update(0.0, -e.bearing_rad, dt);
                let lateral = self.lateral.update(0.0, -e.range_m * e.bearing_rad.sin(), dt);
                let forward = self.forward.update(-standoff_m, -e.range_m, dt);
                (yaw, lateral, forward)
            }
            (true, Some(_)) => (self.yaw.output(), self.lateral.output(), self.forward.output()),
            _ => (self.yaw.coast(dt), self.lateral.coast(dt), self.forward.coast(dt)),
        }
    }
}

/// Frames a track may coast on prediction alone and still count as the target's position (half
/// a second at 30 fps: an elephant briefly hidden behind another).
pub const MAX_PREDICTED_FRAMES: u32 = 15;

/// Whether `track`'s box says where its object is now: measured this frame (detection or flow),
/// or predicted for at most [`MAX_PREDICTED_FRAMES`] since its last detection.
pub fn is_current(track: &Track) -> bool {
    track.source != BoxSource::Prediction || track.frames_since_detection <= MAX_PREDICTED_FRAMES
}

fn wrap(a: f32) -> f32 {
    (a + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

/// Public sets of the servo.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServoSystems {
    /// Errors and loop outputs (`Control`, before whoever turns them into a `VelocityCommand`).
    Compute,
}

/// Adds the visual servo: reads `Tracks`, `VehicleState`, the `CameraGeometry` resource and
/// [`ServoTarget`]; writes [`ServoCommand`] in [`ServoSystems::Compute`].
pub struct VisualServoPlugin(pub ServoConfig);

impl Plugin for VisualServoPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<ServoCommand>()
            .insert_resource(VisualServo::new(self.0.clone()))
            .init_resource::<ServoTarget>()
            .configure_sets(FixedUpdate, ServoSystems::Compute.in_set(EhcPhase::Control))
            .add_systems(FixedUpdate, run_servo.in_set(ServoSystems::Compute));
    }
}

#[allow(clippy::too_many_arguments)]
fn run_servo(
    mut tracks: MessageReader<Tracks>,
    mut states: MessageReader<VehicleState>,
    target: Res<ServoTarget>,
    camera: Option<Res<CameraGeometry>>,
    mut servo: ResMut<VisualServo>,
    mut last_state: Local<Option<VehicleState>>,
    mut last_goal: Local<Option<ServoGoal>>,
    step: Res<ControlStep>,
    mut out: MessageWriter<ServoCommand>,
) {
    if let Some(s) = states.read().last() {
        *last_state = Some(*s);
    }
    let latest = tracks.read().last().cloned();
    // A goal set or cleared restarts the loops; a herd gaining or losing a track does not.
    if last_goal.is_some() != target.0.is_some() {
        servo.reset();
    }
    *last_goal = target.0.clone();
    let (Some(goal), Some(camera), Some(state)) = (&target.0, camera, last_state.as_ref()) else {
        return;
    };
    let now = step.elapsed_s();
    let mut seen = 0;
    let errors = latest.as_ref().and_then(|frame| {
        let boxes: Vec<PixelBox> =
            frame.tracks.iter().filter(|t| goal.track_ids.contains(&t.id) && is_current(t)).map(|t| t.bbox).collect();
        seen = boxes.len();
        servo.errors(&boxes, &camera, state)
    });
    if latest.is_some() {
        servo.tracks_seen = seen;
    }
    let (yaw, right, forward) = servo.step(now, errors, goal.standoff_m);
    out.write(ServoCommand {
        stamp_s: now,
        errors: servo.last_errors,
        seen_age_s: servo.last_seen_s.map_or(f64::INFINITY, |t| now - t),
        tracks_seen: servo.tracks_seen,
        yaw_rate_rad_s: yaw,
        right_m_s: right,
        forward_m_s: forward,
    });
}
