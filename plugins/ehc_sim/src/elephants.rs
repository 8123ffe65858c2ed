//! Elephant families in the world: rapier bodies walked by [`crate::behaviour`], alarmed by the
//! bee sound through [`crate::reaction`].
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use ehc_core::prelude::*;
use ehc_core::world::WorldConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::behaviour::{FamilyMode, Surroundings, desired_velocity, steer_heading, wrap_angle};
use crate::config::{HerdDrive, SimConfig};
use crate::drone::SimDrone;
use crate::reaction::{FamilyReaction, response_strength};
use crate::world::{SimConfigRes, groups};

/// One elephant.
#[derive(Component, Debug, Clone)]
pub struct Elephant {
    /// Unique id, in spawn order (also the tag id of its collar).
    pub id: u32,
    /// Index of its family in [`Families`].
    pub family: usize,
    /// Whether it leads the family.
    pub is_matriarch: bool,
    /// Behavioural heading (ENU, counter-clockwise from east), radians.
    pub heading_rad: f32,
}

/// A family herd.
#[derive(Debug, Clone)]
pub struct Family {
    /// What it does when undisturbed.
    pub drive: HerdDrive,
    /// What it does now.
    pub mode: FamilyMode,
    /// Its alarm state.
    pub reaction: FamilyReaction,
    /// Seconds of flight left.
    pub flee_left_s: f32,
    /// Seconds since the run began when the last flight started.
    pub last_flight_s: Option<f64>,
}

/// All families, indexed by [`Elephant::family`].
#[derive(Resource, Debug, Clone, Default)]
pub struct Families(pub Vec<Family>);

/// Random streams of the elephant model.
#[derive(Resource, Debug, Clone)]
pub struct ElephantRng {
    /// Heading noise.
    pub walk: ChaCha8Rng,
    /// Reaction thresholds.
    pub reaction: ChaCha8Rng,
}

/// Startup: spawn every family of `[[sim.herds]]`.
pub fn spawn_elephants(
    mut commands: Commands,
    sim: Res<SimConfigRes>,
    rng: Res<SeededRng>,
    mut families: ResMut<Families>,
    mut streams: ResMut<ElephantRng>,
) {
    let mut place = rng.stream("sim.elephants.spawn");
    let cfg: &SimConfig = &sim.0;
    let e = &cfg.elephants;
    let mut next_id = 0;
    for (family_index, herd) in cfg.herds.iter().enumerate() {
        let heading = wrap_angle(std::f32::consts::FRAC_PI_2 - herd.heading_deg.to_radians());
        families.0.push(Family {
            drive: herd.drive,
            mode: FamilyMode::Wander,
            reaction: FamilyReaction::new(&cfg.bee_sound, &mut streams.reaction),
            flee_left_s: 0.0,
            last_flight_s: None,
        });
        for member in 0..herd.size {
            // Scatter on a disc, never two at the same spot (rapier would push them apart hard).
            let offset = if member == 0 {
                Vec2::ZERO
            } else {
                let r = herd.spread_m * place.random::<f32>().sqrt().max(0.3);
                Vec2::from_angle(place.random::<f32>() * std::f32::consts::TAU) * r
            };
            let pos = Vec2::from_array(herd.center_m) + offset;
            let [hx, hy, hz] = e.half_extents_m;
            commands.spawn((
                Elephant {
                    id: next_id,
                    family: family_index,
                    is_matriarch: member == 0,
                    heading_rad: heading,
                },
                RigidBody::Dynamic,
                Collider::cuboid(hx, hy, hz),
                CollisionGroups::new(groups::ELEPHANTS, groups::ELEPHANTS | groups::DRONE),
                ColliderMassProperties::Mass(e.mass_kg),
                Friction { coefficient: 0.0, combine_rule: CoefficientCombineRule::Min },
                // Flat ground: the body stays on it (z locked) and upright (x, y rotation locked).
                LockedAxes::TRANSLATION_LOCKED_Z
                    | LockedAxes::ROTATION_LOCKED_X
                    | LockedAxes::ROTATION_LOCKED_Y,
                Velocity::zero(),
                ExternalForce::default(),
                Sleeping::disabled(),
                Transform::from_xyz(pos.x, pos.y, hz).with_rotation(Quat::from_rotation_z(heading)),
            ));
            next_id += 1;
        }
    }
}

/// Everything known about one elephant at the start of a step.
struct Snapshot {
    entity: Entity,
    position: Vec2,
    velocity: Vec2,
    heading_rad: f32,
}

/// `Act` (world dynamics): alarm families, choose modes, walk every elephant.
#[allow(clippy::too_many_arguments)]
pub fn move_elephants(
    mut elephants: Query<(Entity, &mut Elephant, &Transform, &mut Velocity, &mut ExternalForce)>,
    drones: Query<(&SimDrone, &Transform), Without<Elephant>>,
    mut families: ResMut<Families>,
    mut streams: ResMut<ElephantRng>,
    sim: Res<SimConfigRes>,
    world: Res<WorldConfig>,
    step: Res<ControlStep>,
) {
    let cfg = &sim.0;
    let dt = step.dt_s as f32;
    let drone = drones.single().ok().map(|(d, t)| (d.bee_sound_on, t.translation));

    // A stable order (by id) makes every random draw land on the same elephant each run.
    let mut order: Vec<(u32, usize, bool, Snapshot)> = elephants
        .iter()
        .map(|(entity, e, t, v, _)| {
            (
                e.id,
                e.family,
                e.is_matriarch,
                Snapshot {
                    entity,
                    position: t.translation.truncate(),
                    velocity: v.linear.truncate(),
                    heading_rad: e.heading_rad,
                },
            )
        })
        .collect();
    order.sort_by_key(|(id, ..)| *id);

    // Family state: centroid, matriarch velocity, alarm, mode.
    let mut centroids = vec![(Vec2::ZERO, 0u32); families.0.len()];
    let mut matriarch_velocity = vec![Vec2::ZERO; families.0.len()];
    let mut matriarch_heading = vec![0.0f32; families.0.len()];
    for (_, fam, is_m, s) in &order {
        centroids[*fam].0 += s.position;
        centroids[*fam].1 += 1;
        if *is_m {
            matriarch_velocity[*fam] = s.velocity;
            matriarch_heading[*fam] = s.heading_rad;
        }
    }
    let centroids: Vec<Vec2> =
        centroids.iter().map(|(sum, n)| if *n > 0 { *sum / *n as f32 } else { Vec2::ZERO }).collect();
    for (i, family) in families.0.iter_mut().enumerate() {
        update_family(family, centroids[i], drone, cfg, &world, dt, step.elapsed_s(), &mut streams.reaction);
    }

    let positions: Vec<Vec2> = order.iter().map(|(.., s)| s.position).collect();
    let mut others: Vec<Vec2> = Vec::with_capacity(positions.len());
    for (index, (_, fam, is_m, snap)) in order.iter().enumerate() {
        let Ok((_, mut elephant, transform, mut velocity, mut force)) = elephants.get_mut(snap.entity) else {
            continue;
        };
        others.clear();
        others.extend(positions.iter().enumerate().filter(|(j, _)| *j != index).map(|(_, p)| *p));
        let surroundings = Surroundings {
            position: snap.position,
            heading_rad: elephant.heading_rad,
            is_matriarch: *is_m,
            mode: families.0[*fam].mode,
            family_centroid: centroids[*fam],
            matriarch_velocity: matriarch_velocity[*fam],
            matriarch_heading_rad: matriarch_heading[*fam],
            others: &others,
            drone: drone.map(|(_, p)| p),
        };
        let noise: f32 = streams.walk.sample(StandardNormal);
        elephant.heading_rad = steer_heading(&cfg.elephants, &surroundings, noise, dt);
        let wanted = desired_velocity(
            &cfg.elephants,
            &Surroundings { heading_rad: elephant.heading_rad, ..surroundings },
        );

        // Legs push the body toward the wanted velocity, within the elephant's acceleration.
        let e = &cfg.elephants;
        let accel =
            ((wanted - snap.velocity) / e.velocity_time_constant_s).clamp_length_max(e.max_accel_m_s2);
        force.force = (accel * e.mass_kg).extend(0.0);
        // The body turns to face where it walks.
        let body_yaw = {
            let fwd = transform.rotation * Vec3::X;
            fwd.y.atan2(fwd.x)
        };
        let target_yaw = if snap.velocity.length() > 0.2 { snap.velocity.to_angle() } else { body_yaw };
        velocity.angular = Vec3::Z * (wrap_angle(target_yaw - body_yaw) / 0.5).clamp(-1.0, 1.0);
    }
}

#[allow(clippy::too_many_arguments)]
fn update_family(
    family: &mut Family,
    centroid: Vec2,
    drone: Option<(bool, Vec3)>,
    cfg: &SimConfig,
    world: &WorldConfig,
    dt: f32,
    now_s: f64,
    rng: &mut ChaCha8Rng,
) {
    if let Some((true, drone_pos)) = drone {
        let range = drone_pos.distance(centroid.extend(1.5));
        let strength = response_strength(&cfg.bee_sound, range);
        if family.reaction.expose(&cfg.bee_sound, strength, dt, rng) {
            family.flee_left_s = cfg.elephants.flee_duration_s;
            family.last_flight_s = Some(now_s);
        }
    }
    if family.flee_left_s > 0.0 {
        family.flee_left_s -= dt;
        // Run from where the drone is now (or where it was, if it has gone).
        let from = drone.map(|(_, p)| p.truncate()).unwrap_or(match family.mode {
            FamilyMode::Flee { from } => from,
            _ => centroid,
        });
        family.mode = FamilyMode::Flee { from };
        return;
    }
    family.mode = match family.drive {
        HerdDrive::Raid if world.protected_area.contains(centroid) => FamilyMode::Feed,
        HerdDrive::Raid => FamilyMode::Raid { target: world.protected_area.centroid() },
        HerdDrive::Wander => FamilyMode::Wander,
        HerdDrive::Graze => FamilyMode::Graze,
    };
}
