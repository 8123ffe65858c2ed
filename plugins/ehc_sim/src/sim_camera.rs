//! The simulated camera as a backend: renders what the gimbal camera under the rapier drone sees
//! and publishes it as `CameraFrame` in `Sense`, exactly as a real camera driver would, with the
//! frame's ground truth in [`LatestCameraTruth`] and the `CameraTruth` message. With
//! `output = "truth"` it publishes the truth alone ([`crate::camera_truth`]), without rendering.
//!
//! It inserts the camera's `CameraGeometry` for the autonomy, follows `CameraCommand` (on until
//! told otherwise; off: nothing is published) and `GimbalCommand` (the gimbal slews toward the
//! pitch asked at [`GIMBAL_SLEW_DEG_S`], within [`GIMBAL_PITCH_RANGE_DEG`]; the geometry follows),
//! and publishes nothing inside a `camera` fault window (`[[sim.faults]]`).
use std::sync::Arc;

use bevy::prelude::*;
use bevy_rapier3d::prelude::Velocity;
use ehc_core::prelude::*;

use crate::camera::{CameraConfig, CameraOutput, CameraPose, Lighting, PinholeCamera};
use crate::config::FaultKind;
use crate::drone::SimDrone;
use crate::elephants::Elephant;
use crate::render::{ElephantPose, GaitTracker, GtBox, Scene, SceneRenderer};
use crate::{SimConfigRes, SimSystems};

/// The gimbal's pitch rate, degrees per second: half the DJI Zenmuse H20's 120°/s maximum
/// controllable speed (H20 specifications), for smooth footage.
pub const GIMBAL_SLEW_DEG_S: f32 = 60.0;

/// Pitches the gimbal can take, degrees (the H20 tilts −120° to +30°; below the nadir and above
/// the horizon are of no use here).
pub const GIMBAL_PITCH_RANGE_DEG: [f32; 2] = [-90.0, 0.0];

/// Adds the simulated camera. Needs [`crate::SimPlugin`] first; costs a render per frame, so
/// `ehc sim` adds it only when `[sim.camera] enabled = true`.
pub struct SimCameraPlugin {
    /// `[sim.camera]`.
    pub camera: CameraConfig,
}

/// The ground truth of the latest published frame.
#[derive(Resource, Debug, Clone, Default)]
pub struct LatestCameraTruth {
    /// Frame id of the latest frame.
    pub frame_id: u64,
    /// Its stamp, seconds.
    pub stamp_s: f64,
    /// Where the camera was.
    pub pose: Option<CameraPose>,
    /// Every visible elephant's box.
    pub boxes: Vec<GtBox>,
}

/// The camera's renderer and state.
#[derive(Resource)]
pub struct SimCamera {
    /// The renderer (`None` when the camera publishes truth alone).
    renderer: Option<SceneRenderer>,
    pinhole: PinholeCamera,
    /// Whether the autonomy wants the camera on (`CameraCommand`).
    pub powered: bool,
    config: CameraConfig,
    gait: GaitTracker,
    steps_per_frame: u64,
    next_frame_id: u64,
    last_stamp_s: Option<f64>,
    /// The pitch the autonomy asked for (`GimbalCommand`), degrees.
    pitch_goal_deg: Option<f32>,
}

impl Plugin for SimCameraPlugin {
    fn build(&self, app: &mut App) {
        let world = app
            .world()
            .get_resource::<WorldConfig>()
            .cloned()
            .expect("ehc_sim::SimCameraPlugin needs SimPlugin added first");
        let sim = app.world().resource::<SimConfigRes>().0.clone();
        let seed = app.world().resource::<SeededRng>().seed();
        let step_hz = app.world().resource::<Time<Fixed>>().timestep().as_secs_f64().recip();
        // Validate has checked the rate is positive; a rate that does not divide the step rate
        // is rounded to the nearest whole number of steps per frame.
        let steps_per_frame = (step_hz / self.camera.frame_rate_hz).round().max(1.0) as u64;
        let renderer = (self.camera.output == CameraOutput::Pixels)
            .then(|| SceneRenderer::new(&self.camera, &world, sim.elephants.half_extents_m, seed));
        app.insert_resource(self.camera.geometry())
            .insert_resource(SimCamera {
                renderer,
                pinhole: PinholeCamera::from_config(&self.camera),
                powered: true,
                config: self.camera.clone(),
                gait: GaitTracker::default(),
                steps_per_frame,
                next_frame_id: 0,
                last_stamp_s: None,
                pitch_goal_deg: None,
            })
            .init_resource::<LatestCameraTruth>()
            .add_systems(FixedUpdate, publish_camera_frame.in_set(SimSystems::PublishSensors));
    }
}

/// `Sense`: render and publish a frame every `steps_per_frame` steps.
#[allow(clippy::too_many_arguments)]
fn publish_camera_frame(
    mut camera: ResMut<SimCamera>,
    mut truth: ResMut<LatestCameraTruth>,
    drones: Query<&Transform, With<SimDrone>>,
    elephants: Query<(&Elephant, &Transform, &Velocity)>,
    sim: Res<SimConfigRes>,
    world: Res<WorldConfig>,
    step: Res<ControlStep>,
    mut out: MessageWriter<CameraFrame>,
    mut truth_out: MessageWriter<ehc_core::messages::CameraTruth>,
    mut power: MessageReader<CameraCommand>,
    mut gimbal: MessageReader<GimbalCommand>,
    mut geometry: ResMut<CameraGeometry>,
) {
    if let Some(c) = power.read().last() {
        camera.powered = c.on;
    }
    if let Some(g) = gimbal.read().last().filter(|g| g.pitch_deg.is_finite()) {
        camera.pitch_goal_deg = Some(g.pitch_deg.clamp(GIMBAL_PITCH_RANGE_DEG[0], GIMBAL_PITCH_RANGE_DEG[1]));
    }
    if let Some(goal) = camera.pitch_goal_deg {
        let now = camera.config.gimbal_pitch_deg;
        let most = GIMBAL_SLEW_DEG_S * step.dt_s as f32;
        let pitch = now + (goal - now).clamp(-most, most);
        if pitch != now {
            camera.config.gimbal_pitch_deg = pitch;
            geometry.gimbal_pitch_deg = pitch;
        }
    }
    let failed = sim.0.faults.active(FaultKind::Camera, step.elapsed_s()).is_some();
    if !step.index.is_multiple_of(camera.steps_per_frame) || !camera.powered || failed {
        return;
    }
    let Ok(drone) = drones.single() else { return };
    let stamp_s = step.elapsed_s();
    let camera = &mut *camera;
    let dt = camera.last_stamp_s.map_or(0.0, |last| (stamp_s - last) as f32);
    camera.last_stamp_s = Some(stamp_s);
    let stride = camera.config.elephant_stride_m;
    let poses: Vec<ElephantPose> = elephants
        .iter()
        .map(|(e, t, v)| {
            let speed = v.linear.truncate().length();
            let fwd = t.rotation * Vec3::X;
            ElephantPose {
                id: e.id,
                position_m: t.translation,
                yaw_rad: fwd.y.atan2(fwd.x),
                gait_phase_rad: camera.gait.advance(e.id, speed, dt, stride),
                speed_m_s: speed,
            }
        })
        .collect();
    let pose = CameraPose::on_drone(&camera.config, drone.translation, drone.rotation);
    let unix_s = sim.0.start_unix_s as f64 + stamp_s;
    let lighting = Lighting::at(unix_s, world.base.lat_deg, world.base.lon_deg);
    let frame_id = camera.next_frame_id;
    camera.next_frame_id += 1;
    let (width, height) = (camera.pinhole.width, camera.pinhole.height);
    let boxes = match camera.renderer.as_mut() {
        Some(renderer) => {
            let frame =
                renderer.render(&pose, &Scene { elephants: &poses, lighting, markers: &[] }, frame_id);
            out.write(CameraFrame { frame_id, stamp_s, width, height, rgb: Arc::from(frame.rgb) });
            frame.gt
        }
        None => crate::camera_truth::project_truth(
            &camera.pinhole,
            &pose,
            &poses,
            Vec3::from_array(sim.0.elephants.half_extents_m),
        ),
    };
    // The same truth as a message, for simulated sensors (the simulated detector) downstream.
    truth_out.write(ehc_core::messages::CameraTruth {
        frame_id,
        stamp_s,
        width,
        height,
        objects: boxes.iter().map(truth_object).collect(),
        camera: Some(ehc_core::messages::TruthCamera {
            position_m: pose.position_m,
            rotation: pose.rotation,
            focal_px: camera.pinhole.focal_px,
        }),
    });
    *truth = LatestCameraTruth { frame_id, stamp_s, pose: Some(pose), boxes };
}

/// A rendered box as the cross-plugin truth: COCO class 21 (elephant), the box's pixel extent.
fn truth_object(b: &GtBox) -> ehc_core::messages::TruthObject {
    ehc_core::messages::TruthObject {
        id: u64::from(b.id),
        class_id: 21,
        bbox: PixelBox {
            x_min: b.x as f32,
            y_min: b.y as f32,
            x_max: (b.x + b.w) as f32,
            y_max: (b.y + b.h) as f32,
        },
        visible_fraction: b.visibility(),
    }
}
