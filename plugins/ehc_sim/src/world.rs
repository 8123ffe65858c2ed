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

/// Collision groups: the ground touches only the drone; elephants walk on the ground plane
/// (their z is locked, so ground contacts would only cost time) and touch each other and the drone.
pub mod groups {
    use bevy_rapier3d::prelude::Group;
    /// The ground.
    pub const GROUND: Group = Group::GROUP_1;
    /// Elephants.
    pub const ELEPHANTS: Group = Group::GROUP_2;
    /// The drone.
    pub const DRONE: Group = Group::GROUP_3;
}

/// Startup: spawn the ground (a half-space at z = 0), the base and the pad.
pub fn spawn_static_world(mut commands: Commands, world: Res<WorldConfig>) {
    commands.spawn((
        Ground,
        RigidBody::Fixed,
        Collider::halfspace(Vec3::Z).expect("+z is a unit normal"),
        CollisionGroups::new(groups::GROUND, groups::DRONE),
        Friction::coefficient(0.8),
        Transform::IDENTITY,
    ));
    commands.spawn((GroundBase, Transform::IDENTITY));
    let [hx, hy] = world.home_m;
    commands.spawn((HomePad, Transform::from_xyz(hx, hy, 0.0)));
}

/// The simulator's configuration as a resource.
#[derive(Resource, Debug, Clone)]
pub struct SimConfigRes(pub SimConfig);
