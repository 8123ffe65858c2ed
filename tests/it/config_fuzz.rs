//! Fuzzing the configuration loader: mutated scenario overlays (bytes, tokens and values such
//! as NaN, infinities, 1e9, negative and huge integers, duplicated and deleted lines) parsed,
//! merged onto the base configuration and checked exactly as `ehc sim` loads them.
//!
//! The oracle holds for any text: the loader never panics; a refusal names the overlay file and,
//! when the TOML parses, the key at fault; an accepted overlay passes validation, so its
//! numbers are finite.
//!
//! The seed and the number of cases come from `EHC_FUZZ_SEED` and `EHC_FUZZ_CASES` (the fast
//! suite runs a few thousand; `scripts/fuzz-long.sh` ten million).
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use ehc::config::{EhcConfig, default_config_path, project_root};
use ehc_core::config::{ConfigError, Validate, Validator, from_table, merge_tables, read_table};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SEED: u64 = 0x7011_C0F6;
const CASES: u64 = 3_000;

fn env_u64(name: &str) -> Option<u64> {
    let v = std::env::var(name).ok()?;
    let v = v.trim();
    match v.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => v.parse().ok(),
    }
}

const VALUES: [&str; 14] = [
    "nan",
    "inf",
    "-inf",
    "1e9",
    "-1e9",
    "-1",
    "0",
    "1e-30",
    "18446744073709551616",
    "-9223372036854775809",
    "\"\"",
    "[]",
    "{}",
    "true",
];

/// One to four mutations of the overlay's text.
fn mutate(rng: &mut ChaCha8Rng, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..rng.random_range(1..=4) {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let i = rng.random_range(0..lines.len());
        match rng.random_range(0..8) {
            // A value replaced by a hostile one.
            0..=3 => {
                if let Some((key, _)) = lines[i].split_once('=') {
                    lines[i] = format!("{key}= {}", VALUES[rng.random_range(0..VALUES.len())]);
                }
            }
            4 => {
                lines.remove(i);
            }
            5 => {
                let copy = lines[i].clone();
                lines.insert(rng.random_range(0..=lines.len()), copy);
            }
            6 => {
                // A byte flipped or inserted.
                let mut b = lines[i].clone().into_bytes();
                let at = rng.random_range(0..=b.len());
                if at < b.len() && rng.random_bool(0.5) {
                    b[at] ^= 1 << rng.random_range(0..7);
                } else {
                    b.insert(at, b"[]=\"'.,#\n{}"[rng.random_range(0..11)]);
                }
                lines[i] = String::from_utf8_lossy(&b).into_owned();
            }
            _ => {
                // A number scaled.
                if let Some((key, v)) = lines[i].split_once('=')
                    && let Ok(x) = v.split_whitespace().next().unwrap_or("").parse::<f64>()
                {
                    lines[i] = format!("{key}= {:?}", x * [1e6, -1.0, 1e-6, 0.0][rng.random_range(0..4)]);
                }
            }
        }
    }
    lines.join("\n")
}

/// The first non-finite float in `value`, by its dotted key.
fn non_finite(value: &toml::Value, key: &str) -> Option<String> {
    match value {
        toml::Value::Float(f) if !f.is_finite() => Some(key.to_string()),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| non_finite(v, &format!("{key}.{k}"))),
        toml::Value::Array(a) => {
            a.iter().enumerate().find_map(|(i, v)| non_finite(v, &format!("{key}[{i}]")))
        }
        _ => None,
    }
}

/// Load `overlay` on `base` as `ehc sim` does; on success, the first non-finite number the
/// merged configuration holds, if any.
fn check(base: &toml::Table, overlay: &str, path: &Path) -> Result<Option<String>, ConfigError> {
    let table: toml::Table = overlay.parse().map_err(|e: toml::de::Error| ConfigError::Syntax {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut merged = base.clone();
    merge_tables(&mut merged, table);
    let merged = toml::Value::Table(merged);
    let bad = non_finite(&merged, "");
    let toml::Value::Table(merged) = merged else { unreachable!("a table stays a table") };
    let cfg: EhcConfig = from_table(merged, path)?;
    let mut v = Validator::new();
    cfg.validate(&mut v);
    let issues = v.into_issues();
    if issues.is_empty() { Ok(bad) } else { Err(ConfigError::Invalid { path: path.to_path_buf(), issues }) }
}

/// One case; `counts`: accepted, not TOML, wrong keys or types, out of range.
fn one_case(
    base: &toml::Table,
    scenarios: &[String],
    path: &Path,
    seed: u64,
    case: u64,
    counts: &mut [u64; 4],
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(case);
    let which = rng.random_range(0..scenarios.len());
    let text = mutate(&mut rng, &scenarios[which]);
    let result = catch_unwind(AssertUnwindSafe(|| {
        let r = check(base, &text, path);
        if let Ok(bad) = &r {
            assert!(bad.is_none(), "accepted a non-finite number at {bad:?}");
        }
        if let Err(e) = &r {
            let message = e.to_string();
            assert!(message.contains("fuzzed-overlay.toml"), "{message}");
            match e {
                ConfigError::Schema { key, .. } => assert!(!key.is_empty(), "{message}"),
                ConfigError::Invalid { issues, .. } => {
                    assert!(issues.iter().all(|i| !i.key.is_empty()), "{message}")
                }
                _ => {}
            }
        }
        r
    }));
    match result {
        Ok(Ok(_)) => counts[0] += 1,
        Ok(Err(ConfigError::Syntax { .. })) => counts[1] += 1,
        Ok(Err(ConfigError::Schema { .. })) => counts[2] += 1,
        Ok(Err(_)) => counts[3] += 1,
        Err(panic) => {
            eprintln!("config fuzz failure: EHC_FUZZ_SEED={seed:#x}, case {case}, overlay:\n{text}");
            resume_unwind(panic);
        }
    }
}

#[test]
fn mutated_scenario_overlays_are_loaded_or_refused_by_name_never_panic() {
    let base = read_table(&default_config_path()).unwrap();
    let scenarios: Vec<String> = ["default.toml", "camera.toml", "large_herd_polygon.toml"]
        .iter()
        .map(|f| std::fs::read_to_string(project_root().join("configs/scenarios").join(f)).unwrap())
        .collect();
    let path = Path::new("fuzzed-overlay.toml");
    let seed = env_u64("EHC_FUZZ_SEED").unwrap_or(SEED);
    let cases = env_u64("EHC_FUZZ_CASES").unwrap_or(CASES);
    let started = Instant::now();
    // Cases are independent: spread over every core.
    let counts = Mutex::new([0u64; 4]);
    let next = AtomicU64::new(0);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                let mut mine = [0u64; 4];
                loop {
                    let case = next.fetch_add(1, Ordering::Relaxed);
                    if case >= cases {
                        break;
                    }
                    one_case(&base, &scenarios, path, seed, case, &mut mine);
                }
                let mut all = counts.lock().unwrap();
                for (a, m) in all.iter_mut().zip(mine) {
                    *a += m;
                }
            });
        }
    });
    let [accepted, syntax, schema, invalid] = counts.into_inner().unwrap();
    eprintln!(
        "config overlays: {cases} cases in {:.2?}: {accepted} accepted, {syntax} not TOML, {schema} wrong keys or types, {invalid} out of range",
        started.elapsed()
    );
    // Every outcome occurs: the mutations reach the parser, the schema and the range checks.
    for (what, n) in [("accepted", accepted), ("syntax", syntax), ("schema", schema), ("invalid", invalid)] {
        assert!(n > cases / 100, "too few {what}: {accepted} {syntax} {schema} {invalid}");
    }
}
