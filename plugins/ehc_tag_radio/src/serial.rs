//! The hardware backend: an XBee on a serial port (USB adapter or UART).
//!
//! [`SerialXbeeBackend`] opens the device, reads whatever has arrived without blocking, and writes
//! API frames. [`SerialXbeePlugin`] puts it into the app: in `Sense` it publishes the bytes as
//! `RadioBytes`; in `Act` it sends every [`XbeeTransmit`] message. The device's port listing is
//! never used (it needs `/sys/class/tty` and udev); the path comes from the configuration.
use std::io::{Read, Write};
use std::sync::Mutex;
use std::time::Duration;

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
    /// The device could not be opened or configured.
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
    /// The frame could not be encoded.
    #[error("cannot encode XBee frame for {path}: {source}")]
    Encode {
        /// Device path.
        path: String,
        /// Why.
        source: XbeeError,
    },
}

/// An open XBee serial port.
#[derive(Resource)]
pub struct SerialXbeeBackend {
    // `dyn SerialPort` is Send but not Sync; the mutex makes the resource Sync. Access is always
    // through `&mut self`, so it never blocks.
    port: Mutex<Box<dyn SerialPort>>,
    path: String,
    mode: ApiMode,
    max_read_bytes: usize,
    failing: bool,
}

impl std::fmt::Debug for SerialXbeeBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialXbeeBackend").field("path", &self.path).field("mode", &self.mode).finish()
    }
}

impl SerialXbeeBackend {
    /// Open and configure (8N1, raw, no flow control) the device in `config`; frames are written
    /// in API `mode`.
    pub fn open(config: &SerialXbeeConfig, mode: ApiMode) -> Result<Self, SerialError> {
        let port = serialport::new(&config.path, config.baud)
            .timeout(Duration::from_millis(config.write_timeout_ms))
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .open()
            .map_err(|source| SerialError::Open { path: config.path.clone(), baud: config.baud, source })?;
        Ok(Self {
            port: Mutex::new(port),
            path: config.path.clone(),
            mode,
            max_read_bytes: config.max_read_bytes_per_step,
            failing: false,
        })
    }

    /// The device path.
    pub fn path(&self) -> &str {
        &self.path
    }

    fn port(&mut self) -> &mut Box<dyn SerialPort> {
        self.port.get_mut().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Everything received so far (up to the per-step limit), without waiting.
    pub fn read_available(&mut self) -> Result<Vec<u8>, SerialError> {
        let max = self.max_read_bytes;
        let path = self.path.clone();
        let port = self.port();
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
                Ok(0) => {
                    out.truncate(start);
                    break;
                }
                Ok(n) => out.truncate(start + n),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => out.truncate(start),
                Err(e) => return Err(SerialError::Read { path, source: e }),
            }
        }
        Ok(out)
    }

    /// Write raw bytes (a complete encoded frame).
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), SerialError> {
        let path = self.path.clone();
        let port = self.port();
        port.write_all(bytes)
            .and_then(|()| port.flush())
            .map_err(|source| SerialError::Write { path, source })
    }

    /// Encode `frame` in the port's API mode and write it; returns the bytes written.
    pub fn send(&mut self, frame: &XbeeFrame) -> Result<usize, SerialError> {
        let bytes = frame
            .encode(self.mode)
            .map_err(|source| SerialError::Encode { path: self.path.clone(), source })?;
        self.write_bytes(&bytes)?;
        Ok(bytes.len())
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
    /// Failed writes.
    pub write_errors: u64,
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

fn read_serial(
    mut backend: ResMut<SerialXbeeBackend>,
    step: Option<Res<ControlStep>>,
    mut stats: ResMut<SerialLinkStats>,
    mut out: MessageWriter<RadioBytes>,
) {
    match backend.read_available() {
        Ok(bytes) => {
            backend.failing = false;
            if !bytes.is_empty() {
                stats.bytes_read += bytes.len() as u64;
                let stamp_s = step.map_or(0.0, |s| s.elapsed_s());
                out.write(RadioBytes { stamp_s, bytes });
            }
        }
        Err(e) => {
            stats.read_errors += 1;
            // Log the first failure of a run of them, not one per control step.
            if !backend.failing {
                log::error!(target: "ehc_tag_radio", "{e}");
                backend.failing = true;
            }
        }
    }
}

fn write_serial(
    mut backend: ResMut<SerialXbeeBackend>,
    mut frames: MessageReader<XbeeTransmit>,
    mut stats: ResMut<SerialLinkStats>,
) {
    for XbeeTransmit { frame } in frames.read() {
        match backend.send(frame) {
            Ok(n) => {
                stats.frames_written += 1;
                stats.bytes_written += n as u64;
            }
            Err(e) => {
                stats.write_errors += 1;
                log::error!(target: "ehc_tag_radio", "{e}");
            }
        }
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
    use std::time::Instant;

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

    #[test]
    fn app_over_a_pty_decodes_tag_reports_and_transmits_frames() {
        let (mut master, path, _slave) = pty();
        let radio = TagRadioConfig {
            keys: vec![TagKeyConfig { tag_id: 4, key_hex: "01".repeat(32) }],
            serial: config(&path),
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
}
