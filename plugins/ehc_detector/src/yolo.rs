//! YOLO-family ONNX exports (ultralytics v8 / v11 layout) as the tile network.
//!
//! Interface (checked at load, as for the SSD): one float32 input `[1, 3, H, W]` (RGB, 0..1,
//! channels first) and one float32 output `[1, 4 + C, A]`: for each of `A` anchors the box centre,
//! width and height in input pixels, then `C` class scores (already sigmoid-ed; no objectness).
//! The tile is *letterboxed*: resized keeping its aspect to fit `W × H` and centred on grey (114),
//! as ultralytics trains; boxes are mapped back through the same scale and padding. The graph has
//! no NMS: each anchor keeps its best class, anchors under `confidence_threshold` are dropped, and
//! class-aware NMS at `nms_iou` keeps at most `MAX_OUTPUT` boxes.
//!
//! Class names come from the model's metadata (`names`, which ultralytics writes as a Python dict
//! `{0: 'person', 1: 'bicycle', ...}`) or, when `yolo_labels` names a file, from that file
//! (`index name` lines in the model's own indexing). They are mapped *by name* onto the project's
//! labels file (`labels`, COCO ids: 21 = elephant), so the rest of the stack sees the same class
//! ids whatever the network; a model class whose name is not in the labels file is dropped.
use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};

use crate::error::DetectorError;
use crate::labels::LabelMap;
use crate::model::{RawDetection, SessionOptions};
use crate::resize::TileResizer;
use crate::tiles::TileRect;

/// Boxes kept per inference after NMS at most (ultralytics' default `max_det`).
pub const MAX_OUTPUT: usize = 300;
/// The letterbox's padding value (ultralytics').
pub const PAD_VALUE: u8 = 114;

/// A loaded, checked YOLO-layout model.
pub struct YoloModel {
    session: Session,
    path: PathBuf,
    input_name: String,
    width: u32,
    height: u32,
    anchors: usize,
    /// Model class index → project class id (`None`: not in the labels file).
    class_map: Vec<Option<u16>>,
    confidence_threshold: f32,
    nms_iou: f32,
    resizer: TileResizer,
    scaled: Vec<u8>,
    input: Vec<f32>,
}

impl std::fmt::Debug for YoloModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("YoloModel")
            .field("path", &self.path)
            .field("input", &(self.width, self.height))
            .field("anchors", &self.anchors)
            .field("classes", &self.class_map.len())
            .finish()
    }
}

/// Where a tile lands in the letterboxed input: `input = tile · scale + pad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Scale from tile pixels to input pixels.
    pub scale: f32,
    /// Resized tile width and height, input pixels.
    pub size: (u32, u32),
    /// Left and top padding, input pixels.
    pub pad: (u32, u32),
}

impl Letterbox {
    /// The letterbox of a `tile_w × tile_h` tile in a `w × h` input.
    pub fn fit(tile_w: u32, tile_h: u32, w: u32, h: u32) -> Self {
        let scale = (w as f32 / tile_w as f32).min(h as f32 / tile_h as f32);
        let nw = ((tile_w as f32 * scale).round() as u32).clamp(1, w);
        let nh = ((tile_h as f32 * scale).round() as u32).clamp(1, h);
        Self { scale, size: (nw, nh), pad: ((w - nw) / 2, (h - nh) / 2) }
    }

    /// Input pixel → tile pixel.
    pub fn to_tile(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.pad.0 as f32) / self.scale, (y - self.pad.1 as f32) / self.scale)
    }
}

/// Parses ultralytics' `names` metadata: `{0: 'person', 1: "traffic light", ...}`.
pub fn parse_names(text: &str) -> Result<Vec<String>, String> {
    let body =
        text.trim().strip_prefix('{').and_then(|t| t.strip_suffix('}')).ok_or("not a {index: name} dict")?;
    let mut names: Vec<(usize, String)> = Vec::new();
    let mut rest = body.trim();
    while !rest.is_empty() {
        let (index, after) =
            rest.split_once(':').ok_or_else(|| format!("expected `index: name` at `{rest}`"))?;
        let index: usize =
            index.trim().parse().map_err(|_| format!("`{}` is not a class index", index.trim()))?;
        let after = after.trim_start();
        let quote =
            after.chars().next().filter(|c| *c == '\'' || *c == '"').ok_or("class names must be quoted")?;
        let end = after[1..].find(quote).ok_or("unterminated class name")? + 1;
        names.push((index, after[1..end].to_owned()));
        rest = after[end + 1..].trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    names.sort_by_key(|(i, _)| *i);
    if names.iter().enumerate().any(|(k, (i, _))| k != *i) {
        return Err("class indices must be 0, 1, 2, ... without gaps".into());
    }
    if names.is_empty() {
        return Err("no class names".into());
    }
    Ok(names.into_iter().map(|(_, n)| n).collect())
}

/// The model's class index → the project's class id, by name.
pub fn map_classes(model_names: &[String], labels: &LabelMap) -> Vec<Option<u16>> {
    model_names.iter().map(|n| labels.id(n)).collect()
}

/// Class-aware NMS on `dets` (sorted best first on return): a box overlapping a kept one of the
/// same class at IoU ≥ `iou` is dropped; at most `max` are kept.
pub fn nms(dets: &mut Vec<RawDetection>, iou: f32, max: usize) {
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<RawDetection> = Vec::with_capacity(dets.len().min(max));
    for d in dets.drain(..) {
        if kept.len() >= max {
            break;
        }
        let overlaps = kept.iter().any(|k| k.class_id == d.class_id && raw_iou(k, &d) >= iou);
        if !overlaps {
            kept.push(d);
        }
    }
    *dets = kept;
}

fn raw_iou(a: &RawDetection, b: &RawDetection) -> f32 {
    let w = (a.x_max.min(b.x_max) - a.x_min.max(b.x_min)).max(0.0);
    let h = (a.y_max.min(b.y_max) - a.y_min.max(b.y_min)).max(0.0);
    let inter = w * h;
    let area = |r: &RawDetection| (r.x_max - r.x_min).max(0.0) * (r.y_max - r.y_min).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Decodes a `[1, 4 + C, A]` output (row-major) into detections in normalised *tile* coordinates
/// (0..1), before NMS; `class_map` maps model classes to project ids.
pub fn decode(
    output: &[f32],
    anchors: usize,
    class_map: &[Option<u16>],
    letterbox: &Letterbox,
    tile: TileRect,
    min_score: f32,
    out: &mut Vec<RawDetection>,
) {
    let (tile_w, tile_h) = (tile.width, tile.height);
    out.clear();
    let classes = class_map.len();
    if output.len() < (4 + classes) * anchors {
        return;
    }
    let at = |row: usize, a: usize| output[row * anchors + a];
    for a in 0..anchors {
        let (mut best, mut score) = (0usize, f32::NEG_INFINITY);
        for c in 0..classes {
            let s = at(4 + c, a);
            if s > score {
                (best, score) = (c, s);
            }
        }
        let Some(class_id) = class_map[best] else { continue };
        if score.is_nan() || score < min_score {
            continue;
        }
        let (cx, cy, w, h) = (at(0, a), at(1, a), at(2, a), at(3, a));
        if ![cx, cy, w, h].iter().all(|v| v.is_finite()) || w <= 0.0 || h <= 0.0 {
            continue;
        }
        let (x0, y0) = letterbox.to_tile(cx - 0.5 * w, cy - 0.5 * h);
        let (x1, y1) = letterbox.to_tile(cx + 0.5 * w, cy + 0.5 * h);
        out.push(RawDetection {
            x_min: (x0 / tile_w as f32).clamp(0.0, 1.0),
            y_min: (y0 / tile_h as f32).clamp(0.0, 1.0),
            x_max: (x1 / tile_w as f32).clamp(0.0, 1.0),
            y_max: (y1 / tile_h as f32).clamp(0.0, 1.0),
            class_id,
            score: score.min(1.0),
        });
    }
}

impl YoloModel {
    /// Loads the model at `path`, checks its interface and maps its class names (from
    /// `names_file` if given, else from its metadata) onto `labels`.
    #[allow(clippy::too_many_arguments)]
    pub fn load(
        runtime: &crate::runtime::OnnxRuntime,
        path: &Path,
        options: SessionOptions,
        labels: &LabelMap,
        names_file: Option<&Path>,
        confidence_threshold: f32,
        nms_iou: f32,
    ) -> Result<Self, DetectorError> {
        let session = crate::model::open_session(runtime, path, options)?;
        let load_err = |e: &dyn std::fmt::Display| DetectorError::ModelLoad {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let interface = |problem: String| DetectorError::ModelInterface { path: path.to_owned(), problem };
        let (input_name, width, height, classes, anchors) = check_interface(&session).map_err(interface)?;
        let names = match names_file {
            Some(file) => {
                let map = LabelMap::read(file)?;
                (0..classes as u16)
                    .map(|i| {
                        map.name(i).map(str::to_owned).ok_or_else(|| DetectorError::Labels {
                            path: file.to_owned(),
                            message: format!("no name for the model's class {i} (it has {classes})"),
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?
            }
            None => {
                let meta = session.metadata().map_err(|e| load_err(&e))?;
                let text = meta.custom("names").ok_or_else(|| {
                    interface("no `names` in the model's metadata: give `detector.yolo_labels`".into())
                })?;
                parse_names(&text).map_err(|e| interface(format!("metadata `names`: {e}")))?
            }
        };
        if names.len() != classes {
            return Err(interface(format!("{} class names for {classes} class rows", names.len())));
        }
        Ok(Self {
            session,
            path: path.to_owned(),
            input_name,
            width,
            height,
            anchors,
            class_map: map_classes(&names, labels),
            confidence_threshold,
            nms_iou,
            resizer: TileResizer::new(),
            scaled: Vec::new(),
            input: Vec::new(),
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Input width and height, pixels.
    pub fn input_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Model class index → project class id.
    pub fn class_map(&self) -> &[Option<u16>] {
        &self.class_map
    }

    /// Letterboxes `tile` of the RGB8 frame `rgb` (`frame_width` wide) into the network input.
    pub fn prepare(&mut self, rgb: &[u8], frame_width: u32, tile: TileRect) -> Letterbox {
        let lb = Letterbox::fit(tile.width, tile.height, self.width, self.height);
        self.resizer.resize(rgb, frame_width, tile, lb.size.0, lb.size.1, &mut self.scaled);
        let (w, h) = (self.width as usize, self.height as usize);
        let plane = w * h;
        self.input.clear();
        self.input.resize(3 * plane, PAD_VALUE as f32 / 255.0);
        let (nw, nh) = (lb.size.0 as usize, lb.size.1 as usize);
        let (px, py) = (lb.pad.0 as usize, lb.pad.1 as usize);
        for y in 0..nh {
            for x in 0..nw {
                let s = (y * nw + x) * 3;
                let d = (y + py) * w + x + px;
                for c in 0..3 {
                    self.input[c * plane + d] = self.scaled[s + c] as f32 / 255.0;
                }
            }
        }
        lb
    }

    /// Runs the network on the prepared input; detections in normalised tile coordinates.
    pub fn run(
        &mut self,
        lb: &Letterbox,
        tile: TileRect,
        out: &mut Vec<RawDetection>,
    ) -> Result<(), DetectorError> {
        let shape = [1usize, 3, self.height as usize, self.width as usize];
        let input = TensorRef::from_array_view((shape, &self.input[..]))
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => input])
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let (_, data) =
            outputs[0].try_extract_tensor::<f32>().map_err(|e| DetectorError::Inference(e.to_string()))?;
        decode(data, self.anchors, &self.class_map, lb, tile, self.confidence_threshold, out);
        nms(out, self.nms_iou, MAX_OUTPUT);
        Ok(())
    }
}

/// Checks a YOLO-layout interface; returns (input name, width, height, classes, anchors).
fn check_interface(session: &Session) -> Result<(String, u32, u32, usize, usize), String> {
    let inputs = session.inputs();
    if inputs.len() != 1 {
        return Err(format!("expected one input [1, 3, H, W], found {}", inputs.len()));
    }
    let input = &inputs[0];
    let (w, h) = match input.dtype() {
        ValueType::Tensor { ty: TensorElementType::Float32, shape, .. }
            if shape.len() == 4
                && (shape[0] == 1 || shape[0] == -1)
                && shape[1] == 3
                && shape[2] > 0
                && shape[3] > 0 =>
        {
            (shape[3] as u32, shape[2] as u32)
        }
        ValueType::Tensor { ty, shape, .. } => {
            return Err(format!(
                "input `{}` is {ty:?} {:?}, expected Float32 [1, 3, H, W] with fixed H and W",
                input.name(),
                &shape[..]
            ));
        }
        other => return Err(format!("input `{}` is {other:?}, expected a tensor", input.name())),
    };
    let outputs = session.outputs();
    if outputs.len() != 1 {
        return Err(format!("expected one output [1, 4 + classes, anchors], found {}", outputs.len()));
    }
    let output = &outputs[0];
    match output.dtype() {
        ValueType::Tensor { ty: TensorElementType::Float32, shape, .. }
            if shape.len() == 3 && shape[0] == 1 && shape[1] > 4 && shape[2] > 0 =>
        {
            Ok((input.name().to_owned(), w, h, (shape[1] - 4) as usize, shape[2] as usize))
        }
        ValueType::Tensor { ty, shape, .. } => Err(format!(
            "output `{}` is {ty:?} {:?}, expected Float32 [1, 4 + classes, anchors] (ultralytics v8/v11)",
            output.name(),
            &shape[..]
        )),
        other => Err(format!("output `{}` is {other:?}, expected a tensor", output.name())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_names_parse_and_map_onto_the_labels_by_name() {
        let names = parse_names("{0: 'person', 1: \"traffic light\", 2: 'elephant'}").unwrap();
        assert_eq!(names, ["person", "traffic light", "elephant"]);
        assert!(parse_names("{0: 'a', 2: 'b'}").unwrap_err().contains("gaps"));
        assert!(parse_names("[a, b]").is_err());
        let labels = LabelMap::parse("0 person\n21 elephant").unwrap();
        assert_eq!(map_classes(&names, &labels), [Some(0), None, Some(21)]);
    }

    #[test]
    fn the_letterbox_centres_the_tile_and_maps_back() {
        // A 512×412 tile into 640×640: scale 1.25, 640×515 centred, 62 px bands top and bottom.
        let lb = Letterbox::fit(512, 412, 640, 640);
        assert_eq!(lb.size, (640, 515));
        assert_eq!(lb.pad, (0, 62));
        let (x, y) = lb.to_tile(320.0, 62.0 + 257.5);
        assert!((x - 256.0).abs() < 0.01 && (y - 206.0).abs() < 0.01, "{x} {y}");
    }

    const TILE: TileRect = TileRect { x: 0, y: 0, width: 100, height: 100 };

    #[test]
    fn decode_keeps_each_anchors_best_class_and_nms_merges_duplicates() {
        // 3 anchors, 2 classes (project ids 21 and 0), input 100×100 = the tile.
        let lb = Letterbox::fit(100, 100, 100, 100);
        #[rustfmt::skip]
        let output = [
            50.0, 52.0, 20.0, // cx
            50.0, 50.0, 20.0, // cy
            40.0, 40.0, 10.0, // w
            20.0, 20.0, 10.0, // h
            0.9, 0.8, 0.1,    // class 0 (elephant)
            0.1, 0.2, 0.3,    // class 1 (person)
        ];
        let mut out = Vec::new();
        decode(&output, 3, &[Some(21), Some(0)], &lb, TILE, 0.25, &mut out);
        assert_eq!(out.len(), 3);
        nms(&mut out, 0.5, 300);
        assert_eq!(out.len(), 2, "the two overlapping elephants are one: {out:?}");
        assert_eq!((out[0].class_id, out[0].score), (21, 0.9));
        assert!((out[0].x_min - 0.3).abs() < 1e-6 && (out[0].y_max - 0.6).abs() < 1e-6);
        assert_eq!(out[1].class_id, 0);
        // A class not in the labels is dropped.
        decode(&output, 3, &[None, Some(0)], &lb, TILE, 0.25, &mut out);
        assert_eq!(out.len(), 1);
    }
}
