//! `[tracker]`: every parameter of the flow step, with its unit and where it comes from.
use bevy::prelude::*;
use ehc_core::{Validate, Validator};
use serde::{Deserialize, Serialize};

/// `[tracker]`: corner sampling, Lucas-Kanade, the forward-backward check and the robust fits.
#[derive(Resource, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowConfig {
    /// Shi-Tomasi corners asked for per 1000 px² of the sampled region (the box less its inset, in
    /// the frame): an 80×80 px box, sampled on 64×64 px, asks for 16 at 4.0. Fewer corners cost
    /// less (each is tracked forward and back) but fit worse: on the synthetic tests 12 per box
    /// left a worst corner error of 0.105 px, 16 leave 0.094 px (tests/flow.rs).
    pub corners_per_1000_px2: f32,
    /// Most corners asked for in one box, whatever its area.
    pub max_corners_per_box: u32,
    /// Share of the box's width (height) left out on the left and right (top and bottom) when
    /// sampling corners, 0..0.5: corners on the object's outline, whose window straddles the
    /// background, move with neither and bias the fit.
    pub corner_box_inset: f32,
    /// Shi-Tomasi quality level: corners weaker than this fraction of the box's best are dropped
    /// (OpenCV's `qualityLevel`; 0.01 as in OpenCV's documentation example).
    pub corner_quality_level: f64,
    /// Least distance between two corners of a box, pixels (full resolution).
    pub corner_min_distance_px: f64,
    /// Pyramid level corners are found on (0 = full resolution, 1 = half, ...; at most
    /// `lk_max_level`). Level 1 scores a quarter of the pixels; the points are then tracked at
    /// full resolution, so accuracy is unchanged on the synthetic tests (see the README).
    pub corner_level: u32,
    /// Corners are kept from frame to frame (KLT practice: Shi & Tomasi 1994 select features once
    /// and track them; OpenCV's `lk_track.py` sample detects new ones every 5 frames): a box's
    /// forward-backward-surviving fit inliers are tracked again next frame, and Shi-Tomasi is
    /// re-run in the box only when fewer than this share of the corners its last detection found
    /// are left inside it (0..1; 1 re-detects as soon as one is lost).
    pub corner_redetect_fraction: f32,
    /// Corners are re-detected at least every this many frames (1 = every frame, the behaviour
    /// without reuse), so that they keep covering the box as it turns, scales or is occluded.
    pub corner_redetect_interval_frames: u32,
    /// A box given more than this share of its width (height) away from where flow moved it, on
    /// any edge, was re-initialised (by a detection, through the association's filter): its
    /// corners are re-detected, since the kept ones may lie on what the old box wrongly covered.
    pub corner_redetect_box_change: f32,
    /// Lucas-Kanade window side, pixels (odd). OpenCV's default is 21 and its `lk_track` sample's
    /// 15; a point's cost grows with the window's area, and 9 costs about a quarter of 15 here
    /// (`benches/stages.rs`) with every synthetic accuracy test still within 0.1 px.
    pub lk_window_px: u32,
    /// Pyramid levels above full resolution. OpenCV's default is 3; 2 (three levels) follows
    /// motions up to about `(window/2)·(2³−1)` ≈ 28 px per frame with a 9 px window, and costs a
    /// quarter less per point than 3.
    pub lk_max_level: u32,
    /// Pyramid levels above full resolution for a box's kept corners, which Lucas-Kanade starts
    /// where the box's last motion, applied once more, puts them (`OPTFLOW_USE_INITIAL_FLOW`;
    /// Bouguet 2000, the initial guess of the top level): what is left to find is the change of
    /// motion, which 1 level (two) follows up to about 12 px per frame with a 9 px window. Kept
    /// corners LK loses that way are tracked again from where they are on `lk_max_level` levels.
    /// Equal to `lk_max_level`: no prediction.
    pub lk_predicted_max_level: u32,
    /// Lucas-Kanade iterations per level (OpenCV's `lk_track` sample: 10; its default is 30, which
    /// the synthetic scenes never need).
    pub lk_max_iterations: u32,
    /// Lucas-Kanade stops when an iteration moves less than this, pixels (OpenCV's `lk_track`
    /// sample: 0.03; its default is 0.01).
    pub lk_epsilon_px: f64,
    /// Forward-backward check: a point tracked to the new frame and back must land within this
    /// distance of where it started, pixels (Kalal et al. 2010, "Forward-Backward Error").
    pub fb_max_error_px: f32,
    /// Inlier distance of the per-box partial affine, pixels: the consensus fit's
    /// ([`crate::box_flow::fit_partial_affine`]; the threshold of RANSAC, Fischler & Bolles 1981,
    /// and of MSAC's cost, Torr & Zisserman 2000), and `estimateAffinePartial2D`'s in the
    /// reference path.
    pub box_ransac_threshold_px: f64,
    /// Fewest inliers for a box measurement; fewer and the box is skipped.
    pub box_min_inliers: u32,
    /// Smallest inlier share (inliers / points that passed the forward-backward check).
    pub box_min_inlier_ratio: f32,
    /// Largest per-frame scale change of a box: the fitted scale must lie in `[1/x, x]`.
    pub box_max_scale_change: f64,
    /// Largest per-frame in-plane rotation of a box, degrees.
    pub box_max_rotation_deg: f64,
    /// Smallest box side, pixels, after clipping to the frame; smaller boxes are skipped.
    pub box_min_side_px: f32,
    /// Background sample grid columns over the whole frame (points near boxes are dropped; when
    /// fewer than `2 · background_min_inliers` are left the grid is sampled 2× and then 4× as
    /// densely). 8×5 (40 points) instead of 10×6 saves a third of the background's
    /// Lucas-Kanade cost (~0.15 ms a frame at 1280×720) with the synthetic homography tests
    /// still within 0.05 px (`tests/flow.rs`); 12×7 was the first default.
    pub background_grid_cols: u32,
    /// Background sample grid rows.
    pub background_grid_rows: u32,
    /// Grid points closer than this to any box are not used for the background, pixels.
    pub background_box_margin_px: f32,
    /// RANSAC inlier threshold of the background homography (findHomography), pixels.
    pub background_ransac_threshold_px: f64,
    /// Fewest RANSAC inliers for a background homography.
    pub background_min_inliers: u32,
    /// Smallest inlier share of the background points that passed the forward-backward check.
    pub background_min_inlier_ratio: f32,
    /// Largest per-frame area change of the frame under the homography: the mapped frame's area
    /// must lie within `[1/x², x²]` of the frame's.
    pub background_max_scale_change: f64,
    /// `[tracker.simulated]`: the flow made from a truth-only camera ([`crate::simulated`]).
    #[serde(default)]
    pub simulated: crate::simulated::SimulatedFlowConfig,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            corners_per_1000_px2: 4.0,
            max_corners_per_box: 60,
            corner_box_inset: 0.1,
            corner_quality_level: 0.01,
            corner_min_distance_px: 4.0,
            corner_level: 1,
            corner_redetect_fraction: 0.6,
            corner_redetect_interval_frames: 10,
            corner_redetect_box_change: 0.1,
            lk_window_px: 9,
            lk_max_level: 2,
            lk_predicted_max_level: 1,
            lk_max_iterations: 10,
            lk_epsilon_px: 0.03,
            fb_max_error_px: 1.0,
            box_ransac_threshold_px: 1.0,
            box_min_inliers: 6,
            box_min_inlier_ratio: 0.5,
            box_max_scale_change: 1.25,
            box_max_rotation_deg: 15.0,
            box_min_side_px: 8.0,
            background_grid_cols: 8,
            background_grid_rows: 5,
            background_box_margin_px: 8.0,
            background_ransac_threshold_px: 1.5,
            background_min_inliers: 12,
            background_min_inlier_ratio: 0.5,
            background_max_scale_change: 1.25,
            simulated: Default::default(),
        }
    }
}

impl Validate for FlowConfig {
    fn validate(&self, v: &mut Validator) {
        v.section("simulated", &self.simulated);
        v.range("corners_per_1000_px2", f64::from(self.corners_per_1000_px2), 0.01, 1000.0);
        v.range("max_corners_per_box", f64::from(self.max_corners_per_box), 3.0, 10_000.0);
        v.range("corner_box_inset", f64::from(self.corner_box_inset), 0.0, 0.45);
        v.range("corner_quality_level", self.corner_quality_level, 1e-6, 1.0);
        v.range("corner_min_distance_px", self.corner_min_distance_px, 0.0, 1000.0);
        v.range("corner_level", f64::from(self.corner_level), 0.0, f64::from(self.lk_max_level));
        v.range("corner_redetect_fraction", f64::from(self.corner_redetect_fraction), 0.0, 1.0);
        v.range(
            "corner_redetect_interval_frames",
            f64::from(self.corner_redetect_interval_frames),
            1.0,
            1_000_000.0,
        );
        v.range("corner_redetect_box_change", f64::from(self.corner_redetect_box_change), 0.0, 100.0);
        v.range("lk_window_px", f64::from(self.lk_window_px), 3.0, 101.0);
        if self.lk_window_px.is_multiple_of(2) {
            v.fail("lk_window_px", format!("{} must be odd", self.lk_window_px));
        }
        v.range("lk_max_level", f64::from(self.lk_max_level), 0.0, 8.0);
        v.range(
            "lk_predicted_max_level",
            f64::from(self.lk_predicted_max_level),
            0.0,
            f64::from(self.lk_max_level),
        );
        v.range("lk_max_iterations", f64::from(self.lk_max_iterations), 1.0, 1000.0);
        v.above("lk_epsilon_px", self.lk_epsilon_px, 0.0);
        v.above("fb_max_error_px", f64::from(self.fb_max_error_px), 0.0);
        v.above("box_ransac_threshold_px", self.box_ransac_threshold_px, 0.0);
        v.range("box_min_inliers", f64::from(self.box_min_inliers), 2.0, 10_000.0);
        v.range("box_min_inlier_ratio", f64::from(self.box_min_inlier_ratio), 0.0, 1.0);
        v.range("box_max_scale_change", self.box_max_scale_change, 1.0, 10.0);
        v.range("box_max_rotation_deg", self.box_max_rotation_deg, 0.0, 180.0);
        v.range("box_min_side_px", f64::from(self.box_min_side_px), 1.0, 10_000.0);
        v.range("background_grid_cols", f64::from(self.background_grid_cols), 0.0, 1000.0);
        v.range("background_grid_rows", f64::from(self.background_grid_rows), 0.0, 1000.0);
        v.range("background_box_margin_px", f64::from(self.background_box_margin_px), 0.0, 1000.0);
        v.above("background_ransac_threshold_px", self.background_ransac_threshold_px, 0.0);
        v.range("background_min_inliers", f64::from(self.background_min_inliers), 4.0, 1_000_000.0);
        v.range("background_min_inlier_ratio", f64::from(self.background_min_inlier_ratio), 0.0, 1.0);
        v.range("background_max_scale_change", self.background_max_scale_change, 1.0, 10.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        let mut v = Validator::new();
        FlowConfig::default().validate(&mut v);
        assert!(v.into_issues().is_empty());
    }

    #[test]
    fn bad_values_are_reported_with_their_keys() {
        let cfg = FlowConfig { lk_window_px: 20, fb_max_error_px: f32::NAN, ..FlowConfig::default() };
        let mut v = Validator::new();
        v.section("tracker", &cfg);
        let keys: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert_eq!(keys, ["tracker.lk_window_px", "tracker.fb_max_error_px"]);
    }

    /// The `[tracker]` section of `configs/default.toml`, the file's own text.
    fn default_toml_section() -> String {
        let file = include_str!("../../../configs/default.toml");
        let start = file.find("\n[tracker]").expect("configs/default.toml has [tracker]") + 1;
        let rest = &file[start..];
        let body = &rest[rest.find('\n').unwrap() + 1..];
        body[..body.find("\n[").unwrap_or(body.len())].to_string()
    }

    #[test]
    fn the_default_toml_section_is_the_default() {
        assert_eq!(toml::from_str::<FlowConfig>(&default_toml_section()).unwrap(), FlowConfig::default());
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let err = toml::from_str::<FlowConfig>("lk_windw_px = 21").unwrap_err().to_string();
        assert!(err.contains("lk_windw_px"), "{err}");
    }
}
