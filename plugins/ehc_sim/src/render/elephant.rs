//! An elephant's 3-D body for the camera: ellipsoids for the torso, head, trunk, ears, tail and
//! four legs that swing while it walks, fitted to the simulator's collision box.
//!
//! Proportions follow an adult female African savanna elephant seen from the side: the torso is
//! about 60% of the animal's length, the belly about 40% of the shoulder height above the ground,
//! the ears reach down to the jaw, legs are columns about 0.4 m thick (e.g. Laws 1966 and field
//! guides: shoulder height 2.2–2.6 m, body 3–3.5 m without trunk). The model is drawn for the
//! default box (3.2 × 1.4 × 2.6 m, `[sim.elephants] half_extents_m`) and scaled to the configured
//! one, so what the camera sees is what rapier simulates.
use bevy::math::{Mat3, Vec3};

/// Which part of the body a primitive is (its colour).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyPart {
    /// Torso and head.
    Body,
    /// Ears (thinner skin, a little darker).
    Ear,
    /// Legs (dusty with red soil toward the feet).
    Leg,
    /// Trunk and tail.
    Trunk,
}

impl BodyPart {
    /// Albedo as camera codes (0–255) at daylight exposure: dust-covered grey-brown skin.
    pub fn albedo(self) -> [f32; 3] {
        match self {
            BodyPart::Body => [128.0, 117.0, 108.0],
            BodyPart::Ear => [112.0, 100.0, 94.0],
            BodyPart::Leg => [124.0, 106.0, 92.0],
            BodyPart::Trunk => [118.0, 106.0, 98.0],
        }
    }
}

/// One ellipsoid of the body: the points `center + axes · s` for `|s| ≤ 1`, body frame
/// (x forward, y left, z up, origin at the collision box's centre), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    /// Centre.
    pub center: Vec3,
    /// Linear map from the unit sphere (rotation × radii, and the box's scaling).
    pub axes: Mat3,
    /// What it is.
    pub part: BodyPart,
}

/// The default collision half extents the model is drawn for, metres.
const DRAWN_FOR: Vec3 = Vec3::new(1.6, 0.7, 1.3);

/// Hip and shoulder joints (x, y, z) for the default box, metres; legs reach the ground.
const JOINTS: [[f32; 3]; 4] = [
    [0.78, 0.33, 0.0],    // left fore
    [0.78, -0.33, 0.0],   // right fore
    [-0.82, 0.33, -0.1],  // left hind
    [-0.82, -0.33, -0.1], // right hind
];

/// Phase of each leg in the cycle (fraction): the elephant's lateral-sequence walk
/// (left hind, left fore, right hind, right fore a quarter cycle apart; Hutchinson et al. 2006).
const LEG_PHASE: [f32; 4] = [0.25, 0.75, 0.0, 0.5];

/// The body at gait phase `phase_rad` (one cycle = one stride), legs swinging by up to
/// `swing_rad` from vertical, for collision half extents `half_extents_m`.
pub fn body_parts(half_extents_m: Vec3, phase_rad: f32, swing_rad: f32) -> Vec<Ellipsoid> {
    let s = Mat3::from_diagonal(half_extents_m / DRAWN_FOR);
    let part = |center: Vec3, radii: Vec3, rotation: Mat3, part: BodyPart| Ellipsoid {
        center: s * center,
        axes: s * rotation * Mat3::from_diagonal(radii),
        part,
    };
    let tilt = |pitch: f32| Mat3::from_rotation_y(pitch);
    // Seven parts of the body and head, then the legs: one allocation per call.
    let mut parts = Vec::with_capacity(7 + JOINTS.len());
    parts.extend([
        part(Vec3::new(-0.15, 0.0, 0.35), Vec3::new(1.15, 0.62, 0.72), Mat3::IDENTITY, BodyPart::Body),
        part(Vec3::new(1.02, 0.0, 0.72), Vec3::new(0.46, 0.42, 0.52), tilt(0.2), BodyPart::Body),
        // Ears: flat discs beside the head, swept back a little.
        part(
            Vec3::new(0.8, 0.46, 0.62),
            Vec3::new(0.4, 0.07, 0.5),
            Mat3::from_rotation_z(0.35),
            BodyPart::Ear,
        ),
        part(
            Vec3::new(0.8, -0.46, 0.62),
            Vec3::new(0.4, 0.07, 0.5),
            Mat3::from_rotation_z(-0.35),
            BodyPart::Ear,
        ),
        // Trunk in two segments, swinging a little with the stride.
        part(Vec3::new(1.36, 0.0, 0.2), Vec3::new(0.17, 0.16, 0.42), tilt(-0.25), BodyPart::Trunk),
        part(
            Vec3::new(1.44 + 0.04 * phase_rad.sin(), 0.0, -0.5),
            Vec3::new(0.11, 0.11, 0.4),
            tilt(-0.1 + 0.08 * phase_rad.sin()),
            BodyPart::Trunk,
        ),
        part(Vec3::new(-1.34, 0.0, 0.05), Vec3::new(0.05, 0.05, 0.38), tilt(0.25), BodyPart::Trunk),
    ]);
    for (joint, leg_phase) in JOINTS.iter().zip(LEG_PHASE) {
        let joint = Vec3::from_array(*joint);
        let length = joint.z + DRAWN_FOR.z; // joint to the ground
        // Swing about the joint's y axis: positive angle = foot forward.
        let angle = swing_rad * (phase_rad + leg_phase * std::f32::consts::TAU).sin();
        let rotation = tilt(-angle);
        // From 6 cm above the joint (inside the torso) down to the ground.
        let center = joint + rotation * Vec3::new(0.0, 0.0, 0.06 - 0.5 * length);
        parts.push(part(center, Vec3::new(0.21, 0.2, 0.5 * length + 0.06), rotation, BodyPart::Leg));
    }
    parts
}

/// Leg swing amplitude at `speed_m_s`: still when standing, about ±20° at a 1.5 m/s walk.
pub fn swing_for_speed(speed_m_s: f32) -> f32 {
    0.23 * (speed_m_s / 1.5).clamp(0.0, 1.6)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The drawn body fills, and does not leave, the collision box (except the ears' and trunk
    /// tips by a few centimetres), and its feet touch the ground.
    #[test]
    fn the_body_fits_its_collision_box() {
        let half = Vec3::new(2.0, 0.8, 1.5);
        let parts = body_parts(half, 0.7, swing_for_speed(1.5));
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in &parts {
            // Extent of an ellipsoid along each axis: the row norms of its axes matrix.
            let t = p.axes.transpose();
            let r = Vec3::new(t.x_axis.length(), t.y_axis.length(), t.z_axis.length());
            lo = lo.min(p.center - r);
            hi = hi.max(p.center + r);
        }
        assert!((lo.z + half.z).abs() < 0.02, "feet at {} vs ground {}", lo.z, -half.z);
        assert!(hi.z <= half.z * 1.02 && hi.z > half.z * 0.9, "top {}", hi.z);
        assert!(hi.x <= half.x * 1.05 && lo.x >= -half.x * 1.05, "length {lo} {hi}");
        assert!(hi.y <= half.y * 1.05, "width {}", hi.y);
        assert_eq!(parts.iter().filter(|p| p.part == BodyPart::Leg).count(), 4);
    }

    #[test]
    fn legs_move_only_when_walking() {
        let half = Vec3::new(1.6, 0.7, 1.3);
        let legs = |phase: f32, speed: f32| -> Vec<Vec3> {
            body_parts(half, phase, swing_for_speed(speed))
                .iter()
                .filter(|p| p.part == BodyPart::Leg)
                .map(|p| p.center)
                .collect()
        };
        assert_eq!(legs(0.0, 0.0), legs(1.5, 0.0));
        let moved = legs(0.0, 1.5).iter().zip(legs(1.5, 1.5)).map(|(a, b)| a.distance(b)).fold(0.0, f32::max);
        assert!(moved > 0.1, "legs moved {moved} m over a quarter stride");
    }
}
