//! The static world: ground, ground base, home pad and the protected area's marker.
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use ehc_core::world::WorldConfig;

use crate::config::SimConfig;

/// The ground base (beacon and ENU origin).
#[derive(Component, Debug)]
pub struct GroundBase;

/// The drone's home pad.
#[derive(Component, Debug)]
pub struct HomePad;

/// The flat ground.
#[derive(Component, Debug)]
pub struct Ground;

/// Thickness of the ground slab, metres (its top is at z = 0).
const GROUND_THICKNESS_M: f32 = 2.0;

/// Startup: spawn the ground collider, the base and the pad.
pub fn spawn_static_world(mut commands: Commands, sim: Res<SimConfigRes>, world: Res<WorldConfig>) {
    let half = sim.0.ground.half_extent_m;
    commands.spawn((
        Ground,
        RigidBody::Fixed,
        Collider::cuboid(half, half, 0.5 * GROUND_THICKNESS_M),
        Friction::coefficient(0.8),
        Transform::from_xyz(0.0, 0.0, -0.5 * GROUND_THICKNESS_M),
    ));
    commands.spawn((GroundBase, Transform::IDENTITY));
    let [hx, hy] = world.home_m;
    commands.spawn((HomePad, Transform::from_xyz(hx, hy, 0.0)));
}

/// The simulator's configuration as a resource.
#[derive(Resource, Debug, Clone)]
pub struct SimConfigRes(pub SimConfig);
