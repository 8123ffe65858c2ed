//! The farm's geography, shared by autonomy and simulation: the ENU anchor at the ground base, the
//! drone's home pad and the protected area.
use bevy::prelude::*;
use serde::Deserialize;

use crate::config::{Validate, Validator};

/// The WGS84 position of the ground base: the origin of the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub alt_m: f64,
}

/// The area the drone keeps elephants out of, in ENU metres.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum ProtectedArea {
    /// A circle (the beacon's range around the ground base).
    Circle {
        /// Centre, ENU metres (east, north).
        center_m: [f32; 2],
        /// Radius, metres.
        radius_m: f32,
    },
    /// A simple polygon, vertices in order (either winding).
    Polygon {
        /// Vertices, ENU metres (east, north).
        vertices_m: Vec<[f32; 2]>,
    },
}

impl ProtectedArea {
    /// Whether the ground point `p` (east, north) is inside.
    pub fn contains(&self, p: Vec2) -> bool {
        self.signed_distance(p) < 0.0
    }

    /// Distance from `p` to the boundary: negative inside, positive outside, metres.
    pub fn signed_distance(&self, p: Vec2) -> f32 {
        match self {
            ProtectedArea::Circle { center_m, radius_m } => {
                p.distance(Vec2::from_array(*center_m)) - radius_m
            }
            ProtectedArea::Polygon { vertices_m } => {
                let n = vertices_m.len();
                let mut best = f32::INFINITY;
                let mut inside = false;
                for i in 0..n {
                    let a = Vec2::from_array(vertices_m[i]);
                    let b = Vec2::from_array(vertices_m[(i + 1) % n]);
                    let ab = b - a;
                    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                    best = best.min(p.distance(a + ab * t));
                    // Even-odd rule.
                    if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * ab.x {
                        inside = !inside;
                    }
                }
                if inside { -best } else { best }
            }
        }
    }

    /// A representative centre (circle centre, polygon vertex mean), ENU metres.
    pub fn centroid(&self) -> Vec2 {
        match self {
            ProtectedArea::Circle { center_m, .. } => Vec2::from_array(*center_m),
            ProtectedArea::Polygon { vertices_m } => {
                vertices_m.iter().map(|v| Vec2::from_array(*v)).sum::<Vec2>() / vertices_m.len() as f32
            }
        }
    }
}

/// `[world]`: where the farm is.
#[derive(Resource, Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// The ground base (ENU origin).
    pub base: GeoOrigin,
    /// The drone's home pad, ENU metres (east, north).
    pub home_m: [f32; 2],
    /// The protected area.
    pub protected_area: ProtectedArea,
}

impl Validate for WorldConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("base.lat_deg", self.base.lat_deg, -90.0, 90.0);
        v.range("base.lon_deg", self.base.lon_deg, -180.0, 180.0);
        v.range("base.alt_m", self.base.alt_m, -500.0, 9000.0);
        match &self.protected_area {
            ProtectedArea::Circle { radius_m, .. } => {
                v.range("protected_area.radius_m", f64::from(*radius_m), 1.0, 50_000.0)
            }
            ProtectedArea::Polygon { vertices_m } => {
                if vertices_m.len() < 3 {
                    v.fail("protected_area.vertices_m", "a polygon needs at least 3 vertices");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_and_polygon_distances() {
        let c = ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 };
        assert!(c.contains(Vec2::new(100.0, 100.0)));
        assert!((c.signed_distance(Vec2::new(800.0, 0.0)) - 300.0).abs() < 1e-3);
        let square = ProtectedArea::Polygon {
            vertices_m: vec![[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]],
        };
        assert!((square.signed_distance(Vec2::ZERO) + 10.0).abs() < 1e-5);
        assert!((square.signed_distance(Vec2::new(13.0, 0.0)) - 3.0).abs() < 1e-5);
        assert!(!square.contains(Vec2::new(0.0, 11.0)));
        assert_eq!(square.centroid(), Vec2::ZERO);
    }
}
