//! Assembling the application: the autonomy plugins every backend shares, plus one backend.
use bevy::prelude::*;
use bevy::state::app::StatesPlugin;
use bevy::transform::TransformPlugin;
use ehc_association::AssociationPlugin;
use ehc_core::EhcCorePlugin;
use ehc_detector::{DetectorError, DetectorPlugin};
use ehc_flight::FlightEnvelopePlugin;
use ehc_gps::GpsPlugin;
use ehc_mission::{GroundBasePlugin, HerdMissionPlugin, MissionMode, ScriptedMissionPlugin};
use ehc_pid::VisualServoPlugin;
use ehc_sim::camera::CameraOutput;
use ehc_sim::{SimCameraPlugin, SimPlugin, SimTagsPlugin};
use ehc_tag_radio::{TagKey, TagRadioPlugin};
use ehc_tracker::{FlowTrackerPlugin, SimulatedFlowPlugin};

use crate::config::EhcConfig;
use crate::record::RunRecorderPlugin;

/// The autonomy stack, identical on hardware and in simulation: everything between `Sense` and
/// `Act`. Backends are added beside it.
pub struct EhcAutonomyPlugins<'a>(pub &'a EhcConfig);

/// The detector `cfg` asks for (`[detector] backend`), with its files found from the project
/// root: an error names the missing or wrong model, labels or runtime library.
pub fn detector_plugin(cfg: &EhcConfig) -> Result<DetectorPlugin, DetectorError> {
    DetectorPlugin::from_config(crate::detect::resolved(&cfg.detector))
}

/// Says why the app has no detector (it runs on without one; tracks then come from flow alone).
#[derive(Resource, Debug, Clone)]
pub struct DetectorUnavailable(pub String);

/// What the optical flow runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlowInput {
    /// Camera pixels: the OpenCV tracker (hardware, and the simulator's rendering camera).
    Pixels,
    /// The simulated camera's truth alone: the tracker's simulated counterpart.
    Truth,
}

impl FlowInput {
    /// What a simulated run's camera (`[sim.camera] output`) gives the flow.
    pub fn of_sim_camera(cfg: &EhcConfig) -> Self {
        match cfg.sim.camera.output {
            CameraOutput::Truth => Self::Truth,
            CameraOutput::Pixels => Self::Pixels,
        }
    }
}

fn add_flow(app: &mut App, cfg: &EhcConfig, flow: FlowInput) {
    match flow {
        FlowInput::Truth => app.add_plugins(SimulatedFlowPlugin(cfg.tracker.simulated.clone())),
        FlowInput::Pixels => app.add_plugins(FlowTrackerPlugin { config: cfg.tracker.clone() }),
    };
}

impl EhcAutonomyPlugins<'_> {
    /// Add the autonomy plugins to `app` for a simulated run (the flow follows `[sim.camera]
    /// output`). A detector that cannot be made is logged and left out ([`DetectorUnavailable`]
    /// says why; `run_scenario` and `ehc run` refuse such a run).
    pub fn add_to(&self, app: &mut App) {
        self.add_with(app, FlowInput::of_sim_camera(self.0));
    }

    /// Add the autonomy plugins to `app` with the flow on `flow`.
    pub fn add_with(&self, app: &mut App, flow: FlowInput) {
        let cfg = self.0;
        match detector_plugin(cfg) {
            Ok(detector) => {
                app.add_plugins(detector);
            }
            Err(e) => {
                log::error!(target: "ehc", "no detector: {e}");
                app.insert_resource(DetectorUnavailable(e.to_string()));
            }
        }
        add_flow(app, cfg, flow);
        app.add_plugins(TagRadioPlugin::new(cfg.tag_radio.clone()))
            .add_plugins(GpsPlugin::new(cfg.gps.clone()))
            .add_plugins(AssociationPlugin::new(cfg.association.clone()))
            .add_plugins(GroundBasePlugin(cfg.ground_base.clone()))
            .add_plugins(FlightEnvelopePlugin(cfg.flight.clone()))
            .add_plugins(VisualServoPlugin(cfg.servo.clone()));
        match cfg.mission.mode {
            MissionMode::Herd => app.add_plugins(HerdMissionPlugin {
                mission: cfg.mission.clone(),
                herds: cfg.ground_base.herds.clone(),
            }),
            MissionMode::Waypoints => app.add_plugins(ScriptedMissionPlugin(cfg.mission.clone())),
        };
    }
}

/// A headless app running `cfg`'s autonomy against the simulated world, recording the run.
pub fn sim_app(cfg: &EhcConfig) -> App {
    let mut app = headless_base(cfg);
    EhcAutonomyPlugins(cfg).add_to(&mut app);
    add_sim_backend(&mut app, cfg);
    app
}

/// The simulated world and the flight envelope with no mission: whoever uses it writes
/// `VelocityCommand`s (tests, or another project's controller).
pub fn sim_world_app(cfg: &EhcConfig) -> App {
    let mut app = headless_base(cfg);
    app.add_plugins(FlightEnvelopePlugin(cfg.flight.clone()));
    add_sim_backend(&mut app, cfg);
    app
}

fn headless_base(cfg: &EhcConfig) -> App {
    let mut app = App::new();
    // A simulated run is synchronous (nothing is spawned on task pools), so it skips the
    // TaskPoolPlugin, whose per-update tick of the pools costs about 7% of a simulation step;
    // the pools still exist for whatever asks for them.
    app.add_plugins((
        MinimalPlugins.build().disable::<bevy::app::TaskPoolPlugin>(),
        StatesPlugin,
        TransformPlugin,
    ))
    .add_plugins(EhcCorePlugin { config: cfg.core.clone() });
    bevy::tasks::ComputeTaskPool::get_or_init(bevy::tasks::TaskPool::default);
    bevy::tasks::AsyncComputeTaskPool::get_or_init(bevy::tasks::TaskPool::default);
    bevy::tasks::IoTaskPool::get_or_init(bevy::tasks::TaskPool::default);
    app
}

fn add_sim_backend(app: &mut App, cfg: &EhcConfig) {
    // The collars are provisioned with the keys the ground base knows (`Validate` has checked
    // that they parse).
    let keys = cfg
        .tag_radio
        .keys
        .iter()
        .filter_map(|k| TagKey::from_hex(&k.key_hex).ok().map(|key| (k.tag_id, key)))
        .collect();
    app.add_plugins(SimPlugin { sim: cfg.sim.clone(), world: cfg.world.clone() })
        .add_plugins(SimTagsPlugin {
            tags: cfg.sim.tags.clone(),
            radio: cfg.sim.radio.clone(),
            api_mode: cfg.tag_radio.api_mode,
            keys,
            start_unix_s: cfg.sim.start_unix_s,
            faults: cfg.sim.faults.clone(),
        })
        .add_plugins(RunRecorderPlugin);
    // The camera: only when asked for (`[sim.camera] enabled`; rendering costs ms per frame).
    if cfg.sim.camera.enabled {
        app.add_plugins(SimCameraPlugin { camera: cfg.sim.camera.clone() });
    }
    app.finish();
    app.cleanup();
}
