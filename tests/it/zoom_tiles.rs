//! Zoom tiles at the herding geometry, in the honest simulated detector: the drone holds 20 m up,
//! 18 m short of a grazing family of six with the camera 53° down (the herding stand-off), the
//! simulated SSD (fitted to the real network on real elephants) runs one scheduled tile every
//! third frame, the association (births at the real network's aerial score median, 0.66) and
//! simulated flow run as in flight. Over two minutes, from the camera's truth, it measures
//! - of the detector runs that look at a confirmed track's elephant (any processed tile holds its
//!   box centre), the share in which it spans ≥ 100 network pixels;
//! - of the seconds a track is confirmed throughout, the share in which a detection updates it;
//! - confirmed track-seconds at all (how much of the family the tracker holds);
//!
//! with zoom tiles and with the search tiles alone. At this geometry an elephant is ~67 frame px
//! (√area), ~45 network px in a search tile, where the fitted network finds ~3%: without zoom
//! tiles almost nothing is confirmed. The asserted floors are below the figures measured (printed)
//! and above what the search tiles alone reach; the share of looks at ≥ 100 px stays short of
//! 90% because the search tiles, which must keep looking for the rest of the family, look at
//! confirmed elephants too.
use bevy::prelude::*;
use ehc::run::Simulation;
use ehc_association::AssociationSystems;
use ehc_core::messages::{BoxSource, CameraTruth, PixelBox, Tracks};
use ehc_detector::{DetectionRun, DetectorState, INPUT_SIDE, TileRect};

#[derive(Resource, Default)]
struct Seen {
    tracks: Vec<Tracks>,
    truth: Vec<CameraTruth>,
    runs: Vec<DetectionRun>,
}

fn collect(
    mut tracks: MessageReader<Tracks>,
    mut truth: MessageReader<CameraTruth>,
    state: Res<DetectorState>,
    mut seen: ResMut<Seen>,
) {
    seen.tracks.extend(tracks.read().cloned());
    seen.truth.extend(truth.read().cloned());
    if let Some(run) = &state.last_run
        && seen.runs.last().map(|r| r.frame_id) != Some(run.frame_id)
    {
        seen.runs.push(run.clone());
    }
}

/// Network pixels (`√area` after the tile → 300×300 resize) of the part of `b` inside `t`.
fn network_size(t: &TileRect, b: &PixelBox) -> f32 {
    let w = (b.x_max.min(t.x_end() as f32) - b.x_min.max(t.x as f32)).max(0.0);
    let h = (b.y_max.min(t.y_end() as f32) - b.y_min.max(t.y as f32)).max(0.0);
    let s = INPUT_SIDE as f32;
    (w * s / t.width as f32 * h * s / t.height as f32).sqrt()
}

struct Figures {
    looks: u32,
    looks_large: u32,
    track_seconds: u32,
    track_seconds_detected: u32,
    zoom_runs: u32,
    runs: u32,
}

fn measure(zoom: bool) -> Figures {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scenarios/zoom_herding_geometry.toml");
    let mut cfg =
        ehc::config::load(&ehc::config::default_config_path(), Some(std::path::Path::new(path))).unwrap();
    cfg.detector.zoom.enabled = zoom;
    let app = {
        let mut app = ehc::app::sim_app(&cfg);
        app.init_resource::<Seen>().add_systems(FixedUpdate, collect.after(AssociationSystems));
        app
    };
    let mut sim = Simulation::from_app(app, &cfg);
    // Take off, fly to the stand-off point and settle; then measure two minutes.
    sim.run_for(40.0);
    {
        let mut seen = sim.app.world_mut().resource_mut::<Seen>();
        *seen = Seen::default();
    }
    sim.run_for(120.0);
    let seen = sim.app.world().resource::<Seen>();
    assert!(seen.truth.len() > 3000, "{} frames", seen.truth.len());
    let truth_of = |frame_id: u64| seen.truth.iter().find(|t| t.frame_id == frame_id);
    let tracks_of = |frame_id: u64| seen.tracks.iter().find(|t| t.frame_id == frame_id);
    let in_view = seen.truth.iter().map(|t| t.objects.len()).sum::<usize>() as f32 / seen.truth.len() as f32;
    assert!(in_view > 3.0, "only {in_view} elephants in view on average: not the herding geometry");

    let (mut looks, mut looks_large, mut zoom_runs) = (0, 0, 0);
    for run in &seen.runs {
        let (Some(truth), Some(tracks)) = (truth_of(run.frame_id), tracks_of(run.frame_id)) else { continue };
        let rects: Vec<TileRect> = run
            .covered
            .iter()
            .take(run.tiles.len())
            .map(|b| TileRect {
                x: b.x_min as u32,
                y: b.y_min as u32,
                width: b.width() as u32,
                height: b.height() as u32,
            })
            .chain(run.zoom_tiles.iter().copied())
            .collect();
        zoom_runs += u32::from(!run.zoom_tiles.is_empty());
        for track in tracks.tracks.iter().filter(|t| t.confirmed) {
            let Some(elephant) = truth
                .objects
                .iter()
                .filter(|o| o.bbox.iou(&track.bbox) >= 0.3)
                .max_by(|a, b| a.bbox.iou(&track.bbox).total_cmp(&b.bbox.iou(&track.bbox)))
            else {
                continue;
            };
            let c = elephant.bbox.center();
            let sizes: Vec<f32> = rects
                .iter()
                .filter(|r| r.contains(c.x, c.y))
                .map(|r| network_size(r, &elephant.bbox))
                .collect();
            if sizes.is_empty() {
                continue;
            }
            looks += 1;
            looks_large += u32::from(sizes.iter().copied().fold(0.0, f32::max) >= 100.0);
        }
    }

    // Seconds each track was confirmed throughout, and whether a detection updated it in them.
    let t0 = seen.tracks.first().map_or(0.0, |t| t.stamp_s);
    let mut per_second: std::collections::BTreeMap<(u64, i64), (u32, u32, bool)> = Default::default();
    let frames_per_second: std::collections::BTreeMap<i64, u32> =
        seen.tracks.iter().fold(Default::default(), |mut m, t| {
            *m.entry(((t.stamp_s - t0).floor()) as i64).or_default() += 1;
            m
        });
    for tracks in &seen.tracks {
        let second = (tracks.stamp_s - t0).floor() as i64;
        for t in &tracks.tracks {
            let e = per_second.entry((t.id, second)).or_insert((0, 0, false));
            e.0 += 1;
            e.1 += u32::from(t.confirmed);
            e.2 |= t.source == BoxSource::Detection;
        }
    }
    let (mut track_seconds, mut track_seconds_detected) = (0, 0);
    for ((_, second), (frames, confirmed, detected)) in per_second {
        if confirmed == frames && frames == frames_per_second[&second] && frames >= 25 {
            track_seconds += 1;
            track_seconds_detected += u32::from(detected);
        }
    }
    let ids: std::collections::BTreeSet<u64> =
        seen.tracks.iter().flat_map(|t| t.tracks.iter().map(|t| t.id)).collect();
    let confirmed: std::collections::BTreeSet<u64> =
        seen.tracks.iter().flat_map(|t| t.tracks.iter().filter(|t| t.confirmed).map(|t| t.id)).collect();
    let dets: usize = seen.runs.iter().map(|r| r.detections.len()).sum();
    let mut sizes: Vec<f32> = seen
        .truth
        .iter()
        .flat_map(|t| t.objects.iter().map(|o| (o.bbox.width() * o.bbox.height()).sqrt()))
        .collect();
    sizes.sort_by(f32::total_cmp);
    eprintln!(
        "zoom {zoom}: {} track ids, {} confirmed, {dets} detections, {in_view:.1} elephants in view, frame size median {:.0} px",
        ids.len(),
        confirmed.len(),
        sizes.get(sizes.len() / 2).copied().unwrap_or(0.0)
    );
    Figures {
        looks,
        looks_large,
        track_seconds,
        track_seconds_detected,
        zoom_runs,
        runs: seen.runs.len() as u32,
    }
}

#[test]
fn zoom_tiles_give_confirmed_elephants_enough_pixels_and_detections() {
    let share = |a: u32, b: u32| a as f64 / b.max(1) as f64;
    let report = |name: &str, f: &Figures| {
        eprintln!(
            "{name}: {} runs ({} with a zoom tile); looks at confirmed elephants at >= 100 px: {}/{} = {:.1}%; \
             confirmed track-seconds with a detection: {}/{} = {:.1}%",
            f.runs,
            f.zoom_runs,
            f.looks_large,
            f.looks,
            100.0 * share(f.looks_large, f.looks),
            f.track_seconds_detected,
            f.track_seconds,
            100.0 * share(f.track_seconds_detected, f.track_seconds)
        )
    };
    let with = measure(true);
    report("zoom tiles", &with);
    let without = measure(false);
    report("search tiles only", &without);
    assert!(with.track_seconds >= 80, "too few confirmed track-seconds to judge: {}", with.track_seconds);
    assert!(
        with.track_seconds >= 5 * without.track_seconds.max(1),
        "zoom tiles confirm no more of the family"
    );
    assert!(share(with.looks_large, with.looks) >= 0.55, "looks at >= 100 px");
    assert!(share(without.looks_large, without.looks) < 0.1, "the search tiles alone already see them large");
    assert!(
        share(with.track_seconds_detected, with.track_seconds) >= 0.95,
        "track-seconds with a detection below 95%"
    );
}
