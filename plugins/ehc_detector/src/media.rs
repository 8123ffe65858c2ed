//! Images and videos in and out (OpenCV): decode to RGB8 frames, draw detections, write the
//! annotated image or video. Feature `media` (on by default); the detector itself needs none of it.
use std::path::{Path, PathBuf};

use ehc_core::messages::{Detection, PixelBox};
use opencv::core::{Mat, Point, Rect, Scalar, Size, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, videoio};

use crate::labels::LabelMap;

/// Whether `path` is an OpenCV image-sequence pattern (`DIR/%06d.png`) whose first frame, or
/// frame 0, exists (OpenCV's `CAP_IMAGES` reads such sequences as a video).
pub fn is_image_sequence(path: &Path) -> bool {
    let Some(name) = path.file_name().and_then(|n| n.to_str()) else { return false };
    let Some((head, tail)) = name.split_once('%') else { return false };
    let Some(d) = tail.find('d') else { return false };
    let (width, rest) = (&tail[..d], &tail[d + 1..]);
    let width: usize = match width.trim_start_matches('0') {
        "" => 0,
        w => match w.parse() {
            Ok(w) => w,
            Err(_) => return false,
        },
    };
    [0, 1].iter().any(|i| path.with_file_name(format!("{head}{i:0width$}{rest}")).exists())
}

/// A media error, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum MediaError {
    /// The file does not exist.
    #[error("{0} does not exist")]
    Missing(PathBuf),
    /// OpenCV could not decode or open it.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Writing failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// An RGB8 image.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height × 3` bytes, row-major.
    pub rgb: Vec<u8>,
}

fn bgr_to_rgb(bgr: &Mat, path: &Path) -> Result<RgbImage, MediaError> {
    let read_err = |e: opencv::Error| MediaError::Read { path: path.to_owned(), message: e.to_string() };
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(bgr, &mut rgb, imgproc::COLOR_BGR2RGB).map_err(read_err)?;
    let (width, height) = (rgb.cols() as u32, rgb.rows() as u32);
    let bytes = if rgb.is_continuous() {
        rgb.data_bytes().map_err(read_err)?.to_vec()
    } else {
        rgb.try_clone().map_err(read_err)?.data_bytes().map_err(read_err)?.to_vec()
    };
    Ok(RgbImage { width, height, rgb: bytes })
}

fn rgb_to_bgr(image: &RgbImage) -> opencv::Result<Mat> {
    let flat = Mat::from_slice(&image.rgb)?;
    let rgb = flat.reshape(3, image.height as i32)?;
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR)?;
    Ok(bgr)
}

impl RgbImage {
    /// The image as frame `frame_id`, exposed at `stamp_s`, for the detector.
    pub fn frame(&self, frame_id: u64, stamp_s: f64) -> crate::detector::FrameInput<'_> {
        crate::detector::FrameInput {
            frame_id,
            stamp_s,
            width: self.width,
            height: self.height,
            rgb: &self.rgb,
            truth: &[],
            camera: None,
        }
    }
}

/// Reads an image file (any format OpenCV decodes) as RGB8.
pub fn read_image(path: &Path) -> Result<RgbImage, MediaError> {
    if !path.exists() {
        return Err(MediaError::Missing(path.to_owned()));
    }
    let bgr = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR)
        .map_err(|e| MediaError::Read { path: path.to_owned(), message: e.to_string() })?;
    if bgr.empty() {
        return Err(MediaError::Read {
            path: path.to_owned(),
            message: "not an image OpenCV can decode".into(),
        });
    }
    bgr_to_rgb(&bgr, path)
}

/// Frames of a video file, decoded one at a time.
pub struct VideoFrames {
    capture: videoio::VideoCapture,
    path: PathBuf,
    frame: Mat,
    /// Frames per second the file declares (0 if unknown).
    pub fps: f64,
    /// Resize every frame to this size (width, height), bilinear.
    pub resize_to: Option<(u32, u32)>,
    resized: Mat,
}

impl VideoFrames {
    /// Opens a video file, or an image sequence given as a pattern (`DIR/%06d.png`, as
    /// `ehc render` writes).
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        if !path.exists() && !is_image_sequence(path) {
            return Err(MediaError::Missing(path.to_owned()));
        }
        let read_err = |e: opencv::Error| MediaError::Read { path: path.to_owned(), message: e.to_string() };
        let capture = videoio::VideoCapture::from_file(path, videoio::CAP_ANY).map_err(read_err)?;
        if !capture.is_opened().map_err(read_err)? {
            return Err(MediaError::Read {
                path: path.to_owned(),
                message: "OpenCV cannot open it as a video".into(),
            });
        }
        let fps = capture.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        Ok(Self {
            capture,
            path: path.to_owned(),
            frame: Mat::default(),
            fps,
            resize_to: None,
            resized: Mat::default(),
        })
    }

    /// The next frame, or `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<RgbImage>, MediaError> {
        let ok = self
            .capture
            .read(&mut self.frame)
            .map_err(|e| MediaError::Read { path: self.path.clone(), message: e.to_string() })?;
        if !ok || self.frame.empty() {
            return Ok(None);
        }
        if let Some((w, h)) = self.resize_to {
            imgproc::resize(
                &self.frame,
                &mut self.resized,
                Size::new(w as i32, h as i32),
                0.0,
                0.0,
                imgproc::INTER_LINEAR,
            )
            .map_err(|e| MediaError::Read { path: self.path.clone(), message: e.to_string() })?;
            return bgr_to_rgb(&self.resized, &self.path).map(Some);
        }
        bgr_to_rgb(&self.frame, &self.path).map(Some)
    }
}

/// A box to draw and its caption.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// The box, frame pixels.
    pub bbox: PixelBox,
    /// Line and caption colour, R, G, B.
    pub colour: [u8; 3],
    /// Drawn above the box.
    pub caption: String,
}

impl Annotation {
    /// A detection: coloured by class (elephants orange, people green, others blue), captioned
    /// with its class name and score.
    pub fn detection(d: &Detection, labels: &LabelMap) -> Self {
        let colour = match d.class_id {
            crate::labels::ELEPHANT_CLASS_ID => [255, 200, 0],
            0 => [0, 255, 0],
            _ => [0, 128, 255],
        };
        let name =
            labels.name(d.class_id).map(str::to_owned).unwrap_or_else(|| format!("class {}", d.class_id));
        Self { bbox: d.bbox, colour, caption: format!("{name} {:.2}", d.score) }
    }
}

/// Draws each annotation's box and caption on a BGR copy of `image`.
fn draw(image: &RgbImage, annotations: &[Annotation]) -> opencv::Result<Mat> {
    let mut bgr = rgb_to_bgr(image)?;
    for a in annotations {
        let [r, g, b] = a.colour.map(f64::from);
        let colour = Scalar::new(b, g, r, 0.0);
        let bb = &a.bbox;
        let rect = Rect::new(
            bb.x_min as i32,
            bb.y_min as i32,
            bb.width().max(1.0) as i32,
            bb.height().max(1.0) as i32,
        );
        imgproc::rectangle(&mut bgr, rect, colour, 2, imgproc::LINE_8, 0)?;
        let origin = Point::new(bb.x_min as i32, (bb.y_min as i32 - 4).max(12));
        imgproc::put_text(
            &mut bgr,
            &a.caption,
            origin,
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.5,
            colour,
            1,
            imgproc::LINE_AA,
            false,
        )?;
    }
    Ok(bgr)
}

fn detection_annotations(detections: &[Detection], labels: &LabelMap) -> Vec<Annotation> {
    detections.iter().map(|d| Annotation::detection(d, labels)).collect()
}

/// Writes `image` with `detections` drawn on it (format from the extension, e.g. `.png`).
pub fn write_annotated_image(
    path: &Path,
    image: &RgbImage,
    detections: &[Detection],
    labels: &LabelMap,
) -> Result<(), MediaError> {
    write_image_with(path, image, &detection_annotations(detections, labels))
}

/// Writes `image` with `annotations` drawn on it (format from the extension, e.g. `.png`).
pub fn write_image_with(path: &Path, image: &RgbImage, annotations: &[Annotation]) -> Result<(), MediaError> {
    let write_err = |e: opencv::Error| MediaError::Write { path: path.to_owned(), message: e.to_string() };
    let bgr = draw(image, annotations).map_err(write_err)?;
    let ok = imgcodecs::imwrite(path, &bgr, &Vector::new()).map_err(write_err)?;
    if !ok {
        return Err(MediaError::Write {
            path: path.to_owned(),
            message: "OpenCV has no encoder for this extension".into(),
        });
    }
    Ok(())
}

/// An annotated video being written (Motion-JPEG in AVI, which every OpenCV build can write).
pub struct AnnotatedVideo {
    writer: videoio::VideoWriter,
    path: PathBuf,
}

impl AnnotatedVideo {
    /// Creates `path` (an `.avi`) for `width × height` frames at `fps`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, MediaError> {
        let write_err =
            |e: opencv::Error| MediaError::Write { path: path.to_owned(), message: e.to_string() };
        let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').map_err(write_err)?;
        let fps = if fps > 0.0 { fps } else { 30.0 };
        let writer =
            videoio::VideoWriter::new(path, fourcc, fps, Size::new(width as i32, height as i32), true)
                .map_err(write_err)?;
        if !writer.is_opened().map_err(write_err)? {
            return Err(MediaError::Write {
                path: path.to_owned(),
                message: "OpenCV cannot open a video writer".into(),
            });
        }
        Ok(Self { writer, path: path.to_owned() })
    }

    /// Appends one frame with `detections` drawn.
    pub fn write(
        &mut self,
        image: &RgbImage,
        detections: &[Detection],
        labels: &LabelMap,
    ) -> Result<(), MediaError> {
        self.write_with(image, &detection_annotations(detections, labels))
    }

    /// Appends one frame with `annotations` drawn.
    pub fn write_with(&mut self, image: &RgbImage, annotations: &[Annotation]) -> Result<(), MediaError> {
        let write_err =
            |e: opencv::Error| MediaError::Write { path: self.path.clone(), message: e.to_string() };
        let bgr = draw(image, annotations).map_err(write_err)?;
        self.writer.write(&bgr).map_err(write_err)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// One line of a MOTChallenge detection file: `frame,-1,x,y,w,h,score,-1,-1,-1` (1-based frame).
pub fn mot_det_line(frame_1based: u64, d: &Detection) -> String {
    let b = &d.bbox;
    format!(
        "{frame_1based},-1,{:.2},{:.2},{:.2},{:.2},{:.4},-1,-1,-1",
        b.x_min,
        b.y_min,
        b.width(),
        b.height(),
        d.score
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_sequence_patterns_are_recognised_by_their_first_frame() {
        let dir = std::env::temp_dir().join(format!("ehc-media-seq-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("000001.png"), b"x").unwrap();
        assert!(is_image_sequence(&dir.join("%06d.png")));
        assert!(!is_image_sequence(&dir.join("%04d.png")), "no 0001.png");
        assert!(!is_image_sequence(&dir.join("%06d.jpg")));
        assert!(!is_image_sequence(&dir.join("000001.png")), "not a pattern");
        assert!(!is_image_sequence(&dir.join("%6x.png")));
        std::fs::write(dir.join("frame_0.png"), b"x").unwrap();
        assert!(is_image_sequence(&dir.join("frame_%d.png")));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
