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

/// Every position of a farm lies within this distance of the ground base on each axis, metres:
/// the local ENU frame (flat over a farm's few kilometres) and the geofence's scale.
pub const WORLD_EXTENT_M: f32 = 50_000.0;

/// Most vertices a polygon may have.
pub const MAX_POLYGON_VERTICES: usize = 10_000;

/// `p` (east, north) must be finite and within [`WORLD_EXTENT_M`] of the base.
pub fn check_point(v: &mut Validator, key: &str, p: [f32; 2]) {
    let e = f64::from(WORLD_EXTENT_M);
    for (i, c) in p.iter().enumerate() {
        v.range(&format!("{key}[{i}]"), f64::from(*c), -e, e);
    }
}

/// `vertices` must make a polygon: 3 to [`MAX_POLYGON_VERTICES`] points, each finite and within
/// the world, of positive area (at least 1 m²), and simple (no two edges cross or touch but
/// neighbours at their shared vertex).
pub fn check_polygon(v: &mut Validator, key: &str, vertices: &[[f32; 2]]) {
    if vertices.len() < 3 {
        v.fail(key, "a polygon needs at least 3 vertices");
        return;
    }
    if vertices.len() > MAX_POLYGON_VERTICES {
        v.fail(key, format!("{} vertices: at most {MAX_POLYGON_VERTICES}", vertices.len()));
        return;
    }
    let before = v.issue_count();
    for (i, p) in vertices.iter().enumerate() {
        check_point(v, &format!("{key}[{i}]"), *p);
    }
    if v.issue_count() > before {
        return;
    }
    let area = polygon_area_m2(vertices);
    if area.abs() < 1.0 {
        v.fail(key, format!("the polygon's area is {area:.3} m²: it must be positive"));
    }
    if let Some((i, j)) = first_crossing(vertices) {
        v.fail(
            key,
            format!(
                "the polygon is not simple: edge {i}-{} crosses edge {j}-{}",
                (i + 1) % vertices.len(),
                (j + 1) % vertices.len()
            ),
        );
    }
}

/// Signed area by the shoelace formula, m² (positive counter-clockwise).
pub fn polygon_area_m2(vertices: &[[f32; 2]]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            f64::from(a[0]) * f64::from(b[1]) - f64::from(b[0]) * f64::from(a[1])
        })
        .sum::<f64>()
        / 2.0
}

/// The first pair of edges (by their first vertex) that cross or touch, neighbours excepted at
/// their shared vertex.
pub fn first_crossing(vertices: &[[f32; 2]]) -> Option<(usize, usize)> {
    let n = vertices.len();
    let p = |i: usize| [f64::from(vertices[i % n][0]), f64::from(vertices[i % n][1])];
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let on_segment = |a: [f64; 2], b: [f64; 2], q: [f64; 2]| {
        q[0] >= a[0].min(b[0]) && q[0] <= a[0].max(b[0]) && q[1] >= a[1].min(b[1]) && q[1] <= a[1].max(b[1])
    };
    let intersects = |a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]| {
        let (d1, d2, d3, d4) = (cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d));
        ((d1 > 0.0) != (d2 > 0.0)
            && d1 != 0.0
            && d2 != 0.0
            && (d3 > 0.0) != (d4 > 0.0)
            && d3 != 0.0
            && d4 != 0.0)
            || (d1 == 0.0 && on_segment(c, d, a))
            || (d2 == 0.0 && on_segment(c, d, b))
            || (d3 == 0.0 && on_segment(a, b, c))
            || (d4 == 0.0 && on_segment(a, b, d))
    };
    for i in 0..n {
        for j in i + 1..n {
            let neighbours = j == i + 1 || (i == 0 && j == n - 1);
            if neighbours {
                // Neighbours share a vertex; they must not fold back onto each other.
                let (a, b, c) = if j == i + 1 { (p(i), p(i + 1), p(j + 1)) } else { (p(j), p(0), p(1)) };
                if cross(a, b, c) == 0.0
                    && (c[0] - b[0]) * (a[0] - b[0]) + (c[1] - b[1]) * (a[1] - b[1]) > 0.0
                {
                    return Some((i, j));
                }
                continue;
            }
            if intersects(p(i), p(i + 1), p(j), p(j + 1)) {
                return Some((i, j));
            }
        }
    }
    None
}

impl Validate for WorldConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("base.lat_deg", self.base.lat_deg, -90.0, 90.0);
        v.range("base.lon_deg", self.base.lon_deg, -180.0, 180.0);
        v.range("base.alt_m", self.base.alt_m, -500.0, 9000.0);
        check_point(v, "home_m", self.home_m);
        match &self.protected_area {
            ProtectedArea::Circle { center_m, radius_m } => {
                check_point(v, "protected_area.center_m", *center_m);
                v.range("protected_area.radius_m", f64::from(*radius_m), 1.0, 50_000.0)
            }
            ProtectedArea::Polygon { vertices_m } => {
                check_polygon(v, "protected_area.vertices_m", vertices_m)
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

    fn issues(vertices: &[[f32; 2]]) -> Vec<String> {
        let mut v = Validator::new();
        check_polygon(&mut v, "p", vertices);
        v.into_issues().into_iter().map(|i| format!("{}: {}", i.key, i.message)).collect()
    }

    #[test]
    fn polygons_must_be_simple_finite_and_of_positive_area() {
        assert!(issues(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]).is_empty());
        // Concave but simple.
        assert!(issues(&[[0.0, 0.0], [10.0, 0.0], [5.0, 3.0], [10.0, 10.0], [0.0, 10.0]]).is_empty());
        // A bow tie crosses itself.
        let bow = issues(&[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]);
        assert!(bow.iter().any(|m| m.contains("not simple")), "{bow:?}");
        // Zero area: all on a line.
        let flat = issues(&[[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]);
        assert!(flat.iter().any(|m| m.contains("area")), "{flat:?}");
        // A repeated vertex touches.
        let dup = issues(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]);
        assert!(!dup.is_empty(), "{dup:?}");
        // NaN and far away, named by vertex.
        let nan = issues(&[[0.0, 0.0], [f32::NAN, 0.0], [10.0, 10.0]]);
        assert!(nan.iter().any(|m| m.starts_with("p[1][0]")), "{nan:?}");
        let far = issues(&[[0.0, 0.0], [1e9, 0.0], [10.0, 10.0]]);
        assert!(far.iter().any(|m| m.starts_with("p[1][0]")), "{far:?}");
        assert!(!issues(&[[0.0, 0.0], [1.0, 0.0]]).is_empty());
    }
}
