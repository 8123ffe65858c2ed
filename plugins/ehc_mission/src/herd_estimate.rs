//! One estimate of the herd from both sensors: the collar's GPS fixes and the camera's tracks,
//! fused in a linear Kalman filter.
//!
//! # The model
//! The state is, per ground axis, `x = [p, v, b]`: the herd's centre `p` (the mean of its
//! members), its velocity `v`, and the **collar offset** `b`, where the collared elephant (the
//! matriarch) stands relative to that centre. The two axes share one covariance: every noise
//! below is isotropic, so the 6-state filter is exactly two 3-state filters with the same gain.
//!
//! * **Motion**: constant velocity driven by white acceleration of density `q_a`
//!   (`acceleration_std_m_s2`, an elephant family changing pace or direction), the offset a
//!   random walk of `q_b` (`offset_walk_m_per_sqrt_s`: the matriarch moves within her family).
//!   Over `dt`: `F = [[1, dt, 0], [0, 1, 0], [0, 0, 1]]`,
//!   `Q = q_a²·[[dt³/3, dt²/2, 0], [dt²/2, dt, 0], [0, 0, 0]] + q_b²·dt·e₃e₃ᵀ`.
//! * **Collar fix**: `z = p + b − L·v + w`, the matriarch's position `L` seconds before the
//!   report arrived (`collar_latency_s`: the fix's age in the collar and the radio hop), with
//!   per-axis noise `σ = HDOP·UERE/√2` (the standard DOP model: UERE the user-equivalent range
//!   error, `collar_uere_m`, HDOP the fix's own). A fix says nothing about `p` and `b` apart:
//!   with the collar alone, the centre is the collar less the offset last learnt.
//! * **Camera**: the ground points of the herd's tracks (box centres through the camera model),
//!   their mean (with the members remembered out of view) a measurement `z = p + w` of noise
//!   `σ = camera_std_m + camera_std_per_m·R + member_spread_m/√n` at horizontal range `R` with
//!   `n` members counted (a pixel's footprint and the box's jitter grow with range; the mean of
//!   the few members a weak detector finds is off the family's centre by about the members'
//!   spread over √n).
//!
//! Seeing both sensors teaches the filter the offset, so when the camera loses the family the
//! centre it holds the stand-off from is the collar less that offset, not the collar itself.
//!
//! # Members and extent
//! The members are the tracks of the latest camera sighting; the extent is the largest distance
//! of a seen member from the centre, and the **rear** is how far the rearmost seen member trails
//! the collar along the herd's motion (both kept from the latest sighting): with the camera gone,
//! the mission expels on the collar plus that rear.
//!
//! # Invariants
//! The covariance stays symmetric and positive definite (each update is a scalar Joseph-free
//! update of a positive definite matrix by a positive measurement variance); a measurement older
//! than the estimate is folded in at the estimate's time (its age in the latency); non-finite
//! input is ignored.
use bevy::math::Vec2;
use serde::Deserialize;

/// The sensor noise the filter assumes (`[mission.herd.estimate]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateNoise {
    /// White acceleration of the herd's centre, m/s² per √Hz.
    pub acceleration_std_m_s2: f32,
    /// Random walk of the collar's offset from the herd's centre, m per √s.
    pub offset_walk_m_per_sqrt_s: f32,
    /// The offset's spread before the camera has seen the family, metres (1σ per axis).
    pub initial_offset_std_m: f32,
    /// The collar's GPS user-equivalent range error, metres (1σ).
    pub collar_uere_m: f32,
    /// Age of a collar's fix when its report arrives, seconds.
    pub collar_latency_s: f32,
    /// Camera centre noise at zero range, metres (1σ per axis).
    pub camera_std_m: f32,
    /// Camera centre noise growth with range, metres per metre.
    pub camera_std_per_m: f32,
    /// Spread of a family's members about its centre, metres (1σ per axis): the camera's centre
    /// from `n` members is off by this over √n.
    pub member_spread_m: f32,
}

impl Default for EstimateNoise {
    fn default() -> Self {
        Self {
            acceleration_std_m_s2: 0.5,
            offset_walk_m_per_sqrt_s: 0.3,
            initial_offset_std_m: 6.0,
            collar_uere_m: 3.0,
            collar_latency_s: 0.05,
            camera_std_m: 0.3,
            camera_std_per_m: 0.02,
            member_spread_m: 0.0,
        }
    }
}

impl ehc_core::config::Validate for EstimateNoise {
    fn validate(&self, v: &mut ehc_core::config::Validator) {
        v.range("acceleration_std_m_s2", self.acceleration_std_m_s2.into(), 0.001, 20.0);
        v.range("offset_walk_m_per_sqrt_s", self.offset_walk_m_per_sqrt_s.into(), 0.0, 20.0);
        v.range("initial_offset_std_m", self.initial_offset_std_m.into(), 0.0, 200.0);
        v.range("collar_uere_m", self.collar_uere_m.into(), 0.1, 100.0);
        v.range("collar_latency_s", self.collar_latency_s.into(), 0.0, 10.0);
        v.range("camera_std_m", self.camera_std_m.into(), 0.01, 50.0);
        v.range("camera_std_per_m", self.camera_std_per_m.into(), 0.0, 1.0);
        v.range("member_spread_m", self.member_spread_m.into(), 0.0, 100.0);
    }
}

type Mat3 = [[f64; 3]; 3];

/// The fused herd estimate (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct HerdFilter {
    noise: EstimateNoise,
    /// Per axis (east, north): `[p, v, b]`.
    x: [[f64; 3]; 2],
    p: Mat3,
    stamp_s: f64,
    /// When a collar fix was last folded in.
    pub last_collar_s: Option<f64>,
    /// When a camera sighting was last folded in.
    pub last_camera_s: Option<f64>,
    /// The tracks of the latest camera sighting.
    pub members: Vec<u64>,
    /// Largest distance of a seen member from the centre at the latest sighting, metres.
    pub extent_m: Option<f32>,
    /// How far the rearmost seen member trailed the collar along the motion, metres.
    pub rear_behind_collar_m: Option<f32>,
}

impl HerdFilter {
    /// A filter that believes the herd's centre is at `position_m` within `position_std_m`, at
    /// rest within `velocity_std_m_s`, with the collar's offset unknown within the configured
    /// initial spread.
    pub fn new(
        noise: EstimateNoise,
        position_m: Vec2,
        position_std_m: f32,
        velocity_std_m_s: f32,
        stamp_s: f64,
    ) -> Self {
        let mut p = [[0.0; 3]; 3];
        p[0][0] = f64::from(position_std_m).powi(2);
        p[1][1] = f64::from(velocity_std_m_s).powi(2);
        p[2][2] = f64::from(noise.initial_offset_std_m).powi(2);
        Self {
            noise,
            x: [[f64::from(position_m.x), 0.0, 0.0], [f64::from(position_m.y), 0.0, 0.0]],
            p,
            stamp_s,
            last_collar_s: None,
            last_camera_s: None,
            members: Vec::new(),
            extent_m: None,
            rear_behind_collar_m: None,
        }
    }

    /// When the estimate is for.
    pub fn stamp_s(&self) -> f64 {
        self.stamp_s
    }

    /// The herd's centre predicted to `now_s` (no further back than the estimate).
    pub fn centre_at(&self, now_s: f64) -> Vec2 {
        let dt = (now_s - self.stamp_s).max(0.0);
        Vec2::new((self.x[0][0] + self.x[0][1] * dt) as f32, (self.x[1][0] + self.x[1][1] * dt) as f32)
    }

    /// The herd's velocity, m/s.
    pub fn velocity_m_s(&self) -> Vec2 {
        Vec2::new(self.x[0][1] as f32, self.x[1][1] as f32)
    }

    /// The collar's offset from the centre, metres.
    pub fn collar_offset_m(&self) -> Vec2 {
        Vec2::new(self.x[0][2] as f32, self.x[1][2] as f32)
    }

    /// Where the collared elephant is predicted at `now_s`.
    pub fn collar_at(&self, now_s: f64) -> Vec2 {
        self.centre_at(now_s) + self.collar_offset_m()
    }

    /// 1σ of the centre, metres per axis (at the estimate's time).
    pub fn centre_std_m(&self) -> f32 {
        self.p[0][0].sqrt() as f32
    }

    /// 1σ of the collar's predicted position (centre plus offset), metres per axis.
    pub fn collar_std_m(&self) -> f32 {
        (self.p[0][0] + 2.0 * self.p[0][2] + self.p[2][2]).max(0.0).sqrt() as f32
    }

    /// Advance the estimate to `now_s` (nothing if it is not later).
    pub fn predict(&mut self, now_s: f64) {
        let dt = now_s - self.stamp_s;
        if !dt.is_finite() || dt <= 0.0 {
            return;
        }
        for x in &mut self.x {
            x[0] += x[1] * dt;
        }
        let p = self.p;
        // F·P·Fᵀ with F = [[1, dt, 0], [0, 1, 0], [0, 0, 1]].
        let mut n = p;
        n[0][0] = p[0][0] + dt * (p[0][1] + p[1][0]) + dt * dt * p[1][1];
        n[0][1] = p[0][1] + dt * p[1][1];
        n[1][0] = n[0][1];
        n[0][2] = p[0][2] + dt * p[1][2];
        n[2][0] = n[0][2];
        let qa = f64::from(self.noise.acceleration_std_m_s2).powi(2);
        let qb = f64::from(self.noise.offset_walk_m_per_sqrt_s).powi(2);
        n[0][0] += qa * dt.powi(3) / 3.0;
        n[0][1] += qa * dt * dt / 2.0;
        n[1][0] += qa * dt * dt / 2.0;
        n[1][1] += qa * dt;
        n[2][2] += qb * dt;
        self.p = n;
        self.stamp_s = now_s;
    }

    /// Fold in a collar fix at `fix_m` received at `stamp_s` with dilution `hdop`.
    pub fn update_collar(&mut self, fix_m: Vec2, hdop: f32, stamp_s: f64) {
        if !fix_m.is_finite() || hdop.is_nan() || hdop <= 0.0 || !stamp_s.is_finite() {
            return;
        }
        self.predict(stamp_s);
        let lag = f64::from(self.noise.collar_latency_s) + (self.stamp_s - stamp_s).max(0.0);
        let sigma = f64::from(hdop * self.noise.collar_uere_m) / std::f64::consts::SQRT_2;
        self.update([1.0, -lag, 1.0], [f64::from(fix_m.x), f64::from(fix_m.y)], sigma * sigma);
        self.last_collar_s = Some(self.last_collar_s.map_or(stamp_s, |t| t.max(stamp_s)));
    }

    /// Fold in the camera's sighting of the herd: its centre `centre_m` (the mean of its members'
    /// ground points and of those remembered out of view, `counted` in all), seen from `range_m`
    /// at `stamp_s`, its seen tracks `members` (id, ground point).
    pub fn update_camera(
        &mut self,
        centre_m: Vec2,
        range_m: f32,
        counted: usize,
        members: &[(u64, Vec2)],
        stamp_s: f64,
    ) {
        if !centre_m.is_finite() || !range_m.is_finite() || !stamp_s.is_finite() {
            return;
        }
        self.predict(stamp_s);
        let n = counted.max(members.len()).max(1) as f32;
        let sigma = f64::from(
            self.noise.camera_std_m
                + self.noise.camera_std_per_m * range_m.max(0.0)
                + self.noise.member_spread_m / n.sqrt(),
        );
        self.update([1.0, 0.0, 0.0], [f64::from(centre_m.x), f64::from(centre_m.y)], sigma * sigma);
        self.last_camera_s = Some(self.last_camera_s.map_or(stamp_s, |t| t.max(stamp_s)));
        if !members.is_empty() {
            self.members = members.iter().map(|m| m.0).collect();
            let centre = self.centre_at(self.stamp_s);
            self.extent_m = members.iter().map(|m| m.1.distance(centre)).reduce(f32::max);
            let ahead = self.velocity_m_s().normalize_or_zero();
            let collar = self.collar_at(self.stamp_s);
            if ahead != Vec2::ZERO {
                self.rear_behind_collar_m =
                    members.iter().map(|m| (collar - m.1).dot(ahead)).reduce(f32::max).map(|r| r.max(0.0));
            }
        }
    }

    /// The track among `points` (id, ground point) that is the collared elephant: the nearest to
    /// the collar's predicted position at `now_s`, if within the 99% gate of the prediction's and
    /// a camera point's spread together (`gate_sigmas` standard deviations per axis).
    pub fn collared_track(
        &self,
        points: &[(u64, Vec2)],
        now_s: f64,
        range_m: f32,
        gate_sigmas: f32,
    ) -> Option<u64> {
        let collar = self.collar_at(now_s);
        let dt = (now_s - self.stamp_s).max(0.0) as f32;
        let drift = self.p[1][1].sqrt() as f32 * dt;
        let camera = self.noise.camera_std_m + self.noise.camera_std_per_m * range_m;
        let sigma = (self.collar_std_m().powi(2) + drift * drift + camera * camera).sqrt();
        points
            .iter()
            .map(|(id, p)| (*id, p.distance(collar)))
            .filter(|(_, d)| *d <= gate_sigmas * sigma)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id)
    }

    /// One scalar update per axis with measurement row `h`, values `z` (east, north) and variance
    /// `r`.
    fn update(&mut self, h: [f64; 3], z: [f64; 2], r: f64) {
        let p = self.p;
        let ph: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| p[i][j] * h[j]).sum());
        let s = (0..3).map(|i| h[i] * ph[i]).sum::<f64>() + r;
        if !s.is_finite() || s <= 0.0 {
            return;
        }
        let k: [f64; 3] = std::array::from_fn(|i| ph[i] / s);
        for (axis, x) in self.x.iter_mut().enumerate() {
            let innovation = z[axis] - (0..3).map(|i| h[i] * x[i]).sum::<f64>();
            for i in 0..3 {
                x[i] += k[i] * innovation;
            }
        }
        // P − K·(H·P), kept symmetric.
        let n: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| p[i][j] - k[i] * ph[j]));
        self.p = std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (n[i][j] + n[j][i])));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gauss(rng: &mut ChaCha8Rng) -> f32 {
        // Box-Muller.
        let (u, v): (f32, f32) = (rng.random_range(1e-6..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }

    /// A family walking at 1.2 m/s along a gentle curve that speeds up to 3 m/s over 10 s from
    /// t = 60 s, its matriarch leading it by 6 m (and swaying 1.5 m within it); truth at `t`.
    fn truth(t: f64) -> (Vec2, Vec2) {
        let t = t as f32;
        // Distance along the path: 1.2 m/s, then a ramp to 3 m/s between 60 and 70 s.
        let ramp = (t - 60.0).clamp(0.0, 10.0);
        let along = 1.2 * t + 0.09 * ramp * ramp + 1.8 * (t - 70.0).max(0.0);
        let centre = Vec2::new(along, 20.0 * (along / 80.0).sin());
        let heading = Vec2::new(1.0, 0.25 * (along / 80.0).cos()).normalize();
        let matriarch = centre + heading * 6.0 + heading.perp() * 1.5 * (t / 17.0).sin();
        (centre, matriarch)
    }

    /// RMS error of the centre against the truth over 120 s, for a filter fed the collar at
    /// 1 Hz (`collar`), the camera at 10 Hz (`camera`; `camera_gap` seconds without it from t =
    /// 60 s).
    fn rms_error(collar: bool, camera: bool, camera_gap: f64, seed: u64) -> f32 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // The camera here sees the whole family: its centre carries no subset's offset.
        let noise = EstimateNoise { member_spread_m: 0.0, ..EstimateNoise::default() };
        let (c0, _) = truth(0.0);
        let mut f = HerdFilter::new(noise, c0, 20.0, 2.0, 0.0);
        let (mut sum, mut n) = (0.0f64, 0u32);
        let gps_sigma = 1.2 * 3.0 / std::f32::consts::SQRT_2;
        for k in 1..=3600 {
            let t = f64::from(k) / 30.0;
            let (c, m) = truth(t);
            if collar && k % 30 == 0 {
                let fix = m + Vec2::new(gauss(&mut rng), gauss(&mut rng)) * gps_sigma;
                f.update_collar(fix, 1.2, t);
            }
            let camera_on = camera && !(t >= 60.0 && t < 60.0 + camera_gap);
            if camera_on && k % 3 == 0 {
                let range = 18.0;
                let sigma = noise.camera_std_m + noise.camera_std_per_m * range;
                let seen = c + Vec2::new(gauss(&mut rng), gauss(&mut rng)) * sigma;
                f.update_camera(seen, range, 2, &[(1, m), (2, c - (m - c))], t);
            }
            f.predict(t);
            if t > 20.0 {
                sum += f64::from(f.centre_at(t).distance_squared(c));
                n += 1;
            }
        }
        (sum / f64::from(n)).sqrt() as f32
    }

    #[test]
    fn fused_is_no_worse_than_the_better_sensor_alone() {
        for seed in 1..=5 {
            let collar_only = rms_error(true, false, 0.0, seed);
            let camera_only = rms_error(false, true, 0.0, seed);
            let both = rms_error(true, true, 0.0, seed);
            assert!(both <= collar_only.min(camera_only) * 1.02, "{both} vs {collar_only} / {camera_only}");
            // With the camera, the centre is within about its noise; the collar alone is off by
            // the matriarch's lead (6 m), which nothing but the camera can tell.
            assert!(camera_only < 1.0 && collar_only > 4.0, "{camera_only} {collar_only}");
        }
    }

    #[test]
    fn the_offset_learnt_with_the_camera_carries_a_collar_only_stretch() {
        // The camera lost for 40 s from t = 60 s: the fused estimate holds the centre on the
        // collar less the offset it learnt; a filter that never saw the camera is off by the lead.
        for seed in 1..=5 {
            let gap = rms_error(true, true, 40.0, seed);
            let collar_only = rms_error(true, false, 0.0, seed);
            assert!(gap < 0.5 * collar_only, "{gap} vs {collar_only}");
        }
    }

    #[test]
    fn velocity_and_the_collar_point_converge_on_a_steady_walk() {
        let mut f = HerdFilter::new(EstimateNoise::default(), Vec2::ZERO, 10.0, 2.0, 0.0);
        let v = Vec2::new(1.0, -0.5);
        let offset = Vec2::new(3.0, 1.0);
        for k in 1..=600 {
            let t = f64::from(k) * 0.1;
            let c = v * t as f32;
            if k % 10 == 0 {
                f.update_collar(c + offset, 1.0, t);
            }
            f.update_camera(c, 18.0, 1, &[(7, c + offset)], t);
        }
        assert!((f.velocity_m_s() - v).length() < 0.05, "{:?}", f.velocity_m_s());
        assert!((f.collar_offset_m() - offset).length() < 0.2, "{:?}", f.collar_offset_m());
        assert!((f.centre_at(60.0) - v * 60.0).length() < 0.1);
        assert!(f.centre_std_m() > 0.0 && f.centre_std_m() < 0.5);
        // The collared track is the one on the collar's point; one 15 m away is not.
        let c = v * 60.0;
        let points = [(3, c + offset + Vec2::new(0.5, 0.0)), (4, c + offset + Vec2::new(15.0, 0.0))];
        assert_eq!(f.collared_track(&points, 60.0, 18.0, 3.0), Some(3));
        assert_eq!(f.collared_track(&points[1..], 60.0, 18.0, 3.0), None);
        // Members, extent, rear: the member on the collar is ahead of the centre (v's direction).
        assert_eq!(f.members, vec![7]);
        assert!((f.extent_m.unwrap() - offset.length()).abs() < 0.3);
    }

    #[test]
    fn collar_only_puts_the_collar_point_on_the_fixes_and_bad_input_is_ignored() {
        // Started 3 m from the fixes: the collar's point goes onto them; how the 3 m split between
        // the centre and the offset is a matter of their priors (nothing but a camera tells).
        let mut f = HerdFilter::new(EstimateNoise::default(), Vec2::new(52.0, 48.0), 5.0, 2.0, 0.0);
        for k in 1..=30 {
            f.update_collar(Vec2::new(50.0, 50.0), 1.2, f64::from(k));
        }
        assert!((f.collar_at(30.0) - Vec2::new(50.0, 50.0)).length() < 0.3, "{:?}", f.collar_at(30.0));
        assert!((f.centre_at(30.0) - Vec2::new(50.0, 50.0)).length() < 3.0, "{:?}", f.centre_at(30.0));
        let before = f.clone();
        f.update_collar(Vec2::new(f32::NAN, 0.0), 1.2, 31.0);
        f.update_collar(Vec2::ZERO, 0.0, 31.0);
        f.update_camera(Vec2::new(0.0, f32::INFINITY), 10.0, 0, &[], 31.0);
        assert_eq!(f, before);
        // An old report is folded in at the estimate's time with its age as latency.
        f.update_collar(Vec2::new(50.0, 50.0), 1.2, 10.0);
        assert_eq!(f.stamp_s(), 30.0);
        assert!(f.centre_std_m().is_finite() && f.collar_std_m() > 0.0);
    }
}
