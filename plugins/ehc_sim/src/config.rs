//! `[sim]`: every parameter of the simulated world. Defaults and sources are documented in
//! `configs/default.toml`; this file only holds the types and their range checks.
use ehc_core::config::{Validate, Validator};
use serde::Deserialize;

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Unix time at the start of a run, seconds (GPS time of the simulated receivers).
    pub start_unix_s: u64,
    /// `[sim.drone]`.
    pub drone: DroneConfig,
    /// `[sim.battery]`.
    pub battery: BatteryConfig,
    /// `[sim.wind]`.
    pub wind: WindConfig,
    /// `[sim.elephants]`: behaviour shared by all elephants.
    pub elephants: ElephantConfig,
    /// `[sim.bee_sound]`: the drone's emitter as elephants hear it.
    pub bee_sound: BeeSoundConfig,
    /// `[sim.tags]`: the elephants' GPS collars.
    pub tags: crate::tag_device::TagsConfig,
    /// `[sim.radio]`: the XBee link from collars to the ground base.
    pub radio: crate::radio_channel::RadioChannelConfig,
    /// `[sim.drone_gps]`: the drone's GPS receiver.
    pub drone_gps: DroneGpsConfig,
    /// `[sim.camera]`: the gimbal camera under the drone.
    pub camera: crate::camera::CameraConfig,
    /// `[[sim.herds]]`: the families present at the start.
    #[serde(default)]
    pub herds: Vec<HerdSpawn>,
    /// `[[sim.faults]]`: failures injected in windows of time (none by default).
    #[serde(default)]
    pub faults: FaultsConfig,
}

/// What an injected fault breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The collars' radio link to the ground base: nothing sent in the window arrives.
    CollarRadio,
    /// The camera delivers no frames.
    Camera,
    /// The link between the autonomy and the flight controller: no vehicle state reaches the
    /// autonomy and no command the autopilot, which runs its own failsafe
    /// (`[sim.drone] link_loss_land_after_s`).
    FcLink,
    /// A pilot flips the mode switch at `start_s`: the autopilot reports `ModeLost`, ignores the
    /// autonomy from then on (the pilot keeps the vehicle: the window's end does not give it
    /// back), holds, and lands where it is after `link_loss_land_after_s`.
    ModeSwitch,
    /// The autopilot refuses to arm (a preflight check fails): each climb asked on the pad is
    /// answered with `ArmingFailed`, every `ARMING_RETRY_S` while it is still asked.
    ArmingRefused,
    /// The drone's GPS has no fix (its GGA sentences say quality 0).
    GpsDropout,
    /// The drone's GPS reports `hdop` (default 8) and its error grows as much.
    GpsDegraded,
    /// The drone's GPS fix is offset by `offset_m` (default 60 m east).
    GpsJump,
    /// One of the hexacopter's six motors stops: five give at most 5/6 of the thrust; the
    /// autopilot holds if that still lifts the drone with a margin, and lands otherwise.
    MotorFailure,
    /// The pack loses `charge` (default 0.3) of its capacity at `start_s` (a cell fails).
    BatterySag,
    /// The wind gains `wind_m_s` (default 8 m/s from the west).
    WindBurst,
    /// The ground base's serial line to its XBee module is unplugged: no byte arrives, and the
    /// frame on the line when it comes back is cut.
    SerialDisconnect,
}

impl FaultKind {
    /// Every kind.
    pub const ALL: [FaultKind; 12] = [
        FaultKind::CollarRadio,
        FaultKind::Camera,
        FaultKind::FcLink,
        FaultKind::ModeSwitch,
        FaultKind::ArmingRefused,
        FaultKind::GpsDropout,
        FaultKind::GpsDegraded,
        FaultKind::GpsJump,
        FaultKind::MotorFailure,
        FaultKind::BatterySag,
        FaultKind::WindBurst,
        FaultKind::SerialDisconnect,
    ];
}

/// `[[sim.faults]]`: one fault and its window (simulated seconds).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultWindow {
    /// What breaks.
    pub kind: FaultKind,
    /// When it starts, seconds.
    pub start_s: f64,
    /// When it ends, seconds (absent: at the end of the run).
    #[serde(default)]
    pub end_s: Option<f64>,
    /// `gps_degraded`: the HDOP reported.
    #[serde(default)]
    pub hdop: Option<f32>,
    /// `gps_jump`: the offset of the fix, ENU metres (east, north).
    #[serde(default)]
    pub offset_m: Option<[f32; 2]>,
    /// `battery_sag`: the share of the capacity lost, 0..1.
    #[serde(default)]
    pub charge: Option<f32>,
    /// `wind_burst`: the wind added, ENU m/s.
    #[serde(default)]
    pub wind_m_s: Option<[f32; 3]>,
}

impl FaultWindow {
    /// A window of `kind` from `start_s` to `end_s` with the kind's default parameters.
    pub fn new(kind: FaultKind, start_s: f64, end_s: Option<f64>) -> Self {
        Self { kind, start_s, end_s, hdop: None, offset_m: None, charge: None, wind_m_s: None }
    }

    /// Whether it is under way at `now_s`.
    pub fn covers(&self, now_s: f64) -> bool {
        now_s >= self.start_s && self.end_s.is_none_or(|end| now_s < end)
    }
}

/// `[[sim.faults]]`: the faults injected (none by default).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(transparent)]
pub struct FaultsConfig(pub Vec<FaultWindow>);

impl FaultsConfig {
    /// The window of `kind` under way at `now_s`, if any.
    pub fn active(&self, kind: FaultKind, now_s: f64) -> Option<&FaultWindow> {
        self.0.iter().find(|w| w.kind == kind && w.covers(now_s))
    }

    /// Whether a window of `kind` has started by `now_s` (for faults that stay once begun).
    pub fn started(&self, kind: FaultKind, now_s: f64) -> Option<&FaultWindow> {
        self.0.iter().find(|w| w.kind == kind && now_s >= w.start_s)
    }

    /// No fault at all.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl FaultsConfig {
    /// Check every window, under `key` (`faults`: `faults[3].end_s`).
    pub fn validate_as(&self, key: &str, v: &mut Validator) {
        if self.0.len() > MAX_FAULT_WINDOWS {
            v.fail(key, format!("{} windows: at most {MAX_FAULT_WINDOWS}", self.0.len()));
        }
        for (i, w) in self.0.iter().enumerate() {
            v.section(&format!("{key}[{i}]"), w);
        }
    }
}

/// The most fault windows a scenario may list.
pub const MAX_FAULT_WINDOWS: usize = 1000;

impl Validate for FaultWindow {
    fn validate(&self, v: &mut Validator) {
        v.range("start_s", self.start_s, 0.0, 1.0e7);
        if let Some(end) = self.end_s {
            v.range("end_s", end, 0.0, 1.0e7);
            if end <= self.start_s {
                v.fail("end_s", format!("{end} s is not after start_s ({} s)", self.start_s));
            }
        }
        let wrong_kind = |v: &mut Validator, key: &str, set: bool, kind: FaultKind| {
            if set && self.kind != kind {
                v.fail(key, format!("only for kind = {:?}", kind));
            }
        };
        wrong_kind(v, "hdop", self.hdop.is_some(), FaultKind::GpsDegraded);
        wrong_kind(v, "offset_m", self.offset_m.is_some(), FaultKind::GpsJump);
        wrong_kind(v, "charge", self.charge.is_some(), FaultKind::BatterySag);
        wrong_kind(v, "wind_m_s", self.wind_m_s.is_some(), FaultKind::WindBurst);
        if let Some(h) = self.hdop {
            v.range("hdop", h.into(), 0.5, 99.0);
        }
        for (i, o) in self.offset_m.iter().flatten().enumerate() {
            v.range(&format!("offset_m[{i}]"), (*o).into(), -10_000.0, 10_000.0);
        }
        if let Some(c) = self.charge {
            v.range("charge", c.into(), 0.0, 1.0);
        }
        for (i, w) in self.wind_m_s.iter().flatten().enumerate() {
            v.range(&format!("wind_m_s[{i}]"), (*w).into(), -30.0, 30.0);
        }
    }
}

/// `[sim.drone_gps]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneGpsConfig {
    /// Sentences per second, Hz.
    pub rate_hz: f64,
    /// The receiver.
    pub receiver: crate::gps_receiver::GpsReceiverConfig,
}

impl Validate for DroneGpsConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("rate_hz", self.rate_hz, 0.1, 50.0);
        v.section("receiver", &self.receiver);
    }
}

/// Whose rules and flight dynamics the simulated autopilot follows: each autopilot's defaults,
/// from its parameter reference, so phase timings match a flight on that autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SimAutopilot {
    /// The airframe's limits alone: setpoints flown as steps from the ground, disarmed 2 s after
    /// landing.
    #[default]
    Ideal,
    /// ArduCopter in GUIDED: its own takeoff to `takeoff_altitude_m` first (the MAVLink backend
    /// sends NAV_TAKEOFF and no setpoint until airborne) at `WPNAV_SPEED_UP` 2.5 m/s after
    /// `MOT_SPOOL_TIME` 0.5 s, braking to stop at the height; climb ≤ 2.5 m/s, descent ≤
    /// `WPNAV_SPEED_DN` 1.5 m/s, the velocity target changing at ≤ `WPNAV_ACCEL` 2.5 m/s²
    /// (horizontal, fed forward) and a climb's at ≤ `WPNAV_ACCEL_Z` 1 m/s²; `DISARM_DELAY` 10 s
    /// after landing.
    Ardupilot,
    /// PX4 in OFFBOARD: climb ≤ `MPC_Z_VEL_MAX_UP` 3 m/s, descent ≤ `MPC_Z_VEL_MAX_DN` 1.5 m/s,
    /// the target changing at ≤ `MPC_ACC_HOR` 3 m/s² and a climb's at ≤ `MPC_ACC_UP_MAX` 4 m/s²;
    /// `COM_DISARM_LAND` 2 s after landing.
    Px4,
}

/// The flight rules of a [`SimAutopilot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotDynamics {
    /// Climb limit, m/s (`None`: the airframe's).
    pub max_climb_m_s: Option<f32>,
    /// Descent limit, m/s (`None`: the airframe's).
    pub max_descent_m_s: Option<f32>,
    /// How fast the velocity target may change, horizontal and vertical, m/s² (`None`: steps).
    pub max_target_accel_m_s2: Option<(f32, f32)>,
    /// Landed with no climb asked this long → disarmed, seconds.
    pub disarm_after_s: f32,
    /// Its own takeoff before any setpoint: climb rate (m/s) and spool-up time (s).
    pub own_takeoff: Option<(f32, f32)>,
}

impl SimAutopilot {
    /// The rules (sources on the variants).
    pub fn dynamics(self) -> AutopilotDynamics {
        match self {
            SimAutopilot::Ideal => AutopilotDynamics {
                max_climb_m_s: None,
                max_descent_m_s: None,
                max_target_accel_m_s2: None,
                disarm_after_s: crate::drone::DISARM_AFTER_S,
                own_takeoff: None,
            },
            SimAutopilot::Ardupilot => AutopilotDynamics {
                max_climb_m_s: Some(2.5),
                max_descent_m_s: Some(1.5),
                max_target_accel_m_s2: Some((2.5, 1.0)),
                disarm_after_s: 10.0,
                own_takeoff: Some((2.5, 0.5)),
            },
            SimAutopilot::Px4 => AutopilotDynamics {
                max_climb_m_s: Some(3.0),
                max_descent_m_s: Some(1.5),
                max_target_accel_m_s2: Some((3.0, 4.0)),
                disarm_after_s: 2.0,
                own_takeoff: None,
            },
        }
    }
}

fn default_takeoff_altitude_m() -> f32 {
    5.0
}

/// `[sim.drone]`: the hexacopter's body and its velocity-setpoint inner loop.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneConfig {
    /// Total mass, kg.
    pub mass_kg: f32,
    /// Principal moments of inertia (x forward, y left, z up), kg·m².
    pub inertia_kg_m2: [f32; 3],
    /// Half extents of the body's collision box (x, y, z), metres.
    pub half_extents_m: [f32; 3],
    /// Maximum total thrust over weight.
    pub max_thrust_to_weight: f32,
    /// Maximum tilt from vertical, degrees.
    pub max_tilt_deg: f32,
    /// Maximum horizontal speed, m/s.
    pub max_horizontal_speed_m_s: f32,
    /// Maximum climb rate, m/s.
    pub max_climb_m_s: f32,
    /// Maximum descent rate, m/s.
    pub max_descent_m_s: f32,
    /// Maximum yaw rate, degrees per second.
    pub max_yaw_rate_deg_s: f32,
    /// Time constant of the velocity response, seconds.
    pub velocity_time_constant_s: f32,
    /// Integral gain of the velocity loop (wind rejection), 1/s.
    pub velocity_integral_gain: f32,
    /// Time constant of the attitude response, seconds.
    pub attitude_time_constant_s: f32,
    /// Time constant of the yaw-rate response, seconds.
    pub yaw_rate_time_constant_s: f32,
    /// Drag area C_d·A for quadratic drag, m².
    pub drag_area_m2: f32,
    /// Air density, kg/m³.
    pub air_density_kg_m3: f32,
    /// Command timeout: hold position if no setpoint arrives for this long, seconds.
    pub command_timeout_s: f32,
    /// The autopilot's link-loss failsafe: with the companion computer's link lost (no
    /// setpoints) for this long it lands where it is, seconds.
    pub link_loss_land_after_s: f32,
    /// Home pad start position offset above the ground, metres.
    pub start_height_m: f32,
    /// Whose rules and dynamics the autopilot follows (`ideal`, `ardupilot`, `px4`).
    #[serde(default)]
    pub autopilot: SimAutopilot,
    /// Height of the autopilot's own takeoff where it has one (ArduPilot), metres: as
    /// `[mavlink] takeoff_altitude_m`.
    #[serde(default = "default_takeoff_altitude_m")]
    pub takeoff_altitude_m: f32,
}

/// `[sim.battery]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatteryConfig {
    /// Capacity, mAh.
    pub capacity_mah: f32,
    /// Cells in series.
    pub cells: u32,
    /// Cell voltage when full, V.
    pub cell_full_v: f32,
    /// Cell voltage when empty (under load), V.
    pub cell_empty_v: f32,
    /// Pack internal resistance, ohms.
    pub internal_resistance_ohm: f32,
    /// Hover endurance on a full pack, minutes (sets the hover current).
    pub hover_endurance_min: f32,
    /// Current drawn by avionics (Jetson, camera, radio) whatever the thrust, A.
    pub avionics_current_a: f32,
}

/// `[sim.wind]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    /// Steady wind, ENU m/s (east, north, up).
    pub steady_m_s: [f32; 3],
    /// Standard deviation of gusts per horizontal axis, m/s.
    pub gust_std_m_s: f32,
    /// Correlation time of gusts, seconds.
    pub gust_time_constant_s: f32,
}

/// `[sim.elephants]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ElephantConfig {
    /// Body mass, kg.
    pub mass_kg: f32,
    /// Body half extents (length, width, height), metres.
    pub half_extents_m: [f32; 3],
    /// Walking speed, m/s.
    pub walk_speed_m_s: f32,
    /// Speed while wandering, m/s.
    pub wander_speed_m_s: f32,
    /// Speed while feeding inside the crops, m/s.
    pub feeding_speed_m_s: f32,
    /// Speed when fleeing, m/s.
    pub flee_speed_m_s: f32,
    /// Top speed, m/s.
    pub max_speed_m_s: f32,
    /// How long a flight response lasts, seconds.
    pub flee_duration_s: f32,
    /// Maximum horizontal acceleration, m/s².
    pub max_accel_m_s2: f32,
    /// Time constant of velocity tracking, seconds.
    pub velocity_time_constant_s: f32,
    /// Standard deviation of the heading random walk, rad/√s.
    pub heading_noise_rad_sqrt_s: f32,
    /// Followers start pulling back toward the herd beyond this distance from its centroid, m.
    pub cohesion_radius_m: f32,
    /// Cohesion gain, 1/s.
    pub cohesion_gain: f32,
    /// Alignment weight (0..1) of a follower's velocity toward the matriarch's.
    pub alignment_weight: f32,
    /// Separation radius between elephants, metres.
    pub separation_radius_m: f32,
    /// Separation gain, m/s at contact.
    pub separation_gain_m_s: f32,
    /// Elephants keep this far from a drone flying lower than `drone_avoid_height_m`, metres.
    pub drone_avoid_radius_m: f32,
    /// Height under which the drone's body is an obstacle, metres.
    pub drone_avoid_height_m: f32,
}

/// `[sim.bee_sound]`: the drone's bee-sound emitter and the families' response to it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeeSoundConfig {
    /// Sound pressure level at 1 m, dB SPL.
    pub level_at_1m_db: f32,
    /// Within this slant range the response is at full strength ("close range"), metres.
    pub close_range_m: f32,
    /// Below this level the sound has no effect, dB SPL.
    pub threshold_db: f32,
    /// Weibull shape of the reaction time at close range.
    pub reaction_weibull_shape: f32,
    /// Weibull scale of the reaction time at close range, seconds.
    pub reaction_weibull_scale_s: f32,
    /// Fraction by which each completed flight reduces a family's sensitivity (0 = none).
    pub habituation_per_exposure: f32,
}

/// What a family is driven to do when undisturbed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HerdDrive {
    /// Walk toward the crops and feed there.
    Raid,
    /// Wander at random.
    Wander,
    /// Stand and graze (very slow wandering).
    Graze,
}

/// `[[sim.herds]]`: one family at the start.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HerdSpawn {
    /// Number of elephants (1–12); the first is the matriarch.
    pub size: u32,
    /// Centre of the family at the start, ENU metres (east, north).
    pub center_m: [f32; 2],
    /// Initial heading, degrees clockwise from north.
    pub heading_deg: f32,
    /// What the family does when undisturbed.
    pub drive: HerdDrive,
    /// Radius of the initial scatter around the centre, metres.
    pub spread_m: f32,
}

impl Validate for SimConfig {
    fn validate(&self, v: &mut Validator) {
        v.section("drone", &self.drone);
        v.section("battery", &self.battery);
        v.section("wind", &self.wind);
        v.section("elephants", &self.elephants);
        v.section("bee_sound", &self.bee_sound);
        v.section("tags", &self.tags);
        v.section("radio", &self.radio);
        v.section("drone_gps", &self.drone_gps);
        v.section("camera", &self.camera);
        for (i, herd) in self.herds.iter().enumerate() {
            v.section(&format!("herds[{i}]"), herd);
        }
        self.faults.validate_as("faults", v);
    }
}

impl Validate for DroneConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("mass_kg", self.mass_kg.into(), 0.1, 50.0);
        for (i, inertia) in self.inertia_kg_m2.iter().enumerate() {
            v.range(&format!("inertia_kg_m2[{i}]"), (*inertia).into(), 1e-4, 10.0);
        }
        for (i, h) in self.half_extents_m.iter().enumerate() {
            v.range(&format!("half_extents_m[{i}]"), (*h).into(), 0.01, 2.0);
        }
        v.range("max_thrust_to_weight", self.max_thrust_to_weight.into(), 1.1, 5.0);
        v.range("max_tilt_deg", self.max_tilt_deg.into(), 5.0, 60.0);
        v.range("max_horizontal_speed_m_s", self.max_horizontal_speed_m_s.into(), 0.5, 40.0);
        v.range("max_climb_m_s", self.max_climb_m_s.into(), 0.1, 20.0);
        v.range("max_descent_m_s", self.max_descent_m_s.into(), 0.1, 20.0);
        v.range("max_yaw_rate_deg_s", self.max_yaw_rate_deg_s.into(), 1.0, 720.0);
        v.range("velocity_time_constant_s", self.velocity_time_constant_s.into(), 0.05, 10.0);
        v.range("takeoff_altitude_m", self.takeoff_altitude_m.into(), 1.0, 120.0);
        v.range("velocity_integral_gain", self.velocity_integral_gain.into(), 0.0, 5.0);
        v.range("attitude_time_constant_s", self.attitude_time_constant_s.into(), 0.01, 2.0);
        v.range("yaw_rate_time_constant_s", self.yaw_rate_time_constant_s.into(), 0.01, 5.0);
        v.range("drag_area_m2", self.drag_area_m2.into(), 0.0, 5.0);
        v.range("air_density_kg_m3", self.air_density_kg_m3.into(), 0.5, 1.5);
        v.range("command_timeout_s", self.command_timeout_s.into(), 0.05, 60.0);
        v.range("link_loss_land_after_s", self.link_loss_land_after_s.into(), 0.1, 600.0);
        v.range("start_height_m", self.start_height_m.into(), 0.0, 10.0);
    }
}

impl Validate for BatteryConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("capacity_mah", self.capacity_mah.into(), 100.0, 100_000.0);
        v.range("cells", self.cells.into(), 1.0, 14.0);
        v.range("cell_full_v", self.cell_full_v.into(), 3.0, 4.5);
        v.range("cell_empty_v", self.cell_empty_v.into(), 2.5, 4.0);
        if self.cell_empty_v >= self.cell_full_v {
            v.fail("cell_empty_v", "must be below cell_full_v");
        }
        v.range("internal_resistance_ohm", self.internal_resistance_ohm.into(), 0.0, 1.0);
        v.range("hover_endurance_min", self.hover_endurance_min.into(), 1.0, 180.0);
        v.range("avionics_current_a", self.avionics_current_a.into(), 0.0, 20.0);
    }
}

impl Validate for WindConfig {
    fn validate(&self, v: &mut Validator) {
        for (i, w) in self.steady_m_s.iter().enumerate() {
            v.range(&format!("steady_m_s[{i}]"), (*w).into(), -25.0, 25.0);
        }
        v.range("gust_std_m_s", self.gust_std_m_s.into(), 0.0, 15.0);
        v.range("gust_time_constant_s", self.gust_time_constant_s.into(), 0.1, 600.0);
    }
}

impl Validate for ElephantConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("mass_kg", self.mass_kg.into(), 100.0, 10_000.0);
        for (i, h) in self.half_extents_m.iter().enumerate() {
            v.range(&format!("half_extents_m[{i}]"), (*h).into(), 0.2, 5.0);
        }
        let speeds = [
            ("walk_speed_m_s", self.walk_speed_m_s),
            ("wander_speed_m_s", self.wander_speed_m_s),
            ("feeding_speed_m_s", self.feeding_speed_m_s),
            ("flee_speed_m_s", self.flee_speed_m_s),
        ];
        for (key, s) in speeds {
            v.range(key, s.into(), 0.0, self.max_speed_m_s.into());
        }
        v.range("max_speed_m_s", self.max_speed_m_s.into(), 0.5, 12.0);
        v.range("flee_duration_s", self.flee_duration_s.into(), 1.0, 3600.0);
        v.range("max_accel_m_s2", self.max_accel_m_s2.into(), 0.05, 10.0);
        v.range("velocity_time_constant_s", self.velocity_time_constant_s.into(), 0.05, 30.0);
        v.range("heading_noise_rad_sqrt_s", self.heading_noise_rad_sqrt_s.into(), 0.0, 3.0);
        v.range("cohesion_radius_m", self.cohesion_radius_m.into(), 1.0, 500.0);
        v.range("cohesion_gain", self.cohesion_gain.into(), 0.0, 10.0);
        v.range("alignment_weight", self.alignment_weight.into(), 0.0, 1.0);
        v.range("separation_radius_m", self.separation_radius_m.into(), 0.5, 50.0);
        v.range("separation_gain_m_s", self.separation_gain_m_s.into(), 0.0, 10.0);
        v.range("drone_avoid_radius_m", self.drone_avoid_radius_m.into(), 0.0, 100.0);
        v.range("drone_avoid_height_m", self.drone_avoid_height_m.into(), 0.0, 100.0);
    }
}

impl Validate for BeeSoundConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("level_at_1m_db", self.level_at_1m_db.into(), 40.0, 160.0);
        v.range("close_range_m", self.close_range_m.into(), 1.0, 500.0);
        v.range("threshold_db", self.threshold_db.into(), 0.0, 140.0);
        let close_db = self.level_at_1m_db - 20.0 * self.close_range_m.log10();
        if self.threshold_db >= close_db {
            v.fail("threshold_db", format!("must be below the level at close range ({close_db:.1} dB)"));
        }
        v.range("reaction_weibull_shape", self.reaction_weibull_shape.into(), 0.1, 10.0);
        v.range("reaction_weibull_scale_s", self.reaction_weibull_scale_s.into(), 0.1, 3600.0);
        v.range("habituation_per_exposure", self.habituation_per_exposure.into(), 0.0, 1.0);
    }
}

impl Validate for HerdSpawn {
    fn validate(&self, v: &mut Validator) {
        v.range("size", self.size.into(), 1.0, 12.0);
        v.range("heading_deg", self.heading_deg.into(), -360.0, 360.0);
        v.range("spread_m", self.spread_m.into(), 0.0, 200.0);
        for (i, c) in self.center_m.iter().enumerate() {
            v.range(&format!("center_m[{i}]"), (*c).into(), -50_000.0, 50_000.0);
        }
    }
}
