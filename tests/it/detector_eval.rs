//! `ehc detector-eval`: bad input is refused naming the file and line; on the real elephant
//! photographs of `shared/data/elephants-ground` (used where they are, never copied; the test
//! says so and skips that part when they are absent) it reproduces the dataset's reference
//! figures and its fitted overlay reproduces the measured recall per size bin.
use std::path::{Path, PathBuf};

use ehc::detect::DetectPass;
use ehc::detector_eval::{EvalOptions, FIT_MAX_NET_PX, NET_BINS, detector_eval, read_boxes};
use ehc_detector::media::{self, RgbImage};
use ehc_detector::simulated::View;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ehc-detector-eval-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn options(images: &Path, boxes: &Path, out: &Path) -> EvalOptions {
    EvalOptions {
        images: images.to_owned(),
        boxes: boxes.to_owned(),
        pass: DetectPass::AllTiles,
        grid_tile_px: 300,
        size: Some((1280, 720)),
        view: View::GroundPhoto,
        out: out.to_owned(),
    }
}

fn config() -> ehc::config::EhcConfig {
    ehc::config::load(&ehc::config::default_config_path(), None).unwrap()
}

#[test]
fn bad_input_names_the_file_and_the_line() {
    let dir = temp_dir("bad");
    let image = RgbImage { width: 64, height: 48, rgb: vec![100; 64 * 48 * 3] };
    media::write_annotated_image(
        &dir.join("a.png"),
        &image,
        &[],
        &ehc_detector::LabelMap::parse("21 elephant").unwrap(),
    )
    .unwrap();
    let csv = dir.join("boxes.csv");
    let cases = [
        ("image,x,y,w,h\na.png,1,2,10\n", ":2: expected `image,x,y,w,h`"),
        ("image,x,y,w,h\na.png,1,2,ten,5\n", ":2: w `ten` is not a number"),
        ("a.png,1,2,10,10\nb.png,1,2,10,10\n", ":2: image"),
        ("a.png,1,2,10,10\na.png,60,2,10,10\n", ":2: box x 60..70"),
        ("a.png,1,2,0,10\n", ":1: the box has no area"),
    ];
    for (text, expected) in cases {
        std::fs::write(&csv, text).unwrap();
        let err = detector_eval(&config().detector, &options(&dir, &csv, &dir.join("out")))
            .map(|_| ())
            .unwrap_err();
        let message = format!("{err:#}");
        assert!(
            message.contains(&csv.display().to_string()) && message.contains(expected),
            "{text:?}: {message}"
        );
    }
    assert!(read_boxes(&dir.join("missing.csv")).is_err());
}

/// `shared/data/elephants-ground` beside the checkout or a folder above it.
fn shared_photographs() -> Option<PathBuf> {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).parent();
    while let Some(d) = dir {
        let candidate = d.join("shared/data/elephants-ground");
        if candidate.join("boxes.csv").is_file() {
            return Some(candidate);
        }
        dir = d.parent();
    }
    None
}

#[test]
fn on_real_photographs_the_figures_match_and_the_overlay_reproduces_the_recall() {
    let Some(data) = shared_photographs() else {
        eprintln!(
            "SKIPPED: shared/data/elephants-ground not found beside the checkout (the photographs are not in the repository)"
        );
        return;
    };
    let out = temp_dir("real");
    let cfg = config();
    let summary =
        detector_eval(&cfg.detector, &options(&data.join("images"), &data.join("boxes.csv"), &out)).unwrap();
    // The dataset's reference figures (its README): 146 boxes, recall 53%, precision 73%.
    let (n, at05, _) = summary.recall(0.0, f32::INFINITY);
    assert_eq!(n, 146);
    let recall = at05 as f32 / n as f32;
    assert!((recall - 0.53).abs() < 0.03, "recall {recall}");
    for file in ["eval.csv", "recall_by_size.png", "scores.png", "simulated_overlay.toml"] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    // The overlay loads as a scenario and carries the fit.
    let loaded =
        ehc::config::load(&ehc::config::default_config_path(), Some(&out.join("simulated_overlay.toml")))
            .unwrap();
    let fitted = &loaded.detector.simulated.ground_photo;
    assert!((fitted.p_max - summary.fitted.p_max).abs() < 1e-3 && fitted.p_max > 0.3, "{fitted:?}");
    // It reproduces the measured recall per size bin (boxes under 200 px): within 5 points, or
    // two binomial standard errors where fewer than 100 boxes make a bin that uncertain.
    let mut checked = 0;
    for i in 0..NET_BINS.len() - 1 {
        let (lo, hi) = (NET_BINS[i], NET_BINS[i + 1].min(FIT_MAX_NET_PX));
        if lo >= FIT_MAX_NET_PX {
            break;
        }
        let boxes: Vec<_> = summary.boxes.iter().filter(|b| b.size_px >= lo && b.size_px < hi).collect();
        if boxes.is_empty() {
            continue;
        }
        let n = boxes.len() as f32;
        let model03: f32 = boxes.iter().map(|b| fitted.found_probability(b.size_px)).sum::<f32>() / n;
        let model05: f32 = boxes
            .iter()
            .map(|b| fitted.found_probability(b.size_px) * (1.0 - fitted.loose_share(b.size_px)))
            .sum::<f32>()
            / n;
        for (name, model, measured) in [
            ("IoU 0.5", model05, boxes.iter().filter(|b| b.found_iou05).count() as f32 / n),
            ("IoU 0.3", model03, boxes.iter().filter(|b| b.found_iou03).count() as f32 / n),
        ] {
            // The binomial spread of a bin this size around the overlay's recall.
            let se = (model * (1.0 - model) / n).sqrt();
            let bound = if n >= 100.0 { 0.05 } else { (2.0 * se).max(0.05) };
            eprintln!(
                "{lo}-{hi} px {name}: measured {measured:.3} of {n}, overlay {model:.3}, bound {bound:.3}"
            );
            assert!(
                (model - measured).abs() <= bound,
                "{lo}-{hi} px {name}: measured {measured}, overlay {model}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 8, "{checked}");
    // Pooled over every box under 200 px the overlay is within 5 points.
    let small: Vec<_> = summary.boxes.iter().filter(|b| b.size_px < FIT_MAX_NET_PX).collect();
    let n = small.len() as f32;
    let measured = small.iter().filter(|b| b.found_iou03).count() as f32 / n;
    let model = small.iter().map(|b| fitted.found_probability(b.size_px)).sum::<f32>() / n;
    assert!((measured - model).abs() <= 0.05, "pooled: measured {measured}, overlay {model}");
}
