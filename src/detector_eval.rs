//! `ehc detector-eval`: the real detector measured on a user's labelled images, and the
//! `[detector.simulated]` overlay that makes the simulator behave like it.
//!
//! Input: a folder of images and a CSV `image,x,y,w,h` (one ground-truth elephant box per line,
//! pixels of the image as stored, top-left origin). Each image (optionally resized to `--size`,
//! boxes scaled with it) goes through one detector pass (`--pass`, as `ehc detect`). Elephant
//! detections are matched to the truth greedily by score at IoU 0.5 and, separately, at 0.3.
//! A box's size is measured in frame pixels (`√(w·h)`) and in network pixels (`√(w·h)` after the
//! tile that holds most of it is resized to the network input). Written to `--out`:
//! - `eval.csv`: recall at IoU 0.5 and 0.3 by size bin (frame and network pixels), precision by
//!   the detections' own size bins, and the score histogram of the true positives;
//! - `recall_by_size.png`: recall at both IoUs by network size; `scores.png`: true-positive scores;
//! - `simulated_overlay.toml`: `[detector.simulated.<view>]` fitted to these boxes under 200
//!   network px ([`ehc_detector::calibration_fit`]), for `ehc sim --scenario`.
//!
//! Bad input is refused naming the file and line: a malformed CSV line, a missing image, a box
//! outside its image.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ehc_core::messages::{Detection, PixelBox};
use ehc_detector::calibration_fit::{BoxMeasurement, fit_view};
use ehc_detector::media::{self, RgbImage};
use ehc_detector::simulated::View;
use ehc_detector::{DetectorConfig, ELEPHANT_CLASS_ID, INPUT_SIDE, TileGrid, TileRect};
use plotters::prelude::*;

use crate::detect::{DetectPass, load_detector, run_pass};

/// Size bins in network pixels (the calibration's).
pub const NET_BINS: [f32; 8] = [0.0, 32.0, 48.0, 64.0, 96.0, 128.0, 192.0, f32::INFINITY];
/// The overlay is fitted to the boxes smaller than this, network pixels (2/3 of a tile's side).
pub const FIT_MAX_NET_PX: f32 = 200.0;
/// Size bins in frame pixels.
pub const FRAME_BINS: [f32; 6] = [0.0, 40.0, 80.0, 160.0, 320.0, f32::INFINITY];

/// What `ehc detector-eval` was asked.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Folder of the images.
    pub images: PathBuf,
    /// The boxes CSV.
    pub boxes: PathBuf,
    /// The detector pass.
    pub pass: DetectPass,
    /// With the grid pass: the tiles' side.
    pub grid_tile_px: u32,
    /// Resize every image to this size first (boxes scaled with it).
    pub size: Option<(u32, u32)>,
    /// The view the overlay is fitted for.
    pub view: View,
    /// Output folder.
    pub out: PathBuf,
}

/// One ground-truth box and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthBox {
    /// Image file name (relative to the images folder).
    pub image: String,
    /// The box, image pixels.
    pub bbox: PixelBox,
    /// CSV line.
    pub line: usize,
}

/// Reads `image,x,y,w,h` lines; errors name the file and line.
pub fn read_boxes(path: &Path) -> Result<Vec<TruthBox>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if line == 1 && l.replace(' ', "") == "image,x,y,w,h" {
            continue;
        }
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != 5 {
            bail!("{}:{line}: expected `image,x,y,w,h`, got {} fields: `{l}`", path.display(), f.len());
        }
        let mut v = [0f32; 4];
        for (k, name) in ["x", "y", "w", "h"].iter().enumerate() {
            v[k] = f[k + 1].parse::<f32>().ok().filter(|x| x.is_finite()).with_context(|| {
                format!("{}:{line}: {name} `{}` is not a number", path.display(), f[k + 1])
            })?;
        }
        if v[2] <= 0.0 || v[3] <= 0.0 {
            bail!("{}:{line}: the box has no area (w {}, h {})", path.display(), v[2], v[3]);
        }
        if f[0].is_empty() {
            bail!("{}:{line}: no image name", path.display());
        }
        out.push(TruthBox {
            image: f[0].to_owned(),
            bbox: PixelBox { x_min: v[0], y_min: v[1], x_max: v[0] + v[2], y_max: v[1] + v[3] },
            line,
        });
    }
    if out.is_empty() {
        bail!("{}: no boxes", path.display());
    }
    Ok(out)
}

/// Greedy matching by score: for each detection, best first, the unmatched truth box of highest
/// IoU ≥ `iou`. Returns, per truth box, the matched detection's index.
pub fn match_greedy(truth: &[PixelBox], detections: &[Detection], iou: f32) -> Vec<Option<usize>> {
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by(|&a, &b| detections[b].score.total_cmp(&detections[a].score));
    let mut matched: Vec<Option<usize>> = vec![None; truth.len()];
    for d in order {
        let best = (0..truth.len())
            .filter(|&t| matched[t].is_none())
            .map(|t| (t, truth[t].iou(&detections[d].bbox)))
            .filter(|&(_, v)| v >= iou)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((t, _)) = best {
            matched[t] = Some(d);
        }
    }
    matched
}

/// The network size of `b`: in the tile holding the largest part of it.
fn network_size(tiles: &[TileRect], b: &PixelBox) -> f32 {
    let s = INPUT_SIDE as f32;
    tiles
        .iter()
        .map(|t| {
            let w = (b.x_max.min(t.x_end() as f32) - b.x_min.max(t.x as f32)).max(0.0);
            let h = (b.y_max.min(t.y_end() as f32) - b.y_min.max(t.y as f32)).max(0.0);
            (w * h, (b.width() * s / t.width as f32 * b.height() * s / t.height as f32).sqrt())
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(0.0, |(_, size)| size)
}

fn tiles_of(
    config: &DetectorConfig,
    pass: DetectPass,
    grid_tile_px: u32,
    w: u32,
    h: u32,
) -> Result<Vec<TileRect>> {
    Ok(match pass {
        DetectPass::FullFrame => vec![TileRect::full(w, h)],
        DetectPass::Grid => ehc_detector::detector::grid_of_side(w, h, grid_tile_px)?.tiles().to_vec(),
        DetectPass::AllTiles | DetectPass::Scheduled => {
            TileGrid::new(w, h, config.tiles.cols, config.tiles.rows, config.tiles.overlap)?.tiles().to_vec()
        }
    })
}

fn bin_of(bins: &[f32], v: f32) -> usize {
    bins.windows(2).position(|w| v >= w[0] && v < w[1]).unwrap_or(bins.len() - 2)
}

fn label(bins: &[f32], i: usize) -> String {
    if bins[i + 1].is_finite() { format!("{}-{}", bins[i], bins[i + 1]) } else { format!(">={}", bins[i]) }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// What one evaluation measured.
#[derive(Debug, Clone)]
pub struct EvalSummary {
    /// Every ground-truth box's measurement.
    pub boxes: Vec<BoxMeasurement>,
    /// Frame size (`√(w·h)`, pixels) of each box.
    pub frame_sizes: Vec<f32>,
    /// Elephant detections, and of them matched at IoU 0.5 / 0.3, by their own network size bin.
    pub detections_by_bin: Vec<[u32; 3]>,
    /// The fitted view.
    pub fitted: ehc_detector::simulated::ViewModel,
}

impl EvalSummary {
    /// Recall at IoU 0.5 and 0.3 of the boxes whose network size is in `[lo, hi)`: (boxes, 0.5, 0.3).
    pub fn recall(&self, lo: f32, hi: f32) -> (u32, u32, u32) {
        self.boxes.iter().filter(|b| b.size_px >= lo && b.size_px < hi).fold((0, 0, 0), |(n, a, b), m| {
            (n + 1, a + u32::from(m.found_iou05), b + u32::from(m.found_iou03))
        })
    }
}

/// Runs the evaluation (see the module docs).
pub fn detector_eval(config: &DetectorConfig, options: &EvalOptions) -> Result<EvalSummary> {
    let truth = read_boxes(&options.boxes)?;
    let mut by_image: BTreeMap<&str, Vec<&TruthBox>> = BTreeMap::new();
    for t in &truth {
        by_image.entry(&t.image).or_default().push(t);
    }
    let csv = options.boxes.display().to_string();
    let mut images: Vec<(RgbImage, Vec<PixelBox>)> = Vec::new();
    for (name, boxes) in &by_image {
        let path = options.images.join(name);
        if !path.is_file() {
            bail!("{csv}:{}: image {} not found", boxes[0].line, path.display());
        }
        let img = media::read_image(&path)
            .with_context(|| format!("{csv}:{}: {}", boxes[0].line, path.display()))?;
        for b in boxes {
            let r = &b.bbox;
            let tol = 1.0;
            if r.x_min < -tol
                || r.y_min < -tol
                || r.x_max > img.width as f32 + tol
                || r.y_max > img.height as f32 + tol
            {
                bail!(
                    "{csv}:{}: box x {}..{} y {}..{} is outside the {}x{} image {}",
                    b.line,
                    r.x_min,
                    r.x_max,
                    r.y_min,
                    r.y_max,
                    img.width,
                    img.height,
                    path.display()
                );
            }
        }
        let (img, sx, sy) = match options.size {
            Some((w, h)) if (w, h) != (img.width, img.height) => {
                let mut rgb = Vec::new();
                ehc_detector::resize::TileResizer::new().resize(
                    &img.rgb,
                    img.width,
                    TileRect::full(img.width, img.height),
                    w,
                    h,
                    &mut rgb,
                );
                (
                    RgbImage { width: w, height: h, rgb },
                    w as f32 / img.width as f32,
                    h as f32 / img.height as f32,
                )
            }
            _ => (img, 1.0, 1.0),
        };
        let scaled = boxes
            .iter()
            .map(|b| PixelBox {
                x_min: b.bbox.x_min * sx,
                y_min: b.bbox.y_min * sy,
                x_max: b.bbox.x_max * sx,
                y_max: b.bbox.y_max * sy,
            })
            .collect();
        images.push((img, scaled));
    }

    let (mut detector, _, config) = load_detector(config)?;
    let mut measurements = Vec::new();
    let mut frame_sizes = Vec::new();
    let mut detections_by_bin = vec![[0u32; 3]; NET_BINS.len() - 1];
    for (k, (img, truth)) in images.iter().enumerate() {
        let frame = img.frame(k as u64, k as f64);
        let dets: Vec<Detection> = run_pass(&mut detector, options.pass, options.grid_tile_px, &frame, &[])?
            .into_iter()
            .filter(|d| d.class_id == ELEPHANT_CLASS_ID)
            .collect();
        let tiles = tiles_of(&config, options.pass, options.grid_tile_px, img.width, img.height)?;
        let at05 = match_greedy(truth, &dets, 0.5);
        let at03 = match_greedy(truth, &dets, 0.3);
        for (t, b) in truth.iter().enumerate() {
            measurements.push(BoxMeasurement {
                size_px: network_size(&tiles, b),
                found_iou03: at03[t].is_some(),
                found_iou05: at05[t].is_some(),
                score: at05[t].map(|d| dets[d].score),
            });
            frame_sizes.push((b.width() * b.height()).sqrt());
        }
        for (d, det) in dets.iter().enumerate() {
            let bin = bin_of(&NET_BINS, network_size(&tiles, &det.bbox));
            detections_by_bin[bin][0] += 1;
            detections_by_bin[bin][1] += u32::from(at05.contains(&Some(d)));
            detections_by_bin[bin][2] += u32::from(at03.contains(&Some(d)));
        }
    }
    let base = config.simulated.view_model(options.view);
    // Boxes this large rarely lie whole in one tile: their recall measures the tiling, which
    // the simulator reproduces itself (as scripts/fit_simulated_detector.py).
    let fit_on: Vec<BoxMeasurement> =
        measurements.iter().copied().filter(|b| b.size_px < FIT_MAX_NET_PX).collect();
    let fitted = fit_view(&fit_on, config.simulated.score_logit_step, base);
    let summary = EvalSummary { boxes: measurements, frame_sizes, detections_by_bin, fitted };
    write_outputs(&config, options, &summary)?;
    Ok(summary)
}

fn write_outputs(config: &DetectorConfig, options: &EvalOptions, s: &EvalSummary) -> Result<()> {
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("cannot create {}", options.out.display()))?;
    let mut csv =
        String::from("table,bin,boxes_or_detections,matched_iou05,matched_iou03,share_iou05,share_iou03\n");
    let pct = |a: u32, n: u32| if n == 0 { String::new() } else { format!("{:.3}", a as f64 / n as f64) };
    for (table, bins, sizes) in [
        ("recall_by_network_px", &NET_BINS[..], s.boxes.iter().map(|b| b.size_px).collect::<Vec<_>>()),
        ("recall_by_frame_px", &FRAME_BINS[..], s.frame_sizes.clone()),
    ] {
        for i in 0..bins.len() - 1 {
            let (mut n, mut a, mut b) = (0, 0, 0);
            for (m, &size) in s.boxes.iter().zip(&sizes) {
                if bin_of(bins, size) == i {
                    n += 1;
                    a += u32::from(m.found_iou05);
                    b += u32::from(m.found_iou03);
                }
            }
            csv += &format!("{table},{},{n},{a},{b},{},{}\n", label(bins, i), pct(a, n), pct(b, n));
        }
    }
    for (i, [n, a, b]) in s.detections_by_bin.iter().enumerate() {
        csv += &format!(
            "precision_by_network_px,{},{n},{a},{b},{},{}\n",
            label(&NET_BINS, i),
            pct(*a, *n),
            pct(*b, *n)
        );
    }
    let mut levels: BTreeMap<u32, u32> = BTreeMap::new();
    for score in s.boxes.iter().filter_map(|b| b.score) {
        *levels.entry(config.simulated.level_of_score(score)).or_default() += 1;
    }
    for (k, n) in &levels {
        csv += &format!("true_positive_scores,{:.4},{n},,,,\n", config.simulated.score_of_level(*k));
    }
    write_atomic(&options.out.join("eval.csv"), csv.as_bytes())?;

    let f = &s.fitted;
    let view = options.view.name();
    let overlay = format!(
        "# [detector.simulated.{view}] fitted by `ehc detector-eval` to {} boxes (under 200 network px) of {} ({:?} pass).\n\
         # Use: ehc sim --scenario this.toml (or paste into a scenario).\n\
         [detector.simulated.{view}]\n\
         p_max = {:.4}\nsize_50_px = {:.4}\nsize_log_width = {:.4}\n\
         loose_share_at_64px = {:.4}\nloose_share_per_doubling = {:.4}\n\
         score_logit_at_64px = {:.4}\nscore_logit_per_doubling = {:.4}\nscore_logit_std = {:.4}\n\
         wrong_label_share = {:.4}  # not measured here: the configuration's\n",
        s.boxes.iter().filter(|b| b.size_px < FIT_MAX_NET_PX).count(),
        options.boxes.display(),
        options.pass,
        f.p_max,
        f.size_50_px,
        f.size_log_width,
        f.loose_share_at_64px,
        f.loose_share_per_doubling,
        f.score_logit_at_64px,
        f.score_logit_per_doubling,
        f.score_logit_std,
        f.wrong_label_share,
    );
    write_atomic(&options.out.join("simulated_overlay.toml"), overlay.as_bytes())?;
    // The histogram first: it registers the plots' font.
    let scores: Vec<f64> = s.boxes.iter().filter_map(|b| b.score.map(f64::from)).collect();
    crate::plot::draw_histogram(&options.out.join("scores.png"), "true-positive scores (IoU 0.5)", &scores)?;
    plot_recall(&options.out.join("recall_by_size.png"), s)?;
    Ok(())
}

fn plot_recall(path: &Path, s: &EvalSummary) -> Result<()> {
    let bins = &NET_BINS[..NET_BINS.len() - 1];
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).context("drawing the recall plot")?;
    let mut chart = ChartBuilder::on(&root)
        .caption("recall by size in network pixels", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f32..bins.len() as f32, 0f32..1f32)
        .context("drawing the recall axes")?;
    chart
        .configure_mesh()
        .x_labels(bins.len())
        .x_label_formatter(&|x| label(&NET_BINS, (*x as usize).min(bins.len() - 1)))
        .y_desc("recall")
        .draw()
        .context("drawing the recall grid")?;
    for (k, (name, color)) in [("IoU 0.5", BLUE), ("IoU 0.3", RED)].into_iter().enumerate() {
        let bars: Vec<(usize, f32)> = (0..bins.len())
            .map(|i| {
                let (n, a, b) = s.recall(NET_BINS[i], NET_BINS[i + 1]);
                (i, if n == 0 { 0.0 } else { [a, b][k] as f32 / n as f32 })
            })
            .collect();
        chart
            .draw_series(bars.into_iter().map(move |(i, r)| {
                let x0 = i as f32 + 0.1 + 0.4 * k as f32;
                Rectangle::new([(x0, 0.0), (x0 + 0.4, r)], color.mix(0.6).filled())
            }))
            .context("drawing the recall bars")?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], color.mix(0.6).filled()));
    }
    chart.configure_series_labels().border_style(BLACK).draw().context("drawing the legend")?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Prints the headline figures of `s`.
pub fn print_summary(s: &EvalSummary, options: &EvalOptions) {
    let (n, a, b) = s.recall(0.0, f32::INFINITY);
    let dets: u32 = s.detections_by_bin.iter().map(|d| d[0]).sum();
    let tp05: u32 = s.detections_by_bin.iter().map(|d| d[1]).sum();
    let tp03: u32 = s.detections_by_bin.iter().map(|d| d[2]).sum();
    println!(
        "{n} boxes ({:?} pass): recall {:.1}% at IoU 0.5, {:.1}% at 0.3; {dets} elephant detections, precision {:.1}% / {:.1}%",
        options.pass,
        100.0 * a as f64 / n.max(1) as f64,
        100.0 * b as f64 / n.max(1) as f64,
        100.0 * tp05 as f64 / dets.max(1) as f64,
        100.0 * tp03 as f64 / dets.max(1) as f64
    );
    for i in 0..NET_BINS.len() - 1 {
        let (n, a, b) = s.recall(NET_BINS[i], NET_BINS[i + 1]);
        if n > 0 {
            println!("  {:>8} network px: {a:4}/{n:<4} at 0.5, {b:4}/{n:<4} at 0.3", label(&NET_BINS, i));
        }
    }
    println!(
        "wrote {}/eval.csv, recall_by_size.png, scores.png, simulated_overlay.toml",
        options.out.display()
    );
}
