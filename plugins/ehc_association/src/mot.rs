//! MOTChallenge files: read detections and `seqinfo.ini`, track a sequence, write results.
//!
//! * Detections (`det/det.txt`): one per line, `frame,id,bb_left,bb_top,width,height,conf,x,y,z`,
//!   frames 1-based, `id = -1`, the world coordinates `x,y,z` ignored (and optional).
//! * `seqinfo.ini`: the `[Sequence]` section's `name`, `frameRate`, `seqLength`, `imWidth`,
//!   `imHeight`, and, if present, `imDir` and `imExt` (where the frames are, for the flow
//!   pipeline).
//! * Results: `frame,id,bb_left,bb_top,width,height,conf,-1,-1,-1`, frames 1-based, sorted by
//!   frame then id: what TrackEval and the MOTChallenge devkit read.
//!
//! A sequence is tracked frame by frame with Δt = 1 / `frameRate`. A frame's result holds the
//! tracks that are confirmed and were matched to a detection in that frame (the filtered box,
//! not the raw detection), as SORT reports them; coasting tracks are kept internally for
//! re-association but not written, because on MOT15 their predicted boxes cost more false
//! positives than they recover misses. Nothing is written retroactively for the frames in which
//! a track was still tentative: the output is what the tracker knew at that frame.
//!
//! Every error names the file and, for a bad line, its 1-based line number.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ehc_core::messages::{Detection, PixelBox};

use crate::config::AssociationConfig;
use crate::tracker::Tracker;

/// MOTChallenge has one class; it is tracked under this (COCO "person") class id.
pub const MOT_CLASS_ID: u16 = 0;

/// A MOTChallenge file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum MotError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A malformed line.
    #[error("{path}:{line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A missing or malformed `seqinfo.ini` key.
    #[error("{path}: key `{key}`: {message}")]
    SeqInfo {
        /// The file.
        path: PathBuf,
        /// The key at fault.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// What `seqinfo.ini` says about a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqInfo {
    /// Sequence name, e.g. `TUD-Campus`.
    pub name: String,
    /// Frames per second.
    pub frame_rate_hz: f64,
    /// Number of frames (frames are 1..=seq_length).
    pub seq_length: u32,
    /// Image width, pixels.
    pub image_width_px: u32,
    /// Image height, pixels.
    pub image_height_px: u32,
    /// `imDir`: the frames' folder inside the sequence folder (`img1` in MOTChallenge), if given.
    pub image_dir: Option<String>,
    /// `imExt`: the frame files' extension with its dot (`.jpg` in MOTChallenge, `.png` in the
    /// sequences `ehc render` writes), if given.
    pub image_ext: Option<String>,
}

/// One detection line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotDetection {
    /// 1-based frame number.
    pub frame: u32,
    /// The box, pixels.
    pub bbox: PixelBox,
    /// Detector confidence.
    pub score: f32,
}

/// One result line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotResult {
    /// 1-based frame number.
    pub frame: u32,
    /// Track id (≥ 1).
    pub id: u64,
    /// The tracked box, pixels.
    pub bbox: PixelBox,
    /// Score of the detection matched in this frame.
    pub score: f32,
}

fn read_text(path: &Path) -> Result<String, MotError> {
    use ehc_core::limits::{LimitError, MAX_TEXT_BYTES, read_text_bounded};
    read_text_bounded(path, MAX_TEXT_BYTES).map_err(|e| match e {
        LimitError::Read { source, .. } => MotError::Io { path: path.to_path_buf(), source },
        other => MotError::Io { path: path.to_path_buf(), source: std::io::Error::other(other.to_string()) },
    })
}

/// Read a MOTChallenge `seqinfo.ini`.
pub fn read_seqinfo(path: &Path) -> Result<SeqInfo, MotError> {
    parse_seqinfo(&read_text(path)?, path)
}

/// Parse the text of a `seqinfo.ini`; `path` is only used in errors.
pub fn parse_seqinfo(text: &str, path: &Path) -> Result<SeqInfo, MotError> {
    let key_error =
        |key: &str, message: String| MotError::SeqInfo { path: path.to_path_buf(), key: key.into(), message };
    let mut in_sequence = false;
    let mut found: [Option<&str>; 7] = [None; 7];
    const KEYS: [&str; 7] = ["name", "frameRate", "seqLength", "imWidth", "imHeight", "imDir", "imExt"];
    for raw in text.lines() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with(';') || line.starts_with('#') {
            continue;
        }
        if line.starts_with('[') {
            in_sequence = line.eq_ignore_ascii_case("[sequence]");
            continue;
        }
        if !in_sequence {
            continue;
        }
        if let Some((k, v)) = line.split_once('=')
            && let Some(slot) = KEYS.iter().position(|key| key.eq_ignore_ascii_case(k.trim()))
        {
            found[slot] = Some(v.trim());
        }
    }
    let get =
        |i: usize| found[i].ok_or_else(|| key_error(KEYS[i], "missing from the [Sequence] section".into()));
    let positive_int = |i: usize| -> Result<u32, MotError> {
        let v = get(i)?;
        match v.parse::<u32>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(key_error(KEYS[i], format!("`{v}` is not a positive integer"))),
        }
    };
    let name = get(0)?.to_string();
    let rate_text = get(1)?;
    let frame_rate_hz = match rate_text.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => r,
        _ => return Err(key_error(KEYS[1], format!("`{rate_text}` is not a positive number"))),
    };
    Ok(SeqInfo {
        name,
        frame_rate_hz,
        seq_length: positive_int(2)?,
        image_width_px: positive_int(3)?,
        image_height_px: positive_int(4)?,
        image_dir: found[5].filter(|v| !v.is_empty()).map(str::to_string),
        image_ext: found[6].filter(|v| !v.is_empty()).map(str::to_string),
    })
}

/// Read a MOTChallenge detection file.
pub fn read_detections(path: &Path) -> Result<Vec<MotDetection>, MotError> {
    parse_detections(&read_text(path)?, path)
}

/// Parse the text of a detection file; `path` is only used in errors. Blank lines are skipped.
pub fn parse_detections(text: &str, path: &Path) -> Result<Vec<MotDetection>, MotError> {
    let mut out = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let bad = |message: String| MotError::Line { path: path.to_path_buf(), line: index + 1, message };
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < 7 {
            return Err(bad(format!(
                "{} fields, expected at least 7 (frame,id,bb_left,bb_top,width,height,conf): `{line}`",
                fields.len()
            )));
        }
        const NAMES: [&str; 7] = ["frame", "id", "bb_left", "bb_top", "width", "height", "conf"];
        let mut numbers = [0.0f64; 7];
        for (k, name) in NAMES.iter().enumerate() {
            numbers[k] = match fields[k].parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => {
                    return Err(bad(format!(
                        "field {} ({name}) `{}` is not a finite number",
                        k + 1,
                        fields[k]
                    )));
                }
            };
        }
        let [frame, _id, left, top, width, height, conf] = numbers;
        if frame < 1.0 || frame.fract() != 0.0 || frame > f64::from(u32::MAX) {
            return Err(bad(format!("frame `{}` is not an integer ≥ 1", fields[0])));
        }
        if width < 0.0 || height < 0.0 {
            return Err(bad(format!("negative box size {width}×{height}")));
        }
        out.push(MotDetection {
            frame: frame as u32,
            bbox: PixelBox {
                x_min: left as f32,
                y_min: top as f32,
                x_max: (left + width) as f32,
                y_max: (top + height) as f32,
            },
            score: conf as f32,
        });
    }
    Ok(out)
}

/// Track one sequence: frames `1..=max(seq_length, last detection frame)` at Δt = 1/frameRate.
/// Returns result rows sorted by frame, then id (see the module docs for what is written).
pub fn track_sequence(
    detections: &[MotDetection],
    seqinfo: &SeqInfo,
    config: &AssociationConfig,
) -> Vec<MotResult> {
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by_key(|&i| detections[i].frame);
    let last_frame = detections.iter().map(|d| d.frame).max().unwrap_or(0).max(seqinfo.seq_length);
    let dt_s = 1.0 / seqinfo.frame_rate_hz;
    let mut tracker = Tracker::new(config.clone());
    let mut frame_detections: Vec<Detection> = Vec::new();
    let mut results = Vec::new();
    let mut next = 0;
    for frame in 1..=last_frame {
        frame_detections.clear();
        while next < order.len() && detections[order[next]].frame == frame {
            let d = &detections[order[next]];
            frame_detections.push(Detection { bbox: d.bbox, class_id: MOT_CLASS_ID, score: d.score });
            next += 1;
        }
        tracker.step(dt_s, &frame_detections, None);
        let first = results.len();
        results.extend(
            tracker
                .tracks_with_scores()
                .filter(|(t, _)| t.confirmed && t.frames_since_detection == 0)
                .map(|(t, score)| MotResult { frame, id: t.id, bbox: t.bbox, score }),
        );
        results[first..].sort_by_key(|r| r.id);
    }
    results
}

/// Format result rows as MOTChallenge text.
pub fn format_results(results: &[MotResult]) -> String {
    let mut text = String::with_capacity(results.len() * 48);
    for r in results {
        let b = &r.bbox;
        // Writing to a String cannot fail.
        let _ = writeln!(
            text,
            "{},{},{:.2},{:.2},{:.2},{:.2},{:.4},-1,-1,-1",
            r.frame,
            r.id,
            b.x_min,
            b.y_min,
            b.width(),
            b.height(),
            r.score
        );
    }
    text
}

/// Write result rows to `path` in MOTChallenge format.
pub fn write_results(path: &Path, results: &[MotResult]) -> Result<(), MotError> {
    std::fs::write(path, format_results(results))
        .map_err(|source| MotError::Io { path: path.to_path_buf(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEQINFO: &str = "[Sequence]\nname=TUD-Campus\nimDir=img1\nframeRate=25\nseqLength=71\n\
                           imWidth=640\nimHeight=480\nimExt=.jpg\n";

    #[test]
    fn parses_seqinfo() {
        let info = parse_seqinfo(SEQINFO, Path::new("seqinfo.ini")).expect("valid");
        assert_eq!(
            info,
            SeqInfo {
                name: "TUD-Campus".into(),
                frame_rate_hz: 25.0,
                seq_length: 71,
                image_width_px: 640,
                image_height_px: 480,
                image_dir: Some("img1".into()),
                image_ext: Some(".jpg".into()),
            }
        );
    }

    #[test]
    fn seqinfo_errors_name_file_and_key() {
        let cases = [
            (SEQINFO.replace("frameRate=25\n", ""), "frameRate", "missing"),
            (SEQINFO.replace("seqLength=71", "seqLength=-3"), "seqLength", "-3"),
            (SEQINFO.replace("frameRate=25", "frameRate=fast"), "frameRate", "fast"),
            (SEQINFO.replace("[Sequence]", "[Other]"), "name", "missing"),
        ];
        for (text, key, detail) in cases {
            let err = parse_seqinfo(&text, Path::new("seq/seqinfo.ini")).unwrap_err().to_string();
            assert!(err.contains("seq/seqinfo.ini") && err.contains(key) && err.contains(detail), "{err}");
        }
    }

    #[test]
    fn parses_detections() {
        let text = "1,-1,281.931,187.466,79.93,209.537,0.997784,-1,-1,-1\n\n2,-1,10,20,30,40,0.5\n";
        let dets = parse_detections(text, Path::new("det.txt")).expect("valid");
        assert_eq!(dets.len(), 2);
        assert_eq!(dets[0].frame, 1);
        assert!((dets[0].bbox.x_max - (281.931 + 79.93)).abs() < 1e-3);
        assert_eq!(dets[1].bbox, PixelBox { x_min: 10.0, y_min: 20.0, x_max: 40.0, y_max: 60.0 });
        assert_eq!(dets[1].score, 0.5);
    }

    #[test]
    fn detection_errors_name_file_line_and_field() {
        let good = "1,-1,1,2,3,4,0.9,-1,-1,-1\n";
        let cases = [
            ("1,-1,1,2,3\n", "5 fields"),
            ("1,-1,1,two,3,4,0.9,-1,-1,-1\n", "bb_top"),
            ("0,-1,1,2,3,4,0.9,-1,-1,-1\n", "frame"),
            ("1.5,-1,1,2,3,4,0.9,-1,-1,-1\n", "frame"),
            ("1,-1,1,2,-3,4,0.9,-1,-1,-1\n", "negative"),
            ("1,-1,1,2,3,4,nan,-1,-1,-1\n", "conf"),
        ];
        for (bad, detail) in cases {
            let text = format!("{good}{good}{bad}");
            let err = parse_detections(&text, Path::new("ADL/det/det.txt")).unwrap_err().to_string();
            assert!(err.starts_with("ADL/det/det.txt:3:"), "{err}");
            assert!(err.contains(detail), "{err}");
        }
        let err = read_detections(Path::new("/nonexistent/det.txt")).unwrap_err().to_string();
        assert!(err.contains("/nonexistent/det.txt"), "{err}");
    }

    #[test]
    fn tracks_a_sequence_and_round_trips_results() {
        // One object walking right for 10 frames, listed out of order, plus a frame gap at the end.
        let info = SeqInfo { seq_length: 12, ..parse_seqinfo(SEQINFO, Path::new("s")).expect("valid") };
        let mut text = String::new();
        for frame in (1..=10).rev() {
            let _ = writeln!(text, "{frame},-1,{},100,40,90,0.95,-1,-1,-1", 100 + 3 * frame);
        }
        let dets = parse_detections(&text, Path::new("det.txt")).expect("valid");
        let results = track_sequence(&dets, &info, &AssociationConfig::default());
        let confirm = AssociationConfig::default().confirm_hits;
        let frames: Vec<u32> = results.iter().map(|r| r.frame).collect();
        assert_eq!(frames, (confirm..=10).collect::<Vec<_>>());
        assert!(results.iter().all(|r| r.id == 1));
        let out = format_results(&results);
        let first = out.lines().next().expect("a line");
        assert!(first.starts_with(&format!("{confirm},1,")) && first.ends_with(",-1,-1,-1"), "{first}");
        // The output is itself a valid detection file.
        let back = parse_detections(&out, Path::new("out.txt")).expect("parsable");
        assert_eq!(back.len(), results.len());
        assert!((back[0].bbox.x_min - results[0].bbox.x_min).abs() < 0.01);
    }
}
