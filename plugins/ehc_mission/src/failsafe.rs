//! Failsafe checks, PX4's set as the model: the battery reserve computed from the energy needed
//! to fly home, and the geofence (distance from home, altitude band, no-fly zones).
//!
//! **Battery.** The charge to get home is the time home at cruise speed plus the descent at the
//! landing speed plus a margin (`return_margin_s`), times the current the drone draws now
//! (filtered: the hover current dominates a multirotor's draw, and it barely changes with speed
//! at these speeds). The drone returns as soon as what would be left on landing falls to the
//! reserve (`battery_reserve`, PX4's BAT_LOW_THR default 15%). The pack's capacity is
//! estimated from the charge consumed and the charge remaining the flight controller reports,
//! so a worn pack is judged by what it really holds.
use bevy::math::{Vec2, Vec3};
use ehc_core::messages::BatteryState;

use crate::herd_config::FailsafeConfig;

/// Charge that would be left on landing at home, 0..1, for a drone at `position` (height above
/// ground in z) drawing `current_a`, flying home at `cruise_m_s` and landing at `descent_m_s`.
pub fn charge_left_after_return(
    config: &FailsafeConfig,
    battery: &BatteryState,
    current_a: f32,
    position: Vec3,
    home: Vec2,
    cruise_m_s: f32,
    descent_m_s: f32,
) -> f32 {
    let distance = position.truncate().distance(home);
    let time_s =
        distance / cruise_m_s.max(0.1) + position.z.max(0.0) / descent_m_s.max(0.1) + config.return_margin_s;
    let capacity_mah = if battery.consumed_mah > 50.0 && battery.remaining < 0.99 {
        battery.consumed_mah / (1.0 - battery.remaining)
    } else {
        config.battery_capacity_mah
    };
    let needed = current_a.max(0.0) * time_s / 3.6 / capacity_mah;
    battery.remaining - needed
}

/// Which geofence rule `position` breaks, if any (`airborne`: the altitude floor applies).
pub fn geofence_breach(
    config: &FailsafeConfig,
    position: Vec3,
    home: Vec2,
    airborne: bool,
) -> Option<(&'static str, String)> {
    let p = position.truncate();
    let d = p.distance(home);
    if d > config.max_distance_from_home_m {
        return Some((
            "geofence_distance",
            format!("{d:.0} m from home, beyond {:.0} m", config.max_distance_from_home_m),
        ));
    }
    if position.z > config.max_altitude_m {
        return Some((
            "geofence_altitude",
            format!("{:.1} m high, above {:.0} m", position.z, config.max_altitude_m),
        ));
    }
    if airborne && position.z < config.min_altitude_m {
        return Some((
            "geofence_altitude",
            format!("{:.1} m high, below {:.0} m", position.z, config.min_altitude_m),
        ));
    }
    config
        .no_fly_zones
        .iter()
        .find(|z| z.contains(p))
        .map(|z| ("geofence_no_fly", format!("inside no-fly zone {:?}", z.name)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::herd_config::NoFlyZone;

    #[test]
    fn charge_needed_by_hand() {
        let c = FailsafeConfig { return_margin_s: 60.0, ..Default::default() };
        // 12 000 mAh pack half used; 1000 m home at 10 m/s, 20 m down at 1 m/s, 60 s margin:
        // 180 s at 36 A = 1.8 Ah = 15% of the pack.
        let b = BatteryState { voltage_v: 23.0, current_a: 36.0, remaining: 0.5, consumed_mah: 6000.0 };
        let left =
            charge_left_after_return(&c, &b, 36.0, Vec3::new(1000.0, 0.0, 20.0), Vec2::ZERO, 10.0, 1.0);
        assert!((left - 0.35).abs() < 1e-4, "{left}");
        // A worn pack (8 000 mAh really) with the same charge used is much emptier.
        let worn = BatteryState { remaining: 0.25, ..b };
        let left =
            charge_left_after_return(&c, &worn, 36.0, Vec3::new(1000.0, 0.0, 20.0), Vec2::ZERO, 10.0, 1.0);
        assert!((left - (0.25 - 1.8 / 8.0)).abs() < 1e-4, "{left}");
    }

    #[test]
    fn geofence_rules() {
        let c = FailsafeConfig {
            no_fly_zones: vec![NoFlyZone {
                name: "village".into(),
                vertices_m: vec![[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.0, 200.0]],
            }],
            ..Default::default()
        };
        assert!(geofence_breach(&c, Vec3::new(0.0, 0.0, 20.0), Vec2::ZERO, true).is_none());
        assert_eq!(
            geofence_breach(&c, Vec3::new(3000.0, 0.0, 20.0), Vec2::ZERO, true).unwrap().0,
            "geofence_distance"
        );
        assert_eq!(
            geofence_breach(&c, Vec3::new(0.0, 0.0, 80.0), Vec2::ZERO, true).unwrap().0,
            "geofence_altitude"
        );
        assert_eq!(
            geofence_breach(&c, Vec3::new(0.0, 0.0, 2.0), Vec2::ZERO, true).unwrap().0,
            "geofence_altitude"
        );
        assert!(geofence_breach(&c, Vec3::new(0.0, 0.0, 2.0), Vec2::ZERO, false).is_none(), "taking off");
        assert_eq!(
            geofence_breach(&c, Vec3::new(150.0, 150.0, 20.0), Vec2::ZERO, true).unwrap().0,
            "geofence_no_fly"
        );
    }
}
