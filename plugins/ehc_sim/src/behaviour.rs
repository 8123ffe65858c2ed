//! Elephant movement: what velocity an elephant wants, from its family, its drive and the drone.
//!
//! Family herds are matriarchal (Moss 1988; McComb et al. 2001, *Science* 292: 491): the matriarch
//! leads and the others follow. The model is a leader–follower flock in the spirit of Reynolds'
//! boids (1987):
//! * **Matriarch** keeps a heading that does a random walk (`heading_noise_rad_sqrt_s`) and, when
//!   raiding, relaxes toward the crops. Walking speed 1–2 m/s; the mean travel speed measured by
//!   Hutchinson et al. 2003 (*Nature* 422: 493) is 7.2 km/h ≈ 2 m/s, their top speed 6.8 m/s caps
//!   every elephant. Inside the crops a raiding family slows down to feed.
//! * **Followers** align with the matriarch's velocity (alignment), are pulled back to the family
//!   centroid beyond `cohesion_radius_m` (cohesion) and push apart within `separation_radius_m`
//!   (separation).
//! * **Flight**: when the family's reaction fires (see [`crate::reaction`]) every member runs away
//!   from the drone, together (along the line from the drone through the family's centre), at
//!   `flee_speed_m_s` for `flee_duration_s`.
//! * Every elephant keeps clear of the drone's body when it flies low, and of other elephants
//!   (separation here, rigid-body contact in rapier).
use bevy::math::{Vec2, Vec3};

use crate::config::ElephantConfig;

/// What a family is doing right now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FamilyMode {
    /// Walking toward `target` (the crops).
    Raid {
        /// Where the crops are, ENU metres.
        target: Vec2,
    },
    /// Feeding inside the crops.
    Feed,
    /// Wandering.
    Wander,
    /// Standing and grazing.
    Graze,
    /// Running away from `from`.
    Flee {
        /// The drone's position when the flight started (updated as it moves), ENU metres.
        from: Vec2,
    },
}

impl FamilyMode {
    /// A short name for logs and ground truth.
    pub fn name(&self) -> &'static str {
        match self {
            FamilyMode::Raid { .. } => "raid",
            FamilyMode::Feed => "feed",
            FamilyMode::Wander => "wander",
            FamilyMode::Graze => "graze",
            FamilyMode::Flee { .. } => "flee",
        }
    }
}

/// What one elephant knows when it decides where to walk.
#[derive(Debug, Clone, Copy)]
pub struct Surroundings<'a> {
    /// Its position, ENU metres.
    pub position: Vec2,
    /// Its heading (ENU, counter-clockwise from east), radians; the matriarch steers with it.
    pub heading_rad: f32,
    /// Whether it leads the family.
    pub is_matriarch: bool,
    /// The family's mode.
    pub mode: FamilyMode,
    /// The family centroid, ENU metres.
    pub family_centroid: Vec2,
    /// The matriarch's velocity, m/s (followers align with it).
    pub matriarch_velocity: Vec2,
    /// The matriarch's heading, radians (followers steer toward it).
    pub matriarch_heading_rad: f32,
    /// Positions of every other elephant, ENU metres.
    pub others: &'a [Vec2],
    /// The drone's position, ENU metres, if there is one.
    pub drone: Option<Vec3>,
}

/// Rate at which a raiding matriarch turns toward the crops, 1/s.
const RAID_STEER_GAIN: f32 = 0.2;

/// Rate at which a follower turns toward the matriarch's heading, 1/s.
const FOLLOW_STEER_GAIN: f32 = 0.5;

/// The matriarch's new heading after `dt_s`, given a standard-normal draw `noise`.
pub fn steer_heading(config: &ElephantConfig, s: &Surroundings, noise: f32, dt_s: f32) -> f32 {
    let mut heading = s.heading_rad + config.heading_noise_rad_sqrt_s * dt_s.sqrt() * noise;
    let goal = match s.mode {
        FamilyMode::Flee { from } => Some(((s.family_centroid - from).to_angle(), 4.0)),
        _ if !s.is_matriarch => Some((s.matriarch_heading_rad, FOLLOW_STEER_GAIN)),
        FamilyMode::Raid { target } => Some(((target - s.position).to_angle(), RAID_STEER_GAIN)),
        _ => None,
    };
    if let Some((wanted, gain)) = goal {
        heading += wrap_angle(wanted - heading) * (gain * dt_s).min(1.0);
    }
    wrap_angle(heading)
}

/// The velocity the elephant wants, ENU m/s (horizontal).
pub fn desired_velocity(config: &ElephantConfig, s: &Surroundings) -> Vec2 {
    let speed = match s.mode {
        FamilyMode::Raid { .. } => config.walk_speed_m_s,
        FamilyMode::Feed => config.feeding_speed_m_s,
        FamilyMode::Wander => config.wander_speed_m_s,
        FamilyMode::Graze => 0.3 * config.wander_speed_m_s,
        FamilyMode::Flee { .. } => config.flee_speed_m_s,
    };
    let own = Vec2::from_angle(s.heading_rad) * speed;
    let mut v = if s.is_matriarch {
        own
    } else {
        let w = config.alignment_weight;
        s.matriarch_velocity * w + own * (1.0 - w)
    };
    if let FamilyMode::Flee { from } = s.mode {
        // The family runs together, directly away from the drone as seen from its centre: each
        // member running from its own bearing would scatter a family the drone is close to.
        v = (s.family_centroid - from).normalize_or_zero() * config.flee_speed_m_s;
    }
    // Cohesion: pulled back toward the family beyond the cohesion radius (the matriarch too:
    // a leader waits for her family).
    let to_centroid = s.family_centroid - s.position;
    let excess = to_centroid.length() - config.cohesion_radius_m;
    if excess > 0.0 {
        v += to_centroid.normalize_or_zero() * excess * config.cohesion_gain;
    }
    // Separation from every other elephant.
    for &other in s.others {
        let away = s.position - other;
        let d = away.length();
        if d > 1e-3 && d < config.separation_radius_m {
            v += away / d * config.separation_gain_m_s * (1.0 - d / config.separation_radius_m);
        }
    }
    // Keep clear of a low-flying drone's body.
    if let Some(drone) = s.drone {
        let away = s.position - drone.truncate();
        let d = away.length();
        if drone.z < config.drone_avoid_height_m && d < config.drone_avoid_radius_m {
            v += away.normalize_or(Vec2::X) * config.flee_speed_m_s * (1.0 - d / config.drone_avoid_radius_m);
        }
    }
    v.clamp_length_max(config.max_speed_m_s)
}

/// `a` wrapped to (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f32::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn config() -> ElephantConfig {
        ElephantConfig {
            mass_kg: 3000.0,
            half_extents_m: [1.6, 0.7, 1.3],
            walk_speed_m_s: 1.5,
            wander_speed_m_s: 0.6,
            feeding_speed_m_s: 0.2,
            flee_speed_m_s: 3.0,
            max_speed_m_s: 6.8,
            flee_duration_s: 60.0,
            max_accel_m_s2: 1.0,
            velocity_time_constant_s: 1.5,
            heading_noise_rad_sqrt_s: 0.15,
            cohesion_radius_m: 15.0,
            cohesion_gain: 0.1,
            alignment_weight: 0.7,
            separation_radius_m: 5.0,
            separation_gain_m_s: 1.0,
            drone_avoid_radius_m: 10.0,
            drone_avoid_height_m: 6.0,
        }
    }

    fn surroundings(mode: FamilyMode) -> Surroundings<'static> {
        Surroundings {
            position: Vec2::new(100.0, 0.0),
            heading_rad: 0.0,
            is_matriarch: true,
            mode,
            family_centroid: Vec2::new(100.0, 0.0),
            matriarch_velocity: Vec2::ZERO,
            matriarch_heading_rad: 0.0,
            others: &[],
            drone: None,
        }
    }

    #[test]
    fn raiding_matriarch_turns_toward_the_crops() {
        let c = config();
        let mut s = surroundings(FamilyMode::Raid { target: Vec2::ZERO });
        for _ in 0..300 {
            s.heading_rad = steer_heading(&c, &s, 0.0, 0.1);
        }
        assert!((wrap_angle(s.heading_rad - std::f32::consts::PI)).abs() < 0.05, "{}", s.heading_rad);
        assert!((desired_velocity(&c, &s).length() - 1.5).abs() < 1e-4);
    }

    #[test]
    fn fleeing_runs_away_from_the_drone() {
        let c = config();
        let s = surroundings(FamilyMode::Flee { from: Vec2::new(70.0, 0.0) });
        let v = desired_velocity(&c, &s);
        assert!(v.x > 2.9 && v.y.abs() < 1e-4, "{v}");
    }

    #[test]
    fn followers_are_pulled_back_and_pushed_apart() {
        let c = config();
        let mut s = surroundings(FamilyMode::Graze);
        s.is_matriarch = false;
        s.family_centroid = Vec2::new(60.0, 0.0);
        assert!(desired_velocity(&c, &s).x < -1.0);
        let others = [Vec2::new(101.0, 0.0)];
        s.family_centroid = s.position;
        s.others = &others;
        assert!(desired_velocity(&c, &s).x < -0.5);
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-10.0f32, -3.2, 0.0, 3.2, 10.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f32::consts::PI - 1e-6 && w <= std::f32::consts::PI + 1e-6);
            assert!(
                ((a - w) / std::f32::consts::TAU).fract().abs() < 1e-4
                    || ((a - w) / std::f32::consts::TAU).fract().abs() > 0.9999
            );
        }
    }
}
