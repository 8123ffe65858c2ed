//! `ehc detect` on a real image and video (Debian opencv-doc's vtest.avi), and its errors.
use crate::common;

use std::path::Path;

use crate::common::{VTEST, ehc, text};

#[test]
fn detect_on_an_image_writes_the_annotated_image_and_mot_detections() {
    let dir = common::temp_dir("detect-image");
    // Frame 100 of vtest.avi as a PNG, the way a user would have a photo.
    let mut video = ehc_detector::media::VideoFrames::open(Path::new(VTEST))
        .expect("scripts/setup.sh installs opencv-doc");
    let mut frame = None;
    for _ in 0..=100 {
        frame = video.next_frame().unwrap();
    }
    let image = dir.join("street.png");
    let labels = ehc_detector::LabelMap::parse("0 person").unwrap();
    ehc_detector::media::write_annotated_image(&image, &frame.unwrap(), &[], &labels).unwrap();

    let out = dir.join("out");
    let o = ehc(&["detect", "--image", image.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("person 0.9"), "{stdout}");
    assert!(out.join("street_detections.png").is_file());
    let det = std::fs::read_to_string(out.join("det.txt")).unwrap();
    let lines: Vec<&str> = det.lines().collect();
    assert!(lines.len() >= 5, "{det}");
    for line in lines {
        let fields: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(fields.len(), 10, "{line}");
        assert_eq!((fields[0], fields[1]), (1.0, -1.0));
        assert!(fields[4] > 0.0 && fields[5] > 0.0 && fields[6] >= 0.5, "{line}");
    }
}

#[test]
fn detect_on_a_video_writes_an_annotated_video() {
    let dir = common::temp_dir("detect-video");
    let out = dir.join("out");
    let o = ehc(&[
        "detect",
        "--video",
        VTEST,
        "--pass",
        "scheduled",
        "--max-frames",
        "9",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.starts_with("9 frames"), "{stdout}");
    assert!(std::fs::metadata(out.join("detections.avi")).unwrap().len() > 10_000);
    // Scheduled: a run on frames 1, 4, 7 (1-based), one tile each.
    let det = std::fs::read_to_string(out.join("det.txt")).unwrap();
    let frames: std::collections::BTreeSet<u64> =
        det.lines().map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert!(frames.iter().all(|f| [1, 4, 7].contains(f)), "{frames:?}");
}

#[test]
fn detect_errors_name_the_file() {
    let o = ehc(&["detect", "--image", "/nonexistent/photo.jpg"]);
    let (_, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("/nonexistent/photo.jpg") && !stderr.contains("panicked"), "{stderr}");

    let dir = common::temp_dir("detect-errors");
    let bad_config = dir.join("bad.toml");
    let base =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/default.toml")).unwrap();
    std::fs::write(
        &bad_config,
        base.replace(
            "model = \"assets/models/ssd_mobilenet_v2_coco_quant.onnx\"",
            "model = \"assets/models/none.onnx\"",
        ),
    )
    .unwrap();
    let image = dir.join("any.png");
    std::fs::write(&image, b"not decoded: the model is checked first").unwrap();
    let o = ehc(&["detect", "--image", image.to_str().unwrap(), "--config", bad_config.to_str().unwrap()]);
    let (_, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("detector model not found") && stderr.contains("none.onnx"), "{stderr}");
}
