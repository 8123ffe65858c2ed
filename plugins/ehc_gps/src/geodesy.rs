//! WGS84 geodesy: geodetic (latitude, longitude, ellipsoidal height) ↔ ECEF ↔ local ENU.
//!
//! * geodetic → ECEF: the closed form `X = (N + h) cos φ cos λ`, `Y = (N + h) cos φ sin λ`,
//!   `Z = (N (1 − e²) + h) sin φ`, with `N = a / √(1 − e² sin² φ)`.
//! * ECEF → geodetic: Heikkinen's exact closed form (M. Heikkinen, "Geschlossene Formeln zur
//!   Berechnung räumlicher geodätischer Koordinaten aus rechtwinkligen Koordinaten", Z. Vermess.
//!   107, 1982), as given in the Wikipedia article "Geographic coordinate conversion". It is exact
//!   (no iteration, no truncated series) for every point farther than ~50 km from the Earth's
//!   centre; f64 rounding keeps it well under a millimetre (the tests check 10 µm).
//! * ENU: the tangent plane at an origin; `enu = R (ecef − ecef₀)` with the rows of `R` the east,
//!   north and up unit vectors at the origin. `R` is orthonormal, so `ecef = Rᵀ enu + ecef₀`.
//!
//! All arithmetic is f64; ENU values are exact to far below a millimetre at farm scale.
use ehc_core::world::GeoOrigin;
use nalgebra::{Matrix3, Vector3};

/// The WGS84 ellipsoid (NIMA TR8350.2, 3rd ed., table 3.1).
pub mod wgs84 {
    /// Semi-major axis, metres.
    pub const A_M: f64 = 6_378_137.0;
    /// Flattening.
    pub const F: f64 = 1.0 / 298.257_223_563;
    /// Semi-minor axis `a (1 − f)`, metres (6 356 752.314 245 m).
    pub const B_M: f64 = A_M * (1.0 - F);
    /// First eccentricity squared `f (2 − f)`.
    pub const E2: f64 = F * (2.0 - F);
}

/// A WGS84 geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude, degrees, positive north.
    pub lat_deg: f64,
    /// Longitude, degrees, positive east, in (−180, 180].
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub alt_m: f64,
}

impl Geodetic {
    /// A position from degrees and ellipsoidal height in metres.
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self { lat_deg, lon_deg, alt_m }
    }
}

impl From<GeoOrigin> for Geodetic {
    fn from(o: GeoOrigin) -> Self {
        Self { lat_deg: o.lat_deg, lon_deg: o.lon_deg, alt_m: o.alt_m }
    }
}

/// Earth-centred, Earth-fixed coordinates of `g`, metres.
pub fn geodetic_to_ecef(g: Geodetic) -> Vector3<f64> {
    let (sin_lat, cos_lat) = g.lat_deg.to_radians().sin_cos();
    let (sin_lon, cos_lon) = g.lon_deg.to_radians().sin_cos();
    // Prime-vertical radius of curvature.
    let n_m = wgs84::A_M / (1.0 - wgs84::E2 * sin_lat * sin_lat).sqrt();
    Vector3::new(
        (n_m + g.alt_m) * cos_lat * cos_lon,
        (n_m + g.alt_m) * cos_lat * sin_lon,
        (n_m * (1.0 - wgs84::E2) + g.alt_m) * sin_lat,
    )
}

/// Geodetic position of the ECEF point `ecef_m` (Heikkinen's closed form, see the module docs).
///
/// On the polar axis the longitude is 0. Points within ~50 km of the Earth's centre have no
/// meaningful geodetic coordinates; the result there is finite but not exact.
pub fn ecef_to_geodetic(ecef_m: Vector3<f64>) -> Geodetic {
    use wgs84::{A_M as A, B_M as B, E2};
    let (x, y, z) = (ecef_m.x, ecef_m.y, ecef_m.z);
    let p = x.hypot(y);
    let lon_deg = y.atan2(x).to_degrees();
    if p < 1e-9 {
        // On the polar axis: the formula below divides by p.
        let lat_deg = if z >= 0.0 { 90.0 } else { -90.0 };
        return Geodetic { lat_deg, lon_deg: 0.0, alt_m: z.abs() - B };
    }
    let a2 = A * A;
    let b2 = B * B;
    let ep2 = (a2 - b2) / b2; // second eccentricity squared
    let z2 = z * z;
    let f = 54.0 * b2 * z2;
    let g = p * p + (1.0 - E2) * z2 - E2 * (a2 - b2);
    let c = E2 * E2 * f * p * p / (g * g * g);
    let s = (1.0 + c + (c * c + 2.0 * c).sqrt()).cbrt();
    let k = s + 1.0 + 1.0 / s;
    let pp = f / (3.0 * k * k * g * g);
    let q = (1.0 + 2.0 * E2 * E2 * pp).sqrt();
    let r0_arg = 0.5 * a2 * (1.0 + 1.0 / q) - pp * (1.0 - E2) * z2 / (q * (1.0 + q)) - 0.5 * pp * p * p;
    let r0 = -(pp * E2 * p) / (1.0 + q) + r0_arg.max(0.0).sqrt();
    let t = p - E2 * r0;
    let u = (t * t + z2).sqrt();
    let v = (t * t + (1.0 - E2) * z2).sqrt();
    let z0 = b2 * z / (A * v);
    let alt_m = u * (1.0 - b2 / (A * v));
    let lat_deg = (z + ep2 * z0).atan2(p).to_degrees();
    Geodetic { lat_deg, lon_deg, alt_m }
}

/// The local East-North-Up frame tangent to the ellipsoid at an origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuFrame {
    origin: Geodetic,
    origin_ecef_m: Vector3<f64>,
    /// Rows: east, north, up unit vectors in ECEF.
    ecef_to_enu: Matrix3<f64>,
}

impl EnuFrame {
    /// The ENU frame at `origin`.
    pub fn new(origin: Geodetic) -> Self {
        let (sin_lat, cos_lat) = origin.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = origin.lon_deg.to_radians().sin_cos();
        #[rustfmt::skip]
        let ecef_to_enu = Matrix3::new(
            -sin_lon,            cos_lon,            0.0,
            -sin_lat * cos_lon, -sin_lat * sin_lon,  cos_lat,
             cos_lat * cos_lon,  cos_lat * sin_lon,  sin_lat,
        );
        Self { origin, origin_ecef_m: geodetic_to_ecef(origin), ecef_to_enu }
    }

    /// The ENU frame at ehc's ground base.
    pub fn at_origin(origin: &GeoOrigin) -> Self {
        Self::new((*origin).into())
    }

    /// The frame at `origin`, computed once and reused while the origin stays the same (for
    /// systems that run every control step; keep one in a `Local`).
    pub fn cached<'a>(cache: &'a mut Option<(GeoOrigin, EnuFrame)>, origin: &GeoOrigin) -> &'a EnuFrame {
        if cache.as_ref().is_none_or(|(o, _)| o != origin) {
            *cache = Some((*origin, Self::at_origin(origin)));
        }
        &cache.as_ref().expect("filled above").1
    }

    /// The origin.
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// ENU coordinates (east, north, up), metres, of the ECEF point `ecef_m`.
    pub fn ecef_to_enu(&self, ecef_m: Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu * (ecef_m - self.origin_ecef_m)
    }

    /// ECEF coordinates, metres, of the ENU point `enu_m`.
    pub fn enu_to_ecef(&self, enu_m: Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu.transpose() * enu_m + self.origin_ecef_m
    }

    /// ENU coordinates, metres, of a geodetic position.
    pub fn geodetic_to_enu(&self, g: Geodetic) -> Vector3<f64> {
        self.ecef_to_enu(geodetic_to_ecef(g))
    }

    /// Geodetic position of the ENU point `enu_m`.
    pub fn enu_to_geodetic(&self, enu_m: Vector3<f64>) -> Geodetic {
        ecef_to_geodetic(self.enu_to_ecef(enu_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn assert_vec_near(got: Vector3<f64>, want: [f64; 3], tol_m: f64) {
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() <= tol_m,
                "component {i}: got {:.6}, want {:.6} (±{tol_m}); full {got:?}",
                got[i],
                want[i]
            );
        }
    }

    fn assert_geo_near(got: Geodetic, want: Geodetic, tol_m: f64) {
        // 1e-8 degree of latitude is ~1.1 mm; compare positions in metres through ECEF instead.
        let d = (geodetic_to_ecef(got) - geodetic_to_ecef(want)).norm();
        assert!(d <= tol_m, "{got:?} vs {want:?}: {d} m apart");
        assert!((got.alt_m - want.alt_m).abs() <= tol_m, "{got:?} vs {want:?}");
    }

    #[test]
    fn ecef_of_defining_points() {
        // On the equator at the prime meridian: (a, 0, 0); at the pole: (0, 0, b).
        assert_vec_near(geodetic_to_ecef(Geodetic::new(0.0, 0.0, 0.0)), [6_378_137.0, 0.0, 0.0], 1e-9);
        assert_vec_near(geodetic_to_ecef(Geodetic::new(0.0, 90.0, 0.0)), [0.0, 6_378_137.0, 0.0], 1e-9);
        assert_vec_near(geodetic_to_ecef(Geodetic::new(90.0, 0.0, 0.0)), [0.0, 0.0, 6_356_752.314_245], 1e-6);
        assert_vec_near(
            geodetic_to_ecef(Geodetic::new(-90.0, 0.0, 100.0)),
            [0.0, 0.0, -6_356_852.314_245],
            1e-6,
        );
    }

    #[test]
    fn ecef_matches_published_values() {
        // pymap3d's test suite (tests/test_geodetic.py): lla0 = (42, -82, 200) ->
        // xyz0 = (660675.2518247, -4700948.68316, 4245737.66222).
        assert_vec_near(
            geodetic_to_ecef(Geodetic::new(42.0, -82.0, 200.0)),
            [660_675.251_824_7, -4_700_948.683_16, 4_245_737.662_22],
            1e-3,
        );
        // GeographicLib's example-Geocentric.cpp (Mt Everest, 27.99 N 86.93 E 8820 m) prints
        // "302271.4 5635928.4 2979666.1"; pymap3d 3.2.0's geodetic2ecef gives
        // (302271.432714, 5635928.367499, 2979666.134903), which we check to the millimetre.
        let everest = geodetic_to_ecef(Geodetic::new(27.99, 86.93, 8820.0));
        assert_vec_near(everest, [302_271.4, 5_635_928.4, 2_979_666.1], 0.05);
        assert_vec_near(everest, [302_271.432_714, 5_635_928.367_499, 2_979_666.134_903], 1e-3);
        // Southern and eastern hemisphere (Sydney), pymap3d 3.2.0 geodetic2ecef.
        assert_vec_near(
            geodetic_to_ecef(Geodetic::new(-33.9, 151.2, 50.0)),
            [-4_643_982.394_683, 2_553_050.926_178, -3_537_273.235_161],
            1e-3,
        );
    }

    #[test]
    fn geodetic_of_published_ecef() {
        let got = ecef_to_geodetic(Vector3::new(660_675.251_824_7, -4_700_948.683_16, 4_245_737.662_22));
        assert_geo_near(got, Geodetic::new(42.0, -82.0, 200.0), 1e-3);
        // GeographicLib's example-Geocentric.cpp reverse case, X = 302 km, Y = 5636 km, Z = 2980 km;
        // pymap3d 3.2.0 ecef2geodetic: 27.992415475 N, 86.932790432 E, 9027.026651 m.
        let got = ecef_to_geodetic(Vector3::new(302e3, 5636e3, 2980e3));
        assert_geo_near(got, Geodetic::new(27.992_415_475, 86.932_790_432, 9_027.026_651), 2e-3);
        // Poles and equator.
        let pole = ecef_to_geodetic(Vector3::new(0.0, 0.0, 6_356_752.314_245 + 10.0));
        assert!((pole.lat_deg - 90.0).abs() < 1e-12 && (pole.alt_m - 10.0).abs() < 1e-6, "{pole:?}");
        let south = ecef_to_geodetic(Vector3::new(0.0, 0.0, -6_356_752.314_245));
        assert!((south.lat_deg + 90.0).abs() < 1e-12 && south.alt_m.abs() < 1e-6, "{south:?}");
        let eq = ecef_to_geodetic(Vector3::new(0.0, -6_378_137.0 - 5.0, 0.0));
        assert_geo_near(eq, Geodetic::new(0.0, -90.0, 5.0), 1e-6);
    }

    #[test]
    fn round_trip_is_exact_everywhere() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for _ in 0..20_000 {
            let g = Geodetic::new(
                rng.random_range(-90.0..=90.0),
                rng.random_range(-179.999..=180.0),
                rng.random_range(-500.0..=100_000.0),
            );
            let back = ecef_to_geodetic(geodetic_to_ecef(g));
            assert_geo_near(back, g, 1e-5);
            if g.lat_deg.abs() < 89.9 {
                assert!((back.lon_deg - g.lon_deg).abs() < 1e-9, "{g:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn enu_at_a_farm_origin_matches_pymap3d() {
        // A farm in Sri Lanka's dry zone; values from pymap3d 3.2.0 (geodetic2enu, enu2geodetic).
        let frame = EnuFrame::new(Geodetic::new(7.95, 80.75, 180.0));
        // A point ~10.2 km away (6.6 km east, 7.7 km north).
        let enu = frame.geodetic_to_enu(Geodetic::new(8.02, 80.81, 240.0));
        assert_vec_near(enu, [6_614.521_974, 7_742.469_701, 51.840_614], 1e-3);
        let g = frame.enu_to_geodetic(Vector3::new(7000.0, -7000.0, 35.0));
        assert_geo_near(g, Geodetic::new(7.886_703_563_1, 80.813_476_325_9, 222.707_136), 1e-3);
        // pymap3d's own test origin (42, -82, 200): enu of (42.002582, -81.997752, 1139.7018).
        let frame = EnuFrame::new(Geodetic::new(42.0, -82.0, 200.0));
        let enu = frame.geodetic_to_enu(Geodetic::new(42.002_582, -81.997_752, 1_139.701_8));
        assert_vec_near(enu, [186.274_212, 286.845_088, 939.692_621], 1e-3);
    }

    #[test]
    fn enu_axes_and_origin() {
        let origin = Geodetic::new(-1.3, 36.8, 1650.0);
        let frame = EnuFrame::new(origin);
        assert_vec_near(frame.geodetic_to_enu(origin), [0.0, 0.0, 0.0], 1e-9);
        // Straight up is +U only.
        let up = frame.geodetic_to_enu(Geodetic { alt_m: 2650.0, ..origin });
        assert_vec_near(up, [0.0, 0.0, 1000.0], 1e-6);
        // Same meridian, further north: no east component, positive north, negative up (curvature).
        let n = frame.geodetic_to_enu(Geodetic { lat_deg: -1.2, ..origin });
        assert!(n.x.abs() < 1e-6 && n.y > 11_000.0 && n.y < 11_100.0 && n.z < 0.0, "{n:?}");
        // The rotation preserves distances.
        let p = geodetic_to_ecef(Geodetic::new(-1.35, 36.87, 1600.0));
        let d_ecef = (p - geodetic_to_ecef(origin)).norm();
        assert!((frame.ecef_to_enu(p).norm() - d_ecef).abs() < 1e-6);
    }

    #[test]
    fn enu_round_trip_within_a_millimetre_over_ten_kilometres() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2_000 {
            let origin = Geodetic::new(
                rng.random_range(-80.0..80.0),
                rng.random_range(-180.0..180.0),
                rng.random_range(0.0..3000.0),
            );
            let frame = EnuFrame::new(origin);
            let enu = Vector3::new(
                rng.random_range(-10_000.0..10_000.0),
                rng.random_range(-10_000.0..10_000.0),
                rng.random_range(-200.0..500.0),
            );
            let g = frame.enu_to_geodetic(enu);
            let back = frame.geodetic_to_enu(g);
            assert!((back - enu).norm() < 1e-3, "{origin:?} {enu:?} -> {back:?}");
            let g_back = frame.enu_to_geodetic(frame.geodetic_to_enu(g));
            assert_geo_near(g_back, g, 1e-3);
        }
    }
}
