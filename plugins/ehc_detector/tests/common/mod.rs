//! Shared by the detector's integration tests: paths, the runtime, the test video.
#![allow(dead_code)]
use std::path::{Path, PathBuf};

use ehc_detector::media::{RgbImage, VideoFrames};
use ehc_detector::{DetectorConfig, OnnxRuntime, resolve_library_path};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// The default config with its paths made absolute (tests run in the crate directory).
pub fn config() -> DetectorConfig {
    let d = DetectorConfig::default();
    DetectorConfig {
        model: repo().join(&d.model),
        labels: repo().join(&d.labels),
        onnxruntime_library: repo().join(&d.onnxruntime_library),
        ..d
    }
}

/// ONNX Runtime, as `scripts/setup.sh` installs it (or `ORT_DYLIB_PATH`).
pub fn runtime() -> OnnxRuntime {
    let path = resolve_library_path(&config().onnxruntime_library);
    OnnxRuntime::load(&path).unwrap_or_else(|e| panic!("{e} — run scripts/setup.sh (make test does)"))
}

/// Debian opencv-doc's test video (installed by scripts/setup.sh).
pub const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// Frame `index` (0-based) of vtest.avi.
pub fn vtest_frame(index: usize) -> RgbImage {
    let mut video = VideoFrames::open(Path::new(VTEST))
        .unwrap_or_else(|e| panic!("{e} — install Debian's opencv-doc (scripts/setup.sh does)"));
    let mut frame = None;
    for _ in 0..=index {
        frame = video.next_frame().unwrap();
    }
    frame.expect("vtest.avi has that many frames")
}
