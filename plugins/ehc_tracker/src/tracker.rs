//! [`FlowTracker`]: one flow step per frame, plain Rust, no Bevy.
//!
//! Per frame: the grey image's Lucas-Kanade pyramid is built once and kept for the next frame;
//! its Scharr derivatives are computed only in the windows Lucas-Kanade reads
//! ([`crate::pyramid`], overlapping windows merged where that saves pixels): around this frame's
//! sample points before the forward pass (on the previous frame's pyramid; a kept corner's
//! window is there already, filled around the very point by the last frame's backward pass) and
//! around their tracked positions before the backward pass.
//! Points are sampled in the *previous* frame (corners in each box, a grid in the background)
//! and tracked by one batched pyramidal Lucas-Kanade call to this frame and one back
//! (Bouguet's pyramidal LK as `calcOpticalFlowPyrLK`); a point is kept only if both directions
//! converged, it landed inside this frame and its round trip ends within `fb_max_error_px` of
//! where it started (Kalal et al. 2010). Each box then gets its similarity
//! ([`crate::box_flow`]) and the background its homography ([`crate::background`]).
//!
//! A box's corners are kept from frame to frame, as KLT trackers do (Shi & Tomasi 1994 select
//! features once and track them while they last; OpenCV's `lk_track.py` sample adds new ones
//! every 5 frames): the points that passed the forward-backward check and were inliers of
//! the box's fit are, at their tracked positions, the next frame's points for that track. The
//! box is sampled again with Shi-Tomasi only when (see [`FlowConfig`]'s `corner_redetect_*`)
//! fewer than `corner_redetect_fraction` of the corners its last detection found are left inside
//! its sampling region (the box given, less its inset: points that left it are dropped), when its
//! corners are `corner_redetect_interval_frames` old, when the box given differs from the one flow
//! moved it to by more than `corner_redetect_box_change` of its side (a detection re-initialised
//! it), or when it has no kept corners (new track, skipped fit, previous frame missing).
//!
//! Kept corners are tracked forward from a prediction: where the similarity their box was moved
//! by last frame, applied once more, puts them (constant motion in the image), given to
//! Lucas-Kanade as the initial flow (`OPTFLOW_USE_INITIAL_FLOW`) on `lk_predicted_max_level`
//! levels instead of `lk_max_level`: only the change of motion is left to find, and with a good
//! start each level converges in fewer iterations (a kept corner that Lucas-Kanade loses that way
//! is tracked again at once, from where it is on all levels). A box left that way with too few
//! points passing the forward-backward check for a fit (fewer than `box_min_inliers`, or than
//! `box_min_inlier_ratio` of its points: the motion changed by more than the fewer levels
//! follow, a jerk) has all its points tracked again, forward and back, on all levels without the
//! prediction, as every other point is ([`FlowTracker::prediction_misses`] counts these). The
//! backward pass never uses a prediction, so the forward-backward check stays independent of
//! it.
//!
//! The kept corners live in the tracker keyed by track id, only for the tracks of the last call that were
//! measured: a track that is not given again, or not measured, loses them; any frame that
//! breaks the sequence (invalid, another size, [`FlowTracker::reset`]) drops them all.
//!
//! Every buffer (pyramids and their derivative buffers, point lists, masks) lives in the tracker
//! and is reused, so a frame of the same size allocates little on our side: the returned
//! [`FlowResult`]'s vectors and a few `Mat` headers (OpenCV's own calls allocate internally).
use std::collections::HashMap;
use std::ops::Range;

use ehc_core::messages::PixelBox;
use opencv::core::{Mat, Point2f, Rect, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::video;

use crate::background::{fit_homography, sample_grid};
use crate::box_flow::{BoxFit, fit_box_by, sample_corners, sampling_region};
use crate::config::FlowConfig;
use crate::image::GreyOrRgbImage;
use crate::measurement::{FlowResult, SkipReason, SkippedBox, map_affine};
use crate::pyramid::FlowPyramid;

/// Lucas-Kanade's minimum spatial-gradient eigenvalue (OpenCV's default, 1e-4): points on
/// untextured patches below it are not tracked.
const LK_MIN_EIGEN_THRESHOLD: f64 = 1e-4;

/// Optical-flow tracker of boxes and of the camera's motion, frame to frame.
///
/// Feed it every frame in order with the boxes of the *previous* frame; it returns each box moved
/// into this frame and the background homography previous → this frame.
pub struct FlowTracker {
    config: FlowConfig,
    /// The previous frame's pyramid (`None` before the first frame or after an invalid one) and size.
    previous: Option<(u32, u32)>,
    prev_pyramid: FlowPyramid,
    pyramid: FlowPyramid,
    /// Reference mode: OpenCV computes every derivative of every level (tests, benches).
    full_derivatives: bool,
    /// Reference mode: OpenCV's grey conversion into `grey_scratch`, copied into the pyramid.
    opencv_grey: bool,
    /// Reference mode: every point's derivative window computed on its own in both passes, none
    /// shared or reused from the last frame's backward pass (benches).
    separate_windows: bool,
    /// How boxes are fitted ([`BoxFit::OpenCvRansac`]: the reference).
    box_fit: BoxFit,
    grey_scratch: Mat,
    scratch: Scratch,
    /// Per track id, the corners kept for the next call (in the previous frame's pixels).
    kept: HashMap<u64, KeptCorners>,
    /// Last call's kept corners while this call's are collected (a buffer, empty between calls).
    kept_before: HashMap<u64, KeptCorners>,
    /// Shi-Tomasi detections run in boxes since the tracker was made.
    corner_detections: u64,
    /// Boxes whose kept corners were tracked again without their prediction.
    prediction_misses: u64,
    last_error: Option<String>,
}

/// The corners kept for one track from one call to the next.
#[derive(Debug, Clone, PartialEq)]
struct KeptCorners {
    /// Where they were tracked to: pixels of the frame the next call tracks from.
    points: Vec<Point2f>,
    /// The box flow moved the track to in that frame (a box given far from it was re-initialised).
    expected: PixelBox,
    /// The similarity the box's fit moved them by (previous → that frame): applied again, where
    /// they are predicted to be in the next one.
    motion: [f64; 6],
    /// How many corners the detection they come from found.
    detected: u32,
    /// Frames tracked since that detection.
    age: u32,
}

/// Buffers reused from frame to frame.
#[derive(Default)]
struct Scratch {
    corners: Vector<Point2f>,
    points: Vector<Point2f>,
    /// The points whose derivative windows the previous frame's pyramid does not have yet (all
    /// but kept corners).
    fresh: Vec<Point2f>,
    /// Kept corners tracked from a prediction: their indices in `points`, the points, the
    /// predictions (then where they were tracked to), the status.
    predicted_index: Vec<usize>,
    predicted_from: Vector<Point2f>,
    predicted_to: Vector<Point2f>,
    predicted_status: Vector<u8>,
    /// The points tracked without a prediction: their indices in `points`, the points.
    unpredicted_index: Vec<usize>,
    unpredicted: Vector<Point2f>,
    retry_back_status: Vector<u8>,
    forward: Vector<Point2f>,
    backward: Vector<Point2f>,
    status: Vector<u8>,
    back_status: Vector<u8>,
    error: Vector<f32>,
    from: Vector<Point2f>,
    to: Vector<Point2f>,
    inliers: Vector<u8>,
    valid_boxes: Vec<PixelBox>,
    jobs: Vec<Job>,
}

/// The points of one box in [`Scratch::points`].
struct Job {
    index: usize,
    points: Range<usize>,
    /// Corners found by the detection the points come from, and frames since.
    detected: u32,
    age: u32,
    /// The kept corners' buffer, reused for the next call's (empty for a new detection).
    buffer: Vec<Point2f>,
    /// Whether the points are kept corners (tracked from a prediction when that is on).
    kept: bool,
}

impl FlowTracker {
    /// A tracker with `config` (assumed valid: see [`ehc_core::Validate`]).
    pub fn new(config: FlowConfig) -> Self {
        Self {
            config,
            previous: None,
            prev_pyramid: FlowPyramid::default(),
            pyramid: FlowPyramid::default(),
            full_derivatives: false,
            opencv_grey: false,
            box_fit: BoxFit::default(),
            separate_windows: false,
            grey_scratch: Mat::default(),
            scratch: Scratch::default(),
            kept: HashMap::new(),
            kept_before: HashMap::new(),
            corner_detections: 0,
            prediction_misses: 0,
            last_error: None,
        }
    }

    /// The same tracker, but with the frame converted to grey by OpenCV's `cvtColor` into a
    /// scratch image that `buildOpticalFlowPyramid` then copies, instead of converted straight
    /// into the pyramid's level 0 (same pixels, tested): the cost it saves (benches).
    pub fn with_opencv_grey_conversion(mut self) -> Self {
        self.opencv_grey = true;
        self.reset();
        self
    }

    /// The same tracker, but with every derivative of every pyramid level computed by OpenCV's
    /// `buildOpticalFlowPyramid` instead of only where Lucas-Kanade reads them: the reference
    /// the default must match exactly (tests), and the cost it saves (benches).
    pub fn with_full_frame_derivatives(mut self) -> Self {
        self.full_derivatives = true;
        self.reset();
        self
    }

    /// The same tracker, but with each box's similarity fitted by OpenCV's
    /// `estimateAffinePartial2D` (RANSAC, then Levenberg-Marquardt) instead of the deterministic
    /// consensus fit ([`crate::box_flow::fit_partial_affine`]): the previous path (tests, benches).
    pub fn with_opencv_box_fit(mut self) -> Self {
        self.box_fit = BoxFit::OpenCvRansac;
        self
    }

    /// The same tracker, but with the derivatives of every point's Lucas-Kanade window computed
    /// on its own before each pass, as before they were shared and reused (see
    /// [`crate::pyramid`]): same results (tested), the cost it saves (benches).
    pub fn with_separate_derivative_windows(mut self) -> Self {
        self.separate_windows = true;
        self
    }

    /// The configuration.
    pub fn config(&self) -> &FlowConfig {
        &self.config
    }

    /// The size of the frame the next call tracks from, `None` if there is none.
    pub fn previous_frame_size(&self) -> Option<(u32, u32)> {
        self.previous
    }

    /// The OpenCV error of the last [`track`](Self::track) call, if one made it skip everything.
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// Forget the previous frame (and every kept corner): the next call measures nothing (a cut
    /// in the video).
    pub fn reset(&mut self) {
        self.previous = None;
        self.kept.clear();
    }

    /// The corners kept for `track_id` for the next call, in the pixels of the frame it tracks
    /// from (see the module docs), with the number of frames since they were detected.
    pub fn kept_corners(&self, track_id: u64) -> Option<(&[Point2f], u32)> {
        self.kept.get(&track_id).map(|k| (k.points.as_slice(), k.age))
    }

    /// How many tracks have corners kept for the next call (at most the boxes of the last call).
    pub fn tracks_with_kept_corners(&self) -> usize {
        self.kept.len()
    }

    /// How many times Shi-Tomasi corners were detected in a box since the tracker was made.
    pub fn corner_detections(&self) -> u64 {
        self.corner_detections
    }

    /// How many times a box's kept corners, tracked from their prediction on
    /// `lk_predicted_max_level` levels, left too few for a fit and were tracked again on all
    /// levels without it (see [`FlowConfig::lk_predicted_max_level`]), since the tracker was made.
    pub fn prediction_misses(&self) -> u64 {
        self.prediction_misses
    }

    /// Track `boxes` (track id, box in the previous frame's pixels) from the previous frame into
    /// `frame`, and measure the camera's motion between them. Never panics: whatever cannot be
    /// measured is skipped with its reason.
    pub fn track(&mut self, frame: &GreyOrRgbImage, boxes: &[(u64, PixelBox)]) -> FlowResult {
        let size = frame.size();
        self.last_error = None;
        if frame.check(self.config.lk_window_px).is_err() {
            self.reset();
            return FlowResult::all_skipped(boxes, SkipReason::InvalidFrame);
        }
        if let Err(e) = self.build_pyramid(frame) {
            self.last_error = Some(e.to_string());
            self.reset();
            return FlowResult::all_skipped(boxes, SkipReason::OpenCv);
        }
        let result = if self.previous == Some(size) {
            self.flow(size, boxes).unwrap_or_else(|e| {
                self.last_error = Some(e.to_string());
                self.kept.clear();
                FlowResult::all_skipped(boxes, SkipReason::OpenCv)
            })
        } else {
            self.kept.clear();
            FlowResult::all_skipped(boxes, SkipReason::NoPreviousFrame)
        };
        std::mem::swap(&mut self.prev_pyramid, &mut self.pyramid);
        self.previous = Some(size);
        result
    }

    fn build_pyramid(&mut self, frame: &GreyOrRgbImage) -> opencv::Result<()> {
        let win = self.win_size();
        let max_level = self.config.lk_max_level as i32;
        if self.full_derivatives || self.opencv_grey {
            // The references: OpenCV's conversion and copy into the pyramid (and derivatives).
            let grey = frame.grey(&mut self.grey_scratch)?;
            return self.pyramid.build(&grey, win, max_level, self.full_derivatives);
        }
        // Converted (or copied) straight into the pyramid's bordered level 0.
        self.pyramid.build_from_frame(frame, win, max_level)
    }

    fn win_size(&self) -> Size {
        let w = self.config.lk_window_px as i32;
        Size::new(w, w)
    }

    /// The flow step proper; `Err` only for OpenCV errors outside the per-box fits.
    fn flow(&mut self, size: (u32, u32), boxes: &[(u64, PixelBox)]) -> opencv::Result<FlowResult> {
        let cfg = &self.config;
        let s = &mut self.scratch;
        let corner_level = cfg.corner_level.min(cfg.lk_max_level);
        let corner_image = self.prev_pyramid.image(corner_level as usize)?;
        let mut skipped = Vec::new();
        s.points.clear();
        s.fresh.clear();
        s.predicted_index.clear();
        s.predicted_from.clear();
        s.predicted_to.clear();
        s.jobs.clear();
        s.valid_boxes.clear();

        // This call's kept corners are collected afresh; the last call's are taken as used, so
        // whatever is left of them at the end (tracks not given again) is dropped.
        std::mem::swap(&mut self.kept, &mut self.kept_before);
        self.kept.clear();
        for (index, (track_id, bbox)) in boxes.iter().enumerate() {
            let kept = self.kept_before.remove(track_id);
            let mut job = None;
            let sampled = sampling_region(bbox, size.0, size.1, cfg).and_then(|roi| {
                s.valid_boxes.push(*bbox);
                let start = s.points.len();
                if let Some(k) = kept.and_then(|k| reusable(k, bbox, roi, cfg)) {
                    s.points.extend(k.points.iter().copied());
                    for (i, &p) in (start..).zip(&k.points) {
                        let (x, y) = map_affine(&k.motion, f64::from(p.x), f64::from(p.y));
                        let guess = Point2f::new(x as f32, y as f32);
                        let finite = guess.x.is_finite() && guess.y.is_finite();
                        s.predicted_index.push(i);
                        s.predicted_from.push(p);
                        s.predicted_to.push(if finite { guess } else { p });
                    }
                    let (detected, age) = (k.detected, k.age);
                    let points = start..s.points.len();
                    job = Some(Job { index, points, detected, age, buffer: k.points, kept: true });
                    return Ok(());
                }
                self.corner_detections += 1;
                match sample_corners(&corner_image, corner_level, roi, cfg, &mut s.corners) {
                    Ok(()) if s.corners.len() >= cfg.box_min_inliers as usize => {
                        s.points.extend(s.corners.iter());
                        s.fresh.extend(s.corners.iter());
                        let detected = s.corners.len() as u32;
                        let points = start..s.points.len();
                        job = Some(Job { index, points, detected, age: 0, buffer: Vec::new(), kept: false });
                        Ok(())
                    }
                    Ok(()) => Err(SkipReason::TooFewPoints),
                    Err(_) => Err(SkipReason::OpenCv),
                }
            });
            match sampled {
                Ok(()) => s.jobs.extend(job),
                Err(reason) => skipped.push((index, SkippedBox { track_id: *track_id, reason })),
            }
        }
        self.kept_before.clear();
        let background_start = s.points.len();
        sample_grid(size, &s.valid_boxes, cfg, &mut s.points);
        let background_points = background_start..s.points.len();
        s.fresh.extend_from_slice(&s.points.as_slice()[background_points.clone()]);

        if !s.points.is_empty() {
            let criteria = TermCriteria::new(
                TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
                cfg.lk_max_iterations as i32,
                cfg.lk_epsilon_px,
            )?;
            let win = Size::new(cfg.lk_window_px as i32, cfg.lk_window_px as i32);
            let level = cfg.lk_max_level as i32;
            let share = !self.separate_windows;
            let lk = LucasKanade { win, level, criteria, share };
            // The previous frame's pyramid has the derivative windows of its kept corners
            // already: the last call's backward pass filled them around the very points they
            // were tracked to (and nothing has written to that pyramid since).
            let fill = if share { &s.fresh[..] } else { s.points.as_slice() };
            let predicted_level = cfg.lk_predicted_max_level.min(cfg.lk_max_level) as i32;
            let predict = predicted_level < level && !s.predicted_index.is_empty();
            if !predict {
                lk.track(
                    &mut self.prev_pyramid,
                    &self.pyramid,
                    fill,
                    &s.points,
                    &mut s.forward,
                    &mut s.status,
                    &mut s.error,
                )?;
            } else {
                // Kept corners from their predicted places, on fewer levels; the other points
                // (and kept corners LK lost that way) from where they are, on all levels.
                self.prev_pyramid.fill_derivatives(fill, win.width, share)?;
                let predicted = LucasKanade { level: predicted_level, ..lk };
                predicted.track_from_guess(
                    &self.prev_pyramid,
                    &self.pyramid,
                    &s.predicted_from,
                    &mut s.predicted_to,
                    &mut s.predicted_status,
                    &mut s.error,
                )?;
                s.forward.clear();
                s.status.clear();
                for p in s.points.iter() {
                    s.forward.push(p);
                    s.status.push(0);
                }
                scatter(
                    &s.predicted_index,
                    &s.predicted_to,
                    &s.predicted_status,
                    &mut s.forward,
                    &mut s.status,
                );
                // Every point not tracked yet, in order: fresh ones and lost kept ones.
                s.unpredicted_index.clear();
                s.unpredicted.clear();
                let points = s.points.as_slice();
                for (i, &ok) in s.status.as_slice().iter().enumerate() {
                    if ok == 0 {
                        s.unpredicted_index.push(i);
                        s.unpredicted.push(points[i]);
                    }
                }
                if !s.unpredicted.is_empty() {
                    // Their windows are filled: fresh points above, kept ones last frame.
                    track_unpredicted(&lk, &mut self.prev_pyramid, &self.pyramid, s)?;
                    scatter(
                        &s.unpredicted_index,
                        &s.predicted_to,
                        &s.predicted_status,
                        &mut s.forward,
                        &mut s.status,
                    );
                }
            }
            lk.track(
                &mut self.pyramid,
                &self.prev_pyramid,
                s.forward.as_slice(),
                &s.forward,
                &mut s.backward,
                &mut s.back_status,
                &mut s.error,
            )?;
            if predict {
                // A box whose kept corners the prediction left too few for a fit (the motion
                // changed by more than the fewer levels follow: a jerk) has them tracked again,
                // forward and back, from where they are on all levels, as without a prediction.
                s.unpredicted_index.clear();
                s.unpredicted.clear();
                for job in s.jobs.iter().filter(|j| j.kept) {
                    select_tracked(
                        &s.points,
                        &s.forward,
                        &s.backward,
                        [&s.status, &s.back_status],
                        job.points.clone(),
                        size,
                        cfg.fb_max_error_px,
                        &mut s.from,
                        &mut s.to,
                    );
                    let (passed, n) = (s.from.len(), job.points.len());
                    if passed < cfg.box_min_inliers as usize
                        || (passed as f32) < cfg.box_min_inlier_ratio * n as f32
                    {
                        self.prediction_misses += 1;
                        for i in job.points.clone() {
                            s.unpredicted_index.push(i);
                            s.unpredicted.push(s.points.as_slice()[i]);
                        }
                    }
                }
                if !s.unpredicted.is_empty() {
                    // Their windows in the previous frame are there (kept corners).
                    track_unpredicted(&lk, &mut self.prev_pyramid, &self.pyramid, s)?;
                    lk.track(
                        &mut self.pyramid,
                        &self.prev_pyramid,
                        s.predicted_to.as_slice(),
                        &s.predicted_to,
                        &mut s.predicted_from,
                        &mut s.retry_back_status,
                        &mut s.error,
                    )?;
                    let i = &s.unpredicted_index;
                    scatter(i, &s.predicted_to, &s.predicted_status, &mut s.forward, &mut s.status);
                    scatter(i, &s.predicted_from, &s.retry_back_status, &mut s.backward, &mut s.back_status);
                }
            }
        }

        let mut measurements = Vec::with_capacity(s.jobs.len());
        for mut job in s.jobs.drain(..) {
            let (track_id, bbox) = &boxes[job.index];
            let sampled = job.points.len() as u32;
            select_tracked(
                &s.points,
                &s.forward,
                &s.backward,
                [&s.status, &s.back_status],
                job.points,
                size,
                cfg.fb_max_error_px,
                &mut s.from,
                &mut s.to,
            );
            match fit_box_by(
                self.box_fit,
                *track_id,
                bbox,
                &s.from,
                &s.to,
                sampled,
                size,
                cfg,
                &mut s.inliers,
            ) {
                Ok(m) => {
                    // Kept for the next call: the inliers, where they were tracked to.
                    job.buffer.clear();
                    job.buffer
                        .extend(s.to.iter().zip(s.inliers.iter()).filter(|(_, ok)| *ok != 0).map(|(p, _)| p));
                    let kept = KeptCorners {
                        points: job.buffer,
                        expected: m.bbox,
                        motion: m.affine,
                        detected: job.detected,
                        age: job.age + 1,
                    };
                    self.kept.insert(*track_id, kept);
                    measurements.push(m);
                }
                Err(reason) => skipped.push((job.index, SkippedBox { track_id: *track_id, reason })),
            }
        }
        let background = if background_points.len() < cfg.background_min_inliers.max(4) as usize {
            Err(SkipReason::TooFewPoints)
        } else {
            let sampled = background_points.len() as u32;
            select_tracked(
                &s.points,
                &s.forward,
                &s.backward,
                [&s.status, &s.back_status],
                background_points,
                size,
                cfg.fb_max_error_px,
                &mut s.from,
                &mut s.to,
            );
            fit_homography(&s.from, &s.to, sampled, size, cfg, &mut s.inliers)
        };
        skipped.sort_by_key(|(index, _)| *index);
        Ok(FlowResult { background, measurements, skipped: skipped.into_iter().map(|(_, s)| s).collect() })
    }
}

impl std::fmt::Debug for FlowTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlowTracker")
            .field("config", &self.config)
            .field("previous_frame_size", &self.previous)
            .finish_non_exhaustive()
    }
}

/// Tracks the points of `s.unpredicted` from `from` into `to` on all of `lk`'s levels, into
/// `s.predicted_to` and `s.predicted_status` (their derivative windows in `from` must be there).
fn track_unpredicted(
    lk: &LucasKanade,
    from: &mut FlowPyramid,
    to: &FlowPyramid,
    s: &mut Scratch,
) -> opencv::Result<()> {
    lk.track(from, to, &[], &s.unpredicted, &mut s.predicted_to, &mut s.predicted_status, &mut s.error)
}

/// Writes the `k`-th of `points`/`status` (LK's output for a subset of the points) to position
/// `index[k]` of `into`/`into_status` (the outputs for all of them).
fn scatter(
    index: &[usize],
    points: &Vector<Point2f>,
    status: &Vector<u8>,
    into: &mut Vector<Point2f>,
    into_status: &mut Vector<u8>,
) {
    let (into, into_status) = (into.as_mut_slice(), into_status.as_mut_slice());
    for ((&i, &q), &ok) in index.iter().zip(points.as_slice()).zip(status.as_slice()) {
        (into[i], into_status[i]) = (q, ok);
    }
}

/// Fill `from` / `to` with the points of `range` that both LK passes tracked (`status`: forward,
/// backward), that landed in the frame and whose forward-backward error is at most `fb_max_px`.
#[allow(clippy::too_many_arguments)]
fn select_tracked(
    points: &Vector<Point2f>,
    forward: &Vector<Point2f>,
    backward: &Vector<Point2f>,
    [status, back_status]: [&Vector<u8>; 2],
    range: Range<usize>,
    (w, h): (u32, u32),
    fb_max_px: f32,
    from: &mut Vector<Point2f>,
    to: &mut Vector<Point2f>,
) {
    from.clear();
    to.clear();
    let (w, h) = (w as f32, h as f32);
    let (points, forward, backward) = (points.as_slice(), forward.as_slice(), backward.as_slice());
    let (status, back_status) = (status.as_slice(), back_status.as_slice());
    for i in range {
        if status[i] == 0 || back_status[i] == 0 {
            continue;
        }
        let (p, q, back) = (points[i], forward[i], backward[i]);
        let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0;
        let fb_sq = (back.x - p.x).powi(2) + (back.y - p.y).powi(2);
        // NaN fails every comparison, so non-finite points are dropped here too.
        if inside && fb_sq <= fb_max_px * fb_max_px {
            from.push(p);
            to.push(q);
        }
    }
}

/// `kept` (the corners of the box's track, from the last call) with the points outside `roi`
/// (the box's sampling region) dropped, if they are still to be used: young enough, not thinned
/// out, and the box not re-initialised (see the module docs); `None` if the box must be sampled
/// again.
fn reusable(mut kept: KeptCorners, bbox: &PixelBox, roi: Rect, cfg: &FlowConfig) -> Option<KeptCorners> {
    if kept.age >= cfg.corner_redetect_interval_frames || reinitialised(bbox, &kept.expected, cfg) {
        return None;
    }
    let (x0, y0) = (roi.x as f32, roi.y as f32);
    let (x1, y1) = ((roi.x + roi.width) as f32, (roi.y + roi.height) as f32);
    kept.points.retain(|p| p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1);
    let thinned = (kept.points.len() as f32) < cfg.corner_redetect_fraction * kept.detected as f32;
    let too_few = kept.points.len() < cfg.box_min_inliers.max(2) as usize;
    (!thinned && !too_few).then_some(kept)
}

/// Whether `given` differs from `expected` by more than `corner_redetect_box_change` of the
/// expected box's width (height) on any edge; non-finite boxes count as re-initialised.
fn reinitialised(given: &PixelBox, expected: &PixelBox, cfg: &FlowConfig) -> bool {
    let (tx, ty) = (
        cfg.corner_redetect_box_change * expected.width(),
        cfg.corner_redetect_box_change * expected.height(),
    );
    let within = (given.x_min - expected.x_min).abs() <= tx
        && (given.x_max - expected.x_max).abs() <= tx
        && (given.y_min - expected.y_min).abs() <= ty
        && (given.y_max - expected.y_max).abs() <= ty;
    !within
}

/// One pyramidal Lucas-Kanade pass with the tracker's settings.
#[derive(Clone, Copy)]
struct LucasKanade {
    win: Size,
    level: i32,
    criteria: TermCriteria,
    /// Derivative windows merged where that saves pixels ([`FlowPyramid::fill_derivatives`]).
    share: bool,
}

impl LucasKanade {
    /// Tracks `points` from `from` into `to`, first filling `from`'s derivatives where LK reads
    /// them for the points of `fill` (the others' must be there already).
    #[allow(clippy::too_many_arguments)]
    fn track(
        &self,
        from: &mut FlowPyramid,
        to: &FlowPyramid,
        fill: &[Point2f],
        points: &Vector<Point2f>,
        moved: &mut Vector<Point2f>,
        status: &mut Vector<u8>,
        error: &mut Vector<f32>,
    ) -> opencv::Result<()> {
        from.fill_derivatives(fill, self.win.width, self.share)?;
        video::calc_optical_flow_pyr_lk(
            from.levels(),
            to.levels(),
            points,
            moved,
            status,
            error,
            self.win,
            self.level,
            self.criteria,
            0,
            LK_MIN_EIGEN_THRESHOLD,
        )
    }

    /// Tracks `points` from `from` into `to` starting from `moved`'s guesses (overwritten with
    /// the result); `from`'s derivatives must be filled already.
    fn track_from_guess(
        &self,
        from: &FlowPyramid,
        to: &FlowPyramid,
        points: &Vector<Point2f>,
        moved: &mut Vector<Point2f>,
        status: &mut Vector<u8>,
        error: &mut Vector<f32>,
    ) -> opencv::Result<()> {
        video::calc_optical_flow_pyr_lk(
            from.levels(),
            to.levels(),
            points,
            moved,
            status,
            error,
            self.win,
            self.level,
            self.criteria,
            video::OPTFLOW_USE_INITIAL_FLOW,
            LK_MIN_EIGEN_THRESHOLD,
        )
    }
}
