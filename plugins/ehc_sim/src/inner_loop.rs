//! The flight controller's inner loop as the simulated drone runs it: a body-frame velocity
//! setpoint becomes a thrust magnitude and an attitude.
//!
//! This is the documented "simple inner loop" of the simulated hexacopter:
//! 1. The setpoint (forward, right, up, yaw rate) is limited to the envelope (15 m/s horizontal,
//!    5 m/s climb, 90°/s yaw by default) and turned into an ENU velocity with the current heading.
//! 2. A PI velocity loop gives the wanted acceleration, `a = e/τ_v + k_i∫e + drag/m` (first-order
//!    response with time constant `τ_v`; the integral rejects steady wind), limited by the tilt
//!    limit horizontally and the thrust-to-weight ratio vertically.
//! 3. The wanted thrust vector `m(a + g·ẑ)` sets the wanted body z axis; with the wanted heading
//!    it gives the wanted attitude (the geometric construction of Lee, Leok & McClamroch 2010).
//! 4. Attitude follows the wanted attitude as a first-order system (`τ_att`): the loop outputs the
//!    angular velocity that closes the rotation error in `τ_att`. PX4's rate loop runs near 1 kHz,
//!    far faster than this 30 Hz simulation, so its dynamics are folded into that lag.
//! 5. Thrust gives the wanted *vertical* force at the *actual* tilt (altitude has priority), so a
//!    tilting drone accelerates horizontally only as fast as its attitude allows.
//!
//! With τ_v = 0.8 s and τ_att = 0.15 s the closed velocity loop is overdamped (ζ ≈ 1.15), so a
//! velocity step settles (within 5%) in about 3τ_v ≈ 2.5 s plus the attitude lag; the
//! `drone_dynamics` test checks it settles within 4 s.
use bevy::math::{Mat3, Quat, Vec3};
use ehc_core::messages::VelocityCommand;

use crate::config::{AutopilotDynamics, DroneConfig};

/// The velocity integrator only runs when the error is below this, m/s (see `step`: above the
/// 1.2 m/s that holding against 8 m/s of wind takes).
const INTEGRATE_BELOW_M_S: f32 = 2.0;

/// Time constant with which the velocity integral decays while the error is large, seconds.
const INTEGRAL_BLEED_S: f32 = 2.0;

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f32 = 9.80665;

/// What the inner loop asks of the airframe this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Thrust along the body z axis, N.
    pub thrust_n: f32,
    /// Angular velocity to apply, world frame, rad/s.
    pub angular_velocity: Vec3,
    /// The attitude the loop is steering to.
    pub desired_attitude: Quat,
}

/// The velocity-setpoint inner loop (see the module docs).
#[derive(Debug, Clone)]
pub struct InnerLoop {
    config: DroneConfig,
    dynamics: AutopilotDynamics,
    integral: Vec3,
    yaw_rate_enu: f32,
    /// The velocity target as the autopilot shapes it (its acceleration limit), ENU m/s.
    target: Option<Vec3>,
}

/// ENU yaw (counter-clockwise from east) of the body x axis.
pub fn enu_yaw(attitude: Quat) -> f32 {
    let fwd = attitude * Vec3::X;
    fwd.y.atan2(fwd.x)
}

impl InnerLoop {
    /// A loop for the airframe in `config`.
    pub fn new(config: DroneConfig) -> Self {
        let dynamics = config.autopilot.dynamics();
        Self { config, dynamics, integral: Vec3::ZERO, yaw_rate_enu: 0.0, target: None }
    }

    /// Forget integrator and filter state (on the ground, or when disarmed).
    pub fn reset(&mut self) {
        self.integral = Vec3::ZERO;
        self.yaw_rate_enu = 0.0;
        self.target = None;
    }

    /// The autopilot's rules.
    pub fn dynamics(&self) -> &AutopilotDynamics {
        &self.dynamics
    }

    /// Maximum thrust, N.
    pub fn max_thrust_n(&self) -> f32 {
        self.config.mass_kg * GRAVITY_M_S2 * self.config.max_thrust_to_weight
    }

    /// The quadratic drag coefficient ½ρC_dA, N/(m/s)².
    pub fn drag_coefficient(&self) -> f32 {
        0.5 * self.config.air_density_kg_m3 * self.config.drag_area_m2
    }

    /// The ENU velocity a body-frame command asks for at `yaw`, limited to the envelope.
    pub fn setpoint_enu(&self, cmd: &VelocityCommand, yaw: f32) -> Vec3 {
        let c = &self.config;
        let fwd = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        let left = Vec3::new(-yaw.sin(), yaw.cos(), 0.0);
        let horizontal =
            (fwd * cmd.forward_m_s - left * cmd.right_m_s).clamp_length_max(c.max_horizontal_speed_m_s);
        let climb = self.dynamics.max_climb_m_s.map_or(c.max_climb_m_s, |m| m.min(c.max_climb_m_s));
        let descent = self.dynamics.max_descent_m_s.map_or(c.max_descent_m_s, |m| m.min(c.max_descent_m_s));
        let up = cmd.up_m_s.clamp(-descent, climb);
        horizontal + Vec3::Z * up
    }

    /// One step: `cmd` with the drone at `velocity` (ENU) and `attitude`, over `dt_s`.
    pub fn step(&mut self, cmd: &VelocityCommand, velocity: Vec3, attitude: Quat, dt_s: f32) -> Actuation {
        let c = &self.config;
        let yaw = enu_yaw(attitude);
        let mut wanted = self.setpoint_enu(cmd, yaw);
        // The autopilot's own shaping: the target moves toward the setpoint at its acceleration
        // limits (from the vehicle's velocity when control starts), and the target's horizontal
        // acceleration is fed forward (as ArduPilot's and PX4's position controllers do), so the
        // vehicle follows the shaped target closely.
        let mut feed_forward = Vec3::ZERO;
        if let Some((horizontal, vertical)) = self.dynamics.max_target_accel_m_s2 {
            // (A bounce off the ground is not a climb to keep.)
            let from = self.target.unwrap_or(Vec3::new(velocity.x, velocity.y, velocity.z.min(0.0)));
            let step = wanted - from;
            let h = Vec3::new(step.x, step.y, 0.0).clamp_length_max(horizontal * dt_s);
            // Vertically only a climb is shaped: a descent onto the ground must not be held off
            // it by a target still braking (the landing detector needs the vehicle down).
            let dz = if step.z > 0.0 { step.z.min(vertical * dt_s) } else { step.z };
            wanted = from + h + Vec3::Z * dz;
            feed_forward = h / dt_s.max(1e-3);
        }
        self.target = Some(wanted);
        let error = wanted - velocity;

        // PI velocity loop with drag feed-forward (ground velocity: calm-air assumption).
        let tilt_max = c.max_tilt_deg.to_radians();
        let a_horizontal_max = GRAVITY_M_S2 * tilt_max.tan();
        let integral_limit = a_horizontal_max / c.velocity_integral_gain.max(1e-3) * 0.5;
        // Conditional integration (anti-windup): only near the setpoint, so a velocity step does
        // not wind the integrator up and overshoot; far from it the P term dominates anyway, and
        // the integral bleeds off (time constant INTEGRAL_BLEED_S) so that a stale one cannot
        // balance the P term of a large error. The band must exceed the velocity error that the
        // P term alone needs to hold the drone against the strongest wind it meets (τ·drag/m:
        // 1.2 m/s at 8 m/s of wind), or it parks short of its setpoint in the wind.
        if error.length() < INTEGRATE_BELOW_M_S {
            self.integral = (self.integral + error * dt_s).clamp_length_max(integral_limit);
        } else {
            self.integral *= (-dt_s / INTEGRAL_BLEED_S).exp();
        }
        let drag = velocity * velocity.length() * self.drag_coefficient() / c.mass_kg;
        let mut accel = error / c.velocity_time_constant_s
            + self.integral * c.velocity_integral_gain
            + drag
            + feed_forward;
        let horizontal = Vec3::new(accel.x, accel.y, 0.0).clamp_length_max(a_horizontal_max);
        let a_up_max = GRAVITY_M_S2 * (c.max_thrust_to_weight * tilt_max.cos() - 1.0);
        accel = Vec3::new(horizontal.x, horizontal.y, accel.z.clamp(-0.7 * GRAVITY_M_S2, a_up_max));

        // Wanted thrust direction, within the tilt limit.
        let force = c.mass_kg * (accel + Vec3::Z * GRAVITY_M_S2);
        let mut body_z = force.normalize_or(Vec3::Z);
        if body_z.z < tilt_max.cos() {
            let h = Vec3::new(body_z.x, body_z.y, 0.0).normalize_or_zero();
            body_z = h * tilt_max.sin() + Vec3::Z * tilt_max.cos();
        }

        // Yaw rate: first-order response to the (clockwise-positive) command.
        let max_rate = c.max_yaw_rate_deg_s.to_radians();
        let rate_cmd_enu = -cmd.yaw_rate_rad_s.clamp(-max_rate, max_rate);
        let alpha = 1.0 - (-dt_s / c.yaw_rate_time_constant_s).exp();
        self.yaw_rate_enu += (rate_cmd_enu - self.yaw_rate_enu) * alpha;

        // Wanted attitude: body z as above, heading led by one attitude time constant so the
        // first-order attitude response turns at the filtered rate.
        let yaw_wanted = yaw + self.yaw_rate_enu * c.attitude_time_constant_s;
        let heading = Vec3::new(yaw_wanted.cos(), yaw_wanted.sin(), 0.0);
        let body_y = body_z.cross(heading).normalize_or(Vec3::Y);
        let body_x = body_y.cross(body_z);
        let desired = Quat::from_mat3(&Mat3::from_cols(body_x, body_y, body_z)).normalize();

        let (axis, mut angle) = (desired * attitude.inverse()).to_axis_angle();
        if angle > std::f32::consts::PI {
            angle -= 2.0 * std::f32::consts::PI;
        }
        let angular_velocity = axis * angle / c.attitude_time_constant_s;
        // Altitude first: the thrust that gives the wanted vertical force at the *actual* tilt.
        let body_z_now = attitude * Vec3::Z;
        let thrust_n = (force.z / body_z_now.z.max(0.5)).clamp(0.0, self.max_thrust_n());
        Actuation { thrust_n, angular_velocity, desired_attitude: desired }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn drone_config() -> DroneConfig {
        DroneConfig {
            mass_kg: 2.02,
            inertia_kg_m2: [0.011, 0.015, 0.021],
            half_extents_m: [0.35, 0.35, 0.12],
            max_thrust_to_weight: 2.0,
            max_tilt_deg: 35.0,
            max_horizontal_speed_m_s: 15.0,
            max_climb_m_s: 5.0,
            max_descent_m_s: 3.0,
            max_yaw_rate_deg_s: 90.0,
            velocity_time_constant_s: 0.8,
            velocity_integral_gain: 0.2,
            attitude_time_constant_s: 0.15,
            yaw_rate_time_constant_s: 0.2,
            drag_area_m2: 0.08,
            air_density_kg_m3: 1.2,
            command_timeout_s: 0.5,
            link_loss_land_after_s: 5.0,
            start_height_m: 0.2,
            autopilot: Default::default(),
            takeoff_altitude_m: 5.0,
        }
    }

    #[test]
    fn hover_needs_weight_and_level_attitude() {
        let mut l = InnerLoop::new(drone_config());
        let a = l.step(&VelocityCommand::HOLD, Vec3::ZERO, Quat::IDENTITY, 1.0 / 30.0);
        assert!((a.thrust_n - 2.02 * GRAVITY_M_S2).abs() < 1e-3);
        assert!(a.angular_velocity.length() < 1e-4);
    }

    #[test]
    fn forward_command_tilts_the_thrust_along_the_nose() {
        let mut l = InnerLoop::new(drone_config());
        // Nose pointing north (ENU yaw 90°).
        let att = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let cmd = VelocityCommand { forward_m_s: 10.0, ..Default::default() };
        let a = l.step(&cmd, Vec3::ZERO, att, 1.0 / 30.0);
        let z = a.desired_attitude * Vec3::Z;
        assert!(z.y > 0.3 && z.x.abs() < 1e-4, "{z}");
        // The tilt never exceeds the limit.
        assert!(z.z >= 35f32.to_radians().cos() - 1e-4);
        // Right command at north heading means east.
        let sp = l.setpoint_enu(
            &VelocityCommand { right_m_s: 3.0, ..Default::default() },
            std::f32::consts::FRAC_PI_2,
        );
        assert!((sp - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-5, "{sp}");
    }

    #[test]
    fn envelope_limits_are_applied() {
        let l = InnerLoop::new(drone_config());
        let cmd = VelocityCommand { forward_m_s: 40.0, right_m_s: 0.0, up_m_s: 20.0, yaw_rate_rad_s: 0.0 };
        let sp = l.setpoint_enu(&cmd, 0.0);
        assert!((sp.x - 15.0).abs() < 1e-5 && (sp.z - 5.0).abs() < 1e-5);
    }

    #[test]
    fn clockwise_yaw_command_turns_right() {
        let mut l = InnerLoop::new(drone_config());
        let cmd = VelocityCommand { yaw_rate_rad_s: 1.0, ..Default::default() };
        let mut a = l.step(&cmd, Vec3::ZERO, Quat::IDENTITY, 1.0 / 30.0);
        for _ in 0..30 {
            a = l.step(&cmd, Vec3::ZERO, Quat::IDENTITY, 1.0 / 30.0);
        }
        // Clockwise from above = negative ENU z rotation.
        assert!(a.angular_velocity.z < -0.5, "{}", a.angular_velocity);
    }
}
