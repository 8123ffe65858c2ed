//! The whole configuration of a run: every plugin's section, loaded from `configs/default.toml`
//! overlaid by a scenario file (see `ehc_core::config` for the rules and error messages).
use std::path::{Path, PathBuf};

use ehc_association::AssociationConfig;
use ehc_core::config::{ConfigError, Validate, Validator, load_layered};
use ehc_core::{CoreConfig, world::WorldConfig};
use ehc_detector::DetectorConfig;
use ehc_flight::FlightEnvelope;
use ehc_gps::GpsConfig;
use ehc_mavlink::MavlinkConfig;
use ehc_mission::{GroundBaseConfig, MissionConfig};
use ehc_pid::ServoConfig;
use ehc_sim::SimConfig;
use ehc_tag_radio::TagRadioConfig;
use ehc_tracker::FlowConfig;
use serde::Deserialize;

/// `[scenario]`: what this run is.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioInfo {
    /// Short name, used in the report.
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// Simulated duration limit, seconds.
    pub duration_s: f64,
    /// End the run once the mission is complete and the drone has disarmed on the ground.
    pub stop_when_landed: bool,
}

/// `[output]`: what a run writes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Rows per simulated second in `trajectories.csv` (the step rate at most).
    pub trajectory_rate_hz: f64,
    /// Side of the square map plot, pixels.
    pub map_size_px: u32,
}

/// Every section of a run's configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EhcConfig {
    /// `[scenario]`.
    pub scenario: ScenarioInfo,
    /// `[core]`.
    pub core: CoreConfig,
    /// `[world]`.
    pub world: WorldConfig,
    /// `[tag_radio]`.
    pub tag_radio: TagRadioConfig,
    /// `[gps]`.
    pub gps: GpsConfig,
    /// `[ground_base]`.
    pub ground_base: GroundBaseConfig,
    /// `[detector]`.
    pub detector: DetectorConfig,
    /// `[tracker]`.
    pub tracker: FlowConfig,
    /// `[association]`.
    pub association: AssociationConfig,
    /// `[flight]`.
    pub flight: FlightEnvelope,
    /// `[mavlink]`: the hardware flight controller (unused by `ehc sim`).
    pub mavlink: MavlinkConfig,
    /// `[mission]`.
    pub mission: MissionConfig,
    /// `[servo]`.
    pub servo: ServoConfig,
    /// `[sim]`.
    pub sim: SimConfig,
    /// `[output]`.
    pub output: OutputConfig,
    /// `[campaign]`: the ranges `ehc campaign` draws runs from.
    pub campaign: crate::campaign::CampaignConfig,
    /// `[camera]`: the hardware camera (`ehc run`; `ehc sim` uses `[sim.camera]`).
    pub camera: ehc_camera::CameraConfig,
    /// `[sound]`: the hardware bee-sound player (`ehc run`).
    pub sound: crate::hardware::sound::SoundConfig,
}

impl Validate for ScenarioInfo {
    fn validate(&self, v: &mut Validator) {
        v.range("duration_s", self.duration_s, 1.0, 7.0 * 86_400.0);
        if self.name.trim().is_empty() {
            v.fail("name", "must not be empty");
        }
    }
}

impl Validate for OutputConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("trajectory_rate_hz", self.trajectory_rate_hz, 0.01, 1000.0);
        v.range("map_size_px", self.map_size_px.into(), 200.0, 4000.0);
    }
}

impl Validate for EhcConfig {
    fn validate(&self, v: &mut Validator) {
        v.section("scenario", &self.scenario);
        v.section("core", &self.core);
        v.section("world", &self.world);
        v.section("tag_radio", &self.tag_radio);
        v.section("gps", &self.gps);
        v.section("ground_base", &self.ground_base);
        v.section("detector", &self.detector);
        v.section("tracker", &self.tracker);
        v.section("association", &self.association);
        v.section("flight", &self.flight);
        v.section("mavlink", &self.mavlink);
        v.section("mission", &self.mission);
        v.section("servo", &self.servo);
        v.section("sim", &self.sim);
        v.section("output", &self.output);
        v.section("campaign", &self.campaign);
        v.section("camera", &self.camera);
        v.section("sound", &self.sound);
        if self.sim.camera.output == ehc_sim::camera::CameraOutput::Truth
            && self.detector.backend != ehc_detector::config::DetectorBackend::Simulated
        {
            v.fail(
                "sim.camera.output",
                "\"truth\" publishes no pixels: it needs detector.backend = \"simulated\"",
            );
        }
        // Collars that no key opens: every packet would be rejected, no dispatch ever made.
        if self.sim.tags.collared != ehc_sim::tag_device::Collared::None && self.tag_radio.keys.is_empty() {
            v.fail(
                "tag_radio.keys",
                "no keys, but the simulated elephants wear collars (sim.tags.collared): the ground base could authenticate none of them",
            );
        }
        // The camera exposes on control steps: its period must be a whole number of them.
        let steps = self.core.step_hz / self.sim.camera.frame_rate_hz;
        if !(steps >= 1.0 - 1e-9 && (steps - steps.round()).abs() < 1e-6) {
            v.fail(
                "sim.camera.frame_rate_hz",
                format!(
                    "{} Hz is not core.step_hz ({} Hz) divided by a whole number",
                    self.sim.camera.frame_rate_hz, self.core.step_hz
                ),
            );
        }
    }
}

/// Where the project's files are: the working directory if it holds `configs/`, else the source
/// tree this binary was built from.
pub fn project_root() -> PathBuf {
    if Path::new("configs/default.toml").exists() {
        PathBuf::from(".")
    } else {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }
}

/// `configs/default.toml` under [`project_root`].
pub fn default_config_path() -> PathBuf {
    project_root().join("configs/default.toml")
}

/// `configs/cost.toml` under [`project_root`].
pub fn default_cost_path() -> PathBuf {
    project_root().join("configs/cost.toml")
}

/// `configs/scenarios/default.toml` under [`project_root`].
pub fn default_scenario_path() -> PathBuf {
    project_root().join("configs/scenarios/default.toml")
}

/// Load `base` overlaid by `scenario`.
pub fn load(base: &Path, scenario: Option<&Path>) -> Result<EhcConfig, ConfigError> {
    load_layered(base, scenario)
}

/// Load the default configuration overlaid by `scenario` (by default the default scenario).
pub fn load_scenario(scenario: Option<&Path>) -> Result<EhcConfig, ConfigError> {
    let default = default_scenario_path();
    load(&default_config_path(), Some(scenario.unwrap_or(&default)))
}
