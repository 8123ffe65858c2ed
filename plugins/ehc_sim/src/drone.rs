//! The simulated hexacopter: a rapier rigid body flown by [`InnerLoop`], with battery and wind.
//!
//! `Act`: drains `VelocityCommand` and `SoundCommand`, runs the inner loop, sets thrust, drag and
//! attitude rate on the body; writes the autopilot's `FlightControllerEvent`s (with the same
//! `MissionEvent` for the log, as the MAVLink backend does) when an injected fault makes it
//! refuse to arm or leave the companion mode. `Sense`: publishes `VehicleState` as a flight
//! controller would.
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use ehc_core::prelude::*;
use ehc_core::world::WorldConfig;

use crate::battery::Battery;
use crate::config::FaultKind;
use crate::inner_loop::{GRAVITY_M_S2, InnerLoop, enu_yaw};
use crate::wind::Wind;
use crate::world::{SimConfigRes, groups};

/// The simulated drone's flight-controller state.
#[derive(Component, Debug, Clone)]
pub struct SimDrone {
    /// The velocity-setpoint inner loop.
    pub inner_loop: InnerLoop,
    /// The pack.
    pub battery: Battery,
    /// The setpoint being flown.
    pub command: VelocityCommand,
    /// Seconds since the last setpoint arrived.
    pub command_age_s: f32,
    /// Motors armed.
    pub armed: bool,
    /// On the ground.
    pub landed: bool,
    /// Seconds spent landed with no climb asked (disarms after [`DISARM_AFTER_S`]).
    pub landed_idle_s: f32,
    /// Thrust this step, N.
    pub thrust_n: f32,
    /// Bee-sound emitter on.
    pub bee_sound_on: bool,
    /// Ground distance flown, metres.
    pub distance_flown_m: f32,
    /// The autopilot's own failsafe, once it has taken over (e.g. `link_loss_land`).
    pub failsafe: Option<&'static str>,
    /// When the autopilot last refused to arm (`[[sim.faults]]` `arming_refused`), seconds.
    pub arming_refused_at_s: Option<f64>,
    /// The autopilot has left the companion mode (`[[sim.faults]]` `mode_switch`).
    pub mode_lost: bool,
    /// Since when the autopilot flies its own takeoff (ArduPilot profile), seconds.
    pub own_takeoff_since: Option<f64>,
    /// A `battery_sag` window's charge has been taken from the pack.
    pub sag_applied: bool,
    /// A motor is out (`motor_failure`): reported once per window.
    pub motor_out: bool,
}

/// A refused arming is reported again after this long while a climb is still asked, seconds
/// (the MAVLink backend's `arm_retry_after_s` default).
pub const ARMING_RETRY_S: f64 = 5.0;

/// Descent speed of the autopilot's land-in-place failsafe, m/s (PX4 MPC_LAND_SPEED default 0.7;
/// a hexacopter of this size lands at 1).
const FAILSAFE_LAND_SPEED_M_S: f32 = 1.0;

/// Share of the capacity a `battery_sag` fault takes without its own `charge`.
const DEFAULT_SAG_CHARGE: f32 = 0.3;

/// The wind a `wind_burst` fault adds without its own `wind_m_s`, ENU m/s (a squall from the west).
const DEFAULT_WIND_BURST_M_S: [f32; 3] = [8.0, 0.0, 0.0];

/// With a motor out the autopilot keeps flying if five still give this thrust-to-weight (hover
/// needs a margin of control authority above 1); otherwise it lands where it is.
const MOTOR_OUT_HOLD_THRUST_TO_WEIGHT: f32 = 1.4;

/// The simulated wind field.
#[derive(Resource, Debug, Clone)]
pub struct SimWind(pub Wind);

/// A landed drone with no climb command disarms after this long, seconds (PX4's COM_DISARM_LAND
/// default is 2 s), unless `[sim.drone] autopilot` names another's rule.
pub const DISARM_AFTER_S: f32 = 2.0;

/// Height of the body's centre above the ground under which it counts as landed, beyond its half
/// height, metres.
const LANDED_MARGIN_M: f32 = 0.05;

/// Startup: spawn the drone on its home pad, nose north.
pub fn spawn_drone(mut commands: Commands, sim: Res<SimConfigRes>, world: Res<WorldConfig>) {
    let c = &sim.0.drone;
    let [hx, hy, hz] = c.half_extents_m;
    let hover_thrust_n = c.mass_kg * GRAVITY_M_S2;
    let start = Vec3::new(world.home_m[0], world.home_m[1], hz + c.start_height_m);
    commands.spawn((
        SimDrone {
            inner_loop: InnerLoop::new(c.clone()),
            battery: Battery::new(sim.0.battery.clone(), hover_thrust_n),
            command: VelocityCommand::HOLD,
            command_age_s: f32::INFINITY,
            armed: false,
            landed: true,
            landed_idle_s: 0.0,
            thrust_n: 0.0,
            bee_sound_on: false,
            distance_flown_m: 0.0,
            failsafe: None,
            arming_refused_at_s: None,
            mode_lost: false,
            own_takeoff_since: None,
            sag_applied: false,
            motor_out: false,
        },
        RigidBody::Dynamic,
        Collider::cuboid(hx, hy, hz),
        CollisionGroups::new(groups::DRONE, Group::ALL),
        ColliderMassProperties::MassProperties(MassProperties {
            local_center_of_mass: Vec3::ZERO,
            mass: c.mass_kg,
            principal_inertia_local_frame: Quat::IDENTITY,
            principal_inertia: Vec3::from_array(c.inertia_kg_m2),
        }),
        Friction::coefficient(0.8),
        Velocity::zero(),
        ExternalForce::default(),
        Sleeping::disabled(),
        Transform::from_translation(start).with_rotation(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)),
    ));
}

/// `Act`: fly the latest setpoint.
#[allow(clippy::type_complexity)]
pub fn fly_drone(
    mut commands_in: MessageReader<VelocityCommand>,
    mut sound_in: MessageReader<SoundCommand>,
    mut drones: Query<(&mut SimDrone, &Transform, &mut Velocity, &mut ExternalForce)>,
    mut wind: ResMut<SimWind>,
    sim: Res<SimConfigRes>,
    step: Res<ControlStep>,
    mut fc_events: MessageWriter<FlightControllerEvent>,
    mut mission_events: MessageWriter<MissionEvent>,
) {
    let dt = step.dt_s as f32;
    let now = step.elapsed_s();
    let mut report = |kind: FlightControllerEventKind, reason: String| {
        mission_events.write(MissionEvent { stamp_s: now, kind: kind.name().into(), reason: reason.clone() });
        fc_events.write(FlightControllerEvent { stamp_s: now, kind, reason });
    };
    wind.0.step(dt);
    let latest = commands_in.read().last().copied();
    let sound = sound_in.read().last().copied();
    let Ok((mut drone, transform, mut velocity, mut force)) = drones.single_mut() else {
        return;
    };
    let drone = &mut *drone;
    // A broken companion link: nothing the autonomy says arrives.
    let faults = &sim.0.faults;
    let link_lost = faults.active(FaultKind::FcLink, now).is_some();
    // A failed cell: the charge it held is gone.
    if let Some(w) = faults.started(FaultKind::BatterySag, now)
        && !drone.sag_applied
    {
        drone.sag_applied = true;
        drone.battery.lose_charge(w.charge.unwrap_or(DEFAULT_SAG_CHARGE));
    }
    // A motor out: five give 5/6 of the thrust; the autopilot lands unless that still lifts the
    // drone with a margin.
    let mut motor_note = None;
    let motor_out = faults.active(FaultKind::MotorFailure, now).is_some();
    if motor_out != drone.motor_out {
        drone.motor_out = motor_out;
        if motor_out {
            let five = sim.0.drone.max_thrust_to_weight * 5.0 / 6.0;
            if five < MOTOR_OUT_HOLD_THRUST_TO_WEIGHT {
                drone.failsafe.get_or_insert("motor_failure_land");
            }
            motor_note =
                Some(format!("simulated autopilot: a motor stopped; thrust-to-weight {five:.2} on five"));
        }
    }
    let motor_land = drone.failsafe == Some("motor_failure_land");
    // A pilot's mode switch: the autopilot stops listening to the companion.
    if faults.started(FaultKind::ModeSwitch, now).is_some() && !drone.mode_lost {
        drone.mode_lost = true;
        drone.failsafe.get_or_insert("mode_lost_land");
        report(
            FlightControllerEventKind::ModeLost,
            "simulated autopilot: switched out of the companion mode (pilot)".into(),
        );
    }
    let ignored = link_lost || drone.mode_lost || motor_land;
    let (latest, sound) = if ignored { (None, None) } else { (latest, sound) };
    if let Some(s) = sound {
        drone.bee_sound_on = s.on;
    }
    match latest {
        Some(cmd) if cmd.is_finite() => {
            drone.command = cmd;
            drone.command_age_s = 0.0;
        }
        _ => drone.command_age_s += dt,
    }
    // Lost setpoint stream: hold (PX4 offboard-loss behaviour, COM_OBL_RC_ACT "hold").
    if drone.command_age_s > sim.0.drone.command_timeout_s {
        drone.command = VelocityCommand::HOLD;
    }
    // Still nothing after the link-loss delay: the autopilot lands where it is.
    let land_now = motor_land && (drone.armed || !drone.landed);
    if land_now
        || (ignored
            && drone.command_age_s > sim.0.drone.link_loss_land_after_s
            && (drone.armed || !drone.landed))
    {
        drone.failsafe.get_or_insert("link_loss_land");
        drone.command = VelocityCommand { up_m_s: -FAILSAFE_LAND_SPEED_M_S, ..VelocityCommand::HOLD };
    }

    let height = transform.translation.z - sim.0.drone.half_extents_m[2];
    drone.landed = height < LANDED_MARGIN_M && velocity.linear.length() < 0.3;
    let rules = *drone.inner_loop.dynamics();
    // The autopilot's own takeoff (ArduPilot): the setpoints wait until it is done.
    let mut spooling = false;
    if let (Some(since), Some((rate, spool))) = (drone.own_takeoff_since, rules.own_takeoff) {
        if !drone.armed || height >= sim.0.drone.takeoff_altitude_m {
            drone.own_takeoff_since = None;
        } else {
            // Braking at the vertical acceleration limit to stop at the height.
            let brake = rules.max_target_accel_m_s2.map_or(f32::INFINITY, |(_, vertical)| {
                (2.0 * vertical * (sim.0.drone.takeoff_altitude_m - height).max(0.0)).sqrt()
            });
            drone.command = VelocityCommand { up_m_s: rate.min(brake).max(0.2), ..VelocityCommand::HOLD };
            spooling = now - since < f64::from(spool);
        }
    }
    let wants_climb = drone.command.up_m_s > 0.1;
    if drone.landed && !wants_climb {
        drone.landed_idle_s += dt;
        if drone.landed_idle_s > rules.disarm_after_s {
            drone.armed = false;
        }
    } else {
        drone.landed_idle_s = 0.0;
    }
    let refuses = faults.active(FaultKind::ArmingRefused, now).is_some();
    if wants_climb && drone.landed && !drone.armed && refuses {
        if drone.arming_refused_at_s.is_none_or(|at| now - at >= ARMING_RETRY_S) {
            drone.arming_refused_at_s = Some(now);
            report(
                FlightControllerEventKind::ArmingFailed,
                "simulated autopilot: arming denied by a preflight check".into(),
            );
        }
    } else if wants_climb && drone.landed && !drone.battery.is_empty() {
        if !drone.armed && rules.own_takeoff.is_some() {
            drone.own_takeoff_since = Some(now);
            drone.command =
                VelocityCommand { up_m_s: rules.own_takeoff.map_or(0.0, |t| t.0), ..VelocityCommand::HOLD };
            spooling = true;
        }
        drone.armed = true;
    }

    let burst = faults
        .active(FaultKind::WindBurst, now)
        .map_or(Vec3::ZERO, |w| Vec3::from_array(w.wind_m_s.unwrap_or(DEFAULT_WIND_BURST_M_S)));
    let air_velocity = velocity.linear - wind.0.velocity() - burst;
    let drag = -air_velocity * air_velocity.length() * drone.inner_loop.drag_coefficient();
    let motors_on = drone.armed && !drone.battery.is_empty() && (wants_climb || !drone.landed) && !spooling;
    if motors_on {
        let act = drone.inner_loop.step(&drone.command, velocity.linear, transform.rotation, dt);
        let most = drone.inner_loop.max_thrust_n() * if motor_out { 5.0 / 6.0 } else { 1.0 };
        drone.thrust_n = act.thrust_n.min(most);
        velocity.angular = act.angular_velocity;
    } else {
        drone.inner_loop.reset();
        drone.thrust_n = 0.0;
        if drone.landed {
            velocity.angular = Vec3::ZERO;
        }
    }
    force.force = transform.rotation * Vec3::Z * drone.thrust_n + drag;
    force.torque = Vec3::ZERO;
    let armed = drone.armed;
    let thrust = drone.thrust_n;
    drone.battery.step(thrust, armed, step.dt_s);
    let ground_speed = Vec2::new(velocity.linear.x, velocity.linear.y).length();
    drone.distance_flown_m += ground_speed * dt;
    if let Some(reason) = motor_note {
        mission_events.write(MissionEvent { stamp_s: now, kind: "sim_motor_failure".into(), reason });
    }
}

/// `Sense`: publish the drone's state as its flight controller reports it.
pub fn publish_vehicle_state(
    drones: Query<(&SimDrone, &Transform, &Velocity)>,
    step: Res<ControlStep>,
    sim: Res<SimConfigRes>,
    mut out: MessageWriter<VehicleState>,
) {
    if sim.0.faults.active(FaultKind::FcLink, step.elapsed_s()).is_some() {
        return;
    }
    for (drone, transform, velocity) in &drones {
        let yaw = enu_yaw(transform.rotation);
        out.write(VehicleState {
            stamp_s: step.elapsed_s(),
            position_m: transform.translation,
            velocity_m_s: velocity.linear,
            attitude: transform.rotation,
            heading_rad: (std::f32::consts::FRAC_PI_2 - yaw).rem_euclid(std::f32::consts::TAU),
            battery: drone.battery.state(),
            armed: drone.armed,
            landed: drone.landed,
        });
    }
}
