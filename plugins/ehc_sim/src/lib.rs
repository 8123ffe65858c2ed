//! # ehc_sim — the simulated world backend
//!
//! A headless, deterministic world for ehc's autonomy: a local ENU frame anchored at the ground
//! base, flat ground, the farm's protected area, the drone's home pad, a rapier rigid-body
//! hexacopter flown through a velocity-setpoint inner loop ([`inner_loop`]) with battery
//! ([`battery`]), wind ([`wind`]) and a GPS receiver ([`drone_gps`]), and elephant families
//! ([`behaviour`], [`reaction`]) that walk, raid crops and run from the drone's bee sound. With
//! [`SimTagsPlugin`], the elephants wear GPS collars ([`tag_device`], [`tag_power`],
//! [`gps_receiver`]) that report over a lossy XBee link ([`radio_channel`], [`tags`]). With
//! [`SimCameraPlugin`], a gimbal camera under the drone ([`camera`]) renders what it sees on the
//! CPU ([`render`]: textured savanna and crop rows, 3-D elephants with moving legs, sun, shadows,
//! sensor noise) and publishes it with its ground truth ([`LatestCameraTruth`] and the `CameraTruth` message). It is a *backend*: it
//! feeds `Sense` and drains `Act`, exactly as the hardware backends do, so autonomy plugins never
//! depend on it. The renderer is plain Rust ([`render::SceneRenderer`]): tests and tools render
//! frames and ground truth from poses without an app.
//!
//! World frame: ENU, metres (x east, y north, z up); rapier's gravity is set along −z.
//!
//! Failures are injected in windows of time (`[[sim.faults]]`, [`config::FaultWindow`]: the
//! collars' radio, the base's serial line, the camera, the link to the flight controller and its
//! mode switch, arming refusals, the drone's GPS, a motor, the battery, the wind).
//!
//! # Reads
//! `VelocityCommand`, `SoundCommand` (in `Act`), `CameraCommand` (the camera's power); resources [`SimConfigRes`],
//! `ehc_core::world::WorldConfig`, `ehc_core::SeededRng` (streams `sim.wind`,
//! `sim.elephants.walk`, `sim.elephants.reaction`, `sim.elephants.spawn`, `sim.drone_gps`,
//! `sim.tags`, `sim.radio`; with the camera `sim.camera`, `sim.camera.noise`,
//! `sim.camera.ground`); with [`SimCameraPlugin`], the drone's and elephants' rapier poses.
//!
//! # Writes
//! `VehicleState`, `NmeaSentence` (drone GPS), `RadioBytes` (collars, with [`SimTagsPlugin`]),
//! `CameraFrame` and the `CameraTruth` message (with [`SimCameraPlugin`], RGB8 at
//! `frame_rate_hz`; the truth feeds the simulated detector; with `output = "truth"` the truth
//! alone, from [`camera_truth`]) in `Sense`; the `CameraGeometry` resource; resources
//! [`GroundTruth`] (every step, after physics) and [`LatestCameraTruth`] (every camera frame: each
//! visible elephant's box and visible fraction); rapier bodies and forces.
//!
//! # Runs in
//! | set | schedule / phase | what |
//! |---|---|---|
//! | [`SimSystems::PublishSensors`] | `FixedUpdate` / `EhcPhase::Sense` | vehicle state, drone GPS, collars, camera frames |
//! | [`SimSystems::ApplyCommands`] | `FixedUpdate` / `EhcPhase::Act` | drone inner loop, battery, wind |
//! | [`SimSystems::WorldDynamics`] | `FixedUpdate` / `EhcPhase::Act`, after commands | elephants |
//! | rapier `PhysicsSet`s | `FixedPostUpdate` | physics step |
//! | [`SimSystems::RecordTruth`] | `FixedPostUpdate`, after rapier's writeback | [`GroundTruth`] |
//!
//! # Configuration
//! `[sim]` ([`SimConfig`]) and `[world]` of `configs/default.toml`; the camera's is
//! `[sim.camera]` ([`camera::CameraConfig`]: 1280x720, 75° horizontal field of view, gimbal
//! pitched 60° down, 30 fps, `enabled = false`, so `ehc sim` does not pay for rendering).
//!
//! # Example
//! ```no_run
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! # fn configs() -> (ehc_sim::SimConfig, WorldConfig) { unimplemented!() }
//! let (sim, world) = configs();
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, bevy::transform::TransformPlugin, EhcCorePlugin::simulated(30.0, 1)))
//!     .add_plugins(ehc_sim::SimPlugin { sim: sim.clone(), world });
//! // Optional: the camera (publishes `CameraFrame` in `Sense`).
//! app.add_plugins(ehc_sim::SimCameraPlugin { camera: sim.camera });
//! app.update();
//! ```

pub mod battery;
pub mod behaviour;
pub mod camera;
pub mod camera_truth;
pub mod config;
pub mod drone;
pub mod drone_gps;
pub mod elephants;
pub mod gps_receiver;
pub mod ground_truth;
pub mod inner_loop;
pub mod radio_channel;
pub mod reaction;
pub mod render;
pub mod sim_camera;
pub mod tag_device;
pub mod tag_power;
pub mod tags;
pub mod wind;
pub mod world;

use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use ehc_core::prelude::*;

pub use config::SimConfig;
pub use drone::SimDrone;
pub use elephants::{Elephant, Families};
pub use ground_truth::{DroneTruth, ElephantTruth, GroundTruth};
pub use sim_camera::{LatestCameraTruth, SimCameraPlugin};
pub use tags::{SimTags, SimTagsPlugin};
pub use world::SimConfigRes;

/// The simulator's public system sets (see the crate docs for where each runs).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SimSystems {
    /// Publish simulated sensor data.
    PublishSensors,
    /// Apply commands to the drone.
    ApplyCommands,
    /// Move the rest of the world (elephants).
    WorldDynamics,
    /// Record ground truth after physics.
    RecordTruth,
}

/// The simulated world backend. Needs `EhcCorePlugin` and Bevy's `TransformPlugin`.
pub struct SimPlugin {
    /// `[sim]`.
    pub sim: SimConfig,
    /// `[world]`.
    pub world: WorldConfig,
}

impl Plugin for SimPlugin {
    fn build(&self, app: &mut App) {
        let step_s = app
            .world()
            .get_resource::<Time<Fixed>>()
            .map(|t| t.timestep().as_secs_f32())
            .expect("ehc_sim::SimPlugin needs EhcCorePlugin added first");
        let seeds = *app.world().resource::<SeededRng>();
        app.insert_resource(SimConfigRes(self.sim.clone()))
            .insert_resource(self.world.clone())
            .insert_resource(drone::SimWind(wind::Wind::new(&self.sim.wind, seeds.stream("sim.wind"))))
            .insert_resource(elephants::ElephantRng {
                walk: seeds.stream("sim.elephants.walk"),
                reaction: seeds.stream("sim.elephants.reaction"),
            })
            .init_resource::<Families>()
            .init_resource::<GroundTruth>()
            // One physics step of exactly the control period per fixed step.
            .insert_resource(TimestepMode::Fixed { dt: step_s, substeps: 1 })
            .add_plugins(RapierPhysicsPlugin::<NoUserData>::default().in_schedule(FixedPostUpdate))
            .add_plugins(drone_gps::SimDroneGpsPlugin {
                receiver: self.sim.drone_gps.receiver.clone(),
                rate_hz: self.sim.drone_gps.rate_hz,
                start_unix_s: self.sim.start_unix_s,
                faults: self.sim.faults.clone(),
            })
            .add_systems(
                Startup,
                (world::spawn_static_world, drone::spawn_drone, elephants::spawn_elephants, configure_rapier),
            )
            .configure_sets(FixedUpdate, SimSystems::PublishSensors.in_set(EhcPhase::Sense))
            .configure_sets(
                FixedUpdate,
                (SimSystems::ApplyCommands, SimSystems::WorldDynamics)
                    .chain()
                    .in_set(EhcPhase::Act)
                    .after(ehc_flight::FlightSystems::Guard),
            )
            .configure_sets(FixedPostUpdate, SimSystems::RecordTruth.after(PhysicsSet::Writeback))
            .add_systems(FixedUpdate, drone::publish_vehicle_state.in_set(SimSystems::PublishSensors))
            .add_systems(FixedUpdate, drone::fly_drone.in_set(SimSystems::ApplyCommands))
            .add_systems(FixedUpdate, elephants::move_elephants.in_set(SimSystems::WorldDynamics))
            .add_systems(FixedPostUpdate, ground_truth::record_ground_truth.in_set(SimSystems::RecordTruth));
    }
}

/// Solver iterations per step. The world has few contacts (the drone on its pad, elephants
/// brushing each other), so two iterations instead of rapier's four lose nothing measurable and
/// save about a tenth of a step.
const SOLVER_ITERATIONS: usize = 2;

/// ENU world: gravity along −z; the solver's iteration count.
fn configure_rapier(
    mut configs: Query<&mut RapierConfiguration>,
    mut contexts: Query<&mut bevy_rapier3d::plugin::context::RapierContextSimulation>,
) {
    for mut c in &mut configs {
        c.gravity = Vec3::new(0.0, 0.0, -inner_loop::GRAVITY_M_S2);
    }
    for mut c in &mut contexts {
        c.integration_parameters.num_solver_iterations = SOLVER_ITERATIONS;
    }
}
