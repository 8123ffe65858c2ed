//! Run the tracker on MOTChallenge files.
//!
//! ```text
//! cargo run --release -p ehc_association --example track_mot -- \
//!     --det DET.txt --seqinfo seqinfo.ini --out RESULT.txt [--set key=value ...]
//! cargo run --release -p ehc_association --example track_mot -- \
//!     --mot-dir DIR --out-dir DIR [--set key=value ...]
//! ```
//! The second form tracks every `DIR/<seq>/{det/det.txt,seqinfo.ini}` into `OUT/<seq>.txt`.
//! `--set` overrides one `[association]` key (TOML value syntax), e.g. `--set max_age_frames=5`.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ehc_association::AssociationConfig;
use ehc_association::mot::{read_detections, read_seqinfo, track_sequence, write_results};
use ehc_core::{Validate, Validator};

#[derive(Default)]
struct Args {
    det: Option<PathBuf>,
    seqinfo: Option<PathBuf>,
    out: Option<PathBuf>,
    mot_dir: Option<PathBuf>,
    out_dir: Option<PathBuf>,
    overrides: Vec<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args::default();
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--det" => args.det = Some(value()?.into()),
            "--seqinfo" => args.seqinfo = Some(value()?.into()),
            "--out" => args.out = Some(value()?.into()),
            "--mot-dir" => args.mot_dir = Some(value()?.into()),
            "--out-dir" => args.out_dir = Some(value()?.into()),
            "--set" => args.overrides.push(value()?),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(args)
}

fn config_with(overrides: &[String]) -> Result<AssociationConfig, String> {
    let mut table: toml::Table =
        toml::Table::try_from(AssociationConfig::default()).map_err(|e| e.to_string())?;
    for o in overrides {
        let (key, value) = o.split_once('=').ok_or_else(|| format!("--set `{o}`: expected key=value"))?;
        let parsed: toml::Table = format!("v = {value}").parse().map_err(|e| format!("--set `{o}`: {e}"))?;
        let v = parsed.get("v").cloned().ok_or_else(|| format!("--set `{o}`: no value"))?;
        table.insert(key.trim().to_string(), v);
    }
    let config: AssociationConfig = table.try_into().map_err(|e: toml::de::Error| e.to_string())?;
    let mut v = Validator::new();
    config.validate(&mut v);
    let issues = v.into_issues();
    if !issues.is_empty() {
        return Err(issues
            .iter()
            .map(|i| format!("{}: {}", i.key, i.message))
            .collect::<Vec<_>>()
            .join("; "));
    }
    Ok(config)
}

fn run_one(det: &Path, seqinfo: &Path, out: &Path, config: &AssociationConfig) -> Result<usize, String> {
    let info = read_seqinfo(seqinfo).map_err(|e| e.to_string())?;
    let detections = read_detections(det).map_err(|e| e.to_string())?;
    let results = track_sequence(&detections, &info, config);
    write_results(out, &results).map_err(|e| e.to_string())?;
    Ok(results.len())
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let config = config_with(&args.overrides)?;
    match (&args.det, &args.seqinfo, &args.out, &args.mot_dir, &args.out_dir) {
        (Some(det), Some(seqinfo), Some(out), None, None) => {
            let n = run_one(det, seqinfo, out, &config)?;
            eprintln!("{}: {n} boxes", out.display());
        }
        (None, None, None, Some(dir), Some(out_dir)) => {
            std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
            let mut seqs: Vec<PathBuf> = std::fs::read_dir(dir)
                .map_err(|e| format!("{}: {e}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("seqinfo.ini").is_file())
                .collect();
            seqs.sort();
            for seq in seqs {
                let name = seq.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                let out = out_dir.join(format!("{name}.txt"));
                let n = run_one(&seq.join("det/det.txt"), &seq.join("seqinfo.ini"), &out, &config)?;
                eprintln!("{}: {n} boxes", out.display());
            }
        }
        _ => {
            return Err(
                "usage: track_mot --det DET.txt --seqinfo seqinfo.ini --out RESULT.txt [--set k=v]... \
                        | track_mot --mot-dir DIR --out-dir DIR [--set k=v]..."
                    .into(),
            );
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("track_mot: {e}");
            ExitCode::FAILURE
        }
    }
}
