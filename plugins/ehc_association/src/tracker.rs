//! The multi-object tracker: corner Kalman filters, gated Hungarian matching, track lifecycle.
//!
//! One [`Tracker::step`] per camera frame:
//! 1. every track is moved into the current image (camera-motion compensation, when a background
//!    homography is given) and predicted Δt ahead;
//! 2. detections that are not finite, have no area, or score below `min_detection_score` are
//!    dropped; the rest are *strong* (score ≥ `min_birth_score`) or *weak*;
//! 3. the Hungarian method ([`HungarianSolver`]) matches tracks to strong detections on the cost
//!    below, taking the assignment with the most allowed pairs and, among those, the least total
//!    cost; then, the same way, the tracks still unmatched to the weak detections. This two-stage
//!    use of low-score detections is ByteTrack's (Zhang et al. 2022): a weak detection can keep
//!    an occluded or blurred object's track alive but, being often a false positive, never starts
//!    one;
//! 4. matched tracks are updated; a tentative track is confirmed at its `confirm_hits`-th match;
//!    a tentative track that misses is deleted, a confirmed one after `max_age_frames` misses in a
//!    row;
//! 5. every unmatched strong detection starts a new tentative track with a new id (ids count up
//!    from 1 and are never reused).
//!
//! # Cost function
//! For track `i` projected into measurement space (`ẑᵢ`, `Sᵢ = H·Pᵢ·Hᵀ + Rᵢ`) and detection `j`
//! with corners `zⱼ`:
//! ```text
//! d²ᵢⱼ = (zⱼ − ẑᵢ)ᵀ · Sᵢ⁻¹ · (zⱼ − ẑᵢ)                      squared Mahalanobis distance
//! costᵢⱼ = d²ᵢⱼ        if  class_idᵢ = class_idⱼ,  d²ᵢⱼ ≤ gate_mahalanobis_sq  and
//!                          IoU(box(ẑᵢ), box(zⱼ)) ≥ gate_min_iou
//!        = forbidden   otherwise
//! ```
//! `d²` is χ²-distributed with 4 degrees of freedom when the track and detection are the same
//! object, so the default gate 9.4877 keeps 95% of true pairs (DeepSORT's gate). The IoU gate
//! (SORT's 0.3) rejects pairs the Mahalanobis gate lets through when a coasting track's covariance
//! has grown large. Among allowed pairs, the least total `d²` is the most likely joint assignment
//! under the filter's Gaussian model (up to the `ln|S|` terms, which do not depend on which
//! detection a matched track gets).
use ehc_core::messages::{BoxSource, Detection, FlowMeasurements, PixelBox, Track};
use nalgebra::Matrix3;

use crate::assignment::HungarianSolver;
use crate::config::AssociationConfig;
use crate::kalman::{CornerKalman, CornerNoise, CornerProjection, Corners, box_to_corners};

/// One live track's filter and bookkeeping.
#[derive(Debug, Clone)]
struct TrackSlot {
    id: u64,
    filter: CornerKalman,
    class_id: u16,
    age_frames: u32,
    hits: u32,
    frames_since_detection: u32,
    /// Detector looks at the track's region without a match since its last detection.
    missed_looks: u32,
    confirmed: bool,
    source: BoxSource,
    last_detection_score: f32,
}

impl TrackSlot {
    fn to_track(&self) -> Track {
        let p = self.filter.covariance();
        Track {
            id: self.id,
            bbox: self.filter.pixel_box(),
            class_id: self.class_id,
            age_frames: self.age_frames,
            frames_since_detection: self.frames_since_detection,
            confirmed: self.confirmed,
            source: self.source,
            corner_covariance: std::array::from_fn(|r| std::array::from_fn(|c| p[(r, c)] as f32)),
        }
    }
}

/// What one [`Tracker::step`] did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct StepStats {
    /// Detections given.
    pub detections: usize,
    /// Detections dropped: non-finite, zero area or below `min_detection_score`.
    pub detections_dropped: usize,
    /// Track/detection pairs matched, strong and weak detections together.
    pub matched: usize,
    /// Of those, pairs with a weak detection (second stage).
    pub matched_weak: usize,
    /// New tentative tracks.
    pub born: usize,
    /// Tracks deleted.
    pub deleted: usize,
    /// Tracks updated with their optical-flow box (none matched a detection this frame).
    pub flow_updates: usize,
    /// Live tracks after the step.
    pub live: usize,
}

/// One usable detection of the current frame.
#[derive(Debug, Clone, Copy)]
struct UsableDetection {
    /// Index into the frame's detections.
    index: usize,
    corners: Corners,
    strong: bool,
    matched: bool,
}

/// A multi-object tracker (see the module docs). Plain Rust: usable without Bevy.
///
/// Once its buffers have grown to the largest frame seen, a step allocates nothing.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: AssociationConfig,
    noise: CornerNoise,
    /// `noise` with the optical-flow measurement noise in place of the detector's.
    flow_noise: CornerNoise,
    tracks: Vec<TrackSlot>,
    next_id: u64,
    // Per-step scratch, kept to avoid allocating every frame.
    usable: Vec<UsableDetection>,
    projections: Vec<Option<CornerProjection>>,
    track_matched: Vec<bool>,
    stage_tracks: Vec<usize>,
    stage_detections: Vec<usize>,
    costs: Vec<f64>,
    solver: HungarianSolver,
}

/// Whether `d` can be used at all: finite box with positive area and a score ≥ `min_score`.
fn is_usable(d: &Detection, min_score: f32) -> bool {
    let b = &d.bbox;
    let finite = [b.x_min, b.y_min, b.x_max, b.y_max].iter().all(|v| v.is_finite());
    finite && b.x_max > b.x_min && b.y_max > b.y_min && d.score >= min_score
}

impl Tracker {
    /// A tracker with no tracks; the first id it hands out is 1.
    pub fn new(config: AssociationConfig) -> Self {
        Self {
            noise: config.corner_noise(),
            flow_noise: config.flow_corner_noise(),
            config,
            tracks: Vec::new(),
            next_id: 1,
            usable: Vec::new(),
            projections: Vec::new(),
            track_matched: Vec::new(),
            stage_tracks: Vec::new(),
            stage_detections: Vec::new(),
            costs: Vec::new(),
            solver: HungarianSolver::new(),
        }
    }

    /// The parameters in use.
    pub fn config(&self) -> &AssociationConfig {
        &self.config
    }

    /// The id the next new track will get.
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Number of live tracks (tentative and confirmed).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Whether there are no live tracks.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// Live tracks (tentative and confirmed) after the last step, oldest first.
    pub fn tracks(&self) -> impl Iterator<Item = Track> + '_ {
        self.tracks.iter().map(TrackSlot::to_track)
    }

    /// Live tracks with the score of the detection last matched to each.
    pub fn tracks_with_scores(&self) -> impl Iterator<Item = (Track, f32)> + '_ {
        self.tracks.iter().map(|t| (t.to_track(), t.last_detection_score))
    }

    /// Advance by one frame taken `dt_s` seconds after the previous one, with that frame's
    /// `detections` and, if known, the background homography `camera_motion` mapping the previous
    /// frame's pixels to this frame's. Never panics on bad input: unusable detections are dropped
    /// and counted, a non-positive or non-finite `dt_s` is taken as zero. The same as
    /// [`step_frame`](Self::step_frame) with detections and no flow.
    pub fn step(
        &mut self,
        dt_s: f64,
        detections: &[Detection],
        camera_motion: Option<&Matrix3<f64>>,
    ) -> StepStats {
        self.advance(dt_s, Some(detections), &[], camera_motion, None)
    }

    /// Advance by one frame of the flow pipeline (the paper's figure, unrolled): optical flow on
    /// every frame, detections on some.
    ///
    /// 1. With `flow` carrying a background homography, every track is first warped by it
    ///    (camera-motion compensation); then every track is predicted `dt_s` ahead.
    /// 2. With `detections` (`Some`, even empty: the detector ran on this frame), they are
    ///    matched as in [`step`](Self::step); matched tracks get [`BoxSource::Detection`].
    /// 3. Every track not matched to a detection that has a box in `flow` is updated with that
    ///    box as the measurement, with the flow measurement noise
    ///    (`flow_measurement_std_per_extent`), and gets [`BoxSource::Flow`]; the rest keep their
    ///    prediction ([`BoxSource::Prediction`]). The flow box is tied to its track by id (it is
    ///    the track's own previous box moved), so it is not gated: the flow tracker has already
    ///    rejected poorly supported or implausible fits.
    /// 4. Only on frames with detections are tracks confirmed, deleted (a tentative track that
    ///    missed, a confirmed one `max_age_frames` frames after its last detection) and born; on
    ///    a flow-only frame every track lives on. With [`step_frame_covered`](Self::step_frame_covered)
    ///    and the detector's covered regions, only tracks whose predicted centre lies in them were
    ///    looked for: a track elsewhere is not missed, and a confirmed track is deleted after
    ///    `max_missed_looks` looks without a match (frames do not count while nobody looks), and
    ///    any track `max_age_frames × max_missed_looks` frames after its last detection.
    ///
    /// Without `flow` and with `detections`, this is exactly [`step`](Self::step) without a
    /// homography (the MOT15 detections-only path).
    pub fn step_frame(
        &mut self,
        dt_s: f64,
        detections: Option<&[Detection]>,
        flow: Option<&FlowMeasurements>,
    ) -> StepStats {
        self.step_frame_covered(dt_s, detections, &[], flow)
    }

    /// [`step_frame`](Self::step_frame) when the detector looked only at `covered` regions of
    /// the frame (e.g. one scheduled tile); empty `covered` means the whole frame.
    pub fn step_frame_covered(
        &mut self,
        dt_s: f64,
        detections: Option<&[Detection]>,
        covered: &[PixelBox],
        flow: Option<&FlowMeasurements>,
    ) -> StepStats {
        let homography = flow.and_then(FlowMeasurements::homography).map(|h| Matrix3::from_row_slice(&h));
        self.advance(dt_s, detections, covered, homography.as_ref(), flow)
    }

    fn advance(
        &mut self,
        dt_s: f64,
        detections: Option<&[Detection]>,
        covered: &[PixelBox],
        camera_motion: Option<&Matrix3<f64>>,
        flow: Option<&FlowMeasurements>,
    ) -> StepStats {
        let detector_ran = detections.is_some();
        let detections = detections.unwrap_or(&[]);
        let mut stats = StepStats { detections: detections.len(), ..StepStats::default() };

        for t in &mut self.tracks {
            if let Some(h) = camera_motion {
                t.filter.warp_by_homography(h);
            }
            t.filter.predict(dt_s, &self.noise);
            t.age_frames = t.age_frames.saturating_add(1);
            t.frames_since_detection = t.frames_since_detection.saturating_add(1);
            t.source = BoxSource::Prediction;
        }
        self.projections.clear();
        self.projections.extend(self.tracks.iter().map(|t| t.filter.project(&self.noise)));
        self.track_matched.clear();
        self.track_matched.resize(self.tracks.len(), false);

        self.usable.clear();
        for (index, d) in detections.iter().enumerate() {
            if is_usable(d, self.config.min_detection_score) {
                self.usable.push(UsableDetection {
                    index,
                    corners: box_to_corners(&d.bbox),
                    strong: d.score >= self.config.min_birth_score,
                    matched: false,
                });
            }
        }
        stats.detections_dropped = detections.len() - self.usable.len();

        stats.matched = self.match_stage(detections, true);
        stats.matched_weak = self.match_stage(detections, false);
        stats.matched += stats.matched_weak;

        if let Some(flow) = flow {
            stats.flow_updates = self.flow_updates(flow);
        }
        if !detector_ran {
            stats.live = self.tracks.len();
            return stats;
        }

        let before = self.tracks.len();
        if covered.is_empty() {
            let max_age = self.config.max_age_frames;
            self.tracks.retain(|t| {
                t.frames_since_detection == 0 || (t.confirmed && t.frames_since_detection <= max_age)
            });
        } else {
            // Only tracks the detector looked for can have been missed.
            let max_missed = self.config.max_missed_looks;
            for t in &mut self.tracks {
                let c = t.filter.pixel_box().center();
                let looked = covered.iter().any(|r| r.contains(c));
                if t.frames_since_detection == 0 {
                    t.missed_looks = 0;
                } else if looked {
                    t.missed_looks = t.missed_looks.saturating_add(1);
                }
            }
            // And, looked at or not (a track that left every tile), after max_age × max_missed
            // frames without a detection.
            let max_frames = self.config.max_age_frames.saturating_mul(max_missed);
            self.tracks.retain(|t| {
                (t.missed_looks == 0 || (t.confirmed && t.missed_looks <= max_missed))
                    && t.frames_since_detection <= max_frames
            });
        }
        stats.deleted = before - self.tracks.len();

        for u in self.usable.iter().filter(|u| u.strong && !u.matched) {
            let det = &detections[u.index];
            self.tracks.push(TrackSlot {
                id: self.next_id,
                filter: CornerKalman::new(&u.corners, &self.noise),
                class_id: det.class_id,
                age_frames: 0,
                hits: 1,
                frames_since_detection: 0,
                missed_looks: 0,
                confirmed: self.config.confirm_hits <= 1,
                source: BoxSource::Detection,
                last_detection_score: det.score,
            });
            self.next_id += 1;
            stats.born += 1;
        }
        stats.live = self.tracks.len();
        stats
    }

    /// Update every track left unmatched by the detections that has a box in `flow` with it.
    /// Returns the number of tracks updated.
    fn flow_updates(&mut self, flow: &FlowMeasurements) -> usize {
        let mut updated = 0;
        for (i, track) in self.tracks.iter_mut().enumerate() {
            if self.track_matched[i] {
                continue;
            }
            let Some(m) = flow.measurement(track.id) else { continue };
            let Some(projection) = track.filter.project(&self.flow_noise) else { continue };
            if track.filter.update(&box_to_corners(&m.bbox), &projection) {
                track.source = BoxSource::Flow;
                updated += 1;
            }
        }
        updated
    }

    /// Match the still unmatched tracks to the unmatched strong (`strong`) or weak detections;
    /// update the matched tracks. Returns the number of pairs matched.
    fn match_stage(&mut self, detections: &[Detection], strong: bool) -> usize {
        self.stage_tracks.clear();
        self.stage_tracks.extend(
            (0..self.tracks.len()).filter(|&i| !self.track_matched[i] && self.projections[i].is_some()),
        );
        self.stage_detections.clear();
        self.stage_detections.extend(
            (0..self.usable.len()).filter(|&j| self.usable[j].strong == strong && !self.usable[j].matched),
        );
        let (rows, cols) = (self.stage_tracks.len(), self.stage_detections.len());
        if rows == 0 || cols == 0 {
            return 0;
        }
        self.costs.clear();
        self.costs.resize(rows * cols, f64::INFINITY);
        for (r, &i) in self.stage_tracks.iter().enumerate() {
            let (track, Some(projection)) = (&self.tracks[i], &self.projections[i]) else { continue };
            let predicted_box = projection.pixel_box();
            for (c, &j) in self.stage_detections.iter().enumerate() {
                let u = &self.usable[j];
                let det = &detections[u.index];
                if det.class_id != track.class_id || predicted_box.iou(&det.bbox) < self.config.gate_min_iou {
                    continue;
                }
                let d2 = projection.mahalanobis_sq(&u.corners);
                if d2 <= self.config.gate_mahalanobis_sq {
                    self.costs[r * cols + c] = d2;
                }
            }
        }
        let mut matched = 0;
        let assignment = self.solver.solve(&self.costs, rows, cols);
        for (r, c) in assignment.iter().enumerate() {
            let Some(c) = *c else { continue };
            let (i, j) = (self.stage_tracks[r], self.stage_detections[c]);
            let (Some(projection), u) = (self.projections[i].as_ref(), &mut self.usable[j]) else { continue };
            let track = &mut self.tracks[i];
            if !track.filter.update(&u.corners, projection) {
                continue;
            }
            u.matched = true;
            self.track_matched[i] = true;
            track.hits = track.hits.saturating_add(1);
            track.frames_since_detection = 0;
            track.source = BoxSource::Detection;
            track.last_detection_score = detections[u.index].score;
            track.confirmed |= track.hits >= self.config.confirm_hits;
            matched += 1;
        }
        matched
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehc_core::messages::PixelBox;

    fn det(x: f32, y: f32, w: f32, h: f32) -> Detection {
        Detection {
            bbox: PixelBox { x_min: x, y_min: y, x_max: x + w, y_max: y + h },
            class_id: 21,
            score: 0.9,
        }
    }

    fn config() -> AssociationConfig {
        AssociationConfig {
            confirm_hits: 3,
            max_age_frames: 2,
            min_detection_score: 0.1,
            min_birth_score: 0.5,
            ..AssociationConfig::default()
        }
    }

    const DT_S: f64 = 1.0 / 30.0;

    #[test]
    fn a_steady_object_is_confirmed_at_the_third_hit_and_keeps_its_id() {
        let mut tracker = Tracker::new(config());
        for frame in 0..10 {
            let stats = tracker.step(DT_S, &[det(100.0 + frame as f32, 50.0, 40.0, 80.0)], None);
            let tracks: Vec<Track> = tracker.tracks().collect();
            assert_eq!(tracks.len(), 1, "frame {frame}: {stats:?}");
            let t = &tracks[0];
            assert_eq!(t.id, 1);
            assert_eq!(t.confirmed, frame >= 2, "frame {frame}");
            assert_eq!(t.age_frames, frame);
            assert_eq!(t.frames_since_detection, 0);
            assert_eq!(t.source, BoxSource::Detection);
            assert!((t.bbox.x_min - (100.0 + frame as f32)).abs() < 2.0, "{:?}", t.bbox);
            assert!(t.corner_variance().iter().all(|v| *v > 0.0 && v.is_finite()));
        }
    }

    #[test]
    fn coasting_confirmed_track_is_deleted_after_max_age_and_its_id_is_not_reused() {
        let mut tracker = Tracker::new(config());
        for _ in 0..4 {
            tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        }
        // Two empty frames: still alive, predicted.
        for missed in 1..=2 {
            tracker.step(DT_S, &[], None);
            let t: Vec<Track> = tracker.tracks().collect();
            assert_eq!(t.len(), 1);
            assert_eq!(t[0].frames_since_detection, missed);
            assert_eq!(t[0].source, BoxSource::Prediction);
        }
        let stats = tracker.step(DT_S, &[], None);
        assert_eq!(stats.deleted, 1);
        assert!(tracker.is_empty());
        // The same object again: a new id.
        tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        assert_eq!(tracker.tracks().map(|t| t.id).collect::<Vec<_>>(), [2]);
    }

    #[test]
    fn tentative_track_dies_at_its_first_miss() {
        let mut tracker = Tracker::new(config());
        tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        let stats = tracker.step(DT_S, &[], None);
        assert_eq!(stats.deleted, 1);
        assert!(tracker.is_empty());
    }

    #[test]
    fn ids_are_never_reused_under_churn() {
        let mut tracker = Tracker::new(AssociationConfig { confirm_hits: 1, max_age_frames: 1, ..config() });
        let mut seen = std::collections::HashSet::new();
        let mut last_max = 0;
        for frame in 0..300u32 {
            // Objects appear and vanish; jumps force new tracks.
            let n = (frame * 7 % 5) as usize;
            let dets: Vec<Detection> =
                (0..n).map(|k| det(((frame * 37 + k as u32 * 101) % 600) as f32, 10.0, 30.0, 60.0)).collect();
            tracker.step(DT_S, &dets, None);
            for t in tracker.tracks() {
                if t.age_frames == 0 {
                    assert!(seen.insert(t.id), "id {} handed out twice", t.id);
                    assert!(t.id > last_max, "ids must increase");
                    last_max = t.id;
                }
            }
        }
        assert_eq!(seen.len() as u64, tracker.next_id() - 1);
        assert!(seen.len() > 100, "the scenario should create many tracks, made {}", seen.len());
    }

    #[test]
    fn crossing_objects_keep_their_ids() {
        // Two objects moving towards each other in x at different heights; gating and
        // assignment must keep each id on its own object.
        let mut tracker = Tracker::new(config());
        for frame in 0..40 {
            let f = frame as f32;
            let a = det(100.0 + 5.0 * f, 100.0, 40.0, 80.0);
            let b = det(300.0 - 5.0 * f, 160.0, 40.0, 80.0);
            tracker.step(DT_S, &[a, b], None);
        }
        let mut tracks: Vec<Track> = tracker.tracks().collect();
        tracks.sort_by_key(|t| t.id);
        assert_eq!(tracks.iter().map(|t| t.id).collect::<Vec<_>>(), [1, 2]);
        assert!((tracks[0].bbox.x_min - 295.0).abs() < 3.0, "{:?}", tracks[0].bbox);
        assert!((tracks[1].bbox.x_min - 105.0).abs() < 3.0, "{:?}", tracks[1].bbox);
    }

    #[test]
    fn weak_detections_extend_tracks_but_never_start_one() {
        let mut tracker =
            Tracker::new(AssociationConfig { min_detection_score: 0.3, min_birth_score: 0.7, ..config() });
        let weak = |x: f32| Detection { score: 0.5, ..det(x, 50.0, 40.0, 80.0) };
        // A weak detection alone starts nothing.
        let stats = tracker.step(DT_S, &[weak(100.0)], None);
        assert_eq!((stats.born, stats.live), (0, 0));
        // A strong one starts a track, which weak ones then keep (and confirm).
        tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        for _ in 0..3 {
            let stats = tracker.step(DT_S, &[weak(100.0)], None);
            assert_eq!((stats.matched, stats.matched_weak, stats.born), (1, 1, 0));
        }
        let t: Vec<Track> = tracker.tracks().collect();
        assert_eq!((t.len(), t[0].id, t[0].confirmed), (1, 1, true));
        // Strong detections are matched first: with a strong and a weak candidate at the same
        // place, the strong one is taken and the weak one is left over (and starts nothing).
        let stats = tracker.step(DT_S, &[weak(101.0), det(100.0, 50.0, 40.0, 80.0)], None);
        assert_eq!((stats.matched, stats.matched_weak, stats.born), (1, 0, 0));
        assert_eq!(tracker.tracks_with_scores().map(|(_, s)| s).collect::<Vec<_>>(), [0.9]);
        // Below min_detection_score: dropped.
        let stats = tracker.step(DT_S, &[Detection { score: 0.2, ..weak(100.0) }], None);
        assert_eq!((stats.detections_dropped, stats.matched), (1, 0));
    }

    #[test]
    fn different_classes_are_never_matched() {
        let mut tracker = Tracker::new(config());
        tracker.step(DT_S, &[det(100.0, 50.0, 40.0, 80.0)], None);
        let other = Detection { class_id: 1, ..det(100.0, 50.0, 40.0, 80.0) };
        let stats = tracker.step(DT_S, &[other], None);
        assert_eq!((stats.matched, stats.born, stats.deleted), (0, 1, 1));
    }

    #[test]
    fn degenerate_inputs_never_panic_and_are_dropped() {
        let mut tracker = Tracker::new(config());
        assert_eq!(tracker.step(DT_S, &[], None), StepStats::default());
        let nan = PixelBox { x_min: f32::NAN, y_min: 0.0, x_max: 10.0, y_max: 10.0 };
        let inf = PixelBox { x_max: f32::INFINITY, ..PixelBox::default() };
        let zero = PixelBox { x_min: 5.0, y_min: 5.0, x_max: 5.0, y_max: 9.0 };
        let inverted = PixelBox { x_min: 10.0, y_min: 10.0, x_max: 0.0, y_max: 0.0 };
        let bad: Vec<Detection> = [nan, inf, zero, inverted]
            .into_iter()
            .map(|bbox| Detection { bbox, class_id: 21, score: 0.9 })
            .chain([Detection { score: f32::NAN, ..det(1.0, 1.0, 5.0, 5.0) }])
            .collect();
        let stats = tracker.step(DT_S, &bad, None);
        assert_eq!((stats.detections_dropped, stats.born), (5, 0));
        // Good and bad together, odd time steps, a degenerate homography.
        tracker.step(f64::NAN, &[det(1.0, 1.0, 5.0, 5.0)], Some(&Matrix3::zeros()));
        tracker.step(-1.0, &[det(1.0, 1.0, 5.0, 5.0)], None);
        let stats = tracker.step(1e9, &[det(1.0, 1.0, 0.001, 0.001)], Some(&Matrix3::from_element(f64::NAN)));
        assert_eq!(stats.detections_dropped, 0);
        for t in tracker.tracks() {
            assert!(t.corner_variance().iter().all(|v| !v.is_nan()), "{t:?}");
        }
    }

    #[test]
    fn camera_motion_keeps_the_match_when_the_whole_image_shifts() {
        // The camera pans 60 px between frames: without compensation the prediction misses (IoU
        // 0); with the homography the track follows.
        let shift = Matrix3::new(1.0, 0.0, 60.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        for (h, expect_same_id) in [(None, false), (Some(&shift), true)] {
            let mut tracker = Tracker::new(config());
            for frame in 0..5 {
                let x = 100.0 + 60.0 * frame as f32;
                tracker.step(DT_S, &[det(x, 50.0, 40.0, 80.0)], if frame == 0 { None } else { h });
            }
            let ids: Vec<u64> = tracker.tracks().map(|t| t.id).collect();
            assert_eq!(ids == [1], expect_same_id, "{ids:?}");
        }
    }

    fn flow(frame_id: u64, boxes: &[(u64, PixelBox)], homography: Option<[f64; 9]>) -> FlowMeasurements {
        use ehc_core::messages::{BoxMeasurement, CameraMotion, FitQuality, SkipReason};
        FlowMeasurements {
            frame_id,
            stamp_s: frame_id as f64 * DT_S,
            previous_frame_id: frame_id.checked_sub(1),
            background: homography
                .map(|homography| CameraMotion { homography, quality: FitQuality::default() })
                .ok_or(SkipReason::TooFewTracked),
            measurements: boxes
                .iter()
                .map(|&(track_id, bbox)| BoxMeasurement {
                    track_id,
                    bbox,
                    affine: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                    scale: 1.0,
                    rotation_rad: 0.0,
                    quality: FitQuality::default(),
                })
                .collect(),
            skipped: Vec::new(),
        }
    }

    #[test]
    fn step_frame_with_detections_and_no_flow_is_step() {
        let (mut a, mut b) = (Tracker::new(config()), Tracker::new(config()));
        for frame in 0..30u32 {
            let dets: Vec<Detection> = (0..frame % 4)
                .map(|k| det(100.0 + 3.0 * frame as f32 + 90.0 * k as f32, 50.0, 40.0, 80.0))
                .collect();
            assert_eq!(a.step(DT_S, &dets, None), b.step_frame(DT_S, Some(&dets), None));
            assert_eq!(a.tracks().collect::<Vec<_>>(), b.tracks().collect::<Vec<_>>());
        }
    }

    #[test]
    fn flow_frames_update_tracks_between_detections_and_keep_them_alive() {
        // Detections every third frame, flow boxes on every frame; the object moves 6 px/frame.
        let mut tracker = Tracker::new(config());
        let truth = |f: u64| det(100.0 + 6.0 * f as f32, 50.0, 40.0, 80.0).bbox;
        for f in 0..30u64 {
            let dets = [Detection { bbox: truth(f), class_id: 21, score: 0.9 }];
            let detected = f % 3 == 0;
            let ids: Vec<u64> = tracker.tracks().map(|t| t.id).collect();
            let boxes: Vec<(u64, PixelBox)> = ids.iter().map(|&id| (id, truth(f))).collect();
            let m = flow(f, &boxes, Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
            let stats = tracker.step_frame(DT_S, detected.then_some(&dets[..]), (f > 0).then_some(&m));
            let t: Vec<Track> = tracker.tracks().collect();
            // One tentative track survives the flow-only frames and is confirmed at its 3rd hit.
            assert_eq!(t.len(), 1, "frame {f}: {stats:?}");
            assert_eq!(t[0].id, 1);
            assert_eq!(t[0].confirmed, f >= 6, "frame {f}");
            assert_eq!(
                t[0].source,
                if detected { BoxSource::Detection } else { BoxSource::Flow },
                "frame {f}"
            );
            assert_eq!(stats.flow_updates, usize::from(!detected), "frame {f}");
            assert_eq!(t[0].frames_since_detection, (f % 3) as u32);
            assert!(t[0].bbox.iou(&truth(f)) > 0.8, "frame {f}: {:?}", t[0].bbox);
        }
    }

    #[test]
    fn without_flow_boxes_tracks_coast_and_are_not_deleted_between_detections() {
        let mut tracker = Tracker::new(config());
        tracker.step_frame(DT_S, Some(&[det(100.0, 50.0, 40.0, 80.0)]), None);
        // More flow-only frames than max_age_frames (2): a frame without detections decides nothing.
        for f in 1..6 {
            let stats = tracker.step_frame(DT_S, None, Some(&flow(f, &[], None)));
            assert_eq!((stats.deleted, stats.flow_updates, stats.live), (0, 0, 1));
            assert_eq!(tracker.tracks().next().unwrap().source, BoxSource::Prediction);
        }
        // The next detector frame without a match deletes the tentative track.
        let stats = tracker.step_frame(DT_S, Some(&[]), None);
        assert_eq!(stats.deleted, 1);
    }

    #[test]
    fn the_flow_homography_moves_tracks_with_the_camera() {
        // The camera pans 50 px per frame; flow gives no box, only the background homography.
        let mut tracker = Tracker::new(config());
        tracker.step_frame(DT_S, Some(&[det(100.0, 50.0, 40.0, 80.0)]), None);
        let pan = [1.0, 0.0, 50.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        tracker.step_frame(DT_S, None, Some(&flow(1, &[], Some(pan))));
        let b = tracker.tracks().next().unwrap().bbox;
        assert!((b.x_min - 150.0).abs() < 1e-3 && (b.y_min - 50.0).abs() < 1e-3, "{b:?}");
        // A detection there matches the same track.
        tracker.step_frame(DT_S, Some(&[det(150.0, 50.0, 40.0, 80.0)]), Some(&flow(2, &[], None)));
        assert_eq!(
            tracker.tracks().map(|t| (t.id, t.source)).collect::<Vec<_>>(),
            [(1, BoxSource::Detection)]
        );
    }

    #[test]
    fn bad_flow_boxes_never_poison_a_track() {
        let mut tracker = Tracker::new(config());
        tracker.step_frame(DT_S, Some(&[det(100.0, 50.0, 40.0, 80.0)]), None);
        let nan = PixelBox { x_min: f32::NAN, ..det(0.0, 0.0, 1.0, 1.0).bbox };
        let stats =
            tracker.step_frame(DT_S, None, Some(&flow(1, &[(1, nan), (99, nan)], Some([f64::NAN; 9]))));
        assert_eq!(stats.flow_updates, 0);
        let t = tracker.tracks().next().unwrap();
        assert_eq!(t.source, BoxSource::Prediction);
        assert!(t.bbox.x_min.is_finite() && t.corner_variance().iter().all(|v| v.is_finite()), "{t:?}");
    }

    #[test]
    fn with_covered_regions_only_looks_at_a_track_count_as_misses() {
        let config = AssociationConfig { min_birth_score: 0.5, ..AssociationConfig::default() };
        let mut tracker = Tracker::new(config.clone());
        let b = PixelBox { x_min: 100.0, y_min: 100.0, x_max: 160.0, y_max: 150.0 };
        let det = [Detection { bbox: b, class_id: 21, score: 0.95 }];
        let here = [PixelBox { x_min: 0.0, y_min: 0.0, x_max: 400.0, y_max: 300.0 }];
        let elsewhere = [PixelBox { x_min: 800.0, y_min: 400.0, x_max: 1280.0, y_max: 720.0 }];
        for _ in 0..config.confirm_hits {
            tracker.step_frame_covered(1.0 / 30.0, Some(&det), &here, None);
        }
        assert!(tracker.tracks().all(|t| t.confirmed));
        // The detector looks elsewhere for 30 runs: the track is not missed (max_age_frames is 12).
        for _ in 0..30 {
            tracker.step_frame_covered(1.0 / 30.0, Some(&[]), &elsewhere, None);
        }
        assert_eq!(tracker.len(), 1, "a track the detector did not look for was deleted");
        // Looked at and not found: deleted after max_missed_looks looks.
        for look in 1..=config.max_missed_looks {
            tracker.step_frame_covered(1.0 / 30.0, Some(&[]), &here, None);
            assert_eq!(tracker.len(), 1, "deleted after only {look} looks");
        }
        tracker.step_frame_covered(1.0 / 30.0, Some(&[]), &here, None);
        assert_eq!(tracker.len(), 0);
        // A tentative track looked at and missed goes at once; one not looked at stays.
        let mut tracker = Tracker::new(config);
        tracker.step_frame_covered(1.0 / 30.0, Some(&det), &here, None);
        tracker.step_frame_covered(1.0 / 30.0, Some(&[]), &elsewhere, None);
        assert_eq!(tracker.len(), 1);
        tracker.step_frame_covered(1.0 / 30.0, Some(&[]), &here, None);
        assert_eq!(tracker.len(), 0);
    }
}
