//! A campaign folder's records.
//!
//! * `campaign.json` ([`Manifest`]): which campaign the folder holds — scenario, configuration
//!   hash, first seed, total runs, shard. Written (atomically) before the first run, which also
//!   proves the folder writable before any simulation time is spent.
//! * `runs.jsonl`: one [`RunRecord`] per finished run, one line each, appended and flushed the
//!   moment the run finishes, in finishing order. A kill loses at most the runs in progress; a
//!   line cut by a kill mid-write has no newline and is dropped (and cut off on `--resume`).
//! * `tracks.jsonl`: the map's decimated tracks ([`TrackRecord`]) of the runs with index below
//!   [`MAP_RUNS`], written before their run's record (a track without a record is ignored).
//!
//! The configuration hash covers every parameter of the base configuration except `core.seed`
//! (a campaign's seeds are its first seed and run indices, recorded apart), so runs with the same
//! hash and seed are the same runs on any machine.
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use bevy::math::Vec2;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::shard::Shard;
use super::summary::RunSummary;
use crate::config::EhcConfig;
use crate::record::MapHistory;

/// `campaign.json`.
pub const MANIFEST: &str = "campaign.json";
/// `runs.jsonl`.
pub const RUNS: &str = "runs.jsonl";
/// `tracks.jsonl`.
pub const TRACKS: &str = "tracks.jsonl";
/// `summary.json`.
pub const SUMMARY: &str = "summary.json";
/// Runs (the lowest indices) whose tracks are kept for `map.png`: the map stays readable and its
/// cost bounded however many runs there are.
pub const MAP_RUNS: usize = 500;

/// `campaign.json`: which campaign a folder holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Scenario name.
    pub scenario: String,
    /// [`config_hash`] of the base configuration.
    pub config_hash: String,
    /// First seed: run `i` uses `seed + i`.
    pub seed: u64,
    /// Runs of the whole campaign.
    pub runs: usize,
    /// The slice this folder holds (`None`: all of it).
    pub shard: Option<Shard>,
    /// The scenario file the configuration came from, if known (merge reloads it by default).
    pub scenario_file: Option<PathBuf>,
    /// The base configuration file, if known.
    pub config_file: Option<PathBuf>,
    /// `--duration` given to the campaign, seconds (already inside the hash).
    pub duration_s: Option<f64>,
}

impl Manifest {
    /// The run indices this folder is to hold.
    pub fn indices(&self) -> std::ops::Range<usize> {
        self.shard.map_or(0..self.runs, |s| s.range(self.runs))
    }

    /// Read `dir/campaign.json`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not a campaign manifest", path.display()))
    }

    /// Write `dir/campaign.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let json = serde_json::to_string_pretty(self).context("serialising the manifest")?;
        crate::output::write_atomic(&dir.join(MANIFEST), (json + "\n").as_bytes())
    }

    /// An error naming the first field in which `other` is another campaign than `self`.
    pub fn same_campaign(&self, other: &Self) -> Result<(), String> {
        let differs = |what: &str, a: String, b: String| Err(format!("{what} {a} is not {b}"));
        if self.scenario != other.scenario {
            return differs("scenario", format!("{:?}", self.scenario), format!("{:?}", other.scenario));
        }
        if self.config_hash != other.config_hash {
            return differs("config hash", self.config_hash.clone(), other.config_hash.clone());
        }
        if self.seed != other.seed {
            return differs("first seed", self.seed.to_string(), other.seed.to_string());
        }
        if self.runs != other.runs {
            return differs("run count", self.runs.to_string(), other.runs.to_string());
        }
        Ok(())
    }
}

/// The hash that identifies a campaign's configuration (`core.seed` left out).
pub fn config_hash(cfg: &EhcConfig) -> String {
    let mut c = cfg.clone();
    c.core.seed = 0;
    let digest = Sha256::digest(format!("{c:?}").as_bytes());
    digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// One line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Scenario name.
    pub scenario: String,
    /// [`config_hash`] of the campaign's base configuration.
    pub config_hash: String,
    /// The run's index in the campaign (its seed is the first seed plus it).
    pub index: usize,
    /// Wall-clock seconds the run took (not reproducible; never in `summary.json`).
    pub wall_seconds: f64,
    /// The run's summary line.
    pub run: RunSummary,
}

/// One line of `tracks.jsonl`: a run's decimated tracks for the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackRecord {
    /// The run's seed.
    pub seed: u64,
    /// Drone ground positions, one per simulated second.
    pub drone: Vec<[f32; 2]>,
    /// Per elephant: family and ground positions.
    pub elephants: Vec<(usize, Vec<[f32; 2]>)>,
}

impl TrackRecord {
    /// The tracks of `history` for run `seed`.
    pub fn new(seed: u64, history: &MapHistory) -> Self {
        let points = |v: &[Vec2]| v.iter().map(|p| p.to_array()).collect();
        Self {
            seed,
            drone: points(&history.drone),
            elephants: history.elephants.iter().map(|(f, t)| (*f, points(t))).collect(),
        }
    }

    /// Back to a map history.
    pub fn history(&self) -> MapHistory {
        let points = |v: &[[f32; 2]]| v.iter().map(|p| Vec2::from_array(*p)).collect();
        MapHistory {
            drone: points(&self.drone),
            elephants: self.elephants.iter().map(|(f, t)| (*f, points(t))).collect(),
        }
    }
}

/// Where one whole line of a `.jsonl` file lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineAt {
    /// 1-based line number.
    pub line: usize,
    /// Byte offset of the line.
    pub offset: u64,
    /// Bytes, without the newline.
    pub len: usize,
}

/// Visit every whole line of `path` (a missing file has none) with its place; returns the byte
/// length of the whole lines, so a cut last line (a kill mid-write) can be found and dropped.
pub fn for_each_line(path: &Path, mut visit: impl FnMut(LineAt, &str) -> Result<()>) -> Result<u64> {
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let (mut buf, mut offset, mut line) = (String::new(), 0u64, 0usize);
    loop {
        buf.clear();
        let n = reader.read_line(&mut buf).with_context(|| format!("reading {}", path.display()))?;
        if n == 0 || !buf.ends_with('\n') {
            if n > 0 {
                log::warn!(
                    "{}: the last line is cut (a run killed mid-write); it is ignored",
                    path.display()
                );
            }
            return Ok(offset);
        }
        line += 1;
        let text = buf.trim_end_matches('\n');
        if !text.trim().is_empty() {
            visit(LineAt { line, offset, len: text.len() }, text)?;
        }
        offset += n as u64;
    }
}

/// Parse one line of `path` as `T`, the error naming the file and line.
pub fn parse_line<T: serde::de::DeserializeOwned>(path: &Path, at: LineAt, text: &str) -> Result<T> {
    serde_json::from_str(text)
        .with_context(|| format!("{}:{}: not a campaign record", path.display(), at.line))
}

/// Read the line at `at` of the open `file`.
pub fn read_line_at(file: &File, at: LineAt) -> std::io::Result<String> {
    use std::os::unix::fs::FileExt;
    let mut bytes = vec![0; at.len];
    file.read_exact_at(&mut bytes, at.offset)?;
    String::from_utf8(bytes).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
}

/// The appending side of a campaign folder: records written as runs finish.
pub struct Appender {
    runs: File,
    tracks: File,
    dir: PathBuf,
}

impl Appender {
    /// Open `dir`'s `runs.jsonl` and `tracks.jsonl` for appending, first cutting off any cut
    /// last line (so the next record starts on a line of its own).
    pub fn open(dir: &Path) -> Result<Self> {
        let open = |name: &str| -> Result<File> {
            let path = dir.join(name);
            let whole = for_each_line(&path, |_, _| Ok(()))?;
            let mut f = OpenOptions::new()
                .create(true)
                .read(true)
                .write(true)
                .truncate(false)
                .open(&path)
                .with_context(|| format!("cannot write {}", path.display()))?;
            if f.metadata().map(|m| m.len()).unwrap_or(0) > whole {
                f.set_len(whole)
                    .with_context(|| format!("cutting the cut last line of {}", path.display()))?;
            }
            f.seek(SeekFrom::End(0)).with_context(|| format!("seeking {}", path.display()))?;
            Ok(f)
        };
        Ok(Self { runs: open(RUNS)?, tracks: open(TRACKS)?, dir: dir.to_path_buf() })
    }

    /// Append `record` (and its tracks, if kept for the map), each as one write of one line.
    pub fn append(&mut self, record: &RunRecord, track: Option<&TrackRecord>) -> Result<()> {
        if let Some(t) = track {
            let line = serde_json::to_string(t).context("serialising a track")? + "\n";
            self.tracks
                .write_all(line.as_bytes())
                .and_then(|()| self.tracks.flush())
                .with_context(|| format!("appending to {}", self.dir.join(TRACKS).display()))?;
        }
        let line = serde_json::to_string(record).context("serialising a run record")? + "\n";
        self.runs
            .write_all(line.as_bytes())
            .and_then(|()| self.runs.flush())
            .with_context(|| format!("appending to {}", self.dir.join(RUNS).display()))
    }

    /// Sync both files to disk.
    pub fn sync(&self) -> Result<()> {
        self.runs.sync_data().and_then(|()| self.tracks.sync_data()).context("syncing the campaign records")
    }
}

/// Whether `dir` holds outputs of an earlier campaign, and which file says so.
pub fn earlier_campaign(dir: &Path) -> Option<PathBuf> {
    [MANIFEST, RUNS, SUMMARY].iter().map(|n| dir.join(n)).find(|p| p.exists())
}

/// `seeds` as compact ranges, e.g. `3, 7-9, 12` (at most `limit` ranges, then how many more).
pub fn seed_ranges(seeds: &[u64], limit: usize) -> String {
    let mut ranges: Vec<(u64, u64)> = Vec::new();
    for &s in seeds {
        match ranges.last_mut() {
            Some((_, hi)) if *hi + 1 == s => *hi = s,
            _ => ranges.push((s, s)),
        }
    }
    let mut text: Vec<String> = ranges
        .iter()
        .take(limit)
        .map(|&(a, b)| if a == b { a.to_string() } else { format!("{a}-{b}") })
        .collect();
    if ranges.len() > limit {
        text.push(format!("and {} more ranges", ranges.len() - limit));
    }
    text.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_last_line_is_ignored_then_cut_off_before_appending() {
        let dir = std::env::temp_dir().join(format!("ehc-records-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(RUNS), "{\"a\":1}\n{\"a\":2}\n{\"a\":").unwrap();
        let mut seen = Vec::new();
        let whole = for_each_line(&dir.join(RUNS), |at, text| {
            seen.push((at.line, text.to_string()));
            Ok(())
        })
        .unwrap();
        assert_eq!(seen, [(1, "{\"a\":1}".to_string()), (2, "{\"a\":2}".to_string())]);
        assert_eq!(whole, 16);
        let mut a = Appender::open(&dir).unwrap();
        a.runs.write_all(b"{\"a\":3}\n").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join(RUNS)).unwrap(), "{\"a\":1}\n{\"a\":2}\n{\"a\":3}\n");
    }

    #[test]
    fn seed_ranges_are_compact() {
        assert_eq!(seed_ranges(&[3, 7, 8, 9, 12], 10), "3, 7-9, 12");
        assert_eq!(seed_ranges(&[1, 3, 5], 2), "1, 3, and 1 more ranges");
    }
}
