//! Herding geometry: where the drone should be to push a herd out of the protected area, and
//! when the herd counts as expelled.
//!
//! The herd flees directly away from the drone (King et al. 2007 saw families move off from the
//! sound's source), so the drone places itself on the line from the protected area's centre
//! through the herd, on the area's side, at the stand-off distance: the **stand-off point**
//! `P* = c − n̂·d`, with `c` the herd's centre, `n̂` the unit vector from the area's centroid to
//! `c` and `d` the stand-off. The same formula on ground truth gives the "ideal stand-off point"
//! of the run report's trajectory match.
use bevy::math::Vec2;
use ehc_core::world::ProtectedArea;

/// The outward direction from `area` at ground point `p` (from the area's centroid; north if
/// `p` is at the centroid).
pub fn outward(area: &ProtectedArea, p: Vec2) -> Vec2 {
    (p - area.centroid()).normalize_or(Vec2::Y)
}

/// The stand-off point for a herd centred at `herd` (see the module docs).
pub fn standoff_point(area: &ProtectedArea, herd: Vec2, standoff_m: f32) -> Vec2 {
    herd - outward(area, herd) * standoff_m
}

/// Whether an elephant at `p` moving at `v` is expelled: at least `margin_m` outside the
/// boundary and moving outward at `min_speed_m_s` or faster.
pub fn is_expelled(area: &ProtectedArea, p: Vec2, v: Vec2, margin_m: f32, min_speed_m_s: f32) -> bool {
    area.signed_distance(p) >= margin_m && v.dot(outward(area, p)) >= min_speed_m_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standoff_is_between_the_herd_and_the_farm() {
        let area = ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 };
        let p = standoff_point(&area, Vec2::new(300.0, 400.0), 20.0);
        assert!((p - Vec2::new(288.0, 384.0)).length() < 1e-3, "{p}");
        let poly = ProtectedArea::Polygon {
            vertices_m: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
        };
        let p = standoff_point(&poly, Vec2::new(250.0, 50.0), 10.0);
        assert!((p - Vec2::new(240.0, 50.0)).length() < 1e-3, "{p}");
    }

    #[test]
    fn expelled_needs_distance_and_outward_motion() {
        let area = ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 };
        let out = Vec2::new(0.0, 1.0);
        assert!(is_expelled(&area, Vec2::new(0.0, 820.0), out, 300.0, 0.3));
        assert!(!is_expelled(&area, Vec2::new(0.0, 780.0), out, 300.0, 0.3), "not far enough");
        assert!(!is_expelled(&area, Vec2::new(0.0, 820.0), -out, 300.0, 0.3), "coming back");
        assert!(!is_expelled(&area, Vec2::new(0.0, 820.0), Vec2::new(1.0, 0.0), 300.0, 0.3), "walking along");
    }
}
