//! `[mission.herd]` and `[mission.failsafe]`: the herding sortie and its failsafes.
use bevy::math::Vec2;
use ehc_core::config::{Validate, Validator};
use serde::Deserialize;

/// Which mission flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionMode {
    /// The herding state machine ([`crate::herd_mission`]).
    #[default]
    Herd,
    /// The scripted `[[mission.waypoints]]` ([`crate::waypoints`]).
    Waypoints,
}

/// `[mission.herd]`: one sortie from dispatch to landing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HerdConfig {
    /// Take-off and transit height, metres above ground.
    pub cruise_altitude_m: f32,
    /// Height while acquiring and herding, metres.
    pub herd_altitude_m: f32,
    /// Horizontal stand-off from the herd's centre, metres.
    pub standoff_m: f32,
    /// The camera is switched on this close to the tag's predicted position, metres.
    pub camera_on_within_m: f32,
    /// Transit ends this close to the acquisition point, metres.
    pub acquire_within_m: f32,
    /// A track whose ground point lies this close to the tag's predicted position is the target.
    pub match_radius_m: f32,
    /// Tracks this close to the target's ground point belong to its herd, metres.
    pub herd_radius_m: f32,
    /// With no match for this long, fly the search circle, seconds.
    pub search_after_s: f32,
    /// Speed along the search circle, m/s.
    pub search_speed_m_s: f32,
    /// Give up and return after this long without a target, seconds.
    pub acquire_timeout_s: f32,
    /// A herded target unseen for this long is lost: re-acquire from GPS, seconds.
    pub lost_target_after_s: f32,
    /// Tag fixes older than this are stale, seconds.
    pub tag_stale_after_s: f32,
    /// Predict a tag's fix forward by its velocity for at most this long, seconds.
    pub max_prediction_s: f32,
    /// Expelled: every tagged elephant of the herd at least this far outside the boundary ...
    pub expel_margin_m: f32,
    /// ... and moving outward at least this fast, m/s.
    pub expel_outward_speed_m_s: f32,
    /// Gain of the move around the herd onto the stand-off bearing, 1/s.
    pub orbit_gain: f32,
    /// Integral gain of the move around the herd, m/s per metre of arc per second.
    pub orbit_ki: f32,
    /// Largest velocity the orbit's integral may command, m/s.
    pub orbit_integral_limit_m_s: f32,
    /// The bee sound is on only while the drone is within this angle of the stand-off bearing,
    /// degrees.
    pub sound_within_deg: f32,
    /// Share of the herd's estimated velocity fed forward, 0..1.
    pub feed_forward: f32,
    /// Time constant of the herd's velocity estimate, seconds.
    pub velocity_filter_s: f32,
    /// The herd's estimated acceleration is fed forward times this, seconds: the lag of the
    /// velocity estimate and of the vehicle's velocity loop, made up while the herd speeds up.
    pub acceleration_lead_s: f32,
    /// The most acceleration that lead believes, m/s² (more is a jump of the measurement).
    pub max_acceleration_m_s2: f32,
    /// Horizontal distance from home at which the drone starts to land, metres.
    pub home_radius_m: f32,
    /// Frame the herd with the gimbal while herding ([`crate::herd_mission::framing_pitch`]).
    pub framing: bool,
    /// Share of the framing correction taken per frame.
    pub framing_gain: f32,
    /// Pitches the framing may ask for, degrees [lowest, highest].
    pub framing_pitch_range_deg: [f32; 2],
    /// Longest a herd member out of the camera's view is remembered, seconds (0: not at all;
    /// [`crate::herd_memory`]).
    pub member_memory_s: f32,
    /// A track new to the herd this close to a remembered member's prediction is that member, m.
    pub member_merge_radius_m: f32,
    /// A remembered member's prediction in clear view with nothing there for this long is
    /// dropped, seconds.
    pub member_in_view_timeout_s: f32,
    /// Acquire with a fresh collar fix and no track matched for this long: herd on the tag
    /// ([`crate::sensing::Sensing::TagOnly`]), seconds.
    pub tag_only_after_s: f32,
    /// With neither the camera nor the collar, hold this long before climbing to search, seconds.
    pub neither_hold_s: f32,
    /// Height of the search when neither sensor has the herd, metres.
    pub search_altitude_m: f32,
    /// Herding on the collar with no member of the family in view, the rear is assumed this far
    /// behind the collar (or as far as the camera last saw it, if more), metres.
    pub unseen_rear_allowance_m: f32,
    /// Gain of the stand-off held on the fused estimate (tag only), 1/s.
    pub estimate_gain: f32,
    /// A track is the collared elephant within this many standard deviations of the collar's
    /// predicted point.
    pub collar_gate_sigmas: f32,
    /// `[mission.herd.estimate]`: the noise the herd's estimate assumes.
    pub estimate: crate::herd_estimate::EstimateNoise,
}

impl Default for HerdConfig {
    fn default() -> Self {
        Self {
            cruise_altitude_m: 30.0,
            herd_altitude_m: 20.0,
            standoff_m: 18.0,
            camera_on_within_m: 200.0,
            acquire_within_m: 40.0,
            match_radius_m: 25.0,
            herd_radius_m: 40.0,
            search_after_s: 15.0,
            search_speed_m_s: 3.0,
            acquire_timeout_s: 180.0,
            lost_target_after_s: 8.0,
            tag_stale_after_s: 15.0,
            max_prediction_s: 60.0,
            expel_margin_m: 300.0,
            expel_outward_speed_m_s: 0.3,
            orbit_gain: 0.9,
            orbit_ki: 0.3,
            orbit_integral_limit_m_s: 2.0,
            sound_within_deg: 45.0,
            feed_forward: 1.0,
            velocity_filter_s: 0.5,
            acceleration_lead_s: 1.0,
            max_acceleration_m_s2: 2.0,
            home_radius_m: 1.5,
            framing: true,
            framing_gain: 0.2,
            framing_pitch_range_deg: [-75.0, -30.0],
            member_memory_s: 300.0,
            member_merge_radius_m: 3.0,
            member_in_view_timeout_s: 1.5,
            tag_only_after_s: 20.0,
            neither_hold_s: 5.0,
            search_altitude_m: 30.0,
            unseen_rear_allowance_m: 40.0,
            estimate_gain: 0.9,
            collar_gate_sigmas: 3.0,
            estimate: crate::herd_estimate::EstimateNoise::default(),
        }
    }
}

impl HerdConfig {
    /// `sound_within_deg` in radians.
    pub fn sound_within_rad(&self) -> f32 {
        self.sound_within_deg.to_radians()
    }
}

impl Validate for HerdConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("cruise_altitude_m", self.cruise_altitude_m.into(), 5.0, 120.0);
        v.range("herd_altitude_m", self.herd_altitude_m.into(), 5.0, 120.0);
        v.range("standoff_m", self.standoff_m.into(), 5.0, 200.0);
        v.range("camera_on_within_m", self.camera_on_within_m.into(), 0.0, 10_000.0);
        v.range("acquire_within_m", self.acquire_within_m.into(), 1.0, 1000.0);
        v.range("match_radius_m", self.match_radius_m.into(), 1.0, 500.0);
        v.range("herd_radius_m", self.herd_radius_m.into(), 1.0, 500.0);
        v.range("search_after_s", self.search_after_s.into(), 0.0, 3600.0);
        v.range("search_speed_m_s", self.search_speed_m_s.into(), 0.1, 20.0);
        v.range("acquire_timeout_s", self.acquire_timeout_s.into(), 1.0, 3600.0);
        v.range("lost_target_after_s", self.lost_target_after_s.into(), 0.1, 600.0);
        v.range("tag_stale_after_s", self.tag_stale_after_s.into(), 0.5, 3600.0);
        v.range("max_prediction_s", self.max_prediction_s.into(), 0.0, 3600.0);
        v.range("expel_margin_m", self.expel_margin_m.into(), 0.0, 10_000.0);
        v.range("expel_outward_speed_m_s", self.expel_outward_speed_m_s.into(), 0.0, 10.0);
        v.range("orbit_gain", self.orbit_gain.into(), 0.0, 10.0);
        v.range("orbit_ki", self.orbit_ki.into(), 0.0, 10.0);
        v.range("orbit_integral_limit_m_s", self.orbit_integral_limit_m_s.into(), 0.0, 20.0);
        v.range("sound_within_deg", self.sound_within_deg.into(), 0.0, 180.0);
        v.range("feed_forward", self.feed_forward.into(), 0.0, 1.0);
        v.range("velocity_filter_s", self.velocity_filter_s.into(), 0.01, 60.0);
        v.range("acceleration_lead_s", self.acceleration_lead_s.into(), 0.0, 5.0);
        v.range("max_acceleration_m_s2", self.max_acceleration_m_s2.into(), 0.0, 20.0);
        v.range("home_radius_m", self.home_radius_m.into(), 0.1, 100.0);
        v.range("framing_gain", self.framing_gain.into(), 0.0, 1.0);
        v.range("member_memory_s", self.member_memory_s.into(), 0.0, 3600.0);
        v.range("member_merge_radius_m", self.member_merge_radius_m.into(), 0.0, 100.0);
        v.range("member_in_view_timeout_s", self.member_in_view_timeout_s.into(), 0.0, 600.0);
        v.range("tag_only_after_s", self.tag_only_after_s.into(), 0.0, 3600.0);
        v.range("neither_hold_s", self.neither_hold_s.into(), 0.0, 600.0);
        v.range("search_altitude_m", self.search_altitude_m.into(), 5.0, 120.0);
        v.range("unseen_rear_allowance_m", self.unseen_rear_allowance_m.into(), 0.0, 500.0);
        v.range("estimate_gain", self.estimate_gain.into(), 0.0, 10.0);
        v.range("collar_gate_sigmas", self.collar_gate_sigmas.into(), 0.5, 20.0);
        v.section("estimate", &self.estimate);
        let [lo, hi] = self.framing_pitch_range_deg;
        v.range("framing_pitch_range_deg[0]", lo.into(), -90.0, 0.0);
        v.range("framing_pitch_range_deg[1]", hi.into(), -90.0, 0.0);
        if lo >= hi {
            v.fail("framing_pitch_range_deg", "the lowest pitch must be below the highest");
        }
        if self.match_radius_m > self.herd_radius_m {
            v.fail("match_radius_m", "must not exceed herd_radius_m");
        }
    }
}

/// A no-fly zone (a village, a road): a polygon the drone must not enter.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFlyZone {
    /// Its name, for the report.
    pub name: String,
    /// Vertices, ENU metres (east, north), in order.
    pub vertices_m: Vec<[f32; 2]>,
}

impl NoFlyZone {
    /// Whether ground point `p` is inside (even-odd rule).
    pub fn contains(&self, p: Vec2) -> bool {
        let n = self.vertices_m.len();
        let mut inside = false;
        for i in 0..n {
            let a = Vec2::from_array(self.vertices_m[i]);
            let b = Vec2::from_array(self.vertices_m[(i + 1) % n]);
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
        }
        inside
    }
}

/// `[mission.failsafe]`: PX4's failsafe set as the model (battery, geofence, link loss).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailsafeConfig {
    /// Charge that must be left on landing after the flight home, 0..1 (PX4 BAT_LOW_THR = 0.15).
    pub battery_reserve: f32,
    /// Under this charge the drone lands where it is, 0..1 (PX4 BAT_CRIT_THR = 0.07).
    pub battery_critical: f32,
    /// Extra time allowed on the way home (wind, approach), seconds.
    pub return_margin_s: f32,
    /// Pack capacity to assume before the consumed charge says otherwise, mAh.
    pub battery_capacity_mah: f32,
    /// Geofence: largest horizontal distance from home, metres (PX4 GF_MAX_HOR_DIST).
    pub max_distance_from_home_m: f32,
    /// Geofence: lowest height once airborne (transit, acquire, herd), metres.
    pub min_altitude_m: f32,
    /// Geofence: highest height, metres (PX4 GF_MAX_VER_DIST).
    pub max_altitude_m: f32,
    /// Geofence: zones never to enter.
    #[serde(default)]
    pub no_fly_zones: Vec<NoFlyZone>,
    /// Hover in place this long before returning after a geofence breach, seconds.
    pub hold_before_return_s: f32,
    /// No vehicle state for this long: the flight controller's link is lost, seconds.
    pub fc_link_timeout_s: f32,
    /// Failed arming attempts (the flight controller's own reports) before a sortie is
    /// aborted on the pad.
    pub arming_attempts: u32,
    /// The drone's GPS heard once, then no fix for this long: lost, seconds.
    pub gps_timeout_s: f32,
    /// A drone GPS fix with an HDOP over this is degraded.
    pub gps_max_hdop: f32,
    /// A drone GPS fix this far (horizontally) from the flight controller's position is
    /// degraded (a jump), metres.
    pub gps_jump_m: f32,
    /// No camera frame (tracks) for this long while acquiring or herding: the camera is lost,
    /// seconds.
    pub camera_timeout_s: f32,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            battery_reserve: 0.15,
            battery_critical: 0.07,
            return_margin_s: 60.0,
            battery_capacity_mah: 12000.0,
            max_distance_from_home_m: 2500.0,
            min_altitude_m: 8.0,
            max_altitude_m: 60.0,
            no_fly_zones: Vec::new(),
            hold_before_return_s: 3.0,
            fc_link_timeout_s: 3.0,
            arming_attempts: 3,
            gps_timeout_s: 5.0,
            gps_max_hdop: 5.0,
            gps_jump_m: 30.0,
            camera_timeout_s: 3.0,
        }
    }
}

impl Validate for FailsafeConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("battery_reserve", self.battery_reserve.into(), 0.0, 0.9);
        v.range("battery_critical", self.battery_critical.into(), 0.0, 0.5);
        if self.battery_critical >= self.battery_reserve {
            v.fail("battery_critical", "must be below battery_reserve");
        }
        v.range("return_margin_s", self.return_margin_s.into(), 0.0, 3600.0);
        v.range("battery_capacity_mah", self.battery_capacity_mah.into(), 100.0, 1.0e6);
        v.range("max_distance_from_home_m", self.max_distance_from_home_m.into(), 10.0, 1.0e5);
        v.range("min_altitude_m", self.min_altitude_m.into(), 0.0, 500.0);
        v.range("max_altitude_m", self.max_altitude_m.into(), 1.0, 1000.0);
        v.range("hold_before_return_s", self.hold_before_return_s.into(), 0.0, 600.0);
        v.range("fc_link_timeout_s", self.fc_link_timeout_s.into(), 0.1, 600.0);
        v.range("arming_attempts", self.arming_attempts.into(), 1.0, 100.0);
        v.range("gps_timeout_s", self.gps_timeout_s.into(), 0.1, 600.0);
        v.range("gps_max_hdop", self.gps_max_hdop.into(), 0.5, 100.0);
        v.range("gps_jump_m", self.gps_jump_m.into(), 1.0, 10_000.0);
        v.range("camera_timeout_s", self.camera_timeout_s.into(), 0.1, 600.0);
        if self.min_altitude_m >= self.max_altitude_m {
            v.fail("min_altitude_m", "must be below max_altitude_m");
        }
        for (i, z) in self.no_fly_zones.iter().enumerate() {
            ehc_core::world::check_polygon(v, &format!("no_fly_zones[{i}].vertices_m"), &z.vertices_m);
        }
    }
}
