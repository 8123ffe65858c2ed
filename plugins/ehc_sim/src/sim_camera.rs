//! The simulated camera as a backend: renders what the gimbal camera under the rapier drone sees
//! and publishes it as `CameraFrame` in `Sense`, exactly as a real camera driver would, with the
//! frame's ground truth in [`LatestCameraTruth`].
use std::sync::Arc;

use bevy::prelude::*;
use bevy_rapier3d::prelude::Velocity;
use ehc_core::prelude::*;

use crate::camera::{CameraConfig, CameraPose, Lighting};
use crate::drone::SimDrone;
use crate::elephants::Elephant;
use crate::render::{ElephantPose, GaitTracker, GtBox, Scene, SceneRenderer};
use crate::{SimConfigRes, SimSystems};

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
    renderer: SceneRenderer,
    config: CameraConfig,
    gait: GaitTracker,
    steps_per_frame: u64,
    next_frame_id: u64,
    last_stamp_s: Option<f64>,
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
        app.insert_resource(SimCamera {
            renderer: SceneRenderer::new(&self.camera, &world, sim.elephants.half_extents_m, seed),
            config: self.camera.clone(),
            gait: GaitTracker::default(),
            steps_per_frame,
            next_frame_id: 0,
            last_stamp_s: None,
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
) {
    if !step.index.is_multiple_of(camera.steps_per_frame) {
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
    let frame = camera.renderer.render(
        &pose,
        &Scene { elephants: &poses, lighting, markers: &[] },
        camera.next_frame_id,
    );
    // The same truth as a message, for simulated sensors (the simulated detector) downstream.
    truth_out.write(ehc_core::messages::CameraTruth {
        frame_id: camera.next_frame_id,
        stamp_s,
        width: frame.width,
        height: frame.height,
        objects: frame.gt.iter().map(truth_object).collect(),
    });
    *truth = LatestCameraTruth { frame_id: camera.next_frame_id, stamp_s, pose: Some(pose), boxes: frame.gt };
    out.write(CameraFrame {
        frame_id: camera.next_frame_id,
        stamp_s,
        width: frame.width,
        height: frame.height,
        rgb: Arc::from(frame.rgb),
    });
    camera.next_frame_id += 1;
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
