//! [`FlowTracker`]: one flow step per frame, plain Rust, no Bevy.
//!
//! Per frame: the grey image's Lucas-Kanade pyramid is built once and kept for the next frame;
//! its Scharr derivatives are computed only in the windows Lucas-Kanade reads
//! ([`crate::pyramid`]): around this frame's sample points before the forward pass (on the
//! previous frame's pyramid) and around their tracked positions before the backward pass.
//! Points are sampled in the *previous* frame (corners in each box, a grid in the background)
//! and tracked by one batched pyramidal Lucas-Kanade call to this frame and one back
//! (Bouguet's pyramidal LK as `calcOpticalFlowPyrLK`); a point is kept only if both directions
//! converged, it landed inside this frame and its round trip ends within `fb_max_error_px` of
//! where it started (Kalal et al. 2010). Each box then gets its similarity
//! ([`crate::box_flow`]) and the background its homography ([`crate::background`]).
//!
//! Every buffer (pyramids and their derivative buffers, point lists, masks) lives in the tracker
//! and is reused, so a frame of the same size allocates little on our side: the returned
//! [`FlowResult`]'s vectors and a few `Mat` headers (OpenCV's own calls allocate internally).
use std::ops::Range;

use ehc_core::messages::PixelBox;
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::video;

use crate::background::{fit_homography, sample_grid};
use crate::box_flow::{fit_box, sample_corners, sampling_region};
use crate::config::FlowConfig;
use crate::image::GreyOrRgbImage;
use crate::measurement::{FlowResult, SkipReason, SkippedBox};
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
    grey_scratch: Mat,
    scratch: Scratch,
    last_error: Option<String>,
}

/// Buffers reused from frame to frame.
#[derive(Default)]
struct Scratch {
    corners: Vector<Point2f>,
    points: Vector<Point2f>,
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
            grey_scratch: Mat::default(),
            scratch: Scratch::default(),
            last_error: None,
        }
    }

    /// The same tracker, but with every derivative of every pyramid level computed by OpenCV's
    /// `buildOpticalFlowPyramid` instead of only where Lucas-Kanade reads them: the reference
    /// the default must match exactly (tests), and the cost it saves (benches).
    pub fn with_full_frame_derivatives(mut self) -> Self {
        self.full_derivatives = true;
        self.previous = None;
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

    /// Forget the previous frame: the next call measures nothing (a cut in the video).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Track `boxes` (track id, box in the previous frame's pixels) from the previous frame into
    /// `frame`, and measure the camera's motion between them. Never panics: whatever cannot be
    /// measured is skipped with its reason.
    pub fn track(&mut self, frame: &GreyOrRgbImage, boxes: &[(u64, PixelBox)]) -> FlowResult {
        let size = frame.size();
        self.last_error = None;
        if frame.check(self.config.lk_window_px).is_err() {
            self.previous = None;
            return FlowResult::all_skipped(boxes, SkipReason::InvalidFrame);
        }
        if let Err(e) = self.build_pyramid(frame) {
            self.last_error = Some(e.to_string());
            self.previous = None;
            return FlowResult::all_skipped(boxes, SkipReason::OpenCv);
        }
        let result = if self.previous == Some(size) {
            self.flow(size, boxes).unwrap_or_else(|e| {
                self.last_error = Some(e.to_string());
                FlowResult::all_skipped(boxes, SkipReason::OpenCv)
            })
        } else {
            FlowResult::all_skipped(boxes, SkipReason::NoPreviousFrame)
        };
        std::mem::swap(&mut self.prev_pyramid, &mut self.pyramid);
        self.previous = Some(size);
        result
    }

    fn build_pyramid(&mut self, frame: &GreyOrRgbImage) -> opencv::Result<()> {
        let win = self.win_size();
        let max_level = self.config.lk_max_level as i32;
        let grey = frame.grey(&mut self.grey_scratch)?;
        // The input is always copied into the pyramid (its bytes are borrowed only for this call).
        self.pyramid.build(&grey, win, max_level, self.full_derivatives)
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
        s.jobs.clear();
        s.valid_boxes.clear();

        for (index, (track_id, bbox)) in boxes.iter().enumerate() {
            let sampled = sampling_region(bbox, size.0, size.1, cfg).and_then(|roi| {
                s.valid_boxes.push(*bbox);
                match sample_corners(&corner_image, corner_level, roi, cfg, &mut s.corners) {
                    Ok(()) if s.corners.len() >= cfg.box_min_inliers as usize => Ok(()),
                    Ok(()) => Err(SkipReason::TooFewPoints),
                    Err(_) => Err(SkipReason::OpenCv),
                }
            });
            match sampled {
                Ok(()) => {
                    let start = s.points.len();
                    s.points.extend(s.corners.iter());
                    s.jobs.push(Job { index, points: start..s.points.len() });
                }
                Err(reason) => skipped.push((index, SkippedBox { track_id: *track_id, reason })),
            }
        }
        let background_start = s.points.len();
        sample_grid(size, &s.valid_boxes, cfg, &mut s.points);
        let background_points = background_start..s.points.len();

        if !s.points.is_empty() {
            let criteria = TermCriteria::new(
                TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
                cfg.lk_max_iterations as i32,
                cfg.lk_epsilon_px,
            )?;
            let win = Size::new(cfg.lk_window_px as i32, cfg.lk_window_px as i32);
            let level = cfg.lk_max_level as i32;
            let lk = LucasKanade { win, level, criteria };
            lk.track(
                &mut self.prev_pyramid,
                &self.pyramid,
                &s.points,
                &mut s.forward,
                &mut s.status,
                &mut s.error,
            )?;
            lk.track(
                &mut self.pyramid,
                &self.prev_pyramid,
                &s.forward,
                &mut s.backward,
                &mut s.back_status,
                &mut s.error,
            )?;
        }

        let mut measurements = Vec::with_capacity(s.jobs.len());
        for j in 0..s.jobs.len() {
            let (index, points) = (s.jobs[j].index, s.jobs[j].points.clone());
            let (track_id, bbox) = &boxes[index];
            let sampled = points.len() as u32;
            select_tracked(s, points, size, cfg.fb_max_error_px)?;
            match fit_box(*track_id, bbox, &s.from, &s.to, sampled, size, cfg, &mut s.inliers) {
                Ok(m) => measurements.push(m),
                Err(reason) => skipped.push((index, SkippedBox { track_id: *track_id, reason })),
            }
        }
        let background = if background_points.len() < cfg.background_min_inliers.max(4) as usize {
            Err(SkipReason::TooFewPoints)
        } else {
            let sampled = background_points.len() as u32;
            select_tracked(s, background_points, size, cfg.fb_max_error_px)?;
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

/// Fill `s.from` / `s.to` with the points of `range` that both LK passes tracked, that landed in
/// the frame and whose forward-backward error is at most `fb_max_px`.
fn select_tracked(
    s: &mut Scratch,
    range: Range<usize>,
    (w, h): (u32, u32),
    fb_max_px: f32,
) -> opencv::Result<()> {
    s.from.clear();
    s.to.clear();
    let (w, h) = (w as f32, h as f32);
    let (points, forward, backward) = (s.points.as_slice(), s.forward.as_slice(), s.backward.as_slice());
    let (status, back_status) = (s.status.as_slice(), s.back_status.as_slice());
    for i in range {
        if status[i] == 0 || back_status[i] == 0 {
            continue;
        }
        let (p, q, back) = (points[i], forward[i], backward[i]);
        let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0;
        let fb_sq = (back.x - p.x).powi(2) + (back.y - p.y).powi(2);
        // NaN fails every comparison, so non-finite points are dropped here too.
        if inside && fb_sq <= fb_max_px * fb_max_px {
            s.from.push(p);
            s.to.push(q);
        }
    }
    Ok(())
}

/// One pyramidal Lucas-Kanade pass with the tracker's settings.
struct LucasKanade {
    win: Size,
    level: i32,
    criteria: TermCriteria,
}

impl LucasKanade {
    /// Tracks `points` from `from` into `to`, first filling `from`'s derivatives where LK reads them.
    fn track(
        &self,
        from: &mut FlowPyramid,
        to: &FlowPyramid,
        points: &Vector<Point2f>,
        moved: &mut Vector<Point2f>,
        status: &mut Vector<u8>,
        error: &mut Vector<f32>,
    ) -> opencv::Result<()> {
        from.fill_derivatives(points.as_slice(), self.win.width)?;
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
}
