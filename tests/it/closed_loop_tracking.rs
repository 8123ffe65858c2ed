//! The whole perception chain in closed loop on rendered frames: the simulated camera renders
//! 300 frames of one walking elephant while the drone flies alongside at 20 m (both move, so the
//! camera-motion homography matters); the simulated SSD processes one scheduled tile every third
//! frame (the defaults: attention and aging, 3 × 2 tiles), the real OpenCV optical-flow tracker
//! runs on every frame and the association fuses both, counting a track as missed only when the
//! detector looked at its tile. The track must overlap the renderer's ground-truth box with
//! IoU ≥ 0.5 in at least 90% of the frames, keep one identity, and take most in-between boxes
//! from flow.

use bevy::prelude::*;
use ehc::run::Simulation;
use ehc_association::AssociationSystems;
use ehc_core::messages::{BoxSource, CameraTruth, PixelBox, Tracks};

#[derive(Resource, Default)]
struct Seen {
    tracks: Vec<Tracks>,
    truth: Vec<CameraTruth>,
}

fn collect(mut tracks: MessageReader<Tracks>, mut truth: MessageReader<CameraTruth>, mut seen: ResMut<Seen>) {
    seen.tracks.extend(tracks.read().cloned());
    seen.truth.extend(truth.read().cloned());
}

#[test]
fn the_tracker_follows_a_walking_elephant_over_300_rendered_frames() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scenarios/closed_loop_tracking.toml");
    let cfg =
        ehc::config::load(&ehc::config::default_config_path(), Some(std::path::Path::new(path))).unwrap();
    let mut app = ehc::app::sim_app(&cfg);
    app.init_resource::<Seen>().add_systems(FixedUpdate, collect.after(AssociationSystems));
    let mut sim = Simulation::from_app(app, &cfg);
    // Take off and climb (frames rendered and tracked all along), then measure 300 frames.
    sim.run_for(12.0);
    sim.app.world_mut().resource_mut::<Seen>().tracks.clear();
    sim.app.world_mut().resource_mut::<Seen>().truth.clear();
    for _ in 0..300 {
        sim.step();
    }
    let seen = sim.app.world().resource::<Seen>();
    assert_eq!(seen.truth.len(), 300, "one rendered frame per step");

    let mut good = 0;
    let mut ids = std::collections::BTreeMap::<u64, u32>::new();
    let mut sources = std::collections::BTreeMap::<&str, u32>::new();
    let mut drone_moved = Vec::new();
    for truth in &seen.truth {
        assert_eq!(truth.objects.len(), 1, "frame {}: the elephant is in view", truth.frame_id);
        let gt: PixelBox = truth.objects[0].bbox;
        drone_moved.push(gt.center().x);
        let Some(tracks) = seen.tracks.iter().find(|t| t.frame_id == truth.frame_id) else { continue };
        let best = tracks
            .tracks
            .iter()
            .filter(|t| t.confirmed)
            .max_by(|a, b| a.bbox.iou(&gt).total_cmp(&b.bbox.iou(&gt)));
        if let Some(t) = best
            && t.bbox.iou(&gt) >= 0.5
        {
            good += 1;
            *ids.entry(t.id).or_default() += 1;
            let source = match t.source {
                BoxSource::Detection => "detection",
                BoxSource::Flow => "flow",
                BoxSource::Prediction => "prediction",
            };
            *sources.entry(source).or_default() += 1;
        }
    }
    let share = good as f64 / 300.0;
    eprintln!(
        "closed loop: IoU >= 0.5 in {good}/300 frames; boxes by source {sources:?}; frames per id {ids:?}"
    );
    assert!(share >= 0.9, "IoU >= 0.5 in {good}/300 frames; sources {sources:?}, ids {ids:?}");
    // One identity for (nearly) all of it.
    let main_id_frames = ids.values().copied().max().unwrap_or(0);
    assert!(main_id_frames as f64 >= 0.9 * good as f64, "identities {ids:?}");
    // Between detections (one tile every third frame) most boxes come from flow.
    let flow = sources.get("flow").copied().unwrap_or(0);
    assert!(flow as f64 >= 0.4 * good as f64, "sources {sources:?}");
    assert!(sources.get("detection").copied().unwrap_or(0) >= 20, "sources {sources:?}");
    // The elephant really moves across the image (the drone and it both move).
    let travel = drone_moved.first().unwrap() - drone_moved.last().unwrap();
    assert!(travel.abs() > 100.0, "the elephant moved only {travel} px in the image");
}
