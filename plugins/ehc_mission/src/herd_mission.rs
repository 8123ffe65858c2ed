//! The herding mission as a Bevy state machine ([`MissionState`]):
//!
//! ```text
//! Idle ─dispatch→ Takeoff ─at cruise height→ Transit ─near the tag→ Acquire ─target matched→ Herd
//!   ↑                                                   ↑   (search circle;    or collar only │
//!   │                                                   │    timeout with the collar silent   │
//!   │                                                   │    → Return)                        │
//!   │                                                   └── neither camera nor collar ────────┤
//! Land ←─over home── Return ←──────────── expelled / low battery / geofence ─────────────────┘
//! LinkLost: the flight controller stopped answering; its own failsafe flies (hold, land).
//! Yielded: the flight controller left the mode the autonomy flies in (a pilot took over, or its
//!          own failsafe): nothing is commanded any more.
//! ```
//!
//! Every transition is a `MissionEvent` whose `kind` says why (`dispatch`, `expelled`,
//! `return_low_battery`, `geofence_no_fly`, `target_lost`, …) and whose reason reads
//! `"Herd → Return: …"`.
//!
//! * **Transit** flies at cruise height to the acquisition point: the stand-off point (see
//!   [`crate::herding`]) of the tag's latest fix predicted forward by the tag's velocity. The
//!   camera is switched on within `camera_on_within_m`.
//! * **Acquire** descends to the herding height at that point, facing the predicted position,
//!   and picks the confirmed elephant track whose ground point (the box centre on the plane at
//!   the target's height, through the camera's geometry) is nearest the prediction, within
//!   `match_radius_m`; while the collar is fresh, the track the collar gates
//!   ([`HerdFilter::collared_track`]) is preferred. Nothing after `search_after_s`: it circles the
//!   prediction at the stand-off distance, facing in (at `search_altitude_m` once the collar is
//!   silent). Nothing after `tag_only_after_s` while the collar's fix is fresh and the drone is at
//!   the stand-off: Herd on the collar (`herd_on_tag`). Nothing after `acquire_timeout_s` with the
//!   collar silent: Return.
//! * **Herd**: the target and every track within `herd_radius_m` of it are the herd; the visual
//!   servo (`ehc_pid`) keeps their centroid centred at the stand-off range; a lateral term (with
//!   an integral for a steady cross wind) moves the drone around the herd onto the protected
//!   area's side, the herd's velocity (its members' own motion, not the centre's jumps as they
//!   come into view), led by its acceleration over `acceleration_lead_s` so a family breaking
//!   into flight is not followed a second late ([`HerdEstimate::lead_velocity_m_s`]), is fed
//!   forward, and the bee sound is on. Members that leave the view (the
//!   rear of the family walks beside and under the drone at the stand-off) are remembered where
//!   the family's formation puts them ([`crate::herd_memory`]) and count in the centre, and in
//!   the rear elephant that must be out. The gimbal frames the herd ([`framing_pitch`]: the
//!   herd's vertical extent centred in the frame), so members strung out ahead or behind stay in
//!   view (a fleeing family is 25–30 m deep; the view sees ~30 m of ground); elsewhere it holds
//!   the configured pitch. Expelled when every tagged elephant of the herd is
//!   `expel_margin_m` beyond the boundary and moving away (tag fix while fresh; the visual
//!   estimate once the collar sleeps: "tag stale → stay on the visual target"), and so is the
//!   rearmost elephant the camera sees (collars are on matriarchs; the family trails behind).
//! * **One estimate, and modes** ([`crate::herd_estimate`], [`crate::sensing`]): from the dispatch
//!   on, the target collar's fixes and, while herding, the camera's herd centre feed one Kalman
//!   estimate (centre, velocity, the collar's offset from the centre, members, extent). While
//!   herding, the mode follows what is fresh, each change a `sensing_<mode>` event with its
//!   reason: camera and tag (the servo; the collar gates which track is the collared one), tag
//!   only (the stand-off held from the estimate, [`hold_on_estimate`], the sound on, the nose and
//!   camera on the herd), camera only (the servo alone), neither (hover for `neither_hold_s`, then
//!   `target_lost` → Acquire, searching higher). With none of the family in view the collars must
//!   be out by `expel_margin_m` plus the family's depth (`unseen_rear_allowance_m`, or the rear
//!   the camera last saw behind the collar).
//! * **Failsafes**: every step, in every state from the pad to the landing, the conditions
//!   (battery and its prediction, geofence, the flight controller's link and mode, arming
//!   refusals, the drone's GPS, the camera) go to the one policy of [`crate::failsafe_policy`],
//!   and the one action it selects is applied: a hold (the state's logic waits), Return, Land
//!   where the drone is, Disarm on the pad (a sortie being prepared is aborted → Idle, a
//!   dispatch waits), or Yield — LinkLost (the flight controller's link is down; its own
//!   failsafe flies; when vehicle state is back: Return, or Idle if on the ground) or Yielded
//!   (a pilot or the autopilot's failsafe took the mode: a companion never fights it, so the
//!   setpoint stream stops and the sound and camera go off). `ArmingFailed`,
//!   `CommandRejected`, `CommandTimeout` or `ModeRefused` while still on the ground in Takeoff
//!   count as failed arming attempts; `arming_attempts` of them abort the sortie
//!   (`takeoff_aborted`, the autopilot's reasons in the event), and so does `TakeoffFailed` (an
//!   accepted takeoff that never left the ground) at once.
//! * A transition applies once: a step that finds one still pending (two fixed steps in one
//!   frame) does nothing until it has applied.
use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_pid::{ServoCommand, ServoGoal, ServoSystems, ServoTarget};

use crate::failsafe_monitor::{FailsafeMonitor, StepContext};
use crate::failsafe_policy::{FailsafeAction, FailsafeCause, MissionPhase};
use crate::ground_base::{GroundBaseSystems, HerdTags};
use crate::guidance::{Facing, fly_to};
use crate::herd_estimate::HerdFilter;
use crate::herd_memory::{HerdMemory, MemoryLimits, Sighting};
use crate::herding::{is_expelled, outward, standoff_point};
use crate::sensing::Sensing;
use crate::waypoints::{MissionConfig, MissionSystems};

/// The orbit's integral acts within this bearing error of the stand-off bearing, radians (10°).
const ORBIT_INTEGRAL_WITHIN_RAD: f32 = 0.1745;

/// COCO class id of an elephant.
const ELEPHANT_CLASS: u16 = 21;

/// An adult elephant's apparent size, `√(length·height)` metres (3.2 m long, 2.6 m at the
/// shoulder: `[sim.elephants] half_extents_m`), for the detector's zoom on the collar.
const ELEPHANT_SIZE_M: f32 = 2.9;

/// Where the detector should look closely for the collared elephant: the collar's predicted
/// point at `now` (its centre `height` m up) projected into `camera`'s frame from the vehicle in
/// `state`, sized by the range (`ELEPHANT_SIZE_M` at that slant) and as uncertain as the
/// estimate's collar point. `None` when the point is not in the frame.
pub fn collar_focus(
    estimate: &HerdFilter,
    now: f64,
    camera: &CameraGeometry,
    state: &VehicleState,
    height: f32,
    tag_id: u16,
) -> Option<FocusHint> {
    let p = estimate.collar_at(now).extend(height);
    let px = camera.project(p, state.position_m, state.attitude)?;
    let inside =
        px.x >= 0.0 && px.y >= 0.0 && px.x < camera.width_px as f32 && px.y < camera.height_px as f32;
    let slant = camera.centre_world(state.position_m, state.attitude).distance(p).max(1.0);
    inside.then(|| FocusHint {
        center_px: px,
        expected_size_px: camera.focal_px * ELEPHANT_SIZE_M / slant,
        uncertainty_px: camera.focal_px * estimate.collar_std_m() / slant,
        source_id: u64::from(tag_id),
    })
}

/// The gimbal pitch (degrees) that frames a herd whose boxes are `boxes`, seen by `camera` at
/// its current pitch: the herd's vertical extent (from the topmost box's top to the bottom-most
/// box's bottom) is centred in the frame, so a member cut by the top or bottom edge is brought
/// in and the ground on both sides of the herd stays in view. Tilting up by δ moves the image
/// down by about `focal · tan δ`; `framing_gain` of the correction is taken per frame (the view
/// and the tracks take a few frames to follow), and the result stays within
/// `framing_pitch_range_deg`. `None` without boxes.
///
/// Tuned on 20-run campaigns (seeds 1-20): centring gave a median trajectory match of 74%;
/// tilting up as far as the nearest member allows (to look ahead) 70%, because a nearest member
/// that slips out of the bottom is then lost for good; a fixed pitch 52%.
pub fn framing_pitch(boxes: &[PixelBox], camera: &CameraGeometry, h: &crate::HerdConfig) -> Option<f32> {
    let top = boxes.iter().map(|b| b.y_min).reduce(f32::min)?;
    let bottom = boxes.iter().map(|b| b.y_max).reduce(f32::max)?;
    // The image shift (pixels, positive down) that centres the extent.
    let shift_px = 0.5 * camera.height_px as f32 - 0.5 * (top + bottom);
    let delta_deg = (h.framing_gain * shift_px / camera.focal_px).atan().to_degrees();
    let [lo, hi] = h.framing_pitch_range_deg;
    Some((camera.gimbal_pitch_deg + delta_deg).clamp(lo, hi))
}

/// Where the sortie is.
#[derive(States, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum MissionState {
    /// On the pad, waiting for a dispatch.
    #[default]
    Idle,
    /// Climbing over home to cruise height.
    Takeoff,
    /// Flying to the tag's predicted position.
    Transit,
    /// Looking for the target with the camera.
    Acquire,
    /// Pushing the herd out with the bee sound.
    Herd,
    /// Flying home.
    Return,
    /// Landing on the pad.
    Land,
    /// The flight controller does not answer; its own failsafe flies.
    LinkLost,
    /// The flight controller left the autonomy's mode (pilot or failsafe); it flies.
    Yielded,
}

impl MissionState {
    /// Short name for events and reports.
    pub fn name(self) -> &'static str {
        match self {
            MissionState::Idle => "Idle",
            MissionState::Takeoff => "Takeoff",
            MissionState::Transit => "Transit",
            MissionState::Acquire => "Acquire",
            MissionState::Herd => "Herd",
            MissionState::Return => "Return",
            MissionState::Land => "Land",
            MissionState::LinkLost => "LinkLost",
            MissionState::Yielded => "Yielded",
        }
    }

    /// The failsafe policy's phase for this state, with the vehicle `on_ground` or not.
    fn failsafe_phase(self, on_ground: bool) -> MissionPhase {
        match self {
            MissionState::Idle => MissionPhase::OnPad,
            MissionState::Takeoff if on_ground => MissionPhase::OnPad,
            MissionState::Takeoff => MissionPhase::Takeoff,
            MissionState::Transit | MissionState::Acquire | MissionState::Herd => MissionPhase::Mission,
            MissionState::Return => MissionPhase::Returning,
            MissionState::Land => MissionPhase::Landing,
            MissionState::LinkLost | MissionState::Yielded => MissionPhase::FlightControllerFlies,
        }
    }
}

/// The latest estimate of one tag from its reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagEstimate {
    /// Tag id.
    pub tag_id: u16,
    /// Latest fix, ENU metres.
    pub position_m: Vec3,
    /// Velocity from consecutive fixes (low-pass filtered), ENU m/s.
    pub velocity_m_s: Vec3,
    /// When the latest fix was received, seconds.
    pub stamp_s: f64,
}

impl TagEstimate {
    /// Ground position predicted to `now_s`, at most `max_s` ahead of the fix.
    pub fn predict(&self, now_s: f64, max_s: f32) -> Vec2 {
        let ahead = ((now_s - self.stamp_s) as f32).clamp(0.0, max_s);
        (self.position_m + self.velocity_m_s * ahead).truncate()
    }
}

/// The herd as the camera sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HerdEstimate {
    /// Centre on the ground, ENU metres.
    pub position_m: Vec2,
    /// Velocity, ENU m/s (low-pass filtered).
    pub velocity_m_s: Vec2,
    /// Acceleration, ENU m/s² (the filtered velocity's rate of change, low-pass filtered).
    pub acceleration_m_s2: Vec2,
    /// When it was last seen, seconds.
    pub stamp_s: f64,
}

impl HerdEstimate {
    /// The estimate after a sighting at `position_m`, `stamp_s`, of a herd whose members moved
    /// at `raw_velocity_m_s` since the last: velocity and acceleration through first-order
    /// low-pass filters of time constant `filter_s` (the acceleration is the filtered velocity's
    /// rate of change). A sighting not newer than this estimate only moves the position.
    pub fn advanced(&self, position_m: Vec2, raw_velocity_m_s: Vec2, stamp_s: f64, filter_s: f32) -> Self {
        let dt = (stamp_s - self.stamp_s) as f32;
        if dt <= 0.0 {
            return Self { position_m, ..*self };
        }
        let a = dt / (filter_s + dt);
        let velocity_m_s = self.velocity_m_s + (raw_velocity_m_s - self.velocity_m_s) * a;
        let raw_acceleration = (velocity_m_s - self.velocity_m_s) / dt;
        Self {
            position_m,
            velocity_m_s,
            acceleration_m_s2: self.acceleration_m_s2 + (raw_acceleration - self.acceleration_m_s2) * a,
            stamp_s,
        }
    }

    /// The velocity to feed forward: the estimate led by its acceleration (at most
    /// `max_acceleration_m_s2`: more is a jump of the measurement, not an elephant) over
    /// `lead_s` (the lags of the estimate's filter and of the vehicle's velocity loop), so a herd
    /// that speeds up (a family breaking into flight) is not followed a second late.
    pub fn lead_velocity_m_s(&self, lead_s: f32, max_acceleration_m_s2: f32) -> Vec2 {
        self.velocity_m_s + self.acceleration_m_s2.clamp_length_max(max_acceleration_m_s2) * lead_s
    }
}

/// The sortie's memory.
#[derive(Resource, Debug, Clone, Default)]
pub struct Sortie {
    /// The tag the ground base dispatched the drone to.
    pub target_tag: Option<u16>,
    /// The tagged elephants of its herd (all must be expelled).
    pub herd_tags: Vec<u16>,
    /// Where the dispatch said the tag was.
    pub dispatch_position_m: Option<Vec3>,
    /// When the current state was entered, seconds.
    pub since_s: f64,
    /// The track being herded.
    pub target_track: Option<u64>,
    /// The herd's tracks.
    pub herd_tracks: Vec<u64>,
    /// The herd as seen.
    pub herd: Option<HerdEstimate>,
    /// When the mission decided the herd was expelled.
    pub expelled_at_s: Option<f64>,
    /// Sorties flown to the end (landed back home).
    pub completed: u32,
    /// Sorties given up before take-off (the autopilot would not arm).
    pub aborted: u32,
    /// Failed arming attempts in this take-off, with the autopilot's reasons.
    pub arming_failures: Vec<String>,
    /// The autopilot's report that this take-off never left the ground (it is not retried).
    pub takeoff_failed: Option<String>,
    /// A dispatch that came while Idle before the vehicle could take it (no vehicle state yet,
    /// or not on the ground): taken as soon as it can be.
    pub pending_dispatch: Option<DispatchRequest>,
    /// Whether "tag stale" was reported in this herding phase.
    pub tag_stale_reported: bool,
    /// The drone's current, filtered, amperes.
    pub current_a: f32,
    /// The failsafe policy's inputs and memory; the causes it acted on, in order.
    pub failsafe: FailsafeMonitor,
    /// The policy's selection holds the drone where it is (a delayed rule's hold).
    pub failsafe_hold: bool,
    /// The herd's rearmost current track: its distance beyond the boundary (metres) and when.
    pub herd_rear: Option<(f32, f64)>,
    /// Where to land (`None`: home).
    pub land_at: Option<Vec2>,
    /// The latest vehicle state.
    pub vehicle: Option<VehicleState>,
    /// Tags' estimates.
    pub tags: Vec<TagEstimate>,
    /// The gimbal pitch the herd's framing asks for (`None`: the configured one), degrees.
    pub gimbal_goal_deg: Option<f32>,
    /// The camera's configured pitch (as first seen), degrees.
    pub default_pitch_deg: Option<f32>,
    /// The herd's members out of the camera's view (while herding).
    pub herd_memory: HerdMemory,
    /// The herd from collar and camera together (from the dispatch on).
    pub estimate: Option<HerdFilter>,
    /// What the mission senses of the herd while herding (`None` outside Herd).
    pub sensing: Option<Sensing>,
    /// When the herd was last sensed at all (camera or collar) while herding, seconds.
    pub neither_since_s: Option<f64>,
    /// The newest camera frame's tracks: frame id and stamp.
    pub latest_frame: Option<(u64, f64)>,
}

impl Sortie {
    /// Whether the mission has nothing more to do: a sortie flown back to Idle (or aborted on
    /// the pad), or the flight controller flying by itself (link lost, or its mode taken away).
    pub fn over(&self, state: MissionState) -> bool {
        (state == MissionState::Idle && self.completed + self.aborted > 0)
            || matches!(state, MissionState::LinkLost | MissionState::Yielded)
    }

    /// The target tag's estimate.
    pub fn target_estimate(&self) -> Option<&TagEstimate> {
        self.target_tag.and_then(|id| self.tags.iter().find(|t| t.tag_id == id))
    }
}

/// `[mission]` and the herds' tags, as resources.
#[derive(Resource, Debug, Clone)]
pub struct HerdMissionConfig {
    /// `[mission]`.
    pub mission: MissionConfig,
    /// `[[ground_base.herds]]`.
    pub herds: Vec<HerdTags>,
}

/// Adds the herding mission. Needs Bevy's `StatesPlugin`, the ground base
/// ([`crate::GroundBasePlugin`]) and the visual servo (`ehc_pid::VisualServoPlugin`).
pub struct HerdMissionPlugin {
    /// `[mission]`.
    pub mission: MissionConfig,
    /// `[[ground_base.herds]]`: which tags go together.
    pub herds: Vec<HerdTags>,
}

impl Plugin for HerdMissionPlugin {
    fn build(&self, app: &mut App) {
        app.init_state::<MissionState>()
            .insert_resource(HerdMissionConfig { mission: self.mission.clone(), herds: self.herds.clone() })
            .init_resource::<Sortie>()
            .init_resource::<ServoTarget>()
            .configure_sets(
                FixedUpdate,
                MissionSystems::Advance.in_set(EhcPhase::Decide).after(GroundBaseSystems),
            )
            .configure_sets(
                FixedUpdate,
                MissionSystems::Command.in_set(EhcPhase::Control).after(ServoSystems::Compute),
            )
            .add_systems(FixedUpdate, advance.in_set(MissionSystems::Advance))
            .add_systems(FixedUpdate, command.in_set(MissionSystems::Command));
    }
}

/// Writes transitions and their reasons.
struct Transitions<'a, 'w> {
    next: &'a mut NextState<MissionState>,
    events: &'a mut MessageWriter<'w, MissionEvent>,
    now: f64,
    from: MissionState,
    done: bool,
}

impl Transitions<'_, '_> {
    fn go(&mut self, sortie: &mut Sortie, to: MissionState, kind: &str, reason: String) {
        if self.done {
            return;
        }
        self.done = true;
        self.next.set(to);
        sortie.since_s = self.now;
        self.events.write(MissionEvent {
            stamp_s: self.now,
            kind: kind.into(),
            reason: format!("{} → {}: {reason}", self.from.name(), to.name()),
        });
    }
}

fn update_tags(sortie: &mut Sortie, reports: &[TagReport], filter_s: f32) {
    // Reports without a position fix say nothing about where the tag is (as at the ground base).
    for r in reports.iter().filter(|r| r.fix.quality != FixQuality::NoFix) {
        let p = r.fix.enu_m;
        match sortie.tags.iter_mut().find(|t| t.tag_id == r.tag_id) {
            Some(t) => {
                let dt = (r.stamp_s - t.stamp_s) as f32;
                if dt > 0.05 {
                    let raw = (p - t.position_m) / dt;
                    let a = dt / (filter_s + dt);
                    t.velocity_m_s += (raw - t.velocity_m_s) * a;
                    t.position_m = p;
                    t.stamp_s = r.stamp_s;
                }
            }
            None => sortie.tags.push(TagEstimate {
                tag_id: r.tag_id,
                position_m: p,
                velocity_m_s: Vec3::ZERO,
                stamp_s: r.stamp_s,
            }),
        }
    }
}

/// Where the target is believed to be now: the herd as seen, else the fused estimate of collar
/// and camera (predicted at most `max_prediction_s` past its latest measurement), else the tag
/// predicted, else the dispatch position.
fn target_ground(sortie: &Sortie, c: &MissionConfig, now: f64) -> Option<Vec2> {
    let seen = sortie.herd.filter(|h| now - h.stamp_s < f64::from(c.herd.lost_target_after_s));
    seen.map(|h| h.position_m)
        .or_else(|| fused_centre(sortie, c, now))
        .or_else(|| sortie.target_estimate().map(|t| t.predict(now, c.herd.max_prediction_s)))
        .or_else(|| sortie.dispatch_position_m.map(|p| p.truncate()))
}

/// The fused estimate's centre at `now`, predicted at most `max_prediction_s` past its latest
/// measurement (`None` before any).
fn fused_centre(sortie: &Sortie, c: &MissionConfig, now: f64) -> Option<Vec2> {
    let e = sortie.estimate.as_ref()?;
    let last = e.last_collar_s.into_iter().chain(e.last_camera_s).reduce(f64::max)?;
    Some(e.centre_at(now.min(last + f64::from(c.herd.max_prediction_s))))
}

/// Seconds since the target tag's latest fix (infinite: none).
fn tag_age_s(sortie: &Sortie, now: f64) -> f64 {
    sortie.target_estimate().map_or(f64::INFINITY, |e| now - e.stamp_s)
}

/// Ground points of the confirmed elephant tracks in `tracks` that are current (see
/// `ehc_pid::servo::is_current`).
fn track_points(
    tracks: &Tracks,
    camera: &CameraGeometry,
    state: &VehicleState,
    height: f32,
) -> Vec<(u64, Vec2)> {
    tracks
        .tracks
        .iter()
        .filter(|t| t.confirmed && t.class_id == ELEPHANT_CLASS && ehc_pid::servo::is_current(t))
        .filter_map(|t| {
            camera
                .intersect_height(t.bbox.center(), state.position_m, state.attitude, height)
                .map(|p| (t.id, p.truncate()))
        })
        .collect()
}

/// Whether `b` lies inside the frame by a margin of 1% (not cut by its edge).
fn is_whole(b: &PixelBox, camera: &CameraGeometry) -> bool {
    let (w, h) = (camera.width_px as f32, camera.height_px as f32);
    b.x_min > 0.01 * w && b.x_max < 0.99 * w && b.y_min > 0.01 * h && b.y_max < 0.99 * h
}

/// Whether an elephant standing at ground point `p` would be seen in `frame`: its centre (at
/// `height` m) in the middle 80% of the image's width and height, and not behind the box of
/// another elephant. A box whose track stands within `same_within_m` of `p` (its ground point
/// among `points`) does not hide it: that elephant *is* the one expected there, already counted
/// (a duplicate track that died on it left a remembered twin that would never time out).
fn in_clear_view(
    p: Vec2,
    frame: &Tracks,
    points: &[(u64, Vec2)],
    same_within_m: f32,
    camera: &CameraGeometry,
    state: &VehicleState,
    height: f32,
) -> bool {
    let Some(px) = camera.project(p.extend(height), state.position_m, state.attitude) else { return false };
    let (w, h) = (camera.width_px as f32, camera.height_px as f32);
    let inside = px.x > 0.1 * w && px.x < 0.9 * w && px.y > 0.1 * h && px.y < 0.9 * h;
    let is_there = |id: u64| points.iter().any(|(j, q)| *j == id && q.distance(p) <= same_within_m);
    inside && !frame.tracks.iter().any(|t| t.bbox.contains(px) && !is_there(t.id))
}

#[allow(clippy::too_many_arguments)]
fn advance(
    state: Res<State<MissionState>>,
    mut next: ResMut<NextState<MissionState>>,
    mut sortie: ResMut<Sortie>,
    config: Res<HerdMissionConfig>,
    world: Res<WorldConfig>,
    camera: Option<Res<CameraGeometry>>,
    servo_cfg: Option<Res<ehc_pid::VisualServo>>,
    mut vehicle: MessageReader<VehicleState>,
    mut reports: MessageReader<TagReport>,
    mut dispatch: MessageReader<DispatchRequest>,
    mut tracks: MessageReader<Tracks>,
    mut servo: MessageReader<ServoCommand>,
    // With the flight controller's news kept over a step that must wait (see below).
    (mut fc_events, mut deferred_fc, mut gps): (
        MessageReader<FlightControllerEvent>,
        Local<Vec<FlightControllerEvent>>,
        MessageReader<GpsFix>,
    ),
    mut servo_target: ResMut<ServoTarget>,
    step: Res<ControlStep>,
    mut events: MessageWriter<MissionEvent>,
) {
    let c = &config.mission;
    let h = &c.herd;
    let f = &c.failsafe;
    let now = step.elapsed_s();
    let sortie = &mut *sortie;
    if let Some(v) = vehicle.read().last() {
        // The current filter's time constant (2 s) in the states' own seconds, whatever their rate.
        let since = sortie.vehicle.map_or(0.0, |p| (v.stamp_s - p.stamp_s).max(0.0) as f32);
        sortie.vehicle = Some(*v);
        let a = since / (2.0 + since);
        sortie.current_a += (v.battery.current_a - sortie.current_a) * a;
    }
    let reports: Vec<TagReport> = reports.read().cloned().collect();
    update_tags(sortie, &reports, h.velocity_filter_s);
    if let (Some(tag), Some(estimate)) = (sortie.target_tag, sortie.estimate.as_mut()) {
        for r in reports.iter().filter(|r| r.tag_id == tag && r.fix.quality != FixQuality::NoFix) {
            estimate.update_collar(r.fix.enu_m.truncate(), r.fix.hdop, r.stamp_s);
        }
    }
    let latest_tracks = tracks.read().last().cloned();
    if latest_tracks.is_some() {
        sortie.failsafe.observe_frame(now);
    }
    sortie.failsafe.observe_gps(gps.read());
    if let Some(frame) = &latest_tracks {
        sortie.latest_frame = Some((frame.frame_id, frame.stamp_s));
    }
    let latest_servo = servo.read().last().cloned();
    // A dispatch is kept until the vehicle can take it (on hardware the ground base may call
    // before the flight controller is heard): only while Idle, the latest one.
    if let Some(r) = dispatch.read().last().cloned()
        && *state.get() == MissionState::Idle
    {
        sortie.pending_dispatch = Some(r);
    }
    let news: Vec<FlightControllerEvent> = fc_events.read().cloned().collect();
    sortie.failsafe.observe_flight_controller(&news);
    let fc: Vec<FlightControllerEvent> = deferred_fc.drain(..).chain(news).collect();
    let Some(vs) = sortie.vehicle else { return };
    // A transition decided by an earlier step of this frame applies between frames: until then
    // the state's logic must not run again (it would decide, log and count it twice).
    if !matches!(*next, NextState::Unchanged) {
        *deferred_fc = fc;
        return;
    }
    let s = *state.get();
    if sortie.default_pitch_deg.is_none() {
        sortie.default_pitch_deg = camera.as_ref().map(|c| c.gimbal_pitch_deg);
    }
    if s != MissionState::Herd {
        sortie.gimbal_goal_deg = None;
        sortie.herd_memory.clear();
        sortie.sensing = None;
        sortie.neither_since_s = None;
    }
    let mut t = Transitions { next: &mut next, events: &mut events, now, from: s, done: false };
    let home = Vec2::from_array(world.home_m);

    // A takeoff that never left the ground (or disarmed): the backend does not retry it, and
    // the sortie is aborted on the pad as after refused arming.
    if let Some(e) = fc.iter().find(|e| e.kind == FlightControllerEventKind::TakeoffFailed)
        && s == MissionState::Takeoff
    {
        sortie.takeoff_failed = Some(format!("{}: {}", e.kind.name(), e.reason));
    }
    // Arming refused on the pad: a few tries (the backend retries the sequence), then give up.
    if s == MissionState::Takeoff && vs.landed && !vs.armed {
        for e in fc.iter().filter(|e| {
            matches!(
                e.kind,
                FlightControllerEventKind::ArmingFailed
                    | FlightControllerEventKind::CommandRejected
                    | FlightControllerEventKind::CommandTimeout
                    | FlightControllerEventKind::ModeRefused
            )
        }) {
            sortie.arming_failures.push(format!("{}: {}", e.kind.name(), e.reason));
        }
    }
    // The failsafe policy: the step's conditions in, one action out, applied alone.
    let on_ground = vs.landed && !vs.armed;
    let phase = s.failsafe_phase(vs.landed);
    let refused = if s != MissionState::Takeoff {
        None
    } else if let Some(why) = &sortie.takeoff_failed {
        Some(why.clone())
    } else {
        (sortie.arming_failures.len() >= f.arming_attempts as usize)
            .then(|| sortie.arming_failures.join("; "))
    };
    let cx = StepContext {
        config: f,
        now_s: now,
        home,
        cruise_m_s: c.cruise_speed_m_s,
        landing_m_s: c.landing_speed_m_s,
        current_a: sortie.current_a,
        phase,
        above_floor: matches!(s, MissionState::Transit | MissionState::Acquire | MissionState::Herd),
        judge_battery: phase != MissionPhase::OnPad || sortie.pending_dispatch.is_some(),
        camera_expected_since_s: matches!(s, MissionState::Acquire | MissionState::Herd)
            .then_some(sortie.since_s),
        arming_refused: refused.as_deref(),
    };
    let conditions = sortie.failsafe.conditions(&vs, &cx);
    let selection = sortie.failsafe.decide(f, phase, on_ground, conditions, now);
    sortie.failsafe_hold = selection.action == FailsafeAction::Hold;
    if let Some(cause) = selection.cause {
        apply_failsafe(sortie, &mut t, &vs, cause, selection.action, selection.changed);
    }
    // The flight controller answers again after its link was lost: home if airborne.
    if s == MissionState::LinkLost && !t.done && !conditions.fc_link_lost && !conditions.fc_mode_lost {
        if on_ground {
            sortie.aborted += 1;
            t.go(
                sortie,
                MissionState::Idle,
                "fc_link_restored",
                "vehicle state is back, on the ground".into(),
            );
        } else {
            t.go(sortie, MissionState::Return, "fc_link_restored", "vehicle state is back".into());
        }
    }
    // A hold, a disarm on the pad, or a hand-over: the state's own logic waits too.
    let paused =
        matches!(selection.action, FailsafeAction::Hold | FailsafeAction::Disarm | FailsafeAction::Yield);

    let area = &world.protected_area;
    let mut goal = None;
    // A failsafe decided this step: the state's own logic waits for the next state.
    if !t.done && !paused {
        match s {
            MissionState::Idle => {
                if let Some(r) = sortie.pending_dispatch.take_if(|_| vs.landed) {
                    sortie.target_tag = Some(r.tag_id);
                    sortie.herd_tags = config
                        .herds
                        .iter()
                        .find(|herd| herd.tags.contains(&r.tag_id))
                        .map_or_else(|| vec![r.tag_id], |herd| herd.tags.clone());
                    sortie.dispatch_position_m = Some(r.position_m);
                    sortie.land_at = None;
                    sortie.target_track = None;
                    sortie.herd = None;
                    sortie.herd_rear = None;
                    sortie.expelled_at_s = None;
                    sortie.arming_failures.clear();
                    sortie.takeoff_failed = None;
                    // The herd is where the dispatch says its collar is, its offset unknown.
                    sortie.estimate =
                        Some(HerdFilter::new(h.estimate, r.position_m.truncate(), 10.0, 2.0, now));
                    t.go(
                        sortie,
                        MissionState::Takeoff,
                        "dispatch",
                        format!(
                            "tag {} is inside the protected area at {:.0?}",
                            r.tag_id,
                            r.position_m.truncate()
                        ),
                    );
                }
            }
            MissionState::Takeoff => {
                if vs.position_m.z >= h.cruise_altitude_m - 1.5 {
                    t.go(sortie, MissionState::Transit, "transit", format!("at {:.0} m", vs.position_m.z));
                }
            }
            MissionState::Transit => {
                if let Some(target) = target_ground(sortie, c, now) {
                    let point = standoff_point(area, target, h.standoff_m);
                    let d = point.distance(vs.position_m.truncate());
                    if d < h.acquire_within_m {
                        t.go(
                            sortie,
                            MissionState::Acquire,
                            "acquire",
                            format!("{d:.0} m from the acquisition point"),
                        );
                    }
                }
            }
            MissionState::Acquire => {
                let elapsed = (now - sortie.since_s) as f32;
                let target = target_ground(sortie, c, now);
                let tag_age = tag_age_s(sortie, now);
                let tag_fresh = tag_age <= f64::from(h.tag_stale_after_s);
                let matched = match (&latest_tracks, &camera, target) {
                    (Some(frame), Some(cam), Some(target)) => {
                        let points = track_points(frame, cam, &vs, servo_height(&servo_cfg));
                        // The collar gates which track is the collared elephant; without a
                        // fresh fix, the nearest to the prediction within the match radius.
                        let range = vs.position_m.truncate().distance(target);
                        let collared = sortie
                            .estimate
                            .as_ref()
                            .filter(|_| tag_fresh)
                            .and_then(|e| e.collared_track(&points, now, range, h.collar_gate_sigmas))
                            .and_then(|id| points.iter().find(|p| p.0 == id).copied());
                        collared.map(|(id, p)| (id, p, p.distance(target))).or_else(|| {
                            points
                                .into_iter()
                                .map(|(id, p)| (id, p, p.distance(target)))
                                .filter(|(_, _, d)| *d < h.match_radius_m)
                                .min_by(|a, b| a.2.total_cmp(&b.2))
                        })
                    }
                    _ => None,
                };
                let at_standoff = target.is_some_and(|p| {
                    standoff_point(area, p, h.standoff_m).distance(vs.position_m.truncate())
                        < h.acquire_within_m
                });
                if let Some((id, p, d)) = matched {
                    sortie.target_track = Some(id);
                    sortie.herd_tracks = vec![id];
                    sortie.herd =
                        Some(HerdEstimate { position_m: p, stamp_s: now, ..HerdEstimate::default() });
                    sortie.tag_stale_reported = false;
                    goal = Some(ServoGoal {
                        track_ids: vec![id],
                        standoff_m: h.standoff_m,
                        unseen_members_m: Vec::new(),
                    });
                    t.go(
                        sortie,
                        MissionState::Herd,
                        "target_acquired",
                        format!("track {id}, {d:.1} m from the tag's predicted position"),
                    );
                } else if tag_fresh && at_standoff && elapsed > h.tag_only_after_s {
                    // The camera finds nothing the collar vouches for: herd on the collar while
                    // the camera keeps looking.
                    sortie.target_track = None;
                    sortie.herd_tracks.clear();
                    sortie.herd = None;
                    sortie.tag_stale_reported = false;
                    goal = Some(ServoGoal {
                        track_ids: Vec::new(),
                        standoff_m: h.standoff_m,
                        unseen_members_m: Vec::new(),
                    });
                    t.go(
                        sortie,
                        MissionState::Herd,
                        "herd_on_tag",
                        format!("no track matched in {elapsed:.0} s; the collar's fix is {tag_age:.1} s old: herding on the tag"),
                    );
                } else if elapsed > h.acquire_timeout_s && !tag_fresh {
                    t.go(
                        sortie,
                        MissionState::Return,
                        "target_not_found",
                        format!("nothing matched the tag in {elapsed:.0} s and the collar is silent ({tag_age:.0} s)"),
                    );
                }
            }
            MissionState::Herd => {
                let tag_age = tag_age_s(sortie, now);
                let tag_fresh = tag_age <= f64::from(h.tag_stale_after_s);
                let mut sighted: Vec<(u64, Vec2)> = Vec::new();
                // The herd's tracks, around the target (or its nearest successor, or the track the
                // collar vouches for).
                if let (Some(frame), Some(cam)) = (&latest_tracks, &camera) {
                    let points = track_points(frame, cam, &vs, servo_height(&servo_cfg));
                    let seen_lately =
                        sortie.herd.filter(|e| now - e.stamp_s < f64::from(h.lost_target_after_s));
                    let collar_point =
                        sortie.estimate.as_ref().filter(|_| tag_fresh).map(|e| e.collar_at(now));
                    let anchor = seen_lately.map(|e| e.position_m).or(collar_point);
                    let target_point =
                        points.iter().find(|(id, _)| Some(*id) == sortie.target_track).map(|p| p.1);
                    let collared = || {
                        let e = sortie.estimate.as_ref().filter(|_| tag_fresh)?;
                        let range =
                            collar_point.map_or(h.standoff_m, |c| c.distance(vs.position_m.truncate()));
                        let id = e.collared_track(&points, now, range, h.collar_gate_sigmas)?;
                        points.iter().find(|p| p.0 == id).copied()
                    };
                    let centre = target_point.or_else(|| {
                        collared().map(|(id, p)| {
                            sortie.target_track = Some(id);
                            p
                        })
                    });
                    let centre = centre.or_else(|| {
                        anchor.and_then(|a| {
                            points
                                .iter()
                                .filter(|(_, p)| p.distance(a) < h.herd_radius_m)
                                .min_by(|x, y| x.1.distance(a).total_cmp(&y.1.distance(a)))
                                .map(|x| {
                                    sortie.target_track = Some(x.0);
                                    x.1
                                })
                        })
                    });
                    if let Some(centre) = centre {
                        let herd: Vec<&(u64, Vec2)> =
                            points.iter().filter(|(_, p)| p.distance(centre) < h.herd_radius_m).collect();
                        sortie.herd_tracks = herd.iter().map(|x| x.0).collect();
                        sighted = herd.iter().map(|x| **x).collect();
                        if h.framing {
                            let boxes: Vec<PixelBox> = frame
                                .tracks
                                .iter()
                                .filter(|t| {
                                    sortie.herd_tracks.contains(&t.id) && ehc_pid::servo::is_current(t)
                                })
                                .map(|t| t.bbox)
                                .collect();
                            if let Some(p) = framing_pitch(&boxes, cam, h) {
                                sortie.gimbal_goal_deg = Some(p);
                            }
                        }
                        let seen: Vec<Sighting> = herd
                            .iter()
                            .map(|&&(track_id, point_m)| Sighting {
                                track_id,
                                point_m,
                                whole: frame
                                    .tracks
                                    .iter()
                                    .find(|t| t.id == track_id)
                                    .is_some_and(|t| is_whole(&t.bbox, cam)),
                            })
                            .collect();
                        let limits = MemoryLimits {
                            max_age_s: f64::from(h.member_memory_s),
                            merge_radius_m: h.member_merge_radius_m,
                            in_view_timeout_s: f64::from(h.member_in_view_timeout_s),
                            herd_radius_m: h.herd_radius_m,
                        };
                        let velocity = sortie.herd.map_or(Vec2::ZERO, |e| e.velocity_m_s);
                        let same = h.member_merge_radius_m;
                        let view = |p: Vec2| {
                            in_clear_view(p, frame, &points, same, cam, &vs, servo_height(&servo_cfg))
                        };
                        sortie.herd_memory.update(now, &seen, velocity, centre, view, &limits);
                        let rear = herd
                            .iter()
                            .map(|x| x.1)
                            .chain(sortie.herd_memory.points())
                            .map(|p| area.signed_distance(p))
                            .fold(f32::INFINITY, f32::min);
                        if rear.is_finite() {
                            sortie.herd_rear = Some((rear, now));
                        }
                    }
                }
                // The herd as the servo saw it in its latest frame.
                if let Some(cmd) = latest_servo.as_ref().filter(|cmd| cmd.seen_age_s == 0.0)
                    && let Some(e) = cmd.errors
                {
                    let p = e.target_m.truncate();
                    sortie.herd = Some(match sortie.herd {
                        Some(prev) if cmd.stamp_s > prev.stamp_s => {
                            let dt = (cmd.stamp_s - prev.stamp_s) as f32;
                            // The members' own motion: the centre's jumps when one comes into
                            // or leaves the view are not the herd's velocity.
                            let raw = sortie
                                .herd_memory
                                .formation_velocity_m_s()
                                .unwrap_or((p - prev.position_m) / dt);
                            prev.advanced(p, raw, cmd.stamp_s, h.velocity_filter_s)
                        }
                        _ => HerdEstimate { position_m: p, stamp_s: cmd.stamp_s, ..HerdEstimate::default() },
                    });
                    if let Some(estimate) = sortie.estimate.as_mut() {
                        let counted = sighted.len() + sortie.herd_memory.points().count();
                        estimate.update_camera(p, e.range_m, counted, &sighted, cmd.stamp_s);
                    }
                }
                let seen_age = sortie.herd.map_or(f64::INFINITY, |e| now - e.stamp_s);
                // What is sensed of the herd, and each change of it, with its reason.
                let sensing =
                    Sensing::from_ages(seen_age, tag_age, h.lost_target_after_s, h.tag_stale_after_s);
                let from = sortie.sensing.unwrap_or(if seen_age.is_finite() {
                    Sensing::CameraAndTag
                } else {
                    Sensing::TagOnly
                });
                if sortie.sensing != Some(sensing) {
                    if !sensing.camera() {
                        // The formation the members out of view were remembered by is no longer
                        // seen: their predictions would go stale where they were lost.
                        sortie.herd_memory.clear();
                    }
                    if sortie.sensing.is_some() || sensing != from {
                        t.events.write(MissionEvent {
                            stamp_s: now,
                            kind: format!("sensing_{}", sensing.name()),
                            reason: sensing.reason(from, seen_age, tag_age),
                        });
                    }
                    sortie.sensing = Some(sensing);
                }
                if sensing != Sensing::Neither {
                    sortie.neither_since_s = None;
                } else if sortie.neither_since_s.is_none() {
                    sortie.neither_since_s = Some(now);
                }
                let neither_for = sortie.neither_since_s.map_or(0.0, |t0| now - t0);
                // Tags: fresh fixes, or the visual estimate once they are stale.
                let stale = |tag: &u16| {
                    sortie
                        .tags
                        .iter()
                        .find(|e| e.tag_id == *tag)
                        .is_none_or(|e| now - e.stamp_s > f64::from(h.tag_stale_after_s))
                };
                if !sortie.tag_stale_reported && sortie.herd_tags.iter().any(stale) {
                    sortie.tag_stale_reported = true;
                    t.events.write(MissionEvent {
                        stamp_s: now,
                        kind: "tag_stale".into(),
                        reason: "tag reports are stale: herding on the visual target".into(),
                    });
                }
                // The herd's stragglers as seen must be out too, not only its collars; with none
                // of them in view, the collars must be out by the family's depth as well.
                let rear_seen = sortie.herd_rear.filter(|(_, at)| now - *at <= 1.0);
                let rear_out = rear_seen.is_none_or(|(rear, _)| rear >= h.expel_margin_m);
                let collar_margin = if rear_seen.is_some() {
                    h.expel_margin_m
                } else {
                    let behind = sortie.estimate.as_ref().and_then(|e| e.rear_behind_collar_m).unwrap_or(0.0);
                    h.expel_margin_m + h.unseen_rear_allowance_m.max(behind)
                };
                let expelled = rear_out
                    && sortie.herd_tags.iter().all(|tag| {
                        let fresh = sortie
                            .tags
                            .iter()
                            .find(|e| e.tag_id == *tag)
                            .filter(|e| now - e.stamp_s <= f64::from(h.tag_stale_after_s));
                        let estimate = match fresh {
                            Some(e) => Some((e.predict(now, h.max_prediction_s), e.velocity_m_s.truncate())),
                            None => {
                                sortie.herd.filter(|_| seen_age < 1.0).map(|e| (e.position_m, e.velocity_m_s))
                            }
                        };
                        estimate.is_some_and(|(p, v)| {
                            let margin = if fresh.is_some() { collar_margin } else { h.expel_margin_m };
                            is_expelled(area, p, v, margin, h.expel_outward_speed_m_s)
                        })
                    });
                if expelled {
                    sortie.expelled_at_s = Some(now);
                    t.go(sortie, MissionState::Return, "expelled", format!("every tagged elephant of the herd is {collar_margin:.0} m beyond the boundary and moving away"));
                } else if neither_for > f64::from(h.neither_hold_s) {
                    sortie.target_track = None;
                    sortie.herd_tracks.clear();
                    t.go(
                        sortie,
                        MissionState::Acquire,
                        "target_lost",
                        format!(
                            "target unseen for {seen_age:.1} s and the collar silent for {tag_age:.1} s: climb to search from the last estimate"
                        ),
                    );
                } else {
                    goal = Some(ServoGoal {
                        track_ids: sortie.herd_tracks.clone(),
                        standoff_m: h.standoff_m,
                        unseen_members_m: sortie.herd_memory.points().collect(),
                    });
                }
            }
            MissionState::Return => {
                let d = vs.position_m.truncate().distance(home);
                if d < h.home_radius_m && vs.velocity_m_s.truncate().length() < 0.5 {
                    t.go(sortie, MissionState::Land, "land", format!("{d:.1} m from home"));
                }
            }
            MissionState::Land => {
                if vs.landed && !vs.armed {
                    sortie.completed += 1;
                    t.go(sortie, MissionState::Idle, "landed", "disarmed on the pad".into());
                }
            }
            MissionState::LinkLost | MissionState::Yielded => {}
        }
    }
    if servo_target.0 != goal {
        servo_target.0 = goal;
    }
}

/// Apply the failsafe policy's one selected action (`changed`: newly selected, report it).
fn apply_failsafe(
    sortie: &mut Sortie,
    t: &mut Transitions,
    vs: &VehicleState,
    cause: FailsafeCause,
    action: FailsafeAction,
    changed: bool,
) {
    let s = t.from;
    let why = sortie.failsafe.detail(cause).to_string();
    let kind = cause.name();
    let tell = |t: &mut Transitions, what: &str| {
        if changed {
            t.events.write(MissionEvent {
                stamp_s: t.now,
                kind: kind.into(),
                reason: format!("{} ({what}): {why}", s.name()),
            });
        }
    };
    match action {
        FailsafeAction::None => {}
        FailsafeAction::Warn => tell(t, "warning"),
        FailsafeAction::Hold => tell(t, "hold"),
        FailsafeAction::Return => match s {
            MissionState::Takeoff | MissionState::Transit | MissionState::Acquire | MissionState::Herd => {
                t.go(sortie, MissionState::Return, kind, why.clone())
            }
            _ => tell(t, "returning"),
        },
        FailsafeAction::Land => match s {
            MissionState::Land => tell(t, "landing"),
            _ => {
                sortie.land_at = Some(vs.position_m.truncate());
                t.go(sortie, MissionState::Land, kind, why.clone())
            }
        },
        FailsafeAction::Disarm => match s {
            MissionState::Takeoff if !t.done => {
                sortie.aborted += 1;
                t.go(sortie, MissionState::Idle, kind, why.clone())
            }
            MissionState::Takeoff => {}
            _ => tell(t, "stays on the pad"),
        },
        FailsafeAction::Yield => {
            let to = if cause == FailsafeCause::FcModeLost {
                MissionState::Yielded
            } else {
                MissionState::LinkLost
            };
            if s != to {
                let what = match to {
                    MissionState::Yielded => "the flight controller flies; the mission stops commanding",
                    _ => "the flight controller's failsafe flies",
                };
                t.go(sortie, to, kind, format!("{why}: {what}"));
            }
        }
    }
}

fn servo_height(servo: &Option<Res<ehc_pid::VisualServo>>) -> f32 {
    servo.as_ref().map_or(1.3, |s| s.config().target_height_m)
}

/// What `command` needs to write the detector's focus on the collar: the camera, the servo's
/// target height, the writer, and the frame last focused.
type FocusParams<'w, 's> = (
    Option<Res<'w, CameraGeometry>>,
    Option<Res<'w, ehc_pid::VisualServo>>,
    MessageWriter<'w, DetectorFocus>,
    Local<'s, Option<u64>>,
);

#[allow(clippy::too_many_arguments)]
fn command(
    state: Res<State<MissionState>>,
    sortie: Res<Sortie>,
    config: Res<HerdMissionConfig>,
    world: Res<WorldConfig>,
    mut servo: MessageReader<ServoCommand>,
    step: Res<ControlStep>,
    mut velocity_out: MessageWriter<VelocityCommand>,
    mut sound_out: MessageWriter<SoundCommand>,
    mut camera_out: MessageWriter<CameraCommand>,
    mut gimbal_out: MessageWriter<GimbalCommand>,
    mut orbit_integral: Local<f32>,
    (camera, servo_cfg, mut focus_out, mut focused_frame): FocusParams,
) {
    let c = &config.mission;
    let h = &c.herd;
    let now = step.elapsed_s();
    let s = *state.get();
    if s != MissionState::Herd {
        *orbit_integral = 0.0;
    }
    let servo = servo.read().last().cloned();
    let Some(vs) = sortie.vehicle else { return };
    let home = Vec2::from_array(world.home_m);
    let area = &world.protected_area;
    let target = target_ground(&sortie, c, now);
    let near_target = target.is_some_and(|p| p.distance(vs.position_m.truncate()) < h.camera_on_within_m);
    let camera_on = match s {
        MissionState::Acquire | MissionState::Herd => true,
        MissionState::Transit => near_target,
        _ => false,
    };
    camera_out.write(CameraCommand { on: camera_on });
    // The collar's fix projected into the newest frame, for the detector's zoom; withdrawn once
    // the collar is stale. Once per frame.
    if let Some((frame_id, stamp_s)) = sortie.latest_frame.filter(|_| camera_on)
        && *focused_frame != Some(frame_id)
    {
        *focused_frame = Some(frame_id);
        let tag_fresh = tag_age_s(&sortie, now) <= f64::from(h.tag_stale_after_s);
        let hint = match (&sortie.estimate, &camera, sortie.target_tag) {
            (Some(e), Some(cam), Some(tag)) if tag_fresh => {
                collar_focus(e, now, cam, &vs, servo_height(&servo_cfg), tag)
            }
            _ => None,
        };
        focus_out.write(DetectorFocus { frame_id, stamp_s, hints: hint.into_iter().collect() });
    }
    if let Some(pitch_deg) = sortie.gimbal_goal_deg.or(sortie.default_pitch_deg) {
        gimbal_out.write(GimbalCommand { pitch_deg });
    }
    // The sound only from the protected area's side: from elsewhere it would push the herd the
    // wrong way.
    let on_side =
        target.is_some_and(|p| bearing_error(area, p, vs.position_m.truncate()).abs() < h.sound_within_rad());
    sound_out.write(SoundCommand { on: s == MissionState::Herd && on_side });
    let cmd = match s {
        MissionState::Idle | MissionState::LinkLost | MissionState::Yielded => return,
        _ if sortie.failsafe_hold => VelocityCommand::HOLD,
        MissionState::Takeoff => fly_to(c, &vs, home.extend(h.cruise_altitude_m), false, Facing::Keep),
        MissionState::Transit => match target {
            Some(p) => fly_to(
                c,
                &vs,
                standoff_point(area, p, h.standoff_m).extend(h.cruise_altitude_m),
                false,
                Facing::Travel,
            ),
            None => VelocityCommand::HOLD,
        },
        MissionState::Acquire => match target {
            Some(p) => {
                let searching = (now - sortie.since_s) as f32 > h.search_after_s;
                let point = if searching {
                    // Circle the prediction at the stand-off distance, facing in.
                    let angle = (now - sortie.since_s) as f32 * h.search_speed_m_s / h.standoff_m;
                    let start = -outward(area, p);
                    p + Vec2::from_angle(angle).rotate(start) * h.standoff_m
                } else {
                    standoff_point(area, p, h.standoff_m)
                };
                // Without the collar the search climbs for a wider view.
                let tag_fresh = tag_age_s(&sortie, now) <= f64::from(h.tag_stale_after_s);
                let height = if tag_fresh { h.herd_altitude_m } else { h.search_altitude_m };
                fly_to(c, &vs, point.extend(height), false, Facing::Toward(p))
            }
            None => VelocityCommand::HOLD,
        },
        MissionState::Herd if sortie.sensing == Some(Sensing::Neither) => VelocityCommand::HOLD,
        MissionState::Herd => {
            let dt = step.dt_s as f32;
            herd_command(c, &sortie, &vs, area, servo.as_ref(), target, (&mut *orbit_integral, dt))
        }
        MissionState::Return => fly_to(c, &vs, home.extend(h.cruise_altitude_m), false, Facing::Travel),
        MissionState::Land => fly_to(c, &vs, sortie.land_at.unwrap_or(home).extend(0.0), true, Facing::Keep),
    };
    velocity_out.write(cmd);
}

/// How far the drone is around the herd from the stand-off bearing: the signed angle from the
/// herd→drone direction to the herd→stand-off-point direction, radians (positive
/// counter-clockwise).
fn bearing_error(area: &ehc_core::world::ProtectedArea, herd: Vec2, drone: Vec2) -> f32 {
    let wanted = -outward(area, herd);
    let now = (drone - herd).normalize_or(wanted);
    now.angle_to(wanted)
}

/// The herding command: the servo's range and bearing loops, a move around the herd onto the
/// stand-off bearing, the herd's velocity fed forward, and the herding height held.
///
/// The move around the herd is tangential (perpendicular to the herd→drone line) at
/// `orbit_gain · φ · d` m/s for a bearing error `φ` at stand-off `d`, up to the cruise speed, so a
/// drone that arrives behind the herd circles round it at the stand-off range instead of
/// pushing it the wrong way; the range loop keeps the distance meanwhile.
fn herd_command(
    c: &MissionConfig,
    sortie: &Sortie,
    vs: &VehicleState,
    area: &ehc_core::world::ProtectedArea,
    servo: Option<&ServoCommand>,
    target: Option<Vec2>,
    (orbit_integral, dt): (&mut f32, f32),
) -> VelocityCommand {
    let h = &c.herd;
    let Some(centre) = target else { return VelocityCommand::HOLD };
    let point = standoff_point(area, centre, h.standoff_m);
    let fresh = servo.filter(|s| s.errors.is_some() && s.seen_age_s < f64::from(h.lost_target_after_s));
    let heading = vs.heading_rad;
    let drone = vs.position_m.truncate();
    let radial = (drone - centre).normalize_or(-outward(area, centre));
    let phi = bearing_error(area, centre, drone);
    let Some(servo) = fresh else {
        return match sortie.estimate.as_ref() {
            Some(e) => hold_on_estimate(c, vs, area, centre, e.velocity_m_s()),
            None => fly_to(c, vs, point.extend(h.herd_altitude_m), false, Facing::Toward(centre)),
        };
    };
    // The integral only once the drone is nearly round (the orbit of an arrival behind the
    // herd must not wind it up): it takes up a steady wind's share of the tangential error.
    let arc_m = phi * h.standoff_m;
    if phi.abs() < ORBIT_INTEGRAL_WITHIN_RAD {
        *orbit_integral = (*orbit_integral + h.orbit_ki * arc_m * dt)
            .clamp(-h.orbit_integral_limit_m_s, h.orbit_integral_limit_m_s);
    }
    let tangential = radial.perp()
        * (h.orbit_gain * arc_m + *orbit_integral).clamp(-c.cruise_speed_m_s, c.cruise_speed_m_s);
    let herd_velocity = sortie
        .herd
        .map_or(Vec2::ZERO, |e| e.lead_velocity_m_s(h.acceleration_lead_s, h.max_acceleration_m_s2));
    let velocity = herd_velocity * h.feed_forward + tangential;
    let (ff_forward, ff_right) = to_body(velocity, heading);
    let up = (c.altitude_gain * (h.herd_altitude_m - vs.position_m.z))
        .clamp(-c.vertical_speed_m_s, c.vertical_speed_m_s);
    VelocityCommand {
        forward_m_s: servo.forward_m_s + ff_forward,
        right_m_s: servo.right_m_s + ff_right,
        up_m_s: up,
        yaw_rate_rad_s: servo.yaw_rate_rad_s,
    }
}

/// The stand-off held on the fused estimate when the camera does not see the herd: the range
/// held at `estimate_gain · (d − R)` along the herd→drone line, the move around the herd onto the
/// stand-off bearing as in [`herd_command`] (so the drone never cuts across the herd), the herd's
/// estimated velocity fed forward, the nose toward the herd so the camera keeps looking.
fn hold_on_estimate(
    c: &MissionConfig,
    vs: &VehicleState,
    area: &ehc_core::world::ProtectedArea,
    centre: Vec2,
    herd_velocity_m_s: Vec2,
) -> VelocityCommand {
    let h = &c.herd;
    let drone = vs.position_m.truncate();
    let radial = (drone - centre).normalize_or(-outward(area, centre));
    let range = drone.distance(centre);
    let phi = bearing_error(area, centre, drone);
    let radial_speed = h.estimate_gain * (h.standoff_m - range);
    let tangential = h.orbit_gain * phi * h.standoff_m;
    let correction =
        (radial * radial_speed + radial.perp() * tangential).clamp_length_max(c.cruise_speed_m_s);
    let velocity = herd_velocity_m_s * h.feed_forward + correction;
    let (forward, right) = to_body(velocity, vs.heading_rad);
    let up = (c.altitude_gain * (h.herd_altitude_m - vs.position_m.z))
        .clamp(-c.vertical_speed_m_s, c.vertical_speed_m_s);
    let wanted = crate::guidance::compass_of(centre - drone);
    let yaw_rate = c.heading_gain * crate::guidance::wrap(wanted - vs.heading_rad);
    VelocityCommand { forward_m_s: forward, right_m_s: right, up_m_s: up, yaw_rate_rad_s: yaw_rate }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(pitch_deg: f32) -> CameraGeometry {
        CameraGeometry { stabilised: true, ..CameraGeometry::new(1280, 720, 75.0, pitch_deg, 0.0) }
    }

    /// 20 m up over the origin, nose north (ENU yaw 90°).
    fn hovering_north() -> VehicleState {
        VehicleState {
            stamp_s: 0.0,
            position_m: Vec3::new(0.0, 0.0, 20.0),
            velocity_m_s: Vec3::ZERO,
            attitude: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
            heading_rad: 0.0,
            battery: Default::default(),
            armed: true,
            landed: false,
        }
    }

    fn herd_box(y_min: f32, y_max: f32) -> PixelBox {
        PixelBox { x_min: 600.0, y_min, x_max: 700.0, y_max }
    }

    #[test]
    fn a_prediction_on_a_counted_elephant_is_in_view_one_behind_a_nearer_elephant_is_not() {
        let cam = camera(-53.0);
        // 20 m up, nose north (ENU yaw 90°); the remembered member predicted 18 m ahead.
        let vs = hovering_north();
        let p = Vec2::new(0.0, 18.0);
        let px = cam.project(p.extend(1.3), vs.position_m, vs.attitude).unwrap();
        let track = |id| Track {
            id,
            bbox: PixelBox { x_min: px.x - 40.0, y_min: px.y - 30.0, x_max: px.x + 40.0, y_max: px.y + 30.0 },
            class_id: ELEPHANT_CLASS,
            age_frames: 30,
            frames_since_detection: 0,
            confirmed: true,
            source: BoxSource::Detection,
            corner_covariance: [[0.0; 4]; 4],
        };
        let frame = |tracks| Tracks { frame_id: 1, stamp_s: 0.0, tracks };
        let view = |f: &Tracks, points: &[(u64, Vec2)]| in_clear_view(p, f, points, 3.0, &cam, &vs, 1.3);
        assert!(view(&frame(vec![]), &[]), "nothing in the way");
        // A nearer elephant whose box covers the point hides whoever stands behind it.
        assert!(!view(&frame(vec![track(7)]), &[(7, Vec2::new(0.0, 12.0))]));
        // A box without a ground point (e.g. not a herd member) hides it too.
        assert!(!view(&frame(vec![track(7)]), &[]));
        // The elephant standing on the prediction is the one expected there, already counted:
        // the point is in view (so a remembered twin of it times out).
        assert!(view(&frame(vec![track(7)]), &[(7, Vec2::new(0.5, 18.5))]));
        // Outside the middle of the frame: not in view.
        assert!(!in_clear_view(Vec2::new(0.0, 60.0), &frame(vec![]), &[], 3.0, &cam, &vs, 1.3));
    }

    #[test]
    fn the_collar_is_projected_into_the_frame_for_the_detectors_zoom() {
        let cam = camera(-53.0);
        let vs = hovering_north();
        let noise = crate::herd_estimate::EstimateNoise::default();
        // A collar 18 m ahead, its fixes steady there.
        let mut e = HerdFilter::new(noise, Vec2::new(0.0, 18.0), 3.0, 0.5, 0.0);
        for k in 1..=20 {
            e.update_collar(Vec2::new(0.0, 18.0), 1.2, f64::from(k));
        }
        let hint = collar_focus(&e, 20.0, &cam, &vs, 1.3, 1).unwrap();
        let want = cam.project(Vec3::new(0.0, 18.0, 1.3), vs.position_m, vs.attitude).unwrap();
        assert!((hint.center_px - want).length() < 1.0, "{hint:?} vs {want}");
        // At ~26 m slant an elephant spans ~2.9 m · f / 26 ≈ 93 px; the 1σ of the collar's point
        // a few metres, so tens of pixels.
        let slant = cam.centre_world(vs.position_m, vs.attitude).distance(Vec3::new(0.0, 18.0, 1.3));
        assert!((hint.expected_size_px - cam.focal_px * 2.9 / slant).abs() < 1e-3, "{hint:?}");
        assert!(hint.uncertainty_px > 10.0 && hint.uncertainty_px < 400.0, "{hint:?}");
        assert_eq!(hint.source_id, 1);
        // A collar behind the drone is not in the frame: no hint.
        let behind = HerdFilter::new(noise, Vec2::new(0.0, -30.0), 3.0, 0.5, 20.0);
        assert_eq!(collar_focus(&behind, 20.0, &cam, &vs, 1.3, 1), None);
    }

    #[test]
    fn the_led_velocity_keeps_up_with_a_herd_that_speeds_up() {
        // A family breaking into flight: 1 m/s² for 3 s (the simulated elephants' most), then
        // steady at 3 m/s, seen every frame.
        let (dt, tau, lead) = (1.0 / 30.0, 0.5, 0.5);
        let truth = |t: f64| (t.min(3.0) as f32) * Vec2::X;
        let mut e = HerdEstimate::default();
        let (mut worst_filtered, mut worst_led) = (0.0f32, 0.0f32);
        for k in 1..=180 {
            let t = f64::from(k) * dt;
            e = e.advanced(Vec2::ZERO, truth(t), t, tau);
            if (1.5..=3.0).contains(&t) {
                worst_filtered = worst_filtered.max((truth(t) - e.velocity_m_s).length());
                worst_led = worst_led.max((truth(t) - e.lead_velocity_m_s(lead, 2.0)).length());
            }
        }
        // The filter trails a ramp by about a·τ; the lead makes that up.
        assert!((worst_filtered - 0.5).abs() < 0.1, "{worst_filtered}");
        assert!(worst_led < 0.15, "{worst_led}");
        // Once steady the lead adds nothing.
        assert!((e.lead_velocity_m_s(lead, 2.0) - 3.0 * Vec2::X).length() < 0.05, "{e:?}");
        // A jump of the measurement is not an acceleration the lead may follow.
        let jumped = HerdEstimate { acceleration_m_s2: 40.0 * Vec2::Y, ..e };
        assert!((jumped.lead_velocity_m_s(lead, 2.0) - e.velocity_m_s).length() <= 1.0 + 1e-5);
        // A stale or repeated sighting moves only the position.
        let same = e.advanced(Vec2::ONE, Vec2::ZERO, e.stamp_s, tau);
        assert_eq!((same.position_m, same.velocity_m_s), (Vec2::ONE, e.velocity_m_s));
    }

    #[test]
    fn framing_centres_the_herd_vertically_a_share_at_a_time_within_its_range() {
        let h = crate::HerdConfig { framing_gain: 1.0, ..Default::default() };
        let c = camera(-53.0);
        // Centred already: no change.
        let centred = [herd_box(300.0, 360.0), herd_box(360.0, 420.0)];
        assert!((framing_pitch(&centred, &c, &h).unwrap() - -53.0).abs() < 1e-4);
        // A herd in the top half (one member cut by the top edge): tilt up by the angle that
        // brings its extent's centre (y = 130) to the frame's (360): atan(230 / f).
        let high = [herd_box(0.0, 120.0), herd_box(140.0, 260.0)];
        let want = -53.0 + (230.0 / c.focal_px).atan().to_degrees();
        assert!((framing_pitch(&high, &c, &h).unwrap() - want).abs() < 1e-3);
        // In the bottom half: tilt down.
        assert!(framing_pitch(&[herd_box(600.0, 719.0)], &c, &h).unwrap() < -53.0);
        // A share of the correction per frame.
        let half = crate::HerdConfig { framing_gain: 0.5, ..Default::default() };
        let step = framing_pitch(&high, &c, &half).unwrap() + 53.0;
        assert!((step - (115.0 / c.focal_px).atan().to_degrees()).abs() < 1e-3);
        // Bounded.
        let near_top = camera(-31.0);
        assert_eq!(framing_pitch(&high, &near_top, &h).unwrap(), h.framing_pitch_range_deg[1]);
        assert_eq!(framing_pitch(&[], &c, &h), None);
    }
}
