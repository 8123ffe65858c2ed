//! Point-to-point guidance shared by the waypoint and herding missions: a body-frame velocity
//! command that flies the drone to an ENU point.
//!
//! The horizontal speed toward the point is the smallest of the cruise speed, a proportional
//! term `k_p·d` and the braking profile `√(2·a_brake·d)`, so the drone arrives without
//! overshoot; altitude is a proportional loop; the nose turns toward the direction of travel on
//! long legs, or toward a point of interest.
use bevy::prelude::*;
use ehc_core::prelude::*;

use crate::waypoints::MissionConfig;

/// Where the nose points while flying.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Facing {
    /// Along the direction of travel on legs longer than `face_travel_beyond_m`.
    Travel,
    /// Toward this ENU ground point.
    Toward(Vec2),
    /// Keep the current heading.
    Keep,
}

/// Compass heading (clockwise from north) of the ENU direction `d`.
pub fn compass_of(d: Vec2) -> f32 {
    d.x.atan2(d.y)
}

/// `a` wrapped to [−π, π).
pub fn wrap(a: f32) -> f32 {
    (a + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

/// The command that flies `state` toward `target` (ENU, z = height above ground); with `landing`
/// the drone descends at the landing speed instead of holding the target's height.
pub fn fly_to(
    c: &MissionConfig,
    state: &VehicleState,
    target: Vec3,
    landing: bool,
    facing: Facing,
) -> VelocityCommand {
    let d = target - state.position_m;
    let horizontal = Vec2::new(d.x, d.y);
    let dist = horizontal.length();
    let speed = c.cruise_speed_m_s.min(c.position_gain * dist).min((2.0 * c.braking_m_s2 * dist).sqrt());
    let v_enu = horizontal.normalize_or_zero() * speed;
    let up = if landing {
        -c.landing_speed_m_s
    } else {
        (c.altitude_gain * d.z).clamp(-c.vertical_speed_m_s, c.vertical_speed_m_s)
    };
    let h = state.heading_rad;
    let (forward, right) = to_body(v_enu, h);
    let wanted = match facing {
        Facing::Travel if dist > c.face_travel_beyond_m && !landing => Some(compass_of(horizontal)),
        Facing::Toward(p) => {
            let to = p - state.position_m.truncate();
            (to.length() > 1.0).then(|| compass_of(to))
        }
        _ => None,
    };
    let yaw_rate = wanted.map_or(0.0, |w| c.heading_gain * wrap(w - h));
    VelocityCommand { forward_m_s: forward, right_m_s: right, up_m_s: up, yaw_rate_rad_s: yaw_rate }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_helpers() {
        assert!((compass_of(Vec2::new(1.0, 0.0)) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!(compass_of(Vec2::new(0.0, 1.0)).abs() < 1e-6);
        let w = wrap(3.0 * std::f32::consts::PI);
        assert!((w.abs() - std::f32::consts::PI).abs() < 1e-5);
    }
}
