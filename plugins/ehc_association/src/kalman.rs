//! The corner Kalman filter: constant velocity on a box's two corners, with coupled velocities.
//!
//! State `x = [x_tl, y_tl, x_br, y_br, vx_tl, vy_tl, vx_br, vy_br]` (pixels, pixels per second),
//! measurement `z = [x_tl, y_tl, x_br, y_br]` (pixels). Image axes: x right, y down.
//!
//! # Motion model (the paper's "Motion Model")
//! Each corner moves with a blend of its own velocity and the opposite corner's, so a box keeps
//! its shape unless the measurements say otherwise:
//! ```text
//! x_tl += (λ·vx_tl + (1−λ)·vx_br)·Δt      x_br += (λ·vx_br + (1−λ)·vx_tl)·Δt
//! y_tl += (λ·vy_tl + (1−λ)·vy_br)·Δt      y_br += (λ·vy_br + (1−λ)·vy_tl)·Δt
//! ```
//! velocities constant; λ = 0.6 in the paper. λ = 1 is four independent constant-velocity corners.
//!
//! # Noise, scaled with the box (why and how much)
//! Detector error and apparent motion both grow with the object's size in the image (a near
//! elephant is big and moves many pixels; a far one is small and moves few), so every standard
//! deviation is a fraction of the box's extent along its axis: width for x coordinates, height for
//! y. This is DeepSORT's choice (Wojke et al. 2017, std = height/20 for position), per axis here
//! because the state is corners rather than centre/aspect/height. With `w` the width (x) or height
//! (y), both clamped to at least [`MIN_BOX_EXTENT_PX`]:
//! * measurement `R = diag((k_meas·w)²)` per corner coordinate, from the predicted box (as
//!   DeepSORT: the gate then depends only on the track, and one factorisation serves all
//!   detections);
//! * process, per coordinate and its velocity, for a step of Δt seconds: a random walk on the
//!   corner, variance `(k_pos·w)²·Δt`, for shape and size changes the velocity does not explain;
//!   plus continuous white-noise acceleration of spectral density `q = (k_acc·w)²`, which adds
//!   `q·[[Δt³/3, Δt²/2], [Δt²/2, Δt]]` to (corner, velocity) (Bar-Shalom et al. 2001, §6.2.2).
//!   Being defined per second, the same values serve 10 Hz and 30 Hz cameras;
//! * a new track starts at the measured corners with covariance `R` on positions and
//!   `(k_vel0·w)²` on velocities (nothing is known about its velocity).
//!
//! Default values ([`crate::AssociationConfig`], tuned on MOT15, see the crate docs):
//! * `k_meas = 0.2`: a corner of a detector box is off by about a fifth of the box's extent
//!   (a corner is less certain than the centre DeepSORT's 1/20 describes; with 1/20 the χ² gate
//!   rejected a large share of true matches on MOT15);
//! * `k_pos = 0.3` per √s (≈ DeepSORT's h/20 per frame at 30 Hz: 0.05·√30 = 0.27);
//! * `k_acc = 4.5` per s^1.5: over one 1/30 s frame a corner's velocity becomes uncertain by a
//!   further `4.5·w·√(1/30) ≈ 0.8·w` per second, so the next frame's displacement by ≈ 3% of the
//!   box: people (and elephants) start, stop and turn;
//! * `k_vel0 = 2.0` per s: a new object may be moving two box extents per second either way.
//!
//! Fixed-size `nalgebra` on the stack throughout: no allocation. The 8×8 prediction is done by
//! 4×4 blocks and the update on one triangle (both exactly the textbook formulas, cheaper).
use ehc_core::messages::PixelBox;
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};

/// The 8-element state `[x_tl, y_tl, x_br, y_br, vx_tl, vy_tl, vx_br, vy_br]`.
pub type CornerState = SVector<f64, 8>;
/// Covariance of a [`CornerState`].
pub type CornerCovariance = SMatrix<f64, 8, 8>;
/// Four box corners `[x_tl, y_tl, x_br, y_br]`, pixels: the measurement.
pub type Corners = SVector<f64, 4>;
/// Covariance in measurement space (of [`Corners`]), pixels².
pub type CornersCovariance = SMatrix<f64, 4, 4>;

/// Smallest box extent used to scale noise, pixels, so a zero-size box still has positive noise.
pub const MIN_BOX_EXTENT_PX: f64 = 1.0;

/// The noise and motion parameters of [`CornerKalman`] (see the module docs for their meaning).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerNoise {
    /// λ, weight of a corner's own velocity in its motion (the rest is the other corner's).
    pub coupling_lambda: f64,
    /// `k_meas`: measurement standard deviation per pixel of box extent.
    pub measurement_std_per_extent: f64,
    /// `k_pos`: corner random-walk standard deviation after one second, per pixel of extent.
    pub position_std_per_extent_sqrt_s: f64,
    /// `k_acc`: white-noise acceleration density, as a standard deviation per pixel of extent
    /// (pixels / s^1.5 per pixel).
    pub acceleration_std_per_extent: f64,
    /// `k_vel0`: initial velocity standard deviation per pixel of extent, 1/s.
    pub initial_velocity_std_per_extent: f64,
}

/// A track's filter state and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerKalman {
    state: CornerState,
    covariance: CornerCovariance,
}

/// A track's prediction in measurement space, ready for gating and update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerProjection {
    /// Predicted corners `H·x`.
    pub corners: Corners,
    /// Measurement noise `R` used (scaled with the predicted box).
    pub measurement_noise: CornersCovariance,
    /// Inverse of the innovation covariance `S = H·P·Hᵀ + R`.
    pub innovation_cov_inv: CornersCovariance,
}

impl CornerProjection {
    /// Squared Mahalanobis distance of `measured` from the prediction, `yᵀ·S⁻¹·y`.
    pub fn mahalanobis_sq(&self, measured: &Corners) -> f64 {
        let y = measured - self.corners;
        y.dot(&(self.innovation_cov_inv * y))
    }

    /// The predicted box.
    pub fn pixel_box(&self) -> PixelBox {
        corners_to_box(&self.corners)
    }
}

/// The corners of `b` as a measurement.
pub fn box_to_corners(b: &PixelBox) -> Corners {
    Corners::new(f64::from(b.x_min), f64::from(b.y_min), f64::from(b.x_max), f64::from(b.y_max))
}

/// The box spanned by `c` (corners re-ordered if the filter has crossed them).
pub fn corners_to_box(c: &Corners) -> PixelBox {
    PixelBox {
        x_min: c[0].min(c[2]) as f32,
        y_min: c[1].min(c[3]) as f32,
        x_max: c[0].max(c[2]) as f32,
        y_max: c[1].max(c[3]) as f32,
    }
}

/// Width and height of the box `c` for noise scaling, each at least [`MIN_BOX_EXTENT_PX`].
fn extents_px(c: &Corners) -> (f64, f64) {
    let w = (c[2] - c[0]).abs();
    let h = (c[3] - c[1]).abs();
    let clamp = |e: f64| if e.is_finite() { e.max(MIN_BOX_EXTENT_PX) } else { MIN_BOX_EXTENT_PX };
    (clamp(w), clamp(h))
}

/// Extent (width or height) that scales state coordinate `i` (0..4: x, y, x, y).
fn extent_of(i: usize, width_px: f64, height_px: f64) -> f64 {
    if i.is_multiple_of(2) { width_px } else { height_px }
}

/// The transition matrix `F` for a step of `dt_s` seconds with coupling `lambda`.
pub fn transition(dt_s: f64, lambda: f64) -> CornerCovariance {
    let mut f = CornerCovariance::identity();
    let own = lambda * dt_s;
    let other = (1.0 - lambda) * dt_s;
    for i in 0..4 {
        // Velocity of the same coordinate of the other corner: tl <-> br is index ±2.
        let opposite = (i + 2) % 4;
        f[(i, 4 + i)] = own;
        f[(i, 4 + opposite)] = other;
    }
    f
}

/// Measurement noise `R` for a box with corners `c`.
pub fn measurement_noise(c: &Corners, noise: &CornerNoise) -> CornersCovariance {
    let (w, h) = extents_px(c);
    let mut r = CornersCovariance::zeros();
    for i in 0..4 {
        let std = noise.measurement_std_per_extent * extent_of(i, w, h);
        r[(i, i)] = std * std;
    }
    r
}

/// Process noise `Q` for a step of `dt_s` seconds of a box with corners `c`.
pub fn process_noise(c: &Corners, dt_s: f64, noise: &CornerNoise) -> CornerCovariance {
    let (w, h) = extents_px(c);
    let mut q = CornerCovariance::zeros();
    let (dt, dt2, dt3) = (dt_s, dt_s * dt_s, dt_s * dt_s * dt_s);
    for i in 0..4 {
        let e = extent_of(i, w, h);
        let walk = (noise.position_std_per_extent_sqrt_s * e).powi(2);
        let accel = (noise.acceleration_std_per_extent * e).powi(2);
        q[(i, i)] = walk * dt + accel * dt3 / 3.0;
        q[(i, 4 + i)] = accel * dt2 / 2.0;
        q[(4 + i, i)] = accel * dt2 / 2.0;
        q[(4 + i, 4 + i)] = accel * dt;
    }
    q
}

fn symmetrize(p: &mut CornerCovariance) {
    for r in 0..8 {
        for c in (r + 1)..8 {
            let m = 0.5 * (p[(r, c)] + p[(c, r)]);
            p[(r, c)] = m;
            p[(c, r)] = m;
        }
    }
}

/// Inverse of a symmetric positive definite 4×4 matrix through its Cholesky factor `L`
/// (`S⁻¹ = L⁻ᵀ·L⁻¹`); `None` if `s` is not positive definite or anything is not finite.
/// Written out because nalgebra's general-size triangular solves cost several times more here.
pub fn spd_inverse4(s: &CornersCovariance) -> Option<CornersCovariance> {
    let mut l = CornersCovariance::zeros();
    for i in 0..4 {
        for j in 0..=i {
            let mut sum = s[(i, j)];
            for k in 0..j {
                sum -= l[(i, k)] * l[(j, k)];
            }
            if i == j {
                // Also false for NaN.
                if !(sum > 0.0 && sum.is_finite()) {
                    return None;
                }
                l[(i, i)] = sum.sqrt();
            } else {
                l[(i, j)] = sum / l[(j, j)];
            }
        }
    }
    let mut l_inv = CornersCovariance::zeros();
    for i in 0..4 {
        l_inv[(i, i)] = 1.0 / l[(i, i)];
        for j in 0..i {
            let mut sum = 0.0;
            for k in j..i {
                sum += l[(i, k)] * l_inv[(k, j)];
            }
            l_inv[(i, j)] = -sum / l[(i, i)];
        }
    }
    let mut inv = CornersCovariance::zeros();
    for i in 0..4 {
        for j in 0..=i {
            let mut sum = 0.0;
            for k in i..4 {
                sum += l_inv[(k, i)] * l_inv[(k, j)];
            }
            inv[(i, j)] = sum;
            inv[(j, i)] = sum;
        }
    }
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// Where a homography `h` sends the point `p`, and its Jacobian there; `None` if `p` goes to
/// infinity (or behind the camera's horizon) or anything is not finite.
pub fn warp_point(h: &Matrix3<f64>, p: Vector2<f64>) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let w = h[(2, 0)] * p.x + h[(2, 1)] * p.y + h[(2, 2)];
    if !w.is_finite() || w.abs() < 1e-12 {
        return None;
    }
    let x = (h[(0, 0)] * p.x + h[(0, 1)] * p.y + h[(0, 2)]) / w;
    let y = (h[(1, 0)] * p.x + h[(1, 1)] * p.y + h[(1, 2)]) / w;
    // d(x')/d(x, y) = (h_0j − x'·h_2j) / w, likewise for y'.
    let jacobian = Matrix2::new(
        (h[(0, 0)] - x * h[(2, 0)]) / w,
        (h[(0, 1)] - x * h[(2, 1)]) / w,
        (h[(1, 0)] - y * h[(2, 0)]) / w,
        (h[(1, 1)] - y * h[(2, 1)]) / w,
    );
    let out = Vector2::new(x, y);
    (out.iter().chain(jacobian.iter()).all(|v| v.is_finite())).then_some((out, jacobian))
}

impl CornerKalman {
    /// A new track at the measured corners `z`: position covariance `R`, velocity zero with a
    /// broad prior.
    pub fn new(z: &Corners, noise: &CornerNoise) -> Self {
        let mut state = CornerState::zeros();
        state.fixed_rows_mut::<4>(0).copy_from(z);
        let r = measurement_noise(z, noise);
        let (w, h) = extents_px(z);
        let mut covariance = CornerCovariance::zeros();
        covariance.fixed_view_mut::<4, 4>(0, 0).copy_from(&r);
        for i in 0..4 {
            let std = noise.initial_velocity_std_per_extent * extent_of(i, w, h);
            covariance[(4 + i, 4 + i)] = std * std;
        }
        Self { state, covariance }
    }

    /// A filter with an explicit state and covariance (tests, replays).
    pub fn from_parts(state: CornerState, covariance: CornerCovariance) -> Self {
        Self { state, covariance }
    }

    /// The state.
    pub fn state(&self) -> &CornerState {
        &self.state
    }

    /// The state covariance.
    pub fn covariance(&self) -> &CornerCovariance {
        &self.covariance
    }

    /// The estimated corners.
    pub fn corners(&self) -> Corners {
        self.state.fixed_rows::<4>(0).into_owned()
    }

    /// The estimated box.
    pub fn pixel_box(&self) -> PixelBox {
        corners_to_box(&self.corners())
    }

    /// Diagonal of the corner covariance, pixels².
    pub fn corner_variance_px2(&self) -> [f64; 4] {
        [self.covariance[(0, 0)], self.covariance[(1, 1)], self.covariance[(2, 2)], self.covariance[(3, 3)]]
    }

    /// Predict `dt_s` seconds ahead: `x ← F·x`, `P ← F·P·Fᵀ + Q`. A negative or non-finite step
    /// is taken as zero.
    ///
    /// `F = [[I, G], [0, I]]` with `G = Δt·C` (the coupling block), so with `P = [[A, B], [Bᵀ, D]]`
    /// the product is computed by blocks, a quarter of the dense cost:
    /// `A ← A + G·Bᵀ + B·Gᵀ + G·D·Gᵀ`, `B ← B + G·D`, `D` unchanged.
    pub fn predict(&mut self, dt_s: f64, noise: &CornerNoise) {
        let dt_s = if dt_s.is_finite() && dt_s > 0.0 { dt_s } else { 0.0 };
        let q = process_noise(&self.corners(), dt_s, noise);
        let g: CornersCovariance =
            transition(dt_s, noise.coupling_lambda).fixed_view::<4, 4>(0, 4).into_owned();
        let velocity: Corners = self.state.fixed_rows::<4>(4).into_owned();
        let mut position = self.state.fixed_rows_mut::<4>(0);
        position += g * velocity;

        let a: CornersCovariance = self.covariance.fixed_view::<4, 4>(0, 0).into_owned();
        let b: CornersCovariance = self.covariance.fixed_view::<4, 4>(0, 4).into_owned();
        let d: CornersCovariance = self.covariance.fixed_view::<4, 4>(4, 4).into_owned();
        let gd = g * d;
        let g_bt = g * b.transpose();
        let a_new = a + g_bt + g_bt.transpose() + gd * g.transpose();
        let b_new = b + gd;
        self.covariance.fixed_view_mut::<4, 4>(0, 0).copy_from(&a_new);
        self.covariance.fixed_view_mut::<4, 4>(0, 4).copy_from(&b_new);
        self.covariance.fixed_view_mut::<4, 4>(4, 0).copy_from(&b_new.transpose());
        self.covariance += q;
        symmetrize(&mut self.covariance);
    }

    /// The prediction in measurement space (`H = [I₄ 0]`), with `S⁻¹`; `None` if `S` is not
    /// positive definite (a corrupted state).
    pub fn project(&self, noise: &CornerNoise) -> Option<CornerProjection> {
        let corners = self.corners();
        let measurement_noise = measurement_noise(&corners, noise);
        let s: CornersCovariance = self.covariance.fixed_view::<4, 4>(0, 0) + measurement_noise;
        let innovation_cov_inv = spd_inverse4(&s)?;
        innovation_cov_inv.iter().all(|v| v.is_finite()).then_some(CornerProjection {
            corners,
            measurement_noise,
            innovation_cov_inv,
        })
    }

    /// Correct with the measured corners `z`, given this filter's current `projection`:
    /// `K = P·Hᵀ·S⁻¹`, `x ← x + K·(z − H·x)`, `P ← P − K·(P·Hᵀ)ᵀ` (= `P − K·S·Kᵀ`, symmetric by
    /// construction; re-symmetrised against rounding). A measurement that is not finite is
    /// ignored (returns `false`).
    pub fn update(&mut self, z: &Corners, projection: &CornerProjection) -> bool {
        if !z.iter().all(|v| v.is_finite()) {
            return false;
        }
        // P·Hᵀ is the first four columns of P.
        let p_ht: SMatrix<f64, 8, 4> = self.covariance.fixed_columns::<4>(0).into_owned();
        let gain = p_ht * projection.innovation_cov_inv;
        self.state += gain * (z - projection.corners);
        // P − K·(P·Hᵀ)ᵀ on the upper triangle, mirrored: exactly symmetric, half the work.
        for r in 0..8 {
            for c in r..8 {
                let mut reduction = 0.0;
                for k in 0..4 {
                    reduction += gain[(r, k)] * p_ht[(c, k)];
                }
                let v = self.covariance[(r, c)] - reduction;
                self.covariance[(r, c)] = v;
                self.covariance[(c, r)] = v;
            }
        }
        true
    }

    /// Camera-motion compensation: move the track from the previous frame's image into the
    /// current one with the background homography `h` (previous → current pixels).
    ///
    /// Each corner is mapped by `h`; each corner's velocity, and the covariance, by the
    /// Jacobian `J` of the mapping at that corner (first-order, as an extended Kalman filter):
    /// `P ← T·P·Tᵀ` with `T = diag(J_tl, J_br, J_tl, J_br)`. Returns `false` and leaves the
    /// filter unchanged when a corner does not map to a finite point.
    pub fn warp_by_homography(&mut self, h: &Matrix3<f64>) -> bool {
        let tl = Vector2::new(self.state[0], self.state[1]);
        let br = Vector2::new(self.state[2], self.state[3]);
        let (Some((tl2, j_tl)), Some((br2, j_br))) = (warp_point(h, tl), warp_point(h, br)) else {
            return false;
        };
        let v_tl = j_tl * Vector2::new(self.state[4], self.state[5]);
        let v_br = j_br * Vector2::new(self.state[6], self.state[7]);
        self.state = CornerState::from([tl2.x, tl2.y, br2.x, br2.y, v_tl.x, v_tl.y, v_br.x, v_br.y]);
        let mut t = CornerCovariance::zeros();
        for (block, j) in [j_tl, j_br, j_tl, j_br].iter().enumerate() {
            t.fixed_view_mut::<2, 2>(2 * block, 2 * block).copy_from(j);
        }
        self.covariance = t * self.covariance * t.transpose();
        symmetrize(&mut self.covariance);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOISE: CornerNoise = CornerNoise {
        coupling_lambda: 0.6,
        measurement_std_per_extent: 0.05,
        position_std_per_extent_sqrt_s: 0.1,
        acceleration_std_per_extent: 0.5,
        initial_velocity_std_per_extent: 1.0,
    };

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn coupling_equations_move_each_corner_by_the_blend_of_velocities() {
        // State: box (10,20)-(50,100); tl moves (+10,−5) px/s, br moves (+30,+15) px/s.
        let x = CornerState::from([10.0, 20.0, 50.0, 100.0, 10.0, -5.0, 30.0, 15.0]);
        let mut kf = CornerKalman::from_parts(x, CornerCovariance::identity());
        kf.predict(0.5, &NOISE);
        let s = kf.state();
        // x_tl += (0.6·10 + 0.4·30)·0.5 = 9; y_tl += (0.6·−5 + 0.4·15)·0.5 = 1.5
        // x_br += (0.6·30 + 0.4·10)·0.5 = 11; y_br += (0.6·15 + 0.4·−5)·0.5 = 3.5
        let expected = [19.0, 21.5, 61.0, 103.5, 10.0, -5.0, 30.0, 15.0];
        for (i, e) in expected.iter().enumerate() {
            assert!(close(s[i], *e, 1e-12), "state[{i}] = {} != {e}", s[i]);
        }
        // λ = 1 decouples the corners.
        let f = transition(1.0, 1.0);
        assert_eq!(f[(0, 4)], 1.0);
        assert_eq!(f[(0, 6)], 0.0);
    }

    #[test]
    fn block_predict_equals_dense_f_p_ft_plus_q() {
        // A full, non-trivial SPD covariance: M·Mᵀ + I.
        let m = CornerCovariance::from_fn(|r, c| ((r * 8 + c) as f64 * 0.37).sin());
        let p = m * m.transpose() + CornerCovariance::identity();
        let x = CornerState::from([10.0, 20.0, 50.0, 100.0, 3.0, -2.0, 5.0, 1.0]);
        let mut kf = CornerKalman::from_parts(x, p);
        let dt = 0.1;
        kf.predict(dt, &NOISE);
        let f = transition(dt, NOISE.coupling_lambda);
        let want_p = f * p * f.transpose() + process_noise(&x.fixed_rows::<4>(0).into_owned(), dt, &NOISE);
        let want_x = f * x;
        for i in 0..8 {
            assert!(close(kf.state()[i], want_x[i], 1e-12), "x[{i}]");
            for j in 0..8 {
                assert!(close(kf.covariance()[(i, j)], want_p[(i, j)], 1e-12), "P[{i}][{j}]");
            }
        }
    }

    #[test]
    fn predict_covariance_matches_hand_computation() {
        // P = I, dt = 1, λ = 0.6. Row 0 of F is e0 + 0.6·e4 + 0.4·e6, so
        // (F·Fᵀ)[0][0] = 1 + 0.36 + 0.16 = 1.52, (F·Fᵀ)[0][2] = 0.6·0.4 + 0.4·0.6 = 0.48,
        // (F·Fᵀ)[0][4] = 0.6. Q for a 40 px wide box, x: walk (0.1·40)² = 16, accel (0.5·40)² = 400
        // → Q[0][0] = 16 + 400/3, Q[0][4] = 200, Q[4][4] = 400.
        let x = CornerState::from([10.0, 20.0, 50.0, 100.0, 0.0, 0.0, 0.0, 0.0]);
        let mut kf = CornerKalman::from_parts(x, CornerCovariance::identity());
        kf.predict(1.0, &NOISE);
        let p = kf.covariance();
        assert!(close(p[(0, 0)], 1.52 + 16.0 + 400.0 / 3.0, 1e-12), "{}", p[(0, 0)]);
        assert!(close(p[(0, 2)], 0.48, 1e-12), "{}", p[(0, 2)]);
        assert!(close(p[(0, 4)], 0.6 + 200.0, 1e-12), "{}", p[(0, 4)]);
        assert!(close(p[(4, 4)], 1.0 + 400.0, 1e-12), "{}", p[(4, 4)]);
        // y uses the 80 px height: accel (0.5·80)² = 1600.
        assert!(close(p[(5, 5)], 1.0 + 1600.0, 1e-12), "{}", p[(5, 5)]);
    }

    #[test]
    fn update_matches_scalar_kalman_by_hand() {
        // Diagonal P and R decouple the coordinates: each position is a scalar Kalman update,
        // K = P/(P+R), x ← x + K·(z−x), P ← P·R/(P+R). Box 100×200, k_meas = 0.05:
        // R_x = 25, R_y = 100. With P = 75 on positions: K_x = 0.75, K_y = 75/175.
        let x = CornerState::from([0.0, 0.0, 100.0, 200.0, 0.0, 0.0, 0.0, 0.0]);
        let mut p = CornerCovariance::identity();
        for i in 0..4 {
            p[(i, i)] = 75.0;
        }
        let mut kf = CornerKalman::from_parts(x, p);
        let proj = kf.project(&NOISE).expect("positive definite");
        let z = Corners::new(4.0, 7.0, 104.0, 207.0);
        // Mahalanobis²: 2·16/100 + 2·49/175.
        assert!(close(proj.mahalanobis_sq(&z), 2.0 * 16.0 / 100.0 + 2.0 * 49.0 / 175.0, 1e-12));
        assert!(kf.update(&z, &proj));
        let s = kf.state();
        assert!(close(s[0], 3.0, 1e-12), "{}", s[0]);
        assert!(close(s[1], 7.0 * 75.0 / 175.0, 1e-12), "{}", s[1]);
        assert!(close(s[2], 103.0, 1e-12), "{}", s[2]);
        let c = kf.covariance();
        assert!(close(c[(0, 0)], 75.0 * 25.0 / 100.0, 1e-12), "{}", c[(0, 0)]);
        assert!(close(c[(1, 1)], 75.0 * 100.0 / 175.0, 1e-12), "{}", c[(1, 1)]);
        // Velocities uncorrelated with positions: untouched.
        assert_eq!(s[4], 0.0);
        assert!(close(c[(4, 4)], 1.0, 1e-12));
    }

    #[test]
    fn covariance_stays_symmetric_positive_definite_over_10k_steps() {
        let mut kf = CornerKalman::new(&Corners::new(100.0, 50.0, 140.0, 150.0), &NOISE);
        for step in 0..10_000u32 {
            kf.predict(1.0 / 30.0, &NOISE);
            // Measure every third step, with a deterministic wobble; coast otherwise.
            if step % 3 == 0 {
                let t = f64::from(step) / 30.0;
                let wobble = (t * 1.7).sin() * 3.0;
                let z = Corners::new(100.0 + wobble, 50.0, 140.0 + wobble, 150.0 - wobble);
                let proj = kf.project(&NOISE).expect("S positive definite");
                assert!(kf.update(&z, &proj));
            }
            let p = kf.covariance();
            assert_eq!(*p, p.transpose(), "asymmetric at step {step}");
            assert!(p.cholesky().is_some(), "not positive definite at step {step}");
        }
    }

    fn warp_fixture() -> CornerKalman {
        let x = CornerState::from([10.0, 20.0, 50.0, 100.0, 3.0, -2.0, 5.0, 1.0]);
        CornerKalman::new(&x.fixed_rows::<4>(0).into_owned(), &NOISE).with_state(x)
    }

    impl CornerKalman {
        fn with_state(mut self, x: CornerState) -> Self {
            self.state = x;
            self
        }
    }

    #[test]
    fn spd_inverse_matches_nalgebra_and_rejects_indefinite() {
        let m = CornersCovariance::from_fn(|r, c| ((r * 4 + c) as f64 * 0.71).cos());
        let s = m * m.transpose() + CornersCovariance::identity() * 0.5;
        let inv = spd_inverse4(&s).expect("positive definite");
        let want = s.try_inverse().expect("invertible");
        for (a, b) in inv.iter().zip(want.iter()) {
            assert!(close(*a, *b, 1e-10), "{a} vs {b}");
        }
        let mut indefinite = CornersCovariance::identity();
        indefinite[(2, 2)] = -1.0;
        assert!(spd_inverse4(&indefinite).is_none());
        assert!(spd_inverse4(&CornersCovariance::from_element(f64::NAN)).is_none());
    }

    #[test]
    fn identity_homography_changes_nothing() {
        let mut kf = warp_fixture();
        let before = kf;
        assert!(kf.warp_by_homography(&Matrix3::identity()));
        assert_eq!(kf, before);
    }

    #[test]
    fn translation_homography_shifts_corners_and_keeps_velocities() {
        let mut kf = warp_fixture();
        let before = kf;
        let h = Matrix3::new(1.0, 0.0, 7.0, 0.0, 1.0, -3.0, 0.0, 0.0, 1.0);
        assert!(kf.warp_by_homography(&h));
        let (s, b) = (kf.state(), before.state());
        for i in 0..4 {
            let shift = if i % 2 == 0 { 7.0 } else { -3.0 };
            assert!(close(s[i], b[i] + shift, 1e-12), "corner {i}");
            assert_eq!(s[4 + i], b[4 + i], "velocity {i}");
        }
        assert_eq!(kf.covariance(), before.covariance());
    }

    #[test]
    fn scaling_homography_scales_corners_velocities_and_covariance() {
        let mut kf = warp_fixture();
        let before = kf;
        let h = Matrix3::new(2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0);
        assert!(kf.warp_by_homography(&h));
        for i in 0..8 {
            assert!(close(kf.state()[i], 2.0 * before.state()[i], 1e-12), "state {i}");
        }
        assert!(close(kf.covariance()[(0, 0)], 4.0 * before.covariance()[(0, 0)], 1e-12));
        assert!(close(kf.covariance()[(7, 7)], 4.0 * before.covariance()[(7, 7)], 1e-12));
    }

    #[test]
    fn projective_jacobian_matches_finite_differences() {
        let h = Matrix3::new(1.1, 0.05, 3.0, -0.02, 0.95, 4.0, 1e-4, -2e-4, 1.0);
        let p = Vector2::new(120.0, 80.0);
        let (_, j) = warp_point(&h, p).expect("finite");
        let eps = 1e-4;
        for axis in 0..2 {
            let mut d = Vector2::zeros();
            d[axis] = eps;
            let (plus, _) = warp_point(&h, p + d).expect("finite");
            let (minus, _) = warp_point(&h, p - d).expect("finite");
            let numeric = (plus - minus) / (2.0 * eps);
            assert!(close(j[(0, axis)], numeric.x, 1e-6), "dx'/d{axis}");
            assert!(close(j[(1, axis)], numeric.y, 1e-6), "dy'/d{axis}");
        }
    }

    #[test]
    fn degenerate_homography_leaves_filter_unchanged() {
        let mut kf = warp_fixture();
        let before = kf;
        assert!(!kf.warp_by_homography(&Matrix3::zeros()));
        assert!(!kf.warp_by_homography(&Matrix3::from_element(f64::NAN)));
        assert_eq!(kf, before);
    }

    #[test]
    fn non_finite_measurement_is_ignored() {
        let mut kf = warp_fixture();
        let before = kf;
        let proj = kf.project(&NOISE).expect("positive definite");
        assert!(!kf.update(&Corners::new(f64::NAN, 0.0, 1.0, 1.0), &proj));
        assert_eq!(kf, before);
    }
}
