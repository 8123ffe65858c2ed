//! `ehc campaign merge`: the shards of one campaign joined into the folder one process would
//! have written.
//!
//! Checks, each failing with the folder that breaks it: every shard is of the same campaign
//! (scenario, configuration hash, first seed, run count) and of the configuration given; no seed
//! is recorded twice (within or across shards); every seed of the campaign is recorded (the
//! missing ones are listed). The output folder gets `campaign.json` (no shard), `runs.jsonl` and
//! `tracks.jsonl` in seed order, then the summary and plots computed exactly as
//! [`super::run_campaign`] computes them.
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::records::{self, LineAt, MAP_RUNS, Manifest, RunRecord, TrackRecord, config_hash, seed_ranges};
use super::summary::{FolderSummary, summarise_folder};
use crate::config::EhcConfig;
use crate::output::AtomicFile;

/// What a merge produced.
pub struct MergeOutput {
    /// The merged folder's summary.
    pub folder: FolderSummary,
    /// Shards merged.
    pub shards: usize,
    /// Wall-clock seconds the runs took, summed over every record (core-seconds of simulation).
    pub run_seconds: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Merge the campaign folders `dirs` of the campaign of `base` into `out`.
pub fn merge_campaigns(dirs: &[PathBuf], base: &EhcConfig, out: &Path, plots: bool) -> Result<MergeOutput> {
    if dirs.is_empty() {
        bail!("merge: give at least one shard folder");
    }
    let manifests: Vec<Manifest> = dirs.iter().map(|d| Manifest::read(d)).collect::<Result<_>>()?;
    let first = &manifests[0];
    for (dir, m) in dirs.iter().zip(&manifests).skip(1) {
        m.same_campaign(first).map_err(|why| {
            anyhow::anyhow!(
                "merge: {} is another campaign than {}: its {why}",
                dir.display(),
                dirs[0].display()
            )
        })?;
    }
    let hash = config_hash(base);
    if hash != first.config_hash {
        bail!(
            "merge: the shards ran configuration hash {}, but the configuration given hashes to {hash} \
             (another --scenario, --config or --duration than the shards')",
            first.config_hash
        );
    }
    let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    for d in dirs {
        if std::path::absolute(d).is_ok_and(|d| d == out_abs) {
            bail!("merge: --out {} is one of the shard folders", out.display());
        }
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output directory {}", out.display()))?;
    if let Some(file) = records::earlier_campaign(out) {
        bail!(
            "merge: {} holds an earlier campaign ({}): choose another --out",
            out.display(),
            file.display()
        );
    }

    // Every record's place, by seed, across the shards.
    let mut index: Vec<(u64, usize, LineAt)> = Vec::new();
    let mut run_seconds = 0.0;
    for (k, (dir, m)) in dirs.iter().zip(&manifests).enumerate() {
        let path = dir.join(records::RUNS);
        records::for_each_line(&path, |at, text| {
            let r: RunRecord = records::parse_line(&path, at, text)?;
            if r.config_hash != m.config_hash
                || r.index >= m.runs
                || r.run.draw.seed != m.seed.wrapping_add(r.index as u64)
            {
                bail!(
                    "{}:{}: run {} (seed {}) is not a run of this campaign",
                    path.display(),
                    at.line,
                    r.index,
                    r.run.draw.seed
                );
            }
            run_seconds += r.wall_seconds;
            index.push((r.run.draw.seed, k, at));
            Ok(())
        })?;
    }
    index.sort_by_key(|(seed, k, at)| (*seed, *k, at.line));
    if let Some(w) = index.windows(2).find(|w| w[0].0 == w[1].0) {
        let place = |(_, k, at): &(u64, usize, LineAt)| {
            format!("{}:{}", dirs[*k].join(records::RUNS).display(), at.line)
        };
        bail!(
            "merge: seed {} is recorded twice ({} and {}): the shards overlap",
            w[0].0,
            place(&w[0]),
            place(&w[1])
        );
    }
    if index.len() != first.runs {
        let mut missing = Vec::new();
        let mut recorded = index.iter().map(|(s, _, _)| *s).peekable();
        for i in 0..first.runs as u64 {
            let seed = first.seed.wrapping_add(i);
            if recorded.peek() == Some(&seed) {
                recorded.next();
            } else {
                missing.push(seed);
            }
        }
        bail!(
            "merge: {} of the campaign's {} runs are missing (seeds {}); run the shards that hold them \
             (with --resume) and merge again",
            missing.len(),
            first.runs,
            seed_ranges(&missing, 12)
        );
    }

    // The merged folder: records in seed order, then the summary as one process writes it.
    let manifest = Manifest { shard: None, ..first.clone() };
    manifest.write(out)?;
    let files: Vec<File> = dirs
        .iter()
        .map(|d| {
            File::open(d.join(records::RUNS))
                .with_context(|| format!("reading {}", d.join(records::RUNS).display()))
        })
        .collect::<Result<_>>()?;
    let runs_path = out.join(records::RUNS);
    let mut runs = AtomicFile::create(&runs_path)?;
    for (_, k, at) in &index {
        let line = records::read_line_at(&files[*k], *at)
            .with_context(|| format!("reading {}", dirs[*k].display()))?;
        writeln!(runs, "{line}").with_context(|| format!("writing {}", runs_path.display()))?;
    }
    runs.commit()?;
    copy_map_tracks(dirs, &manifest, out)?;
    let folder = summarise_folder(out, &manifest, base.mission.failsafe.battery_reserve)?;
    let files = folder.write(out, base, plots)?;
    Ok(MergeOutput { folder, shards: dirs.len(), run_seconds, files })
}

/// The map runs' tracks of every shard, into `out/tracks.jsonl` in seed order (the latest line of
/// a seed within its shard wins, as when one folder is summarised).
fn copy_map_tracks(dirs: &[PathBuf], manifest: &Manifest, out: &Path) -> Result<()> {
    let mut tracks = std::collections::BTreeMap::new();
    for dir in dirs {
        let path = dir.join(records::TRACKS);
        records::for_each_line(&path, |at, text| {
            let t: TrackRecord = records::parse_line(&path, at, text)?;
            if t.seed.wrapping_sub(manifest.seed) < MAP_RUNS as u64 {
                tracks.insert(t.seed, text.to_string());
            }
            Ok(())
        })?;
    }
    let path = out.join(records::TRACKS);
    let mut w = AtomicFile::create(&path)?;
    for line in tracks.values() {
        writeln!(w, "{line}").with_context(|| format!("writing {}", path.display()))?;
    }
    w.commit()
}
