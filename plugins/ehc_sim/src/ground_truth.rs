//! Ground truth of every simulated entity, refreshed after each physics step.
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use ehc_core::prelude::*;
use ehc_core::world::WorldConfig;

use crate::drone::SimDrone;
use crate::elephants::{Elephant, Families};

/// The drone's true state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DroneTruth {
    /// Position, ENU metres.
    pub position_m: Vec3,
    /// Velocity, ENU m/s.
    pub velocity_m_s: Vec3,
    /// Body-to-ENU rotation.
    pub attitude: Quat,
    /// Thrust, N.
    pub thrust_n: f32,
    /// Battery.
    pub battery: BatteryState,
    /// Motors armed.
    pub armed: bool,
    /// On the ground.
    pub landed: bool,
    /// Bee sound on.
    pub bee_sound_on: bool,
    /// Ground distance flown so far, metres.
    pub distance_flown_m: f32,
}

/// One elephant's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElephantTruth {
    /// Elephant id.
    pub id: u32,
    /// Family index.
    pub family: usize,
    /// Leads the family.
    pub is_matriarch: bool,
    /// Body centre, ENU metres.
    pub position_m: Vec3,
    /// Velocity, ENU m/s.
    pub velocity_m_s: Vec3,
    /// Body yaw (ENU, counter-clockwise from east), radians.
    pub yaw_rad: f32,
    /// The family's mode (`raid`, `feed`, `wander`, `graze`, `flee`).
    pub mode: &'static str,
    /// Inside the protected area.
    pub inside_protected_area: bool,
}

/// The world's true state at the end of the latest step.
#[derive(Resource, Debug, Clone, Default)]
pub struct GroundTruth {
    /// Steps completed.
    pub steps: u64,
    /// Simulated seconds at the end of the latest step.
    pub time_s: f64,
    /// The drone.
    pub drone: DroneTruth,
    /// Every elephant, by id.
    pub elephants: Vec<ElephantTruth>,
}

/// `FixedPostUpdate`, after the physics writeback: record the truth.
pub fn record_ground_truth(
    mut truth: ResMut<GroundTruth>,
    drones: Query<(&SimDrone, &Transform, &Velocity)>,
    elephants: Query<(&Elephant, &Transform, &Velocity)>,
    families: Res<Families>,
    world: Res<WorldConfig>,
    step: Res<ControlStep>,
) {
    truth.steps = step.index + 1;
    truth.time_s = truth.steps as f64 * step.dt_s;
    if let Ok((d, t, v)) = drones.single() {
        truth.drone = DroneTruth {
            position_m: t.translation,
            velocity_m_s: v.linear,
            attitude: t.rotation,
            thrust_n: d.thrust_n,
            battery: d.battery.state(),
            armed: d.armed,
            landed: d.landed,
            bee_sound_on: d.bee_sound_on,
            distance_flown_m: d.distance_flown_m,
        };
    }
    truth.elephants.clear();
    for (e, t, v) in &elephants {
        let fwd = t.rotation * Vec3::X;
        truth.elephants.push(ElephantTruth {
            id: e.id,
            family: e.family,
            is_matriarch: e.is_matriarch,
            position_m: t.translation,
            velocity_m_s: v.linear,
            yaw_rad: fwd.y.atan2(fwd.x),
            mode: families.0.get(e.family).map_or("unknown", |f| f.mode.name()),
            inside_protected_area: world.protected_area.contains(t.translation.truncate()),
        });
    }
    truth.elephants.sort_by_key(|e| e.id);
}
