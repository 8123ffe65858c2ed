//! Image sequences in MOTChallenge layout: `SEQ/img1/000001.jpg`, `000002.jpg`, ... read with
//! OpenCV's imgcodecs into the RGB bytes a [`CameraFrame`](ehc_core::messages::CameraFrame)
//! carries.
//!
//! The directory given may be the frames' folder itself (`SEQ/img1`) or the sequence folder
//! holding it (`SEQ`, with the frames in `SEQ/<im_dir>`, `img1` unless `seqinfo.ini`'s `imDir`
//! says otherwise). Frame `k` (1-based) is `{k:06}{ext}`; the extension is `seqinfo.ini`'s
//! `imExt` (`.jpg` in MOTChallenge, `.png` in the sequences `ehc render` writes), or, if none is
//! given, whichever of `.jpg` and `.png` the first frame exists with. Every error names the file
//! at fault.
use std::path::{Path, PathBuf};

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

/// Why a frame of a sequence could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    /// The directory does not exist or is not a directory.
    #[error("{path}: no such image directory")]
    MissingDir {
        /// The directory.
        path: PathBuf,
    },
    /// No frame file for this frame number.
    #[error("{path}: frame {frame} is missing")]
    MissingFrame {
        /// The file looked for.
        path: PathBuf,
        /// 1-based frame number.
        frame: u32,
    },
    /// The file exists but OpenCV could not decode it.
    #[error("{path}: not a readable image ({reason})")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What OpenCV said, or that it decoded nothing.
        reason: String,
    },
    /// The image's size is not the sequence's.
    #[error(
        "{path}: image is {width}x{height}, expected {expected_width}x{expected_height} (seqinfo.ini / first frame)"
    )]
    SizeMismatch {
        /// The file.
        path: PathBuf,
        /// Its width, pixels.
        width: u32,
        /// Its height, pixels.
        height: u32,
        /// The sequence's width, pixels.
        expected_width: u32,
        /// The sequence's height, pixels.
        expected_height: u32,
    },
}

/// One decoded frame: tightly packed RGB8.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R, G, B.
    pub rgb: Vec<u8>,
}

/// A MOTChallenge-layout image sequence on disk.
#[derive(Debug)]
pub struct ImageSequence {
    frames_dir: PathBuf,
    extension: String,
    size: Option<(u32, u32)>,
    bgr: Mat,
    rgb: Mat,
}

impl ImageSequence {
    /// Open the sequence at `dir` (the frames' folder, or the sequence folder containing
    /// `im_dir`, default `img1`). `extension` is `seqinfo.ini`'s `imExt` (with or without the
    /// dot), `None` to take `.jpg` or `.png`, whichever frame 1 has; `size` is the width and
    /// height every frame must have (`imWidth`, `imHeight`), `None` to take frame 1's.
    pub fn open(
        dir: &Path,
        im_dir: Option<&str>,
        extension: Option<&str>,
        size: Option<(u32, u32)>,
    ) -> Result<Self, SequenceError> {
        if !dir.is_dir() {
            return Err(SequenceError::MissingDir { path: dir.to_path_buf() });
        }
        let nested = dir.join(im_dir.unwrap_or("img1"));
        let frames_dir = if nested.is_dir() { nested } else { dir.to_path_buf() };
        let extension = match extension.map(str::trim).filter(|e| !e.is_empty()) {
            Some(e) if e.starts_with('.') => e.to_string(),
            Some(e) => format!(".{e}"),
            None => [".jpg", ".png"]
                .into_iter()
                .find(|e| frames_dir.join(format!("{:06}{e}", 1)).is_file())
                .unwrap_or(".jpg")
                .to_string(),
        };
        Ok(Self { frames_dir, extension, size, bgr: Mat::default(), rgb: Mat::default() })
    }

    /// The folder the frame files are in.
    pub fn frames_dir(&self) -> &Path {
        &self.frames_dir
    }

    /// The frame files' extension, with its dot.
    pub fn extension(&self) -> &str {
        &self.extension
    }

    /// The file of 1-based frame `frame`.
    pub fn frame_path(&self, frame: u32) -> PathBuf {
        self.frames_dir.join(format!("{frame:06}{}", self.extension))
    }

    /// Read 1-based frame `frame` as RGB8. The first frame read fixes the size when none was
    /// given; every frame must have it.
    pub fn read_rgb(&mut self, frame: u32) -> Result<RgbFrame, SequenceError> {
        let path = self.frame_path(frame);
        if !path.is_file() {
            return Err(SequenceError::MissingFrame { path, frame });
        }
        let unreadable = |reason: String| SequenceError::Unreadable { path: path.clone(), reason };
        let name = path.to_str().ok_or_else(|| unreadable("the path is not UTF-8".into()))?;
        ehc_core::limits::check_image_pixels(&path).map_err(|e| unreadable(e.to_string()))?;
        self.bgr = imgcodecs::imread(name, imgcodecs::IMREAD_COLOR).map_err(|e| unreadable(e.to_string()))?;
        if self.bgr.empty() || self.bgr.channels() != 3 {
            return Err(unreadable("OpenCV decoded no image".into()));
        }
        let (width, height) = (self.bgr.cols() as u32, self.bgr.rows() as u32);
        let (expected_width, expected_height) = *self.size.get_or_insert((width, height));
        if (width, height) != (expected_width, expected_height) {
            return Err(SequenceError::SizeMismatch { path, width, height, expected_width, expected_height });
        }
        imgproc::cvt_color(&self.bgr, &mut self.rgb, imgproc::COLOR_BGR2RGB, 0)
            .map_err(|e| unreadable(e.to_string()))?;
        let rgb = self.rgb.data_bytes().map_err(|e| unreadable(e.to_string()))?.to_vec();
        Ok(RgbFrame { width, height, rgb })
    }
}

/// Write `frame` to `path` (format from the extension: `.png`, `.jpg`, ...) with OpenCV, for
/// tools that make sequences (tests, renderers). Errors name the file.
pub fn write_rgb(path: &Path, frame: &RgbFrame) -> Result<(), SequenceError> {
    let unwritable = |reason: String| SequenceError::Unreadable { path: path.to_path_buf(), reason };
    let expected = frame.width as usize * frame.height as usize * 3;
    if frame.rgb.len() != expected || frame.width == 0 || frame.height == 0 {
        return Err(unwritable(format!(
            "{}x{} RGB needs {expected} bytes, got {}",
            frame.width,
            frame.height,
            frame.rgb.len()
        )));
    }
    let rgb = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(
        frame.height as i32,
        frame.width as i32,
        &frame.rgb,
    )
    .map_err(|e| unwritable(e.to_string()))?;
    let mut bgr = Mat::default();
    imgproc::cvt_color(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR, 0).map_err(|e| unwritable(e.to_string()))?;
    let name = path.to_str().ok_or_else(|| unwritable("the path is not UTF-8".into()))?;
    match imgcodecs::imwrite(name, &bgr, &Vector::new()) {
        Ok(true) => Ok(()),
        Ok(false) => Err(unwritable("OpenCV wrote nothing (unknown extension or unwritable folder)".into())),
        Err(e) => Err(unwritable(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ehc_tracker_seq_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("img1")).unwrap();
        dir
    }

    fn gradient(width: u32, height: u32) -> RgbFrame {
        let rgb = (0..width * height).flat_map(|i| [(i % 256) as u8, (i / 7 % 256) as u8, 200]).collect();
        RgbFrame { width, height, rgb }
    }

    #[test]
    fn png_frames_round_trip_and_errors_name_the_file() {
        let dir = temp_dir("png");
        let frame = gradient(40, 30);
        write_rgb(&dir.join("img1/000001.png"), &frame).unwrap();
        write_rgb(&dir.join("img1/000002.png"), &gradient(30, 30)).unwrap();
        std::fs::write(dir.join("img1/000003.png"), b"not a png").unwrap();

        // Sequence folder or frames folder; extension from frame 1 or given.
        for (d, ext) in [(dir.clone(), None), (dir.join("img1"), Some("png")), (dir.clone(), Some(".png"))] {
            let mut seq = ImageSequence::open(&d, None, ext, None).unwrap();
            assert_eq!((seq.frames_dir(), seq.extension()), (dir.join("img1").as_path(), ".png"));
            assert_eq!(seq.read_rgb(1).unwrap(), frame, "PNG is lossless");
        }
        let mut seq = ImageSequence::open(&dir, None, None, Some((40, 30))).unwrap();
        seq.read_rgb(1).unwrap();
        let err = seq.read_rgb(2).unwrap_err().to_string();
        assert!(err.contains("000002.png") && err.contains("30x30") && err.contains("40x30"), "{err}");
        let err = seq.read_rgb(3).unwrap_err().to_string();
        assert!(err.contains("000003.png") && err.contains("not a readable image"), "{err}");
        let err = seq.read_rgb(4).unwrap_err().to_string();
        assert!(err.contains("000004.png") && err.contains("frame 4 is missing"), "{err}");
        let err = ImageSequence::open(&dir.join("nope"), None, None, None).unwrap_err().to_string();
        assert!(err.contains("nope") && err.contains("no such image directory"), "{err}");
        // A size from seqinfo that frame 1 does not have.
        let mut seq = ImageSequence::open(&dir, None, Some(".png"), Some((640, 480))).unwrap();
        assert!(matches!(seq.read_rgb(1), Err(SequenceError::SizeMismatch { width: 40, .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
