//! The visual servo (the paper's Control): the tracked target's box becomes yaw-rate, lateral and
//! forward velocity commands.
//!
//! Errors. The target is one track or a herd of them; its centre is the mean of the members'
//! ground points (each box centre's ray met with the plane at `target_height_m`: the ground point
//! of the boxes' mean pixel would fall metres short of a herd strung out in depth, the view
//! compressing distance with depth) and of the members the goal says are out of view
//! ([`ServoGoal::unseen_members_m`], the mission's memory of a herd's rear walking beside and
//! under the drone), its size the mean box area of the members seen. Both are read through the
//! camera's geometry and the drone's attitude, so the drone's own tilt while it accelerates is
//! not mistaken for target motion; the bearing and the range are those of that centre:
//! * **Δx → bearing** `β`: the horizontal angle from the nose to the target's centre
//!   (positive right). It drives the yaw rate and, as a lateral offset `R·sin β`, the roll loop.
//! * **Δy → range**: a box's ray's depression angle `δ` gives the horizontal range to the
//!   target's centre height `h_t`, `R_y = (z_cam − h_t) / tan δ`; for a herd, the range to the
//!   mean of its members' points.
//! * **ΔA → range**: a target of apparent area `a` m² at slant range `s` covers `f²·a/s²` pixels,
//!   so the box area gives `s_A = f·√(a / A)` and a horizontal range `R_A`.
//!
//! The forward loop drives the fused range `R = (1 − w)·R_y + w·R_A` (`w = area_weight`) to the
//! stand-off distance: range from the box's row is precise when the ground is flat, range from
//! its area is independent of the ground but changes by about two with the elephant's pose
//! (side-on vs head-on), hence its small weight, and `a` is learnt: it starts at
//! `target_area_m2` and follows the area the row's range implies with time constant
//! `area_learning_s`, so a tail-on elephant does not read as farther away than it is while the
//! area still answers quickly to a change of range. Each loop is a [`Pid`] with derivative on the measurement, clamping anti-windup, output and rate
//! limits; when the target is missing from a frame the loops coast (decay to zero) and the
//! command says so.
//!
//! Tuning (on the simulator). The loops act on metres and radians, so gains are physical. A
//! proportional gain `k_p` gives a first-order approach with time constant `1/k_p`, which must be
//! slower than the drone's velocity response (0.8 s in `[sim.drone]`) to stay well damped:
//! forward `k_p = 0.9 /s` (τ ≈ 1.1 s) with an integral (0.3 /s², up to 2 m/s) for a target
//! walking steadily and a vehicle that falls short of its velocity in strong wind, acting only
//! within 2 m of the stand-off (`integral_band`: an integral wound up on
//! the approach from 30-40 m overshot the point by 1.5 m and took 15 s to unwind), and a
//! derivative of 0.2 s filtered at 0.3 s to damp the approach; yaw `k_p = 1.5 /s` (τ ≈ 0.7 s,
//! faster than the translation so the target stays in view). When the servo takes the vehicle
//! over its loops start from the velocity it flies ([`VisualServo::start_from`], bumpless), not
//! from rest. The step response on an ideal vehicle (target 30° off the nose, 12 m beyond the
//! stand-off) settles with under 1.5 m of overshoot (`the_loops_centre_the_target_at_the_standoff`).
//! The defaults were chosen on 40-run campaigns of the default scenario (seeds 1-40) by the
//! trajectory match (share of herding time within 1 m of the ideal stand-off point), once the
//! herd's estimate was right (the mission's member memory): forward `k_p` 0.6 → 0.9 with the
//! herd velocity filtered at 0.5 s instead of 1 s, 90.5% → 93.5% median; the integral band
//! 88.9% → 90.5%; bumpless transfer → 94.3%; the range from the box area given no weight
//! (`area_weight = 0`; 81% → 88% median on seeds 1-40 at the time): it is the range to the
//! members *seen*, while the centre includes the members out of view, and an elephant's area
//! changes by two with its pose. Within the noise of those campaigns (±0.5%): forward output
//! limits 6-9 m/s and rate limits 4-6 m/s², `kd` 0.1-0.3, lateral `k_p` 0.6 (worse, 93.5%).
//!
//! The approach. Herding starts with the drone 30-40 m short of the stand-off at cruise speed;
//! a linear loop clamped at 6 m/s braked it to 6 m/s at once and crept in on `k_p·e`. The
//! forward loop's proportional term is now a square-root controller beyond `a/k_p²` = 3.7 m
//! (`sqrt_accel = 3` m/s², [`crate::pid::proportional`]): it keeps the cruise speed
//! (`output_limit = 10` m/s) until the braking curve meets it. Campaigns of 120 runs (seeds 1
//! and 7), median trajectory match: 95.6% with it and the mission's acceleration lead, 95.1%
//! with the lead alone, 94.3% with it alone, 93.9% with neither; `sqrt_accel` 2 or
//! 4 m/s² (limit 12) no better, 6 m/s² worse (the range jumps as far members come into view,
//! and a hard braking curve overshoots); forward `k_p` 0.7 worse (95.0%), 1.1 alike. Then the
//! forward integral 0.05 → 0.3 /s² (limit 1 → 2 m/s): in 7-8 m/s winds the drone had trailed
//! the fleeing herd by 0.6 m on average (its velocity loop's own integral is slow), scoring
//! 40%; on 300 further runs (seed 2000) the mean match went 94.7% → 95.3%, the median 95.8% →
//! 95.9%; `ki` 0.15 or 0.5, or a 3 m band, alike.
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
    /// Time constant with which the target's apparent area is learnt from the row's range,
    /// seconds.
    pub area_learning_s: f32,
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
        v.range("area_learning_s", self.area_learning_s.into(), 0.1, 600.0);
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
    /// Members of the target out of the camera's view, where the owner believes they are (ENU
    /// ground points, metres): they count in the target's centre as the seen members do.
    pub unseen_members_m: Vec<Vec2>,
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
    /// The target's apparent area that the row's range implies, m².
    pub area_from_row_m2: f32,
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
    apparent_area_m2: f32,
}

impl VisualServo {
    /// Loops at rest.
    pub fn new(config: ServoConfig) -> Self {
        Self {
            yaw: Pid::new(config.yaw),
            lateral: Pid::new(config.lateral),
            forward: Pid::new(config.forward),
            last_errors: None,
            last_seen_s: None,
            last_update_s: None,
            tracks_seen: 0,
            apparent_area_m2: config.target_area_m2,
            config,
        }
    }

    /// The errors of the latest sighting.
    pub fn last_errors(&self) -> Option<ServoErrors> {
        self.last_errors
    }

    /// The configuration.
    pub fn config(&self) -> &ServoConfig {
        &self.config
    }

    /// Forget everything (new goal, or no goal).
    pub fn reset(&mut self) {
        *self = Self::new(self.config.clone());
    }

    /// Bumpless transfer from whoever flew the vehicle before the servo: the loops start from its
    /// current forward and right velocity (m/s, body frame) and yaw rate (rad/s), not from rest.
    pub fn start_from(&mut self, forward_m_s: f32, right_m_s: f32, yaw_rate_rad_s: f32) {
        self.forward.start_from(forward_m_s);
        self.lateral.start_from(right_m_s);
        self.yaw.start_from(yaw_rate_rad_s);
    }

    /// The errors of a target made of `boxes`, seen by `camera` from the vehicle in `state`, or
    /// `None` if its point does not look down to the target's height.
    pub fn errors(
        &self,
        boxes: &[PixelBox],
        camera: &CameraGeometry,
        state: &VehicleState,
    ) -> Option<ServoErrors> {
        self.errors_with_unseen(boxes, &[], camera, state)
    }

    /// [`Self::errors`] of a target made of `boxes` and of members out of view at ground points
    /// `unseen_m` (they move its centre, not its size). Nothing without a box.
    pub fn errors_with_unseen(
        &self,
        boxes: &[PixelBox],
        unseen_m: &[Vec2],
        camera: &CameraGeometry,
        state: &VehicleState,
    ) -> Option<ServoErrors> {
        if boxes.is_empty() {
            return None;
        }
        let n = boxes.len() as f32;
        let area = boxes.iter().map(PixelBox::area).sum::<f32>() / n;
        let c = &self.config;
        // The target's centre is the mean of its members' ground points, each box centre put on
        // the ground on its own. (The ground point of the boxes' mean pixel is not that: the view
        // compresses distance with depth, so for a herd strung out 30 m deep it lands metres short
        // of the herd's centre, toward the drone.)
        let (sum, hits) = boxes
            .iter()
            .filter_map(|b| {
                camera.intersect_height(b.center(), state.position_m, state.attitude, c.target_height_m)
            })
            .fold((Vec3::ZERO, 0.0f32), |(s, k), p| (s + p, k + 1.0));
        if hits == 0.0 {
            return None;
        }
        let unseen = unseen_m.iter().map(|p| p.extend(c.target_height_m)).sum::<Vec3>();
        let target = (sum + unseen) / (hits + unseen_m.len() as f32);
        let eye = camera.centre_world(state.position_m, state.attitude);
        let offset = (target - eye).truncate();
        let range_from_row = offset.length();
        // Bearing from the nose (compass heading, clockwise), positive right.
        let compass = offset.x.atan2(offset.y);
        let bearing = wrap(compass - state.heading_rad);
        let drop = eye.z - c.target_height_m;
        let slant = camera.focal_px * (self.apparent_area_m2 / area.max(1.0)).sqrt();
        let range_from_area = (slant * slant - drop * drop).max(0.0).sqrt();
        let slant_from_row = (range_from_row * range_from_row + drop * drop).sqrt();
        let area_from_row = area * (slant_from_row / camera.focal_px).powi(2);
        let range = (1.0 - c.area_weight) * range_from_row + c.area_weight * range_from_area;
        let all_finite = [bearing, range_from_row, range_from_area].iter().all(|v| v.is_finite());
        all_finite.then_some(ServoErrors {
            bearing_rad: bearing,
            range_from_row_m: range_from_row,
            range_from_area_m: range_from_area,
            range_m: range,
            target_m: target,
            area_from_row_m2: area_from_row,
        })
    }

    /// The apparent area the range from the box area assumes now, m².
    pub fn apparent_area_m2(&self) -> f32 {
        self.apparent_area_m2
    }

    /// One step at `now_s` with this frame's `errors` (`None`: the target was not in a frame
    /// this step) toward `standoff_m`.
    pub fn step(&mut self, now_s: f64, errors: Option<ServoErrors>, standoff_m: f32) -> (f32, f32, f32) {
        let dt = self.last_update_s.map_or(0.0, |t| (now_s - t) as f32);
        self.last_update_s = Some(now_s);
        if let Some(e) = errors {
            self.last_errors = Some(e);
            self.last_seen_s = Some(now_s);
            if dt > 0.0 && e.area_from_row_m2.is_finite() {
                let a = dt / (self.config.area_learning_s + dt);
                self.apparent_area_m2 += (e.area_from_row_m2.clamp(0.1, 100.0) - self.apparent_area_m2) * a;
            }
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
    // A goal set or cleared restarts the loops (a goal set: from the velocity the vehicle flies,
    // bumpless); a herd gaining or losing a track does not.
    if last_goal.is_some() != target.0.is_some() {
        servo.reset();
        if let (Some(_), Some(s)) = (&target.0, last_state.as_ref()) {
            let (forward, right) = to_body(s.velocity_m_s.truncate(), s.heading_rad);
            servo.start_from(forward, right, 0.0);
        }
    }
    *last_goal = target.0.clone();
    let (Some(goal), Some(camera), Some(state)) = (&target.0, camera, last_state.as_ref()) else {
        return;
    };
    let now = step.elapsed_s();
    let mut seen = 0;
    let errors = latest.as_ref().and_then(|frame| {
        let boxes: Vec<PixelBox> = frame
            .tracks
            .iter()
            .filter(|t| goal.track_ids.contains(&t.id) && is_current(t))
            .map(|t| t.bbox)
            .collect();
        seen = boxes.len();
        servo.errors_with_unseen(&boxes, &goal.unseen_members_m, &camera, state)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> ServoConfig {
        let g = |kp, ki, limit| PidGains {
            kp,
            ki,
            kd: 0.1,
            derivative_filter_s: 0.3,
            integral_limit: 1.0,
            output_limit: limit,
            rate_limit_per_s: 4.0,
            integral_band: 0.0,
            sqrt_accel: 0.0,
        };
        ServoConfig {
            yaw: g(1.5, 0.0, 1.2),
            lateral: g(0.4, 0.0, 4.0),
            forward: g(0.6, 0.05, 6.0),
            target_height_m: 1.3,
            target_area_m2: 6.0,
            area_weight: 0.2,
            area_learning_s: 10.0,
            hold_last_s: 0.5,
        }
    }

    fn camera() -> CameraGeometry {
        CameraGeometry::new(1280, 720, 75.0, -45.0, 0.0)
    }

    /// A vehicle at `p` with compass heading `heading` (level).
    fn vehicle(p: Vec3, heading: f32) -> VehicleState {
        VehicleState {
            stamp_s: 0.0,
            position_m: p,
            velocity_m_s: Vec3::ZERO,
            attitude: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2 - heading),
            heading_rad: heading,
            battery: Default::default(),
            armed: true,
            landed: false,
        }
    }

    /// The box an elephant-sized target at `target` makes: centred on its projection, with the
    /// area the servo's target model gives at that slant range.
    fn box_of(c: &ServoConfig, cam: &CameraGeometry, v: &VehicleState, target: Vec3) -> PixelBox {
        let centre = cam.project(target, v.position_m, v.attitude).unwrap();
        let slant = target.distance(cam.centre_world(v.position_m, v.attitude));
        let side = (c.target_area_m2).sqrt() * cam.focal_px / slant;
        PixelBox {
            x_min: centre.x - side / 2.0,
            y_min: centre.y - side / 2.0,
            x_max: centre.x + side / 2.0,
            y_max: centre.y + side / 2.0,
        }
    }

    #[test]
    fn errors_recover_bearing_and_range_from_the_box() {
        let c = config();
        let servo = VisualServo::new(c.clone());
        let cam = camera();
        let v = vehicle(Vec3::new(0.0, 0.0, 20.0), 0.0);
        // 25 m north, 4 m east of the drone: bearing atan(4/25) right, range 25.3 m.
        let target = Vec3::new(4.0, 25.0, 1.3);
        let e = servo.errors(&[box_of(&c, &cam, &v, target)], &cam, &v).unwrap();
        assert!((e.bearing_rad - (4.0f32).atan2(25.0)).abs() < 1e-3, "{e:?}");
        assert!((e.range_from_row_m - 4.0f32.hypot(25.0)).abs() < 0.05, "{e:?}");
        assert!((e.range_from_area_m - 4.0f32.hypot(25.0)).abs() < 0.2, "{e:?}");
        assert!((e.target_m - target).length() < 0.05, "{e:?}");
        // A herd: the centroid of its boxes.
        let other = Vec3::new(-4.0, 25.0, 1.3);
        let e = servo.errors(&[box_of(&c, &cam, &v, target), box_of(&c, &cam, &v, other)], &cam, &v).unwrap();
        assert!(e.bearing_rad.abs() < 0.01 && (e.target_m.x).abs() < 0.1, "{e:?}");
        // A herd strung out in depth (10 and 40 m ahead): the mean of its ground points (25 m),
        // not the ground point of its boxes' mean pixel (which the view's perspective puts about
        // 19 m ahead).
        let (near, far) = (Vec3::new(0.0, 10.0, 1.3), Vec3::new(0.0, 40.0, 1.3));
        let e = servo.errors(&[box_of(&c, &cam, &v, near), box_of(&c, &cam, &v, far)], &cam, &v).unwrap();
        assert!((e.target_m.y - 25.0).abs() < 0.1, "{e:?}");
        let mid_px = (box_of(&c, &cam, &v, near).center() + box_of(&c, &cam, &v, far).center()) * 0.5;
        let pixel_mean = cam.intersect_height(mid_px, v.position_m, v.attitude, 1.3).unwrap();
        assert!(pixel_mean.y < 21.0, "{pixel_mean:?}");
        // A member out of view (beside the drone, 6 m east) counts in the centre, not the area.
        let seen = [box_of(&c, &cam, &v, near), box_of(&c, &cam, &v, far)];
        let e2 = servo.errors_with_unseen(&seen, &[Vec2::new(6.0, 1.0)], &cam, &v).unwrap();
        assert!((e2.target_m - Vec3::new(2.0, 17.0, 1.3)).length() < 0.1, "{e2:?}");
        assert_eq!(e2.range_from_area_m, e.range_from_area_m);
        assert!(servo.errors_with_unseen(&[], &[Vec2::new(6.0, 1.0)], &cam, &v).is_none(), "nothing seen");
        // Nothing to see, or a ray that never comes down: no errors.
        assert!(servo.errors(&[], &cam, &v).is_none());
        let up = PixelBox { x_min: 600.0, y_min: 0.0, x_max: 680.0, y_max: 2.0 };
        let level = CameraGeometry::new(1280, 720, 75.0, 10.0, 0.0);
        assert!(servo.errors(&[up], &level, &v).is_none());
    }

    /// The closed loop on an ideal point-mass drone that flies its commands: from 30° off the
    /// nose and 12 m beyond the stand-off, the servo centres the target at the stand-off range,
    /// overshooting it by less than 1.5 m.
    #[test]
    fn the_loops_centre_the_target_at_the_standoff() {
        let c = config();
        let cam = camera();
        let mut servo = VisualServo::new(c.clone());
        let target = Vec3::new(0.0, 0.0, 1.3);
        let start = Vec2::from_angle(-2.0) * 30.0;
        let mut p = Vec3::new(start.x, start.y, 20.0);
        let mut heading = (target - p).truncate();
        let mut heading_rad = heading.x.atan2(heading.y) + 30f32.to_radians();
        let dt = 1.0 / 30.0;
        let mut min_range = f32::INFINITY;
        for k in 0..30 * 30 {
            let v = vehicle(p, heading_rad);
            let e = servo.errors(&[box_of(&c, &cam, &v, target)], &cam, &v);
            let (yaw, right, forward) = servo.step(f64::from(k as f32 * dt), e, 18.0);
            let fwd = Vec2::new(heading_rad.sin(), heading_rad.cos());
            let rgt = Vec2::new(heading_rad.cos(), -heading_rad.sin());
            let d = fwd * forward + rgt * right;
            p += Vec3::new(d.x, d.y, 0.0) * dt;
            heading_rad += yaw * dt;
            heading = (target - p).truncate();
            if k > 30 * 5 {
                min_range = min_range.min(heading.length());
            }
        }
        let v = vehicle(p, heading_rad);
        let e = servo.errors(&[box_of(&c, &cam, &v, target)], &cam, &v).unwrap();
        assert!(e.bearing_rad.abs() < 0.02, "{e:?}");
        assert!((e.range_m - 18.0).abs() < 0.3, "{e:?}");
        assert!(min_range > 16.5, "overshoot to {min_range} m");
    }

    #[test]
    fn a_lost_target_is_held_briefly_then_the_loops_coast() {
        let c = config();
        let mut servo = VisualServo::new(c.clone());
        let cam = camera();
        let v = vehicle(Vec3::new(0.0, 0.0, 20.0), 0.0);
        let e = servo.errors(&[box_of(&c, &cam, &v, Vec3::new(10.0, 40.0, 1.3))], &cam, &v);
        let mut last = (0.0, 0.0, 0.0);
        for k in 0..30 {
            last = servo.step(f64::from(k) / 30.0, e, 18.0);
        }
        assert!(last.0 > 0.1 && last.2 > 0.5, "turning right and closing in: {last:?}");
        // Lost: within hold_last_s the loops go on acting on the last sighting (tracks arrive
        // with detector runs, not every step) ...
        let held = servo.step(1.0 + 0.2, None, 18.0);
        assert!(held.0 >= last.0 - 0.05 && held.2 >= last.2 - 0.05, "{held:?} vs {last:?}");
        // ... then they decay toward zero, never jump, and stay finite.
        let mut out = held;
        for k in 0..60 {
            out = servo.step(1.5 + f64::from(k) / 30.0, None, 18.0);
            assert!(out.0.is_finite() && out.1.is_finite() && out.2.is_finite());
        }
        assert!(out.0.abs() < 0.05 && out.2.abs() < 0.1, "{out:?}");
    }
}
