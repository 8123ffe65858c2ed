//! The simulated detector reproduces the shipped SSD's measurements on real elephants.
//!
//! `calibration/ssd_mobilenet_v2_coco_quant_bins.csv` holds the measured counts per view and
//! 4-px size bin of the boxes under 200 network px (made by `scripts/fit_simulated_detector.py`
//! from the calibration table; the table itself is not needed). Every measured box is simulated
//! at its size and view, repeated until each bin has 8000 draws — one inference each, as a box of
//! that many network pixels seen along a line of sight of the view — and per view and size bin of the table (< 32, 32–48, 48–64, 64–96, 96–200
//! network px) the simulated recall at IoU 0.5 and 0.3 must be within 5 points of the measured
//! one. A bin of fewer than 100 boxes is itself uncertain by more than that: there the bound is
//! two of its standard errors when larger than 5 points. The median score of the found boxes must
//! be within one quantisation level of the measured median (bins with at least 20 scores).
use bevy::math::{Mat3, Quat, Vec3};
use ehc_core::messages::{Detection, PixelBox, TruthCamera, TruthObject};
use ehc_detector::simulated::{SimulatedDetectorConfig, SimulatedSsd, View, ViewModel};
use ehc_detector::{FrameInput, TileInference, TileRect};

const BINS: &str = include_str!("../calibration/ssd_mobilenet_v2_coco_quant_bins.csv");
const FIT: &str = include_str!("../calibration/ssd_mobilenet_v2_coco_quant.toml");
const DEFAULT_CONFIG: &str = include_str!("../../../configs/default.toml");
const EDGES: [f32; 6] = [0.0, 32.0, 48.0, 64.0, 96.0, 200.0];
/// Simulated boxes per view and size bin at least (each measured box is repeated to reach it).
const SAMPLES_PER_BIN: u32 = 8000;

struct Row {
    view: View,
    lo: f32,
    hi: f32,
    boxes: u32,
    found03: u32,
    found05: u32,
    levels: Vec<u32>,
}

fn rows() -> Vec<Row> {
    BINS.lines()
        .enumerate()
        .filter(|(_, l)| !l.starts_with('#') && !l.starts_with("view,"))
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let bad = |what: &str| -> ! { panic!("bins.csv line {}: {what}: {line}", i + 1) };
            if f.len() != 7 {
                bad("expected 7 fields");
            }
            let view = View::ALL.into_iter().find(|v| v.name() == f[0]).unwrap_or_else(|| bad("view"));
            let num = |s: &str| s.parse::<f32>().unwrap_or_else(|_| bad("number"));
            Row {
                view,
                lo: num(f[1]),
                hi: num(f[2]),
                boxes: num(f[3]) as u32,
                found03: num(f[4]) as u32,
                found05: num(f[5]) as u32,
                levels: f[6].split(' ').map(|s| num(s) as u32).collect(),
            }
        })
        .collect()
}

/// A camera looking north, `pitch_down_deg` below the horizon.
fn camera(pitch_down_deg: f32) -> TruthCamera {
    let t = pitch_down_deg.to_radians();
    let forward = Vec3::new(0.0, t.cos(), -t.sin());
    let down = forward.cross(Vec3::X);
    TruthCamera {
        position_m: Vec3::new(0.0, 0.0, 20.0),
        rotation: Quat::from_mat3(&Mat3::from_cols(Vec3::X, down, forward)),
        focal_px: 830.0,
    }
}

fn pitch_of(view: View) -> f32 {
    match view {
        View::GroundPhoto => 5.0,
        View::ObliqueAerial => 45.0,
        View::NadirSurvey => 80.0,
    }
}

#[derive(Default)]
struct Tally {
    boxes: u32,
    found03: u32,
    found05: u32,
    levels: Vec<u32>,
}

fn median_level(levels: &[u32]) -> Option<f32> {
    let n: u32 = levels.iter().sum();
    if n == 0 {
        return None;
    }
    let mut seen = 0;
    for (k, &c) in levels.iter().enumerate() {
        seen += c;
        if 2 * seen >= n {
            return Some(k as f32);
        }
    }
    None
}

fn bin_of(s: f32) -> usize {
    EDGES.windows(2).position(|w| s >= w[0] && s < w[1]).expect("the bins hold boxes under 200 px")
}

#[test]
fn the_model_reproduces_the_measured_recall_and_scores() {
    let config = SimulatedDetectorConfig { false_positives_per_tile: 0.0, ..Default::default() };
    let mut sim = SimulatedSsd::new(config.clone(), 2024);
    // The whole frame as one 300×300 inference: a square network box of side s is
    // s·1280/300 × s·720/300 frame pixels, centred, so its line of sight is the camera's axis.
    let tile = TileRect { x: 0, y: 0, width: 1280, height: 720 };
    let mut measured: Vec<Vec<Tally>> =
        View::ALL.iter().map(|_| (0..5).map(|_| Tally::default()).collect()).collect();
    let mut simulated: Vec<Vec<Tally>> =
        View::ALL.iter().map(|_| (0..5).map(|_| Tally::default()).collect()).collect();
    let mut out: Vec<Detection> = Vec::new();
    let mut id = 0u64;
    let rows = rows();
    let mut bin_boxes = [[0u32; 5]; 3];
    for row in &rows {
        bin_boxes[View::ALL.iter().position(|&x| x == row.view).unwrap()][bin_of(row.lo)] += row.boxes;
    }
    for row in rows {
        let v = View::ALL.iter().position(|&x| x == row.view).unwrap();
        let b = bin_of(row.lo);
        let m = &mut measured[v][b];
        m.boxes += row.boxes;
        m.found03 += row.found03;
        m.found05 += row.found05;
        m.levels.resize(row.levels.len(), 0);
        for (k, c) in row.levels.iter().enumerate() {
            m.levels[k] += c;
        }
        let cam = camera(pitch_of(row.view));
        let repeats = SAMPLES_PER_BIN.div_ceil(bin_boxes[v][bin_of(row.lo)].max(1));
        let n = (row.boxes * repeats) as usize;
        for i in 0..n {
            // Sizes spread over the 4-px bin.
            let s = row.lo + (row.hi - row.lo) * (i as f32 + 0.5) / n as f32;
            let (w, h) = (s * 1280.0 / 300.0, s * 720.0 / 300.0);
            let bbox = PixelBox {
                x_min: 640.0 - w / 2.0,
                y_min: 360.0 - h / 2.0,
                x_max: 640.0 + w / 2.0,
                y_max: 360.0 + h / 2.0,
            };
            id += 1;
            let truth = [TruthObject { id, class_id: 21, bbox, visible_fraction: 1.0 }];
            let frame = FrameInput {
                frame_id: id,
                stamp_s: 0.0,
                width: 1280,
                height: 720,
                rgb: &[],
                truth: &truth,
                camera: Some(cam),
            };
            sim.infer_tile(&frame, tile, &mut out).unwrap();
            let best = out
                .iter()
                .filter(|d| d.class_id == 21)
                .max_by(|a, b| a.bbox.iou(&bbox).total_cmp(&b.bbox.iou(&bbox)));
            let t = &mut simulated[v][b];
            t.boxes += 1;
            if let Some(d) = best {
                let iou = d.bbox.iou(&bbox);
                t.found03 += u32::from(iou >= 0.3);
                if iou >= 0.5 {
                    t.found05 += 1;
                    let k = config.level_of_score(d.score) as usize;
                    if t.levels.len() <= k {
                        t.levels.resize(k + 1, 0);
                    }
                    t.levels[k] += 1;
                }
            }
        }
    }
    let mut failures = Vec::new();
    let mut checked = 0;
    for (v, view) in View::ALL.iter().enumerate() {
        for b in 0..5 {
            let (m, s) = (&measured[v][b], &simulated[v][b]);
            if m.boxes == 0 {
                continue;
            }
            for (name, mf, sf) in [("IoU 0.5", m.found05, s.found05), ("IoU 0.3", m.found03, s.found03)] {
                let (pm, ps) = (mf as f32 / m.boxes as f32, sf as f32 / s.boxes as f32);
                let se = (pm * (1.0 - pm) / m.boxes as f32).sqrt();
                let bound = if m.boxes >= 100 { 0.05 } else { (2.0 * se).max(0.05) };
                let line = format!(
                    "{} {}–{} px {name}: measured {:.1}% of {}, simulated {:.1}% (bound ±{:.1})",
                    view.name(),
                    EDGES[b],
                    EDGES[b + 1],
                    100.0 * pm,
                    m.boxes,
                    100.0 * ps,
                    100.0 * bound
                );
                println!("{line}");
                checked += 1;
                if (pm - ps).abs() > bound {
                    failures.push(line);
                }
            }
            if m.levels.iter().sum::<u32>() >= 20 {
                let (mm, sm) = (median_level(&m.levels).unwrap(), median_level(&s.levels).unwrap_or(-9.0));
                let line = format!(
                    "{} {}–{} px median score: measured {:.3} (level {mm}), simulated {:.3} (level {sm})",
                    view.name(),
                    EDGES[b],
                    EDGES[b + 1],
                    config.score_of_level(mm as u32),
                    config.score_of_level(sm.max(0.0) as u32),
                );
                println!("{line}");
                checked += 1;
                if (mm - sm).abs() > 1.0 {
                    failures.push(line);
                }
            }
        }
    }
    assert!(checked >= 25, "only {checked} checks: the bins file lost rows");
    assert!(failures.is_empty(), "outside the bounds:\n{}", failures.join("\n"));
}

#[test]
fn the_default_is_the_fit_and_the_shipped_config() {
    let default = SimulatedDetectorConfig::default();
    // The fit file's per-view values are the default's.
    let fit: toml::Table = FIT.parse().expect("fit file parses");
    let step = fit["score_logit_step"].as_float().unwrap() as f32;
    assert_eq!(step, default.score_logit_step);
    for view in View::ALL {
        let model: &ViewModel = default.view_model(view);
        let mine = toml::Table::try_from(model).unwrap();
        let fitted = fit[view.name()].as_table().unwrap_or_else(|| panic!("fit lacks [{}]", view.name()));
        for (key, value) in fitted {
            let fitted = value.as_float().unwrap() as f32;
            let ours = mine[key].as_float().unwrap() as f32;
            assert_eq!(fitted, ours, "[{}] {key}: fit {fitted}, default {ours}", view.name());
        }
    }
    // configs/default.toml carries the same values.
    let file: toml::Table = DEFAULT_CONFIG.parse().expect("configs/default.toml parses");
    let section = file["detector"]["simulated"].clone();
    let shipped: SimulatedDetectorConfig = section.try_into().expect("[detector.simulated] loads");
    assert_eq!(shipped, default);
}
