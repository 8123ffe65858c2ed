//! Frame conversions between MAVLink's aerospace conventions and ehc's.
//!
//! | | MAVLink (PX4, ArduPilot) | ehc |
//! |---|---|---|
//! | world | NED: x north, y east, z down | ENU: x east, y north, z up |
//! | body | FRD: x forward, y right, z down | FLU: x forward, y left, z up |
//! | attitude | ATTITUDE roll φ, pitch θ, yaw ψ: `R_ned←frd = Rz(ψ)·Ry(θ)·Rx(φ)` (ZYX Tait–Bryan, intrinsic) | `VehicleState::attitude`: `R_enu←flu` |
//! | heading | yaw ψ, clockwise from north | `heading_rad`: clockwise from north, in [0, 2π) |
//! | yaw rate | positive about z down = clockwise seen from above | `VelocityCommand::yaw_rate_rad_s`: clockwise positive |
//!
//! **Attitude.** `R_enu←flu = M · R_ned←frd · F` with `M` (ENU←NED, swap x and y, negate z) and
//! `F` (FRD←FLU, negate y and z, i.e. `Rx(π)`). Moving `Rx(π)` left through the Euler product
//! negates the pitch and yaw angles (a rotation about y or z conjugated by a half turn about x is
//! the opposite rotation), and `M · Rx(π) = Rz(π/2)`, so
//!
//! `R_enu←flu = Rz(π/2 − ψ) · Ry(−θ) · Rx(φ)`.
//!
//! Checks by hand (tests below): level, ψ = 0 (nose north) → the nose (body x) points to ENU
//! (0, 1, 0), the left side to west (−1, 0, 0), the same pose the simulator starts in
//! (`Quat::from_rotation_z(π/2)`); ψ = 90° → the nose points east; θ = +30° (nose up) facing
//! north → nose (0, cos 30°, sin 30°); φ = +30° (right wing down) facing north → the left wing
//! rises: body y → (−cos 30°, 0, sin 30°).
//!
//! **Velocity setpoints** go out in `MAV_FRAME_BODY_NED` (8): in both PX4 and ArduPilot its
//! velocity axes are the vehicle's *heading* frame — x forward along the heading, horizontal; y
//! right; z down — rotated by yaw alone, not tilted with the body. That is exactly
//! `VelocityCommand` (forward horizontal, right, up). `MAV_FRAME_BODY_OFFSET_NED` (9) has the
//! same velocity axes and differs only in how *positions* are read, which ehc ignores; the
//! tilting `MAV_FRAME_BODY_FRD` (12) would make "forward" climb when the nose pitches down to
//! accelerate, and ArduPilot does not accept it in SET_POSITION_TARGET_LOCAL_NED. So
//! `vx = forward`, `vy = right`, `vz = −up`, `yaw_rate` unchanged.
use std::f32::consts::{FRAC_PI_2, TAU};

use bevy::math::{Quat, Vec3};

/// A NED vector (north, east, down) in ENU (east, north, up).
pub fn ned_to_enu(v: Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// The body (FLU) → ENU rotation of the MAVLink ATTITUDE angles (radians, FRD body relative to
/// NED; see the module docs for the derivation).
pub fn attitude_enu_from_ned_euler(roll_rad: f32, pitch_rad: f32, yaw_rad: f32) -> Quat {
    Quat::from_rotation_z(FRAC_PI_2 - yaw_rad)
        * Quat::from_rotation_y(-pitch_rad)
        * Quat::from_rotation_x(roll_rad)
}

/// A NED yaw (radians, clockwise from north, any range) as a compass heading in [0, 2π).
pub fn compass_heading(yaw_rad: f32) -> f32 {
    let h = yaw_rad.rem_euclid(TAU);
    // rem_euclid of a tiny negative number can round up to exactly TAU.
    if h >= TAU { 0.0 } else { h }
}

/// `SET_POSITION_TARGET_LOCAL_NED.type_mask` bits (MAVLink `POSITION_TARGET_TYPEMASK`); a set bit
/// means "ignore this field".
pub mod type_mask {
    /// Bit 0: ignore x position.
    pub const X_IGNORE: u16 = 1;
    /// Bit 1: ignore y position.
    pub const Y_IGNORE: u16 = 2;
    /// Bit 2: ignore z position.
    pub const Z_IGNORE: u16 = 4;
    /// Bit 3: ignore x velocity.
    pub const VX_IGNORE: u16 = 8;
    /// Bit 4: ignore y velocity.
    pub const VY_IGNORE: u16 = 16;
    /// Bit 5: ignore z velocity.
    pub const VZ_IGNORE: u16 = 32;
    /// Bit 6: ignore x acceleration.
    pub const AX_IGNORE: u16 = 64;
    /// Bit 7: ignore y acceleration.
    pub const AY_IGNORE: u16 = 128;
    /// Bit 8: ignore z acceleration.
    pub const AZ_IGNORE: u16 = 256;
    /// Bit 9: the acceleration fields are a force.
    pub const FORCE_SET: u16 = 512;
    /// Bit 10: ignore yaw.
    pub const YAW_IGNORE: u16 = 1024;
    /// Bit 11: ignore yaw rate.
    pub const YAW_RATE_IGNORE: u16 = 2048;

    /// What ehc sends: velocity and yaw rate used; position, acceleration and yaw ignored.
    /// `0b0101_1100_0111` = 0x05C7 = 1479 (ArduPilot's "use velocity" 3527 also ignores the
    /// yaw rate, which ehc needs).
    pub const VELOCITY_AND_YAW_RATE: u16 =
        X_IGNORE | Y_IGNORE | Z_IGNORE | AX_IGNORE | AY_IGNORE | AZ_IGNORE | YAW_IGNORE;
}

/// A velocity setpoint in `MAV_FRAME_BODY_NED`: (vx forward, vy right, vz down) m/s and the
/// yaw rate, rad/s clockwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyNedVelocity {
    /// Forward, m/s.
    pub vx_m_s: f32,
    /// Right, m/s.
    pub vy_m_s: f32,
    /// Down, m/s.
    pub vz_m_s: f32,
    /// Yaw rate, rad/s, positive clockwise seen from above.
    pub yaw_rate_rad_s: f32,
}

impl From<&ehc_core::messages::VelocityCommand> for BodyNedVelocity {
    fn from(c: &ehc_core::messages::VelocityCommand) -> Self {
        Self {
            vx_m_s: c.forward_m_s,
            vy_m_s: c.right_m_s,
            vz_m_s: -c.up_m_s,
            yaw_rate_rad_s: c.yaw_rate_rad_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::f32::consts::PI;

    use bevy::math::Mat3;

    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-5
    }

    /// `M · R_ned←frd(φ, θ, ψ) · F` multiplied out as matrices, independently of the closed form.
    fn by_matrices(roll: f32, pitch: f32, yaw: f32) -> Mat3 {
        let m =
            Mat3::from_cols(Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -1.0));
        let f = Mat3::from_diagonal(Vec3::new(1.0, -1.0, -1.0));
        let r_ned = Mat3::from_rotation_z(yaw) * Mat3::from_rotation_y(pitch) * Mat3::from_rotation_x(roll);
        m * r_ned * f
    }

    #[test]
    fn hand_computed_attitudes() {
        let c30 = 30f32.to_radians().cos();
        let s30 = 30f32.to_radians().sin();
        // Level, nose north: as the simulator spawns the drone.
        let q = attitude_enu_from_ned_euler(0.0, 0.0, 0.0);
        assert!(close(q * Vec3::X, Vec3::Y), "nose north");
        assert!(close(q * Vec3::Y, -Vec3::X), "left is west");
        assert!(close(q * Vec3::Z, Vec3::Z), "up is up");
        assert!(q.dot(Quat::from_rotation_z(FRAC_PI_2)).abs() > 1.0 - 1e-6);
        // Nose east.
        let q = attitude_enu_from_ned_euler(0.0, 0.0, FRAC_PI_2);
        assert!(close(q * Vec3::X, Vec3::X));
        assert!(close(q * Vec3::Y, Vec3::Y), "left is north when facing east");
        // Nose up 30° facing north.
        let q = attitude_enu_from_ned_euler(0.0, 30f32.to_radians(), 0.0);
        assert!(close(q * Vec3::X, Vec3::new(0.0, c30, s30)));
        // Right wing down 30° facing north: the left wing rises.
        let q = attitude_enu_from_ned_euler(30f32.to_radians(), 0.0, 0.0);
        assert!(close(q * Vec3::Y, Vec3::new(-c30, 0.0, s30)));
        assert!(close(q * Vec3::Z, Vec3::new(s30, 0.0, c30)), "thrust tilts east, to the right");
        // Facing south-west (225°): nose to (−√½, −√½, 0).
        let q = attitude_enu_from_ned_euler(0.0, 0.0, 225f32.to_radians());
        let h = std::f32::consts::FRAC_1_SQRT_2;
        assert!(close(q * Vec3::X, Vec3::new(-h, -h, 0.0)));
    }

    #[test]
    fn closed_form_matches_the_matrix_product() {
        for &(r, p, y) in &[(0.1, -0.2, 0.3), (-0.7, 0.4, 2.9), (0.3, 1.2, -2.0), (PI - 0.1, 0.05, 4.0)] {
            let q = attitude_enu_from_ned_euler(r, p, y);
            let m = by_matrices(r, p, y);
            for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
                assert!(close(q * axis, m * axis), "{r} {p} {y}: {:?} vs {:?}", q * axis, m * axis);
            }
        }
    }

    #[test]
    fn heading_and_vectors() {
        assert_eq!(compass_heading(0.0), 0.0);
        assert!((compass_heading(-FRAC_PI_2) - 1.5 * PI).abs() < 1e-6, "−90° is west, 270°");
        assert!((compass_heading(3.0 * PI) - PI).abs() < 1e-5);
        assert!(compass_heading(-1e-9) < TAU);
        // 3 m/s north, 4 m/s east, 1 m/s down.
        assert_eq!(ned_to_enu(Vec3::new(3.0, 4.0, 1.0)), Vec3::new(4.0, 3.0, -1.0));
    }

    #[test]
    fn setpoint_axes_and_type_mask() {
        let cmd = ehc_core::messages::VelocityCommand {
            forward_m_s: 2.0,
            right_m_s: -1.0,
            up_m_s: 0.5,
            yaw_rate_rad_s: 0.2,
        };
        let sp = BodyNedVelocity::from(&cmd);
        assert_eq!(sp, BodyNedVelocity { vx_m_s: 2.0, vy_m_s: -1.0, vz_m_s: -0.5, yaw_rate_rad_s: 0.2 });
        assert_eq!(type_mask::VELOCITY_AND_YAW_RATE, 1479);
        assert_eq!(type_mask::VELOCITY_AND_YAW_RATE, 0b0101_1100_0111);
        let used = !type_mask::VELOCITY_AND_YAW_RATE & 0x0FFF;
        assert_eq!(
            used,
            type_mask::VX_IGNORE
                | type_mask::VY_IGNORE
                | type_mask::VZ_IGNORE
                | type_mask::YAW_RATE_IGNORE
                | type_mask::FORCE_SET,
            "velocity and yaw rate are the fields used; the force bit stays clear"
        );
    }
}
