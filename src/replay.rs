//! `ehc replay --video FILE`: the drone's perception stack on recorded footage, at full speed.
//!
//! Each frame of the video goes through what flies: the real detector (ONNX Runtime, `[detector]`:
//! tiled and scheduled by attention and aging, on every N-th frame) and the optical-flow tracker
//! with the association ([`TrackingPipeline`], the same stages as `ehc track --images`). The
//! detector sees the newest tracks as its attention, as `DetectorPlugin` does in flight, and runs
//! synchronously so that every due frame is detected (in flight a run still going is skipped).
//! Nothing waits for the footage's clock: the FPS printed is what the stack sustains.
//!
//! Writes, in the output directory:
//! * `tracks.avi`: the footage with each result row drawn (box, `#id`, class, score); if OpenCV
//!   cannot write a video, `frames/000001.png`, ... instead (the summary says which);
//! * `results.txt`: MOTChallenge results, `frame,id,x,y,w,h,conf,-1,-1,-1`, 1-based frames;
//! * `det.txt`: the detector's raw output, MOTChallenge det format.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ehc_association::AssociationConfig;
use ehc_association::mot::{self, MotResult};
use ehc_core::messages::PixelBox;
use ehc_detector::DetectorConfig;
use ehc_detector::media::{self, AnnotatedVideo, Annotation, RgbImage, VideoFrames};
use ehc_tracker::FlowConfig;

use crate::track::TrackingPipeline;

/// Frame rate assumed when the file declares none.
const FALLBACK_FPS: f64 = 30.0;

/// What `ehc replay` is asked to do.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recorded video.
    pub video: PathBuf,
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// Run the detector on every N-th frame [default: `detector.detect_every_n_frames`].
    pub detect_every: Option<u32>,
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
    /// Resize the footage to this size first (width, height): the drone camera's resolution.
    pub size: Option<(u32, u32)>,
}

/// Where the annotated footage went.
#[derive(Debug, Clone, PartialEq)]
pub enum AnnotatedOutput {
    /// A Motion-JPEG AVI.
    Video(PathBuf),
    /// One PNG per frame in this folder (the video writer failed, for the reason given).
    Frames {
        /// The folder.
        dir: PathBuf,
        /// Why no video.
        reason: String,
    },
}

/// What a replay did and how fast.
#[derive(Debug, Clone)]
pub struct ReplaySummary {
    /// Frames replayed.
    pub frames: u64,
    /// The footage's size.
    pub width: u32,
    /// The footage's size.
    pub height: u32,
    /// The frame rate the file declares (or [`FALLBACK_FPS`]).
    pub video_fps: f64,
    /// Detector runs.
    pub detector_runs: u64,
    /// Detections they returned.
    pub detections: usize,
    /// Result rows written.
    pub rows: usize,
    /// Of those, boxes moved by optical flow.
    pub rows_from_flow: usize,
    /// Distinct track ids in the results.
    pub tracks: usize,
    /// Wall time of the whole replay.
    pub wall: Duration,
    /// Decoding the video.
    pub decode: Duration,
    /// The detector (every tile run).
    pub detect: Duration,
    /// Flow tracker and association.
    pub track: Duration,
    /// Drawing and writing the annotated output.
    pub annotate: Duration,
    /// The annotated footage.
    pub annotated: AnnotatedOutput,
    /// The MOTChallenge result file.
    pub results: PathBuf,
    /// The detections file.
    pub det: PathBuf,
    /// CPU time of the process (all threads, user + system) during the replay, seconds.
    pub cpu_s: Option<f64>,
    /// Peak resident memory of the process (VmHWM), bytes.
    pub peak_rss_bytes: Option<u64>,
}

/// CPU time of this process so far (all threads, user + system), seconds, from
/// `/proc/self/stat` (fields 14 and 15, in USER_HZ = 100 ticks per second on Linux).
pub fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) may hold spaces; the fields after its ')' are plain.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (u64, u64) = (fields.get(11)?.parse().ok()?, fields.get(12)?.parse().ok()?);
    Some((utime + stime) as f64 / 100.0)
}

impl ReplaySummary {
    /// Frames per wall-clock second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.wall.as_secs_f64().max(1e-9)
    }
}

/// The annotated output: a video, or PNG frames once the video writer has failed.
enum Sink {
    Pending,
    Video(AnnotatedVideo),
    Frames { dir: PathBuf, reason: String },
}

impl Sink {
    fn write(
        &mut self,
        out_dir: &Path,
        image: &RgbImage,
        fps: f64,
        frame: u64,
        boxes: &[Annotation],
    ) -> Result<()> {
        if let Sink::Pending = self {
            let path = out_dir.join("tracks.avi");
            *self = match AnnotatedVideo::create(
                &crate::output::temp_path(&path),
                image.width,
                image.height,
                fps,
            ) {
                Ok(video) => Sink::Video(video),
                Err(e) => Self::frames(out_dir, e.to_string())?,
            };
        }
        if let Sink::Video(video) = self
            && let Err(e) = video.write_with(image, boxes)
        {
            *self = Self::frames(out_dir, e.to_string())?;
        }
        if let Sink::Frames { dir, .. } = self {
            crate::output::write_with(&dir.join(format!("{frame:06}.png")), |temp| {
                Ok(media::write_image_with(temp, image, boxes)?)
            })?;
        }
        Ok(())
    }

    fn frames(out_dir: &Path, reason: String) -> Result<Self> {
        let dir = out_dir.join("frames");
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Sink::Frames { dir, reason })
    }
}

/// A track's colour: fixed per id, spread around the hue circle.
fn id_colour(id: u64) -> [u8; 3] {
    let hue = (id.wrapping_mul(97) % 360) as f32;
    let x = 1.0 - ((hue / 60.0) % 2.0 - 1.0).abs();
    let (r, g, b) = match (hue / 60.0) as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|c: f32| (55.0 + 200.0 * c) as u8)
}

/// Replay `options.video` through the detector (`detector`) and the tracker (`association`,
/// `flow`). Fails, naming the file, when the video or the model cannot be read.
pub fn replay_video(
    detector: &DetectorConfig,
    association: &AssociationConfig,
    flow: &FlowConfig,
    options: &ReplayOptions,
) -> Result<ReplaySummary> {
    if let Some(n) = options.detect_every {
        anyhow::ensure!(n >= 1, "--detect-every must be at least 1, got 0");
    }
    let mut frames = VideoFrames::open(&options.video)?;
    frames.resize_to = options.size;
    let (mut net, _, config) = crate::detect::load_detector(detector)?;
    let every_n = u64::from(options.detect_every.unwrap_or(config.detect_every_n_frames).max(1));
    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("cannot create output directory {}", options.out_dir.display()))?;
    let det_path = options.out_dir.join("det.txt");
    let mut det_file = crate::output::AtomicFile::create(&det_path)?;
    let video_fps = if frames.fps > 0.0 { frames.fps } else { FALLBACK_FPS };
    let mut pipeline = TrackingPipeline::new(video_fps, association, flow);
    let mut sink = Sink::Pending;
    let mut results: Vec<MotResult> = Vec::new();
    let mut attention: Vec<PixelBox> = Vec::new();
    let (mut n, mut runs, mut detections, mut rows_from_flow) = (0u64, 0u64, 0usize, 0usize);
    let (mut width, mut height) = (0, 0);
    let [mut decode, mut detect, mut track, mut annotate] = [Duration::ZERO; 4];
    let started = Instant::now();
    let cpu_at_start = process_cpu_s();
    loop {
        if options.max_frames.is_some_and(|m| n >= m) {
            break;
        }
        let t0 = Instant::now();
        let Some(image) = frames.next_frame()? else { break };
        let t1 = Instant::now();
        decode += t1 - t0;
        (width, height) = (image.width, image.height);
        let frame = u32::try_from(n + 1).context("too many frames")?;
        let detected = if n.is_multiple_of(every_n) {
            let run = net
                .detect(&image.frame(n + 1, n as f64 / video_fps), attention.iter())
                .with_context(|| format!("detector on frame {frame} of {}", options.video.display()))?;
            runs += 1;
            detections += run.detections.len();
            for d in &run.detections {
                writeln!(det_file, "{}", media::mot_det_line(n + 1, d))?;
            }
            Some((run.detections, run.covered))
        } else {
            None
        };
        let t2 = Instant::now();
        detect += t2 - t1;
        let rgb: Arc<[u8]> = Arc::from(image.rgb.as_slice());
        let out = pipeline.step(frame, image.width, image.height, rgb, detected);
        let t3 = Instant::now();
        track += t3 - t2;
        attention = out.live_boxes;
        rows_from_flow += out.rows_from_flow;
        let boxes: Vec<Annotation> = out
            .rows
            .iter()
            .map(|r| Annotation {
                bbox: r.bbox,
                colour: id_colour(r.id),
                caption: format!("#{} {:.2}", r.id, r.score),
            })
            .collect();
        sink.write(&options.out_dir, &image, video_fps, n + 1, &boxes)?;
        annotate += t3.elapsed();
        results.extend(out.rows);
        n += 1;
    }
    let wall = started.elapsed();
    let cpu_s = process_cpu_s().zip(cpu_at_start).map(|(end, start)| end - start);
    anyhow::ensure!(n > 0, "{} holds no frame OpenCV can decode", options.video.display());
    det_file.commit()?;
    let results_path = options.out_dir.join("results.txt");
    crate::output::write_with(&results_path, |temp| Ok(mot::write_results(temp, &results)?))?;
    let annotated = match sink {
        Sink::Video(video) => {
            let path = options.out_dir.join("tracks.avi");
            drop(video);
            crate::output::finish_temp(&path)?;
            AnnotatedOutput::Video(path)
        }
        Sink::Frames { dir, reason } => AnnotatedOutput::Frames { dir, reason },
        Sink::Pending => unreachable!("a frame was written"),
    };
    Ok(ReplaySummary {
        frames: n,
        width,
        height,
        video_fps,
        detector_runs: runs,
        detections,
        rows: results.len(),
        rows_from_flow,
        tracks: results.iter().map(|r| r.id).collect::<std::collections::BTreeSet<_>>().len(),
        wall,
        decode,
        detect,
        track,
        annotate,
        annotated,
        results: results_path,
        cpu_s,
        peak_rss_bytes: crate::run::peak_rss_bytes(),
        det: det_path,
    })
}

/// Prints the summary: what was replayed, the FPS reached and where the time went.
pub fn print_summary(s: &ReplaySummary, video: &Path) {
    let per_frame = |d: Duration| d.as_secs_f64() * 1e3 / s.frames.max(1) as f64;
    println!(
        "replayed {} frames ({}x{}, {:.1} fps footage) of {} in {:.2} s: {:.1} FPS",
        s.frames,
        s.width,
        s.height,
        s.video_fps,
        video.display(),
        s.wall.as_secs_f64(),
        s.fps()
    );
    println!(
        "ms/frame: decode {:.1}, detector {:.1} ({} runs, {:.1} ms each), flow + association {:.1}, annotate + write {:.1}",
        per_frame(s.decode),
        per_frame(s.detect),
        s.detector_runs,
        s.detect.as_secs_f64() * 1e3 / s.detector_runs.max(1) as f64,
        per_frame(s.track),
        per_frame(s.annotate)
    );
    println!(
        "CPU {} ({} of one core); peak memory {}",
        s.cpu_s.map_or("unknown".into(), |c| format!("{c:.2} s")),
        s.cpu_s.map_or("unknown".into(), |c| format!("{:.0}%", 100.0 * c / s.wall.as_secs_f64().max(1e-9))),
        s.peak_rss_bytes.map_or("unknown".into(), |b| format!("{:.0} MB", b as f64 / 1e6))
    );
    println!(
        "{} detections -> {} track boxes ({} from flow), {} tracks",
        s.detections, s.rows, s.rows_from_flow, s.tracks
    );
    match &s.annotated {
        AnnotatedOutput::Video(path) => println!("wrote {} (annotated video)", path.display()),
        AnnotatedOutput::Frames { dir, reason } => {
            println!("wrote {}/*.png (annotated frames; no video: {reason})", dir.display())
        }
    }
    println!("wrote {}", s.results.display());
    println!("wrote {}", s.det.display());
}
