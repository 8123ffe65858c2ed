//! A small `log` backend for the CLI: one line per record on stderr,
//! `LEVEL target: message`, at the level `EHC_LOG` names (`error`, `warn`, `info` (default),
//! `debug`, `trace`, `off`). The plugins log through the `log` facade (serial device lost,
//! camera dropped, detector missing, …); without a backend those lines would go nowhere.
use log::{LevelFilter, Log, Metadata, Record};

struct StderrLogger;

impl Log for StderrLogger {
    fn enabled(&self, metadata: &Metadata) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &Record) {
        if self.enabled(record.metadata()) {
            eprintln!("{:5} {}: {}", record.level(), record.target(), record.args());
        }
    }

    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// The level `EHC_LOG` asks for (`None` when it names none).
pub fn level_from(value: Option<&str>) -> Option<LevelFilter> {
    match value.map(str::trim) {
        None | Some("") => Some(LevelFilter::Info),
        Some(v) => v.parse().ok(),
    }
}

/// Install the logger (once; later calls do nothing). A bad `EHC_LOG` keeps `info` and says so.
pub fn init() {
    let value = std::env::var("EHC_LOG").ok();
    let level = level_from(value.as_deref());
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(level.unwrap_or(LevelFilter::Info));
        if level.is_none() {
            log::warn!(target: "ehc", "EHC_LOG={:?} is not a level (error, warn, info, debug, trace, off): using info", value.unwrap_or_default());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_parse_and_default_to_info() {
        assert_eq!(level_from(None), Some(LevelFilter::Info));
        assert_eq!(level_from(Some("warn")), Some(LevelFilter::Warn));
        assert_eq!(level_from(Some("OFF")), Some(LevelFilter::Off));
        assert_eq!(level_from(Some("loud")), None);
    }
}
