//! `ehc bench campaign-merge`: shards of synthetic per-run records, written then merged, to
//! measure the merge's time and memory at cluster scale without simulating anything.
//!
//! The records are drawn from the campaign's own randomisation (the real draws of each seed) with
//! outcome figures from a seeded stream, so they exercise every aggregate; the first
//! [`MAP_RUNS`](super::records::MAP_RUNS) runs get short synthetic tracks for the map.
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use rand::Rng;

use super::randomized;
use super::records::{self, MAP_RUNS, Manifest, RunRecord, TrackRecord, config_hash};
use super::shard::Shard;
use super::summary::RunSummary;
use crate::config::EhcConfig;

/// Write `shards` shard folders `dir/shard-K` of a synthetic `runs`-run campaign of `base`.
pub fn write_synthetic_shards(
    dir: &Path,
    base: &EhcConfig,
    runs: usize,
    shards: usize,
    seed: u64,
) -> Result<()> {
    let hash = config_hash(base);
    let mut rng = ehc_core::SeededRng::new(seed).stream("bench-campaign-merge");
    for index in 0..shards {
        let shard = Shard { index, count: shards };
        let out = dir.join(format!("shard-{index}"));
        std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
        let manifest = Manifest {
            scenario: base.scenario.name.clone(),
            config_hash: hash.clone(),
            seed,
            runs,
            shard: Some(shard),
            scenario_file: None,
            config_file: None,
            duration_s: None,
        };
        manifest.write(&out)?;
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(out.join(records::RUNS))
                .with_context(|| format!("writing {}", out.display()))?,
        );
        let mut tracks = std::io::BufWriter::new(
            std::fs::File::create(out.join(records::TRACKS))
                .with_context(|| format!("writing {}", out.display()))?,
        );
        for i in shard.range(runs) {
            let (_, draw) = randomized(base, seed, i as u64);
            let expelled = rng.random_bool(0.97);
            let run = RunSummary {
                draw,
                expelled,
                time_to_expel_s: expelled.then(|| rng.random_range(60.0..900.0)),
                min_distance_m: Some(rng.random_range(12.0..40.0)),
                battery_min: rng.random_range(0.3..0.9),
                charge_used: rng.random_range(0.1..0.7),
                airborne_s: rng.random_range(200.0..900.0),
                crashed: false,
                failsafes: if rng.random_bool(0.05) { vec!["geofence".into()] } else { Vec::new() },
                trajectory_match: Some(rng.random_range(0.8..1.0)),
                mean_standoff_error_m: Some(rng.random_range(0.2..2.0)),
                sim_seconds: rng.random_range(300.0..1800.0),
                ended_because: "mission_complete".into(),
                error: None,
            };
            if i < MAP_RUNS {
                let walk = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<[f32; 2]> {
                    let mut p = [rng.random_range(-600.0..600.0), rng.random_range(-600.0..600.0)];
                    (0..60)
                        .map(|_| {
                            p[0] += rng.random_range(-5.0..5.0);
                            p[1] += rng.random_range(-5.0..5.0);
                            p
                        })
                        .collect()
                };
                let t = TrackRecord {
                    seed: run.draw.seed,
                    drone: walk(&mut rng),
                    elephants: vec![(0, walk(&mut rng))],
                };
                writeln!(tracks, "{}", serde_json::to_string(&t)?)?;
            }
            let record = RunRecord {
                scenario: base.scenario.name.clone(),
                config_hash: hash.clone(),
                index: i,
                wall_seconds: rng.random_range(0.5..2.0),
                run,
            };
            writeln!(w, "{}", serde_json::to_string(&record)?)
                .with_context(|| format!("writing {}", out.display()))?;
        }
        w.flush()?;
        tracks.flush()?;
    }
    Ok(())
}
