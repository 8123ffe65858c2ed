//! Fitting a [`ViewModel`] of the simulated detector to per-box measurements of a real network.
//!
//! Each measured ground-truth box gives its size in network pixels `s`, whether a detection
//! matched it at IoU ≥ 0.3 and at IoU ≥ 0.5, and the matched score. By maximum likelihood
//! (Nelder–Mead on the log-likelihood), as `scripts/fit_simulated_detector.py` does for the
//! shipped calibration:
//! - found: Bernoulli with `p_max · σ(ln(s / size_50_px) / size_log_width)`;
//! - loose (of found, not matched at 0.5): Bernoulli with
//!   `clamp(loose_share_at_64px + loose_share_per_doubling · log2(s / 64))`;
//! - score level `k = round(logit(score) / q)`: a normal in logit, mean linear in `log2(s / 64)`,
//!   rounded to levels and truncated at level 0 (the confidence threshold 0.5).
use crate::simulated::ViewModel;

/// One measured ground-truth box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxMeasurement {
    /// Size in network pixels, `√(w·h)` after the resize to the network input.
    pub size_px: f32,
    /// Matched at IoU ≥ 0.3.
    pub found_iou03: bool,
    /// Matched at IoU ≥ 0.5.
    pub found_iou05: bool,
    /// The matched detection's score at IoU 0.5.
    pub score: Option<f32>,
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn normal_cdf(x: f64) -> f64 {
    // Abramowitz & Stegun 26.2.17.
    let t = 1.0 / (1.0 + 0.231_641_9 * x.abs());
    let poly = t
        * (0.319_381_530
            + t * (-0.356_563_782 + t * (1.781_477_937 + t * (-1.821_255_978 + t * 1.330_274_429))));
    let tail = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt() * poly;
    if x >= 0.0 { 1.0 - tail } else { tail }
}

/// Minimises `f` from `x0` with initial steps `step` (Nelder–Mead, standard coefficients).
pub fn nelder_mead(f: impl Fn(&[f64]) -> f64, x0: &[f64], step: &[f64], iterations: usize) -> Vec<f64> {
    let n = x0.len();
    let mut simplex: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step[i];
        simplex.push(x);
    }
    let mut values: Vec<f64> = simplex.iter().map(|x| f(x)).collect();
    for _ in 0..iterations {
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        values = order.iter().map(|&i| values[i]).collect();
        if (values[n] - values[0]).abs() < 1e-10 {
            break;
        }
        let centroid: Vec<f64> =
            (0..n).map(|j| simplex[..n].iter().map(|x| x[j]).sum::<f64>() / n as f64).collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n).map(|j| centroid[j] + t * (simplex[n][j] - centroid[j])).collect()
        };
        let reflect = along(-1.0);
        let fr = f(&reflect);
        if fr < values[0] {
            let expand = along(-2.0);
            let fe = f(&expand);
            (simplex[n], values[n]) = if fe < fr { (expand, fe) } else { (reflect, fr) };
        } else if fr < values[n - 1] {
            (simplex[n], values[n]) = (reflect, fr);
        } else {
            let contract = along(0.5);
            let fc = f(&contract);
            if fc < values[n] {
                (simplex[n], values[n]) = (contract, fc);
            } else {
                let best = simplex[0].clone();
                for k in 1..=n {
                    simplex[k] = (0..n).map(|j| best[j] + 0.5 * (simplex[k][j] - best[j])).collect();
                    values[k] = f(&simplex[k]);
                }
            }
        }
    }
    let best = (0..=n).min_by(|&a, &b| values[a].total_cmp(&values[b])).expect("a simplex");
    simplex[best].clone()
}

/// Fits a view's parameters to `boxes` with score levels `σ(k·q)`, `q = score_logit_step`;
/// `base` supplies what the measurements cannot (`wrong_label_share`) and any part without data
/// (no box found: recall and scores stay `base`'s).
pub fn fit_view(boxes: &[BoxMeasurement], score_logit_step: f32, base: &ViewModel) -> ViewModel {
    let mut fitted = base.clone();
    if !boxes.iter().any(|b| b.found_iou03) {
        return ViewModel { p_max: 0.0, ..fitted };
    }
    let size = |b: &BoxMeasurement| f64::from(b.size_px.max(1.0));
    let recall = |p: &[f64]| -> f64 {
        let (p_max, s50, w) = (logistic(p[0]), p[1].exp(), p[2].exp());
        boxes
            .iter()
            .map(|b| {
                let q = (p_max * logistic((size(b) / s50).ln() / w)).clamp(1e-9, 1.0 - 1e-9);
                -if b.found_iou03 { q.ln() } else { (1.0 - q).ln() }
            })
            .sum()
    };
    let x = nelder_mead(recall, &[1.0, 80f64.ln(), 0.3f64.ln()], &[0.5, 0.2, 0.3], 4000);
    fitted.p_max = logistic(x[0]) as f32;
    fitted.size_50_px = x[1].exp() as f32;
    fitted.size_log_width = x[2].exp() as f32;

    let found: Vec<&BoxMeasurement> = boxes.iter().filter(|b| b.found_iou03).collect();
    let loose = |p: &[f64]| -> f64 {
        found
            .iter()
            .map(|b| {
                let l = (p[0] + p[1] * (size(b) / 64.0).log2()).clamp(1e-3, 1.0 - 1e-3);
                -if b.found_iou05 { (1.0 - l).ln() } else { l.ln() }
            })
            .sum()
    };
    let x = nelder_mead(loose, &[0.15, 0.0], &[0.05, 0.05], 2000);
    fitted.loose_share_at_64px = x[0].clamp(0.0, 1.0) as f32;
    fitted.loose_share_per_doubling = x[1].clamp(-1.0, 1.0) as f32;

    let q = f64::from(score_logit_step);
    let scored: Vec<(f64, f64)> = boxes
        .iter()
        .filter_map(|b| b.score.map(|s| (size(b), s)))
        .map(|(s, score)| {
            let score = f64::from(score).clamp(1e-6, 1.0 - 1e-6);
            (s, ((score / (1.0 - score)).ln() / q).round().max(0.0))
        })
        .collect();
    if scored.len() >= 3 {
        let scores = |p: &[f64]| -> f64 {
            let sd = p[2].exp();
            scored
                .iter()
                .map(|&(s, k)| {
                    let mu = p[0] + p[1] * (s / 64.0).log2();
                    let hi = normal_cdf(((k + 0.5) * q - mu) / sd);
                    let lo = normal_cdf(((k - 0.5) * q - mu) / sd);
                    let kept = (1.0 - normal_cdf((-0.5 * q - mu) / sd)).max(1e-12);
                    -((hi - lo) / kept).max(1e-12).ln()
                })
                .sum()
        };
        let x = nelder_mead(scores, &[1.0, 0.5, 0.0], &[0.3, 0.3, 0.3], 4000);
        fitted.score_logit_at_64px = x[0] as f32;
        fitted.score_logit_per_doubling = x[1] as f32;
        fitted.score_logit_std = x[2].exp() as f32;
    }
    fitted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulated::SimulatedDetectorConfig;

    #[test]
    fn the_fit_recovers_a_known_curve() {
        // Boxes drawn from a known model: found with p(s) exactly, deterministic quantiles.
        let truth = ViewModel {
            p_max: 0.7,
            size_50_px: 90.0,
            size_log_width: 0.25,
            ..SimulatedDetectorConfig::default().oblique_aerial
        };
        let mut boxes = Vec::new();
        for i in 0..4000 {
            let s = 20.0 + (i % 200) as f32;
            let u = ((i * 7919) % 4000) as f32 / 4000.0;
            let found = u < truth.found_probability(s);
            boxes.push(BoxMeasurement {
                size_px: s,
                found_iou03: found,
                found_iou05: found,
                score: found.then_some(0.79),
            });
        }
        let fit = fit_view(&boxes, 0.3316, &SimulatedDetectorConfig::default().oblique_aerial);
        for s in [40.0, 80.0, 120.0, 200.0] {
            let (a, b) = (fit.found_probability(s), truth.found_probability(s));
            assert!((a - b).abs() < 0.05, "at {s} px: fitted {a}, true {b} ({fit:?})");
        }
        assert!(fit.loose_share_at_64px < 0.02, "nothing was loose: {fit:?}");
    }
}
