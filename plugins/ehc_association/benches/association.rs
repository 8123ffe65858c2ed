//! Speed of association + Kalman over the six MOT15 sequences' detections, file I/O excluded.
//!
//! `CARGO_TARGET_DIR=/work/target-assoc cargo bench -p ehc_association` prints frames per second
//! and microseconds per frame. The data is read from `$EHC_MOT15_DIR`, else `shared/data/mot15`
//! beside the repository; without it the bench says so and exits.
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use ehc_association::mot::{MOT_CLASS_ID, read_detections, read_seqinfo};
use ehc_association::{AssociationConfig, Tracker};
use ehc_core::messages::Detection;

const SEQUENCES: [&str; 6] =
    ["TUD-Campus", "ETH-Sunnyday", "ETH-Pedcross2", "ADL-Rundle-8", "Venice-2", "KITTI-17"];

/// One sequence, detections grouped by frame.
struct Sequence {
    dt_s: f64,
    frames: Vec<Vec<Detection>>,
}

fn data_dir() -> PathBuf {
    std::env::var_os("EHC_MOT15_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/mot15"))
}

fn load() -> Result<Vec<Sequence>, String> {
    let dir = data_dir();
    SEQUENCES
        .iter()
        .map(|name| {
            let seq = dir.join(name);
            let info = read_seqinfo(&seq.join("seqinfo.ini")).map_err(|e| e.to_string())?;
            let dets = read_detections(&seq.join("det/det.txt")).map_err(|e| e.to_string())?;
            let mut frames = vec![Vec::new(); info.seq_length as usize];
            for d in dets {
                let i = d.frame as usize - 1;
                if i >= frames.len() {
                    frames.resize(i + 1, Vec::new());
                }
                frames[i].push(Detection { bbox: d.bbox, class_id: MOT_CLASS_ID, score: d.score });
            }
            Ok(Sequence { dt_s: 1.0 / info.frame_rate_hz, frames })
        })
        .collect()
}

/// Track every sequence once with a fresh tracker; returns the number of confirmed track-frames.
fn track_all(sequences: &[Sequence], config: &AssociationConfig) -> usize {
    let mut confirmed = 0;
    for seq in sequences {
        let mut tracker = Tracker::new(config.clone());
        for frame in &seq.frames {
            tracker.step(seq.dt_s, black_box(frame), None);
            confirmed += tracker.tracks().filter(|t| t.confirmed && t.frames_since_detection == 0).count();
        }
    }
    confirmed
}

fn main() {
    let sequences = match load() {
        Ok(s) => s,
        Err(e) => {
            println!("association bench skipped: MOT15 data not available ({e}); set EHC_MOT15_DIR");
            return;
        }
    };
    let frames: usize = sequences.iter().map(|s| s.frames.len()).sum();
    let detections: usize = sequences.iter().flat_map(|s| &s.frames).map(Vec::len).sum();
    let config = AssociationConfig::default();
    let boxes = track_all(&sequences, &config); // warm-up
    let mut live_track_frames = 0usize;
    for seq in &sequences {
        let mut tracker = Tracker::new(config.clone());
        for frame in &seq.frames {
            tracker.step(seq.dt_s, frame, None);
            live_track_frames += tracker.len();
        }
    }
    let mut runs = 0u32;
    let start = Instant::now();
    while runs < 5 || start.elapsed() < Duration::from_secs(2) {
        black_box(track_all(&sequences, &config));
        runs += 1;
    }
    let per_run = start.elapsed() / runs;
    let us_per_frame = per_run.as_secs_f64() * 1e6 / frames as f64;
    println!(
        "association + Kalman, six MOT15 sequences: {frames} frames, {detections} detections, \
         {boxes} confirmed boxes, {:.1} live tracks per frame on average; {runs} runs",
        live_track_frames as f64 / frames as f64
    );
    println!(
        "  {:.3} ms per pass, {us_per_frame:.2} µs per frame, {:.0} frames per second",
        per_run.as_secs_f64() * 1e3,
        1e6 / us_per_frame
    );
}
