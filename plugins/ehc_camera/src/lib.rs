//! # ehc_camera — the camera on hardware: OpenCV `VideoCapture`
//!
//! [`VideoCaptureCameraPlugin`] opens a [`CameraSource`] — a V4L2 device index, a GStreamer
//! pipeline string (Jetson CSI cameras) or a video file — and captures on its own thread, so the
//! control loop never waits for the camera. Each fixed step, in
//! [`EhcPhase::Sense`](ehc_core::EhcPhase::Sense), the newest captured frame is published as a
//! `CameraFrame` stamped with its capture time on the loop's clock; older frames not yet
//! published are dropped (the autonomy wants the newest view). `CameraCommand { on: false }`
//! stops publishing (the thread keeps the device open so switching back on is immediate).
//! When the device drops (a read fails), the thread reopens it every `reconnect_interval` and
//! counts the reconnections; a video file that ends is reported as ended, not reopened.
//!
//! [`VideoCaptureCameraPlugin::open`] fails with a clear [`CameraError`] when the source cannot
//! be opened at start. [`VideoCaptureCameraPlugin::from_config`] opens the `[camera]` section's
//! source ([`CameraConfig`]), with its file pacing and looping.
//!
//! # Reads
//! `CameraCommand` (on/off), `ControlStep` (the stamp's clock).
//!
//! # Writes
//! `CameraFrame` (RGB8), in `EhcPhase::Sense`; the [`VideoCaptureCamera`] resource (counters).
//! If a `CameraGeometry` resource exists (the `[camera]` calibration) and frames come at
//! another size, the geometry is rescaled to the frames (same field of view) and that is
//! logged once, so pixels and rays stay consistent.
pub mod config;

pub use config::CameraConfig;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use crossbeam_channel::{Receiver, Sender, TrySendError};
use ehc_core::EhcPhase;
use ehc_core::camera::CameraGeometry;
use ehc_core::messages::{CameraCommand, CameraFrame};
use ehc_core::time::ControlStep;
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgproc, videoio};

/// Where frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSource {
    /// A V4L2 device index (`/dev/videoN`).
    Device(i32),
    /// A GStreamer pipeline ending in `appsink`.
    Pipeline(String),
    /// A video file (tests, bench footage).
    File(PathBuf),
}

impl std::fmt::Display for CameraSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Device(i) => write!(f, "camera device {i} (/dev/video{i})"),
            Self::Pipeline(p) => write!(f, "GStreamer pipeline `{p}`"),
            Self::File(p) => write!(f, "video file {}", p.display()),
        }
    }
}

/// The camera could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// Opening failed.
    #[error("cannot open {source_name}: {reason}")]
    Open {
        /// The source, in words.
        source_name: String,
        /// Why.
        reason: String,
    },
}

fn open_capture(source: &CameraSource) -> Result<videoio::VideoCapture, CameraError> {
    let fail = |reason: String| CameraError::Open { source_name: source.to_string(), reason };
    let capture = match source {
        CameraSource::Device(i) => videoio::VideoCapture::new(*i, videoio::CAP_V4L2),
        CameraSource::Pipeline(p) => videoio::VideoCapture::from_file(p, videoio::CAP_GSTREAMER),
        CameraSource::File(p) => {
            if !p.exists() {
                return Err(fail("the file does not exist".into()));
            }
            let name = p.to_str().ok_or_else(|| fail("the path is not UTF-8".into()))?;
            videoio::VideoCapture::from_file(name, videoio::CAP_ANY)
        }
    }
    .map_err(|e| fail(e.to_string()))?;
    if !capture.is_opened().map_err(|e| fail(e.to_string()))? {
        return Err(fail("OpenCV's VideoCapture did not open it (missing, busy or unsupported)".into()));
    }
    Ok(capture)
}

/// One captured frame, RGB8.
struct Captured {
    at: Instant,
    width: u32,
    height: u32,
    rgb: Arc<[u8]>,
}

/// Counters the capture thread keeps.
#[derive(Debug, Default)]
struct Counters {
    captured: AtomicU64,
    reconnects: AtomicU64,
    loops: AtomicU64,
    ended: AtomicBool,
    stop: AtomicBool,
}

/// The camera's state, for the loop and for tests.
#[derive(Resource)]
pub struct VideoCaptureCamera {
    frames: Receiver<Captured>,
    counters: Arc<Counters>,
    thread: Option<JoinHandle<()>>,
    started: Instant,
    next_frame_id: u64,
    /// Whether the autonomy wants frames (`CameraCommand`).
    pub powered: bool,
    /// Frames published.
    pub published: u64,
}

impl VideoCaptureCamera {
    /// Frames the thread has captured.
    pub fn captured(&self) -> u64 {
        self.counters.captured.load(Ordering::Relaxed)
    }
    /// Times the device was reopened after a failed read.
    pub fn reconnects(&self) -> u64 {
        self.counters.reconnects.load(Ordering::Relaxed)
    }
    /// Times a looping video file started again.
    pub fn loops(&self) -> u64 {
        self.counters.loops.load(Ordering::Relaxed)
    }
    /// Whether a video file has ended.
    pub fn ended(&self) -> bool {
        self.counters.ended.load(Ordering::Relaxed)
    }
}

impl Drop for VideoCaptureCamera {
    fn drop(&mut self) {
        self.counters.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn to_rgb(bgr: &Mat) -> opencv::Result<Captured> {
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
    let rgb = if rgb.is_continuous() { rgb } else { rgb.try_clone()? };
    Ok(Captured {
        at: Instant::now(),
        width: rgb.cols() as u32,
        height: rgb.rows() as u32,
        rgb: Arc::from(rgb.data_bytes()?),
    })
}

fn capture_loop(
    source: CameraSource,
    mut capture: Option<videoio::VideoCapture>,
    out: Sender<Captured>,
    counters: Arc<Counters>,
    reconnect_interval: Duration,
    pace: Option<Duration>,
    loop_file: bool,
) {
    let mut bgr = Mat::default();
    while !counters.stop.load(Ordering::Relaxed) {
        let Some(cap) = capture.as_mut() else {
            std::thread::sleep(reconnect_interval);
            match open_capture(&source) {
                Ok(c) => {
                    counters.reconnects.fetch_add(1, Ordering::Relaxed);
                    log::info!(target: "ehc_camera", "{source} reopened");
                    capture = Some(c);
                }
                Err(e) => log::warn!(target: "ehc_camera", "{e}"),
            }
            continue;
        };
        let started = Instant::now();
        let ok = cap.read(&mut bgr).unwrap_or(false) && !bgr.empty();
        if !ok {
            if matches!(source, CameraSource::File(_))
                && loop_file
                && cap.get(videoio::CAP_PROP_FRAME_COUNT).unwrap_or(0.0) > 0.0
                && cap.set(videoio::CAP_PROP_POS_FRAMES, 0.0).unwrap_or(false)
            {
                counters.loops.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            if matches!(source, CameraSource::File(_)) {
                counters.ended.store(true, Ordering::Relaxed);
                return;
            }
            log::warn!(target: "ehc_camera", "{source} dropped; reconnecting");
            capture = None;
            continue;
        }
        let Ok(frame) = to_rgb(&bgr) else { continue };
        counters.captured.fetch_add(1, Ordering::Relaxed);
        // Bounded: when the loop is behind, the newest frames win (the loop drains to the last).
        match out.try_send(frame) {
            Ok(()) | Err(TrySendError::Full(_)) => {}
            Err(TrySendError::Disconnected(_)) => return,
        }
        if let Some(period) = pace {
            std::thread::sleep(period.saturating_sub(started.elapsed()));
        }
    }
}

/// Adds the camera (see the crate docs). Built with [`Self::open`].
pub struct VideoCaptureCameraPlugin {
    source: CameraSource,
    capture: std::sync::Mutex<Option<videoio::VideoCapture>>,
    /// Wait between reopen attempts after the device dropped.
    pub reconnect_interval: Duration,
    /// For a file: pace the reads at this frame rate (a camera paces itself); `None` reads
    /// as fast as it decodes.
    pub file_rate_hz: Option<f64>,
    /// For a file: start again at its end instead of ending.
    pub loop_file: bool,
}

impl VideoCaptureCameraPlugin {
    /// Opens `source` now, so a camera that cannot be opened is an error at start.
    pub fn open(source: CameraSource) -> Result<Self, CameraError> {
        let capture = open_capture(&source)?;
        Ok(Self {
            source,
            capture: std::sync::Mutex::new(Some(capture)),
            reconnect_interval: Duration::from_millis(500),
            file_rate_hz: None,
            loop_file: false,
        })
    }

    /// Opens the `[camera]` section's source with its reconnect interval, file rate and looping.
    pub fn from_config(config: &CameraConfig) -> Result<Self, CameraError> {
        let source = config.parsed_source().map_err(|reason| CameraError::Open {
            source_name: format!("camera source `{}`", config.source),
            reason,
        })?;
        let mut plugin = Self::open(source)?;
        plugin.reconnect_interval = Duration::from_secs_f64(config.reconnect_interval_s);
        plugin.file_rate_hz = (config.file_rate_hz > 0.0).then_some(config.file_rate_hz);
        plugin.loop_file = config.loop_file;
        Ok(plugin)
    }
}

impl Plugin for VideoCaptureCameraPlugin {
    fn build(&self, app: &mut App) {
        let capture = self.capture.lock().unwrap_or_else(|e| e.into_inner()).take();
        let (tx, rx) = crossbeam_channel::bounded(4);
        let counters = Arc::new(Counters::default());
        let (source, c, interval, looping) =
            (self.source.clone(), counters.clone(), self.reconnect_interval, self.loop_file);
        let pace = self.file_rate_hz.filter(|r| *r > 0.0).map(|r| Duration::from_secs_f64(1.0 / r));
        let thread = std::thread::Builder::new()
            .name("ehc_camera".into())
            .spawn(move || capture_loop(source, capture, tx, c, interval, pace, looping))
            .expect("spawn the camera thread");
        app.insert_resource(VideoCaptureCamera {
            frames: rx,
            counters,
            thread: Some(thread),
            started: Instant::now(),
            next_frame_id: 0,
            powered: true,
            published: 0,
        })
        .add_systems(FixedUpdate, publish_frames.in_set(EhcPhase::Sense));
    }
}

/// `Sense`: publish the newest captured frame, stamped on the loop's clock.
fn publish_frames(
    mut camera: ResMut<VideoCaptureCamera>,
    step: Option<Res<ControlStep>>,
    mut power: MessageReader<CameraCommand>,
    geometry: Option<ResMut<CameraGeometry>>,
    mut out: MessageWriter<CameraFrame>,
) {
    if let Some(c) = power.read().last() {
        camera.powered = c.on;
    }
    let Some(newest) = camera.frames.try_iter().last() else { return };
    if !camera.powered {
        return;
    }
    // The loop's clock when available (`ControlStep`), minus how long ago the frame was taken.
    let now_s = step.map_or_else(|| camera.started.elapsed().as_secs_f64(), |s| s.elapsed_s());
    let stamp_s = (now_s - newest.at.elapsed().as_secs_f64()).max(0.0);
    if let Some(mut g) = geometry
        && (g.width_px, g.height_px) != (newest.width, newest.height)
    {
        let scale = newest.width as f32 / g.width_px as f32;
        log::warn!(
            target: "ehc_camera",
            "frames are {}x{}, the camera geometry {}x{}: geometry rescaled to the frames (focal {:.1} -> {:.1} px)",
            newest.width, newest.height, g.width_px, g.height_px, g.focal_px, g.focal_px * scale
        );
        g.focal_px *= scale;
        g.width_px = newest.width;
        g.height_px = newest.height;
    }
    let frame_id = camera.next_frame_id;
    camera.next_frame_id += 1;
    camera.published += 1;
    out.write(CameraFrame { frame_id, stamp_s, width: newest.width, height: newest.height, rgb: newest.rgb });
}
