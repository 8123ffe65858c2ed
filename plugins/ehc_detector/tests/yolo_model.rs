//! A YOLO-layout ONNX model through ONNX Runtime and the detector: the test writes the model's
//! protobuf bytes itself (below: ONNX's `ModelProto` fields by number), a graph with input
//! `images` `[1, 3, 64, 64]` and output `output0` `[1, 6, 4]` (4 box rows + 2 classes, 4
//! anchors) computed as `boxes + 0 · mean(images)`, so the network really reads its input while
//! its output is known; ultralytics' `names` metadata names the classes. The boxes must come out
//! through the letterbox at their place in the frame, with the project's class ids, after NMS.
mod common;

use ehc_detector::yolo::YoloModel;
use ehc_detector::{
    DetectionMode, DetectorConfig, DetectorFormat, FrameDetector, LabelMap, OnnxTileInference,
};
use ehc_detector::{FrameInput, SessionOptions};

/// Protobuf encoding, the few wire types ONNX needs.
fn varint(mut v: u64, out: &mut Vec<u8>) {
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return;
        }
        out.push(byte | 0x80);
    }
}

fn field_varint(field: u32, v: u64, out: &mut Vec<u8>) {
    varint(u64::from(field) << 3, out);
    varint(v, out);
}

fn field_bytes(field: u32, bytes: &[u8], out: &mut Vec<u8>) {
    varint((u64::from(field) << 3) | 2, out);
    varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

fn msg(build: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut out = Vec::new();
    build(&mut out);
    out
}

/// TensorProto: float32 `dims` holding `data`.
fn tensor(name: &str, dims: &[i64], data: &[f32]) -> Vec<u8> {
    msg(|m| {
        for &d in dims {
            field_varint(1, d as u64, m);
        }
        field_varint(2, 1, m); // FLOAT
        let floats: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        field_bytes(4, &floats, m); // float_data, packed
        field_bytes(8, name.as_bytes(), m);
    })
}

/// ValueInfoProto: a float32 tensor of fixed `dims`.
fn value_info(name: &str, dims: &[i64]) -> Vec<u8> {
    let shape = msg(|s| {
        for &d in dims {
            field_bytes(1, &msg(|dim| field_varint(1, d as u64, dim)), s);
        }
    });
    let tensor_type = msg(|t| {
        field_varint(1, 1, t); // elem_type FLOAT
        field_bytes(2, &shape, t);
    });
    msg(|v| {
        field_bytes(1, name.as_bytes(), v);
        field_bytes(2, &msg(|ty| field_bytes(1, &tensor_type, ty)), v);
    })
}

fn node(op: &str, inputs: &[&str], output: &str, attributes: &[Vec<u8>]) -> Vec<u8> {
    msg(|n| {
        for i in inputs {
            field_bytes(1, i.as_bytes(), n);
        }
        field_bytes(2, output.as_bytes(), n);
        field_bytes(3, output.as_bytes(), n);
        field_bytes(4, op.as_bytes(), n);
        for a in attributes {
            field_bytes(5, a, n);
        }
    })
}

/// The model (see the module docs); `boxes` is the `[1, 6, 4]` output, row-major.
fn yolo_model_bytes(boxes: &[f32], names: Option<&str>) -> Vec<u8> {
    let axes = msg(|a| {
        field_bytes(1, b"axes", a);
        for ax in [1u64, 2, 3] {
            field_varint(8, ax, a);
        }
        field_varint(20, 7, a); // INTS
    });
    let keepdims = msg(|a| {
        field_bytes(1, b"keepdims", a);
        field_varint(3, 0, a);
        field_varint(20, 2, a); // INT
    });
    let graph = msg(|g| {
        field_bytes(1, &node("ReduceMean", &["images"], "mean", &[axes, keepdims]), g);
        field_bytes(1, &node("Mul", &["mean", "zero"], "nothing", &[]), g);
        field_bytes(1, &node("Add", &["boxes", "nothing"], "output0", &[]), g);
        field_bytes(2, b"tiny_yolo_layout", g);
        field_bytes(5, &tensor("boxes", &[1, 6, 4], boxes), g);
        field_bytes(5, &tensor("zero", &[1], &[0.0]), g);
        field_bytes(11, &value_info("images", &[1, 3, 64, 64]), g);
        field_bytes(12, &value_info("output0", &[1, 6, 4]), g);
    });
    msg(|m| {
        field_varint(1, 8, m); // ir_version
        field_bytes(2, b"ehc test", m);
        field_bytes(7, &graph, m);
        field_bytes(8, &msg(|o| field_varint(2, 13, o)), m); // opset 13
        if let Some(names) = names {
            field_bytes(
                14,
                &msg(|p| {
                    field_bytes(1, b"names", p);
                    field_bytes(2, names.as_bytes(), p);
                }),
                m,
            );
        }
    })
}

#[rustfmt::skip]
const BOXES: [f32; 24] = [
    // anchors:   0     1     2     3
    /* cx */    32.0, 33.0, 10.0, 50.0,
    /* cy */    32.0, 32.0, 40.0, 20.0,
    /* w  */    20.0, 20.0,  8.0,  6.0,
    /* h  */    10.0, 10.0, 16.0,  6.0,
    /* elephant */ 0.9, 0.7, 0.1, 0.1,
    /* person   */ 0.1, 0.1, 0.6, 0.2,
];

fn write_model(tag: &str, names: Option<&str>) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("ehc-yolo-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tiny_yolo.onnx");
    std::fs::write(&path, yolo_model_bytes(&BOXES, names)).unwrap();
    path
}

#[test]
fn a_yolo_layout_model_decodes_through_the_letterbox_with_the_projects_class_ids() {
    let path = write_model("decode", Some("{0: 'elephant', 1: 'person'}"));
    let base = common::config();
    let labels = LabelMap::read(&base.labels).unwrap();
    let config = DetectorConfig {
        format: DetectorFormat::Yolo,
        model: path.clone(),
        mode: DetectionMode::FullFrame,
        classes: vec!["elephant".into(), "person".into()],
        ..base
    };
    // Through the config, as a user would fly it.
    let inference = OnnxTileInference::load(&config).unwrap();
    let mut detector = FrameDetector::new(inference, &config, &labels, 0).unwrap();
    // A 128×64 frame letterboxes into 64×64 at scale 0.5 with 16 px bands above and below.
    let rgb = vec![90u8; 128 * 64 * 3];
    let frame =
        FrameInput { frame_id: 0, stamp_s: 0.0, width: 128, height: 64, rgb: &rgb, truth: &[], camera: None };
    let run = detector.detect(&frame, [].iter()).unwrap();
    assert_eq!(run.detections.len(), 2, "{:?}", run.detections);
    let elephant = run.detections[0];
    assert_eq!((elephant.class_id, elephant.score), (21, 0.9), "the duplicate anchor is suppressed");
    let b = elephant.bbox;
    for (got, want) in [(b.x_min, 44.0), (b.y_min, 22.0), (b.x_max, 84.0), (b.y_max, 42.0)] {
        assert!((got - want).abs() < 0.01, "{b:?}");
    }
    let person = run.detections[1];
    assert_eq!(person.class_id, 0);
    assert!((person.bbox.x_min - 12.0).abs() < 0.01 && (person.bbox.y_max - 64.0).abs() < 0.01, "{person:?}");
    // Anchor 3 (0.2) is under the confidence threshold.
}

#[test]
fn names_come_from_a_labels_file_when_the_metadata_has_none_and_bad_models_are_named() {
    let runtime = common::runtime();
    let labels = LabelMap::read(&common::config().labels).unwrap();
    let path = write_model("names", None);
    let err =
        YoloModel::load(&runtime, &path, SessionOptions::default(), &labels, None, 0.5, 0.5).unwrap_err();
    assert!(err.to_string().contains("yolo_labels"), "{err}");
    let names = path.with_file_name("names.txt");
    std::fs::write(&names, "0 person\n1 elephant\n").unwrap();
    let model =
        YoloModel::load(&runtime, &path, SessionOptions::default(), &labels, Some(&names), 0.5, 0.5).unwrap();
    assert_eq!(model.class_map(), [Some(0), Some(21)]);
    assert_eq!(model.input_size(), (64, 64));
    // The shipped SSD is not a YOLO export: the error says which tensor and what was expected.
    let ssd = common::config().model;
    let err =
        YoloModel::load(&runtime, &ssd, SessionOptions::default(), &labels, None, 0.5, 0.5).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("[1, 3, H, W]") && text.contains(&ssd.display().to_string()), "{text}");
}
