//! The hardware backend: an XBee on a serial port (USB adapter or UART).
//!
//! [`SerialXbeeBackend`] opens the device, reads whatever has arrived without blocking, and writes
//! API frames. [`SerialXbeePlugin`] puts it into the app: in `Sense` it publishes the bytes as
//! `RadioBytes`; in `Act` it sends every [`XbeeTransmit`] message. The device's port listing is
//! never used (it needs `/sys/class/tty` and udev); the path comes from the configuration.
use std::io::{Read, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use bevy::prelude::*;
use ehc_core::messages::RadioBytes;
use ehc_core::{ControlStep, EhcPhase, Validate, Validator};
use serde::Deserialize;
use serialport::SerialPort;

use crate::xbee::{ApiMode, XbeeError, XbeeFrame};

/// Baud rates an XBee's `BD` setting offers (XBee 3 user guide, "BD (UART Baud Rate)").
pub const XBEE_BAUD_RATES: [u32; 11] =
    [1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 921_600];

/// `[tag_radio.serial]`: where the XBee is.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialXbeeConfig {
    /// Device path, e.g. `/dev/ttyUSB0`.
    pub path: String,
    /// UART speed, bits per second; must match the XBee's `BD` (factory default 9600).
    pub baud: u32,
    /// Longest a write may wait for the UART to take the bytes, milliseconds.
    pub write_timeout_ms: u64,
    /// Most bytes read in one control step; the rest waits for the next step.
    pub max_read_bytes_per_step: usize,
}

impl Default for SerialXbeeConfig {
    fn default() -> Self {
        Self { path: "/dev/ttyUSB0".into(), baud: 9600, write_timeout_ms: 50, max_read_bytes_per_step: 4096 }
    }
}

impl Validate for SerialXbeeConfig {
    fn validate(&self, v: &mut Validator) {
        if self.path.trim().is_empty() {
            v.fail("path", "must name the serial device, e.g. /dev/ttyUSB0");
        }
        if !XBEE_BAUD_RATES.contains(&self.baud) {
            v.fail("baud", format!("{} is not an XBee baud rate ({XBEE_BAUD_RATES:?})", self.baud));
        }
        v.range("write_timeout_ms", self.write_timeout_ms as f64, 1.0, 1000.0);
        v.range("max_read_bytes_per_step", self.max_read_bytes_per_step as f64, 64.0, 1_048_576.0);
    }
}

/// A serial-port failure; every message names the device.
#[derive(Debug, thiserror::Error)]
pub enum SerialError {
    /// The device could not be opened or configured (missing, permission denied, not a tty).
    #[error("cannot open XBee serial device {path} at {baud} baud: {source}")]
    Open {
        /// Device path.
        path: String,
        /// Requested speed.
        baud: u32,
        /// Why.
        source: serialport::Error,
    },
    /// Reading failed (device unplugged, I/O error).
    #[error("reading XBee serial device {path}: {source}")]
    Read {
        /// Device path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Writing failed or timed out.
    #[error("writing to XBee serial device {path}: {source}")]
    Write {
        /// Device path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The device was lost and has not been reopened yet.
    #[error("XBee serial device {path} is disconnected (reopening it every {RECONNECT_INTERVAL:?})")]
    Disconnected {
        /// Device path.
        path: String,
    },
    /// The frame could not be encoded.
    #[error("cannot encode XBee frame for {path}: {source}")]
    Encode {
        /// Device path.
        path: String,
        /// Why.
        source: XbeeError,
    },
}

/// How often a lost device is reopened.
pub const RECONNECT_INTERVAL: Duration = Duration::from_secs(1);

/// Failed reopen attempts between two "still unavailable" log lines (one a minute).
const LOG_EVERY_ATTEMPTS: u64 = 60;

/// A lost device: since when, and when to try again.
#[derive(Debug, Clone, Copy)]
struct Outage {
    since: Instant,
    next_attempt: Instant,
    failed_attempts: u64,
    frames_dropped: u64,
}

/// An XBee serial port, reopened when it is lost.
///
/// A read or write error on an open port (the USB adapter unplugged: the kernel hangs the tty
/// up, and every call fails with `EIO`) closes it and starts an outage: [`poll`](Self::poll)
/// then tries to reopen the same path every [`RECONNECT_INTERVAL`], without waiting in between,
/// logs the loss, the first failed attempt, one line a minute while it lasts and the
/// reconnection, and counts all of them in [`SerialLinkStats`]. Frames sent meanwhile are
/// dropped and counted as write errors. A device that comes back under another name (a
/// different `/dev/ttyUSBn`) is found again if the configured path is a stable link
/// (`/dev/serial/by-id/...`).
#[derive(Resource)]
pub struct SerialXbeeBackend {
    // `dyn SerialPort` is Send but not Sync; the mutex makes the resource Sync. Access is always
    // through `&mut self`, so it never blocks.
    port: Mutex<Option<Box<dyn SerialPort>>>,
    config: SerialXbeeConfig,
    mode: ApiMode,
    outage: Option<Outage>,
}

impl std::fmt::Debug for SerialXbeeBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialXbeeBackend")
            .field("path", &self.config.path)
            .field("mode", &self.mode)
            .field("connected", &self.is_connected())
            .finish()
    }
}

fn open_port(config: &SerialXbeeConfig) -> Result<Box<dyn SerialPort>, SerialError> {
    serialport::new(&config.path, config.baud)
        .timeout(Duration::from_millis(config.write_timeout_ms))
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .open()
        .map_err(|source| SerialError::Open { path: config.path.clone(), baud: config.baud, source })
}

/// Errors that say nothing about the device being gone.
fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::{Interrupted, TimedOut, WouldBlock};
    matches!(e.kind(), Interrupted | TimedOut | WouldBlock)
}

impl SerialXbeeBackend {
    /// Open and configure (8N1, raw, no flow control) the device in `config`; frames are written
    /// in API `mode`. A device missing or refused at start is an error (naming the path), not
    /// an outage: the configuration is more likely wrong than the cable.
    pub fn open(config: &SerialXbeeConfig, mode: ApiMode) -> Result<Self, SerialError> {
        let port = open_port(config)?;
        Ok(Self { port: Mutex::new(Some(port)), config: config.clone(), mode, outage: None })
    }

    /// The device path.
    pub fn path(&self) -> &str {
        &self.config.path
    }

    /// Whether the port is open (no outage).
    pub fn is_connected(&self) -> bool {
        self.outage.is_none()
    }

    fn port(&mut self) -> Option<&mut Box<dyn SerialPort>> {
        self.port.get_mut().unwrap_or_else(|poisoned| poisoned.into_inner()).as_mut()
    }

    fn disconnected(&self) -> SerialError {
        SerialError::Disconnected { path: self.config.path.clone() }
    }

    /// Everything received so far (up to the per-step limit), without waiting. Errors are
    /// returned as they are; [`poll`](Self::poll) is the variant that handles them.
    pub fn read_available(&mut self) -> Result<Vec<u8>, SerialError> {
        let max = self.config.max_read_bytes_per_step;
        let path = self.config.path.clone();
        let disconnected = self.disconnected();
        let port = self.port().ok_or(disconnected)?;
        let mut out = Vec::new();
        while out.len() < max {
            let waiting = port
                .bytes_to_read()
                .map_err(|e| SerialError::Read { path: path.clone(), source: e.into() })?;
            if waiting == 0 {
                break;
            }
            let start = out.len();
            let want = (waiting as usize).min(max - start);
            out.resize(start + want, 0);
            match port.read(&mut out[start..]) {
                // Bytes were waiting, yet end of file: the tty was hung up.
                Ok(0) => {
                    let source = std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "device hung up");
                    return Err(SerialError::Read { path, source });
                }
                Ok(n) => out.truncate(start + n),
                Err(e) if is_transient(&e) => out.truncate(start),
                Err(e) => return Err(SerialError::Read { path, source: e }),
            }
        }
        Ok(out)
    }

    /// One control step's reading: the bytes that arrived, or none while the device is lost.
    /// A read failure closes the port and starts reconnecting; while disconnected, a reopen is
    /// tried when `now` is [`RECONNECT_INTERVAL`] past the last try. Never waits for the
    /// device. Counts everything in `stats` and logs (target `ehc_tag_radio`) the loss (error),
    /// failed reopens (warn, the first and one a minute) and the reconnection (info).
    pub fn poll(&mut self, now: Instant, stats: &mut SerialLinkStats) -> Vec<u8> {
        if self.outage.is_some() && !self.try_reconnect(now, stats) {
            return Vec::new();
        }
        match self.read_available() {
            Ok(bytes) => {
                stats.bytes_read += bytes.len() as u64;
                bytes
            }
            Err(e) => {
                stats.read_errors += 1;
                self.lose(now, &e, stats);
                Vec::new()
            }
        }
    }

    /// Close the port after `e` and start an outage.
    fn lose(&mut self, now: Instant, e: &SerialError, stats: &mut SerialLinkStats) {
        // Dropping the port closes the fd and releases the exclusive lock, so the same device
        // can be reopened.
        *self.port.get_mut().unwrap_or_else(|p| p.into_inner()) = None;
        stats.disconnects += 1;
        log::error!(target: "ehc_tag_radio", "{e}: device lost, reopening it every {RECONNECT_INTERVAL:?}");
        self.outage = Some(Outage { since: now, next_attempt: now, failed_attempts: 0, frames_dropped: 0 });
    }

    /// Reopen if an attempt is due; whether the port is open afterwards.
    fn try_reconnect(&mut self, now: Instant, stats: &mut SerialLinkStats) -> bool {
        let Some(mut outage) = self.outage else { return true };
        if now < outage.next_attempt {
            return false;
        }
        stats.reconnect_attempts += 1;
        match open_port(&self.config) {
            Ok(port) => {
                *self.port.get_mut().unwrap_or_else(|p| p.into_inner()) = Some(port);
                self.outage = None;
                stats.reconnects += 1;
                log::info!(
                    target: "ehc_tag_radio",
                    "XBee serial device {} reopened after {:.1?} ({} failed attempts, {} frames not sent)",
                    self.config.path,
                    now.saturating_duration_since(outage.since),
                    outage.failed_attempts,
                    outage.frames_dropped
                );
                true
            }
            Err(e) => {
                outage.failed_attempts += 1;
                outage.next_attempt = now + RECONNECT_INTERVAL;
                if outage.failed_attempts % LOG_EVERY_ATTEMPTS == 1 {
                    log::warn!(
                        target: "ehc_tag_radio",
                        "{e}; still unavailable after {} attempts over {:.0?}, retrying every {RECONNECT_INTERVAL:?}",
                        outage.failed_attempts,
                        now.saturating_duration_since(outage.since)
                    );
                }
                self.outage = Some(outage);
                false
            }
        }
    }

    /// Write raw bytes (a complete encoded frame).
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), SerialError> {
        let path = self.config.path.clone();
        let disconnected = self.disconnected();
        let port = self.port().ok_or(disconnected)?;
        port.write_all(bytes)
            .and_then(|()| port.flush())
            .map_err(|source| SerialError::Write { path, source })
    }

    /// Encode `frame` in the port's API mode and write it; returns the bytes written.
    pub fn send(&mut self, frame: &XbeeFrame) -> Result<usize, SerialError> {
        let bytes = frame
            .encode(self.mode)
            .map_err(|source| SerialError::Encode { path: self.config.path.clone(), source })?;
        self.write_bytes(&bytes)?;
        Ok(bytes.len())
    }

    /// [`send`](Self::send), counted in `stats`: a frame sent while the device is lost is
    /// dropped (logged once per outage); a write failure other than a timeout starts an outage.
    pub fn send_counted(&mut self, frame: &XbeeFrame, now: Instant, stats: &mut SerialLinkStats) {
        match self.send(frame) {
            Ok(n) => {
                stats.frames_written += 1;
                stats.bytes_written += n as u64;
            }
            Err(e) => {
                stats.write_errors += 1;
                match (&e, self.outage.as_mut()) {
                    (SerialError::Disconnected { .. }, Some(outage)) => {
                        outage.frames_dropped += 1;
                        if outage.frames_dropped == 1 {
                            log::warn!(target: "ehc_tag_radio", "{e}: XBee frames are dropped until it is back");
                        }
                    }
                    (SerialError::Write { source, .. }, _) if !is_transient(source) => {
                        self.lose(now, &e, stats)
                    }
                    _ => log::error!(target: "ehc_tag_radio", "{e}"),
                }
            }
        }
    }
}

/// A frame for the XBee to transmit (usually a [`XbeeFrame::TransmitRequest`]); sent in `Act`.
#[derive(Message, Debug, Clone, PartialEq, Eq)]
pub struct XbeeTransmit {
    /// The frame.
    pub frame: XbeeFrame,
}

/// What the serial backend did since the app started.
#[derive(Resource, Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SerialLinkStats {
    /// Bytes read from the device.
    pub bytes_read: u64,
    /// Frames written.
    pub frames_written: u64,
    /// Bytes written.
    pub bytes_written: u64,
    /// Failed reads.
    pub read_errors: u64,
    /// Failed writes, frames dropped while disconnected included.
    pub write_errors: u64,
    /// Times the device was lost (a read or write failed and the port was closed).
    pub disconnects: u64,
    /// Reopen attempts while disconnected, successful ones included.
    pub reconnect_attempts: u64,
    /// Successful reopens.
    pub reconnects: u64,
}

/// Adds an opened [`SerialXbeeBackend`]: `Sense` publishes `RadioBytes`, `Act` sends
/// `XbeeTransmit` messages.
pub struct SerialXbeePlugin {
    backend: Mutex<Option<SerialXbeeBackend>>,
}

impl SerialXbeePlugin {
    /// Open the device; the error names the path.
    pub fn open(config: &SerialXbeeConfig, mode: ApiMode) -> Result<Self, SerialError> {
        Ok(Self::from_backend(SerialXbeeBackend::open(config, mode)?))
    }

    /// Use an already opened backend.
    pub fn from_backend(backend: SerialXbeeBackend) -> Self {
        Self { backend: Mutex::new(Some(backend)) }
    }
}

impl Plugin for SerialXbeePlugin {
    fn build(&self, app: &mut App) {
        let backend = self.backend.lock().unwrap_or_else(|p| p.into_inner()).take();
        let Some(backend) = backend else {
            log::error!(target: "ehc_tag_radio", "SerialXbeePlugin built twice; the port is already in use");
            return;
        };
        app.add_message::<RadioBytes>()
            .add_message::<XbeeTransmit>()
            .insert_resource(backend)
            .init_resource::<SerialLinkStats>()
            .add_systems(FixedUpdate, read_serial.in_set(EhcPhase::Sense))
            .add_systems(FixedUpdate, write_serial.in_set(EhcPhase::Act));
    }
}

// The reconnect clock is the wall clock: it is about real hardware coming back, whatever the
// control step's pace.
fn read_serial(
    mut backend: ResMut<SerialXbeeBackend>,
    step: Option<Res<ControlStep>>,
    mut stats: ResMut<SerialLinkStats>,
    mut out: MessageWriter<RadioBytes>,
) {
    let bytes = backend.poll(Instant::now(), &mut stats);
    if !bytes.is_empty() {
        let stamp_s = step.map_or(0.0, |s| s.elapsed_s());
        out.write(RadioBytes { stamp_s, bytes });
    }
}

fn write_serial(
    mut backend: ResMut<SerialXbeeBackend>,
    mut frames: MessageReader<XbeeTransmit>,
    mut stats: ResMut<SerialLinkStats>,
) {
    for XbeeTransmit { frame } in frames.read() {
        backend.send_counted(frame, Instant::now(), &mut stats);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::tests::{key, sample};
    use crate::plugin::{RadioLinkStats, TagKeyConfig, TagRadioConfig, TagRadioPlugin};
    use crate::xbee::{BROADCAST_ADDR64, ReceivePacket, TransmitRequest, UNKNOWN_ADDR16};
    use ehc_core::EhcCorePlugin;
    use ehc_core::messages::TagReport;
    use nix::fcntl::{FcntlArg, OFlag, fcntl};
    use std::fs::File;
    use std::os::fd::OwnedFd;

    /// A pty pair: the master as a non-blocking file (the "XBee" side), the slave's path for the
    /// backend, and the slave fd kept open for the pair's lifetime.
    fn pty() -> (File, String, OwnedFd) {
        let pair = nix::pty::openpty(None, None).expect("openpty");
        let path = nix::unistd::ttyname(&pair.slave).expect("ttyname");
        fcntl(&pair.master, FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).expect("O_NONBLOCK");
        (File::from(pair.master), path.to_string_lossy().into_owned(), pair.slave)
    }

    fn read_master(master: &mut File, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        while got.len() < want && Instant::now() < deadline {
            match master.read(&mut buf) {
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(2))
                }
                Err(e) => panic!("reading the pty master: {e}"),
            }
        }
        got
    }

    fn config(path: &str) -> SerialXbeeConfig {
        SerialXbeeConfig { path: path.into(), ..SerialXbeeConfig::default() }
    }

    #[test]
    fn opening_a_missing_device_is_an_error_naming_it() {
        let err = SerialXbeeBackend::open(&config("/dev/ehc-no-such-xbee"), ApiMode::Escaped).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("/dev/ehc-no-such-xbee") && msg.contains("9600"), "{msg}");
        assert!(SerialXbeePlugin::open(&config("/dev/ehc-no-such-xbee"), ApiMode::Escaped).is_err());
    }

    #[test]
    fn backend_reads_and_writes_over_a_pty() {
        let (mut master, path, _slave) = pty();
        let mut backend = SerialXbeeBackend::open(&config(&path), ApiMode::Escaped).unwrap();
        assert_eq!(backend.path(), path);
        assert_eq!(backend.read_available().unwrap(), Vec::<u8>::new(), "nothing sent yet");
        // Every byte value, including CR, LF and the XBee specials, passes unchanged.
        let all: Vec<u8> = (0..=255u8).collect();
        master.write_all(&all).unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < all.len() && Instant::now() < deadline {
            got.extend(backend.read_available().unwrap());
        }
        assert_eq!(got, all);
        let frame = XbeeFrame::TransmitRequest(TransmitRequest {
            frame_id: 1,
            dest_addr64: BROADCAST_ADDR64,
            dest_addr16: UNKNOWN_ADDR16,
            broadcast_radius: 0,
            options: 0,
            payload: vec![0x7E, 0x0A, 0x0D, 0x11],
        });
        let n = backend.send(&frame).unwrap();
        let wire = frame.encode(ApiMode::Escaped).unwrap();
        assert_eq!(n, wire.len());
        assert_eq!(read_master(&mut master, wire.len()), wire);
    }

    /// An app with the radio plugin (tag 4 keyed) and the serial backend on `path`, started.
    fn serial_app(path: &str) -> (App, TagRadioConfig) {
        let radio = TagRadioConfig {
            keys: vec![TagKeyConfig { tag_id: 4, key_hex: "01".repeat(32) }],
            serial: config(path),
            ..TagRadioConfig::default()
        };
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins,
            EhcCorePlugin::simulated(30.0, 1),
            TagRadioPlugin::new(radio.clone()),
            SerialXbeePlugin::open(&radio.serial, radio.api_mode).unwrap(),
        ));
        app.update();
        (app, radio)
    }

    #[test]
    fn app_over_a_pty_decodes_tag_reports_and_transmits_frames() {
        let (mut master, path, _slave) = pty();
        let (mut app, radio) = serial_app(&path);
        // The tag's XBee hands its packet to ours; ours emits a Receive Packet on the UART.
        let rx = XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: 0x0013_A200_4152_7D11,
            src_addr16: 0x1234,
            options: 0x01,
            payload: sample(4, 77).seal(&key(1)).to_vec(),
        });
        let wire = rx.encode(radio.api_mode).unwrap();
        master.write_all(&wire[..10]).unwrap();
        app.update();
        master.write_all(&wire[10..]).unwrap();
        let mut reports: Vec<TagReport> = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(5);
        while reports.is_empty() && Instant::now() < deadline {
            app.update();
            let mut msgs = app.world_mut().resource_mut::<Messages<TagReport>>();
            reports.extend(msgs.drain());
        }
        assert_eq!(reports.len(), 1, "{:?}", app.world().resource::<RadioLinkStats>());
        assert_eq!((reports[0].tag_id, reports[0].sequence, reports[0].battery_mv), (4, 77, 3712));
        assert!(reports[0].hears_beacon);
        assert_eq!(app.world().resource::<SerialLinkStats>().bytes_read, wire.len() as u64);
        // And the other way: a Transmit Request written by ehc reaches the XBee byte for byte.
        let tx = XbeeFrame::TransmitRequest(TransmitRequest {
            frame_id: 9,
            dest_addr64: 0x0013_A200_4152_7D11,
            dest_addr16: 0x1234,
            broadcast_radius: 0,
            options: 0,
            payload: b"wake\x7e\x13".to_vec(),
        });
        app.world_mut().write_message(XbeeTransmit { frame: tx.clone() });
        app.update();
        let want = tx.encode(radio.api_mode).unwrap();
        assert_eq!(read_master(&mut master, want.len()), want);
        let stats = *app.world().resource::<SerialLinkStats>();
        assert_eq!(
            (stats.frames_written, stats.bytes_written, stats.write_errors),
            (1, want.len() as u64, 0)
        );
    }

    #[test]
    fn frames_written_in_random_chunks_over_a_pty_all_decode() {
        use rand::{Rng, SeedableRng};
        let (mut master, path, _slave) = pty();
        let (mut app, radio) = serial_app(&path);
        // 40 frames, back to back, cut at random points and written with pauses between chunks.
        let mut stream = Vec::new();
        for seq in 1..=40u32 {
            let rx = XbeeFrame::ReceivePacket(ReceivePacket {
                src_addr64: 0x0013_A200_0000_0004,
                src_addr16: 0xFFFE,
                options: 0x01,
                payload: sample(4, seq).seal(&key(1)).to_vec(),
            });
            stream.extend(rx.encode(radio.api_mode).unwrap());
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let mut sequences = Vec::new();
        let mut rest = &stream[..];
        while !rest.is_empty() {
            let n = rng.random_range(1..=rest.len().min(97));
            master.write_all(&rest[..n]).unwrap();
            rest = &rest[n..];
            app.update();
            let mut msgs = app.world_mut().resource_mut::<Messages<TagReport>>();
            sequences.extend(msgs.drain().map(|r| r.sequence));
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while sequences.len() < 40 && Instant::now() < deadline {
            app.update();
            let mut msgs = app.world_mut().resource_mut::<Messages<TagReport>>();
            sequences.extend(msgs.drain().map(|r| r.sequence));
        }
        assert_eq!(sequences, (1..=40).collect::<Vec<_>>());
        let stats = app.world().resource::<RadioLinkStats>();
        assert_eq!(stats.decoder.bytes_dropped, 0, "{stats:?}");
    }

    /// A path for a symlink to a pty slave, unique to this test process and `name`.
    fn link_path(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("ehc-xbee-{}-{name}", std::process::id()))
    }

    fn point_link(link: &std::path::Path, target: &str) {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(target, link).expect("symlink");
    }

    fn poll_until(backend: &mut SerialXbeeBackend, stats: &mut SerialLinkStats, want: usize) -> Vec<u8> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            got.extend(backend.poll(Instant::now(), stats));
        }
        got
    }

    #[test]
    fn an_unplugged_device_is_logged_and_reopened_every_second() {
        crate::test_log::install();
        let frame = XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: 0x0013_A200_0000_0001,
            src_addr16: 0x0001,
            options: 0x01,
            payload: sample(4, 1).seal(&key(1)).to_vec(),
        });
        let wire = frame.encode(ApiMode::Escaped).unwrap();
        // The backend's path is a symlink, like /dev/serial/by-id/..., re-pointed to a new pty
        // when the "device" comes back (a new pty has a new /dev/pts/N).
        let link = link_path("replug");
        let (mut master, slave_path, slave) = pty();
        point_link(&link, &slave_path);
        let cfg = config(link.to_str().unwrap());
        let mut backend = SerialXbeeBackend::open(&cfg, ApiMode::Escaped).unwrap();
        let mut stats = SerialLinkStats::default();
        master.write_all(&wire).unwrap();
        assert_eq!(poll_until(&mut backend, &mut stats, wire.len()), wire);
        assert!(backend.is_connected());

        // Unplug: the master goes away, the kernel hangs the slave up.
        drop(master);
        drop(slave);
        let t0 = Instant::now();
        assert_eq!(backend.poll(t0, &mut stats), Vec::<u8>::new());
        assert!(!backend.is_connected());
        assert_eq!((stats.read_errors, stats.disconnects, stats.reconnect_attempts), (1, 1, 0), "{stats:?}");
        let logs = crate::test_log::lines();
        let path = link.to_str().unwrap();
        assert!(
            logs.iter().any(|l| l.starts_with("ERROR") && l.contains(path) && l.contains("lost")),
            "{logs:?}"
        );
        // Sending meanwhile drops the frame, counted, without touching the device.
        backend.send_counted(&frame, t0, &mut stats);
        assert!(matches!(backend.send(&frame), Err(SerialError::Disconnected { .. })));
        assert_eq!((stats.write_errors, stats.frames_written), (1, 0));

        // The first attempt is due at once; it fails (the old pty is gone), and the next waits
        // a full interval.
        assert!(backend.poll(t0, &mut stats).is_empty());
        assert_eq!(stats.reconnect_attempts, 1);
        assert!(backend.poll(t0 + RECONNECT_INTERVAL / 2, &mut stats).is_empty());
        assert_eq!(stats.reconnect_attempts, 1, "retried before the interval");
        assert!(backend.poll(t0 + RECONNECT_INTERVAL, &mut stats).is_empty());
        assert_eq!((stats.reconnect_attempts, stats.reconnects), (2, 0));
        let logs = crate::test_log::lines();
        assert!(
            logs.iter().any(|l| l.starts_with("WARN") && l.contains(path) && l.contains("still unavailable")),
            "{logs:?}"
        );

        // Plug back in: a new pty behind the same path. The next due attempt reopens it.
        let (mut master, slave_path, _slave) = pty();
        point_link(&link, &slave_path);
        let t1 = t0 + 2 * RECONNECT_INTERVAL;
        assert!(backend.poll(t1, &mut stats).is_empty());
        assert!(backend.is_connected(), "{stats:?}");
        assert_eq!((stats.reconnect_attempts, stats.reconnects, stats.disconnects), (3, 1, 1));
        // (Written only now: until the backend opens it, the new pty is not in raw mode.)
        master.write_all(&wire).unwrap();
        assert_eq!(poll_until(&mut backend, &mut stats, wire.len()), wire);
        let logs = crate::test_log::lines();
        assert!(
            logs.iter().any(|l| l.starts_with("INFO") && l.contains(path) && l.contains("reopened")),
            "{logs:?}"
        );
        // And writing works again.
        backend.send_counted(&frame, t1, &mut stats);
        assert_eq!(stats.frames_written, 1);
        assert_eq!(read_master(&mut master, wire.len()), wire);
        let _ = std::fs::remove_file(&link);
    }

    #[test]
    fn app_survives_the_device_going_away() {
        let (master, path, slave) = pty();
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins,
            EhcCorePlugin::simulated(30.0, 1),
            SerialXbeePlugin::open(&config(&path), ApiMode::Escaped).unwrap(),
        ));
        app.update();
        drop((master, slave));
        for _ in 0..5 {
            app.world_mut().write_message(XbeeTransmit {
                frame: XbeeFrame::Other { frame_type: 0x08, data: b"NI".to_vec() },
            });
            app.update();
        }
        let stats = *app.world().resource::<SerialLinkStats>();
        assert_eq!(stats.disconnects, 1, "{stats:?}");
        assert!(stats.reconnect_attempts >= 1 && stats.reconnects == 0, "{stats:?}");
        assert!(stats.write_errors >= 1 && stats.frames_written == 0, "{stats:?}");
        assert!(!app.world().resource::<SerialXbeeBackend>().is_connected());
    }

    #[test]
    fn paths_that_are_not_serial_devices_are_errors_naming_them() {
        let file = link_path("regular-file");
        std::fs::write(&file, b"not a tty").unwrap();
        let dir = std::env::temp_dir();
        for path in [file.to_str().unwrap(), "/dev/null", dir.to_str().unwrap()] {
            let err = SerialXbeeBackend::open(&config(path), ApiMode::Escaped).unwrap_err();
            let msg = err.to_string();
            assert!(matches!(err, SerialError::Open { .. }) && msg.contains(path), "{msg}");
        }
        // Permission denied: a file the process may not open. Root may open anything, so there
        // the same file is refused as "not a tty" instead (checked above).
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o000)).unwrap();
        let err = SerialXbeeBackend::open(&config(file.to_str().unwrap()), ApiMode::Escaped).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(file.to_str().unwrap()), "{msg}");
        if !nix::unistd::geteuid().is_root() {
            assert!(msg.to_lowercase().contains("permission denied"), "{msg}");
        }
        let _ = std::fs::remove_file(&file);
    }
}
