//! The map plot: protected area, ground base, home pad, drone track and elephant tracks (PNG).
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use ehc_core::world::{ProtectedArea, WorldConfig};
use plotters::prelude::*;

use crate::record::MapHistory;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/LICENSE-DejaVu.txt`), so text renders
/// without system fonts.
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

const FAMILY_COLORS: [RGBColor; 6] = [
    RGBColor(139, 69, 19),
    RGBColor(128, 0, 128),
    RGBColor(0, 100, 0),
    RGBColor(200, 100, 0),
    RGBColor(70, 70, 70),
    RGBColor(0, 128, 128),
];

/// Draw `history` over the farm of `world` into the PNG `path`, `size_px` square.
pub fn draw_map(
    path: &Path,
    world: &WorldConfig,
    history: &MapHistory,
    title: &str,
    size_px: u32,
) -> Result<()> {
    draw_campaign_map(path, world, std::slice::from_ref(history), title, size_px)
}

/// Draw every run of a campaign over the farm of `world` into the PNG `path`.
pub fn draw_campaign_map(
    path: &Path,
    world: &WorldConfig,
    histories: &[MapHistory],
    title: &str,
    size_px: u32,
) -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("cannot load the plot font"))?;
    // Extent: everything drawn, plus a margin, square.
    let mut points: Vec<(f32, f32)> =
        histories.iter().flat_map(|h| h.drone.iter().map(|p| (p.x, p.y))).collect();
    points.extend(
        histories.iter().flat_map(|h| h.elephants.iter().flat_map(|(_, t)| t.iter().map(|p| (p.x, p.y)))),
    );
    points.push((world.home_m[0], world.home_m[1]));
    points.push((0.0, 0.0));
    match &world.protected_area {
        ProtectedArea::Circle { center_m, radius_m } => {
            points.push((center_m[0] - radius_m, center_m[1] - radius_m));
            points.push((center_m[0] + radius_m, center_m[1] + radius_m));
        }
        ProtectedArea::Polygon { vertices_m } => points.extend(vertices_m.iter().map(|v| (v[0], v[1]))),
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for (x, y) in &points {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let half = 0.5 * (x1 - x0).max(y1 - y0) * 1.08 + 10.0;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));

    let root = BitMapBackend::new(path, (size_px, size_px)).into_drawing_area();
    root.fill(&RGBColor(245, 240, 225)).context("drawing the map")?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .context("drawing the map axes")?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .light_line_style(RGBColor(230, 225, 210))
        .draw()
        .context("drawing the map grid")?;

    let area_outline: Vec<(f32, f32)> = match &world.protected_area {
        ProtectedArea::Circle { center_m, radius_m } => (0..=128)
            .map(|i| {
                let a = i as f32 / 128.0 * std::f32::consts::TAU;
                (center_m[0] + radius_m * a.cos(), center_m[1] + radius_m * a.sin())
            })
            .collect(),
        ProtectedArea::Polygon { vertices_m } => {
            vertices_m.iter().chain(vertices_m.first()).map(|v| (v[0], v[1])).collect()
        }
    };
    chart
        .draw_series(std::iter::once(Polygon::new(area_outline.clone(), RGBColor(190, 230, 170).mix(0.5))))
        .context("drawing the protected area")?;
    chart
        .draw_series(LineSeries::new(area_outline, GREEN.stroke_width(2)))
        .context("drawing the protected area")?
        .label("protected area")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN.stroke_width(2)));

    // One run: solid lines; many: faint ones, so density shows.
    let alpha = if histories.len() > 1 { 0.35 } else { 1.0 };
    for (run, history) in histories.iter().enumerate() {
        for (id, (family, track)) in history.elephants.iter().enumerate() {
            let color = FAMILY_COLORS[family % FAMILY_COLORS.len()];
            let series = chart
                .draw_series(LineSeries::new(
                    track.iter().map(|p| (p.x, p.y)),
                    color.mix(alpha).stroke_width(1),
                ))
                .context("drawing an elephant track")?;
            if id == 0 && run == 0 {
                series
                    .label("elephants")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            }
            if let Some(last) = track.last().filter(|_| histories.len() == 1) {
                chart.draw_series(std::iter::once(Circle::new((last.x, last.y), 3, color.filled())))?;
            }
        }
    }
    for (run, history) in histories.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(
                history.drone.iter().map(|p| (p.x, p.y)),
                BLUE.mix(alpha).stroke_width(2),
            ))
            .context("drawing the drone track")?;
        if run == 0 {
            series
                .label("drone")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        }
    }
    chart
        .draw_series(std::iter::once(TriangleMarker::new((0.0, 0.0), 8, RED.filled())))?
        .label("ground base")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, RED.filled()));
    chart
        .draw_series(std::iter::once(Cross::new(
            (world.home_m[0], world.home_m[1]),
            7,
            BLACK.stroke_width(2),
        )))?
        .label("home pad")
        .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .context("drawing the legend")?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// A histogram of `values` (20 bins over their range) titled `title`, into the PNG `path`.
pub fn draw_histogram(path: &Path, title: &str, values: &[f64]) -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("cannot load the plot font"))?;
    const BINS: usize = 20;
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, if hi > lo { hi } else { lo + 1.0 }) } else { (0.0, 1.0) };
    let width = (hi - lo) / BINS as f64;
    let mut counts = [0u32; BINS];
    for v in values {
        counts[(((v - lo) / width) as usize).min(BINS - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1);
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).context("drawing the histogram")?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}, {} runs", values.len()), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(lo..hi, 0u32..top + 1)
        .context("drawing the histogram axes")?;
    chart.configure_mesh().y_desc("runs").draw().context("drawing the histogram grid")?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = lo + i as f64 * width;
            Rectangle::new([(x0, 0), (x0 + width, c)], BLUE.mix(0.6).filled())
        }))
        .context("drawing the histogram bars")?;
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
