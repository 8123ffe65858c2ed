//! The Bevy side: `RadioBytes` in, `TagReport` out, counters in [`RadioLinkStats`].
use std::collections::HashSet;

use bevy::prelude::*;
use ehc_core::messages::FixQuality;
use ehc_core::messages::{GpsFix, GpsSource, RadioBytes, StampS, TagReport};
use ehc_core::world::{GeoOrigin, WorldConfig};
use ehc_core::{EhcPhase, Validate, Validator};
use ehc_gps::{EnuFrame, Geodetic};
use serde::Deserialize;

use crate::auth::{RejectionCounts, TagAuthenticator};
use crate::payload::{TagKey, TagPayload, WakeState};
use crate::serial::SerialXbeeConfig;
use crate::xbee::{ApiMode, DecoderStats, XbeeDecoder, XbeeFrame};

/// One tag's key.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagKeyConfig {
    /// Tag (elephant) id.
    pub tag_id: u16,
    /// HMAC-SHA256 key, 32 to 128 hex digits (16 to 64 bytes).
    pub key_hex: String,
}

/// `[tag_radio]`: the XBee link and the tags' keys.
#[derive(Resource, Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagRadioConfig {
    /// The XBee's `AP` setting: 1 = API without escaping, 2 = API with escaping.
    pub api_mode: ApiMode,
    /// Largest frame data accepted, bytes; bounds how long noise can delay resynchronisation.
    pub max_frame_data_bytes: usize,
    /// The tags ehc listens to.
    pub keys: Vec<TagKeyConfig>,
    /// The serial port, used when running on hardware ([`crate::SerialXbeePlugin`]).
    pub serial: SerialXbeeConfig,
}

impl Default for TagRadioConfig {
    fn default() -> Self {
        Self {
            api_mode: ApiMode::Escaped,
            max_frame_data_bytes: 300,
            keys: Vec::new(),
            serial: SerialXbeeConfig::default(),
        }
    }
}

impl Validate for TagRadioConfig {
    fn validate(&self, v: &mut Validator) {
        // A 0x90 header is 12 bytes; below that no tag packet fits.
        v.range("max_frame_data_bytes", self.max_frame_data_bytes as f64, 64.0, 65_535.0);
        let mut seen = HashSet::new();
        for (i, k) in self.keys.iter().enumerate() {
            if !seen.insert(k.tag_id) {
                v.fail(&format!("keys[{i}].tag_id"), format!("tag {} has more than one key", k.tag_id));
            }
            if let Err(e) = TagKey::from_hex(&k.key_hex) {
                v.fail(&format!("keys[{i}].key_hex"), e);
            }
        }
        v.section("serial", &self.serial);
    }
}

impl TagRadioConfig {
    /// An authenticator with the configured keys. Keys that do not parse are left out and
    /// logged (`Validate` reports them before this runs).
    pub fn authenticator(&self) -> TagAuthenticator {
        TagAuthenticator::new(self.keys.iter().filter_map(|k| match TagKey::from_hex(&k.key_hex) {
            Ok(key) => Some((k.tag_id, key)),
            Err(e) => {
                log::error!(target: "ehc_tag_radio", "tag {}: key ignored: {e}", k.tag_id);
                None
            }
        }))
    }
}

/// What the radio decoder did since the app started.
#[derive(Resource, Debug, Default, Clone, PartialEq, Eq)]
pub struct RadioLinkStats {
    /// Bytes read from `RadioBytes`.
    pub bytes_received: u64,
    /// Framing: frames, dropped bytes, bad checksums, ...
    pub decoder: DecoderStats,
    /// 0x90 Receive Packets (candidate tag packets).
    pub packets_received: u64,
    /// `TagReport`s written.
    pub tag_reports: u64,
    /// Tag packets refused, by reason.
    pub rejected: RejectionCounts,
    /// 0x8B Transmit Status: delivered.
    pub transmit_delivered: u64,
    /// 0x8B Transmit Status: failed.
    pub transmit_failed: u64,
    /// Frames of other types (AT responses, modem status, ...), ignored.
    pub other_frames: u64,
}

/// Bytes to tag reports, without Bevy: the XBee decoder plus the authenticator.
#[derive(Resource, Debug, Clone)]
pub struct TagRadioReceiver {
    decoder: XbeeDecoder,
    auth: TagAuthenticator,
    stats: RadioLinkStats,
}

impl TagRadioReceiver {
    /// A receiver for `config`.
    pub fn new(config: &TagRadioConfig) -> Self {
        Self {
            decoder: XbeeDecoder::new(config.api_mode, config.max_frame_data_bytes),
            auth: config.authenticator(),
            stats: RadioLinkStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> &RadioLinkStats {
        &self.stats
    }

    /// Feed received bytes; append the authenticated reports to `out`. `enu` anchors the fixes'
    /// `enu_m` (zero without it, and for packets without a fix).
    pub fn receive(
        &mut self,
        bytes: &[u8],
        stamp_s: StampS,
        enu: Option<&EnuFrame>,
        out: &mut Vec<TagReport>,
    ) {
        self.stats.bytes_received += bytes.len() as u64;
        self.decoder.push(bytes);
        while let Some(frame) = self.decoder.next_frame() {
            match frame {
                Err(e) => log::debug!(target: "ehc_tag_radio", "XBee framing: {e}"),
                Ok(XbeeFrame::ReceivePacket(rx)) => {
                    self.stats.packets_received += 1;
                    match self.auth.accept(&rx.payload) {
                        Ok(p) => {
                            self.stats.tag_reports += 1;
                            out.push(report(&p, stamp_s, enu));
                        }
                        Err(reason) => {
                            self.stats.rejected.record(&reason);
                            log::warn!(
                                target: "ehc_tag_radio",
                                "rejected tag packet from XBee {:016X}: {reason}",
                                rx.src_addr64
                            );
                        }
                    }
                }
                Ok(XbeeFrame::TransmitStatus(s)) if s.delivered() => self.stats.transmit_delivered += 1,
                Ok(XbeeFrame::TransmitStatus(s)) => {
                    self.stats.transmit_failed += 1;
                    log::warn!(
                        target: "ehc_tag_radio",
                        "XBee transmit (frame id {}) failed with delivery status {:#04x}",
                        s.frame_id,
                        s.delivery_status
                    );
                }
                Ok(_) => self.stats.other_frames += 1,
            }
        }
        self.stats.decoder = *self.decoder.stats();
    }
}

/// The `TagReport` of an accepted payload.
pub fn report(p: &TagPayload, stamp_s: StampS, enu: Option<&EnuFrame>) -> TagReport {
    let (lat_deg, lon_deg, alt_m) = (p.lat_deg(), p.lon_deg(), p.alt_m());
    let enu_m = match enu {
        Some(frame) if p.fix != FixQuality::NoFix => {
            let e = frame.geodetic_to_enu(Geodetic::new(lat_deg, lon_deg, alt_m));
            Vec3::new(e.x as f32, e.y as f32, e.z as f32)
        }
        _ => Vec3::ZERO,
    };
    TagReport {
        tag_id: p.tag_id,
        sequence: p.sequence,
        stamp_s,
        fix_time_unix_s: p.gps_time_unix_s,
        fix: GpsFix {
            source: GpsSource::Tag(p.tag_id),
            stamp_s,
            lat_deg,
            lon_deg,
            alt_m,
            enu_m,
            hdop: p.hdop(),
            satellites: p.satellites,
            quality: p.fix,
        },
        battery_mv: p.battery_mv,
        hears_beacon: p.wake == WakeState::Awake,
    }
}

/// The system set of the tag radio decoder (in [`EhcPhase::Perceive`]).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TagRadioSystems;

/// Decodes `RadioBytes` into authenticated `TagReport`s. See the crate docs.
#[derive(Debug, Clone, Default)]
pub struct TagRadioPlugin {
    /// Link and keys.
    pub config: TagRadioConfig,
}

impl TagRadioPlugin {
    /// The plugin with `config`.
    pub fn new(config: TagRadioConfig) -> Self {
        Self { config }
    }
}

impl Plugin for TagRadioPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<RadioBytes>()
            .add_message::<TagReport>()
            .insert_resource(self.config.clone())
            .insert_resource(TagRadioReceiver::new(&self.config))
            .init_resource::<RadioLinkStats>()
            .add_systems(FixedUpdate, receive_tag_reports.in_set(EhcPhase::Perceive).in_set(TagRadioSystems));
    }
}

fn receive_tag_reports(
    mut bytes: MessageReader<RadioBytes>,
    mut receiver: ResMut<TagRadioReceiver>,
    mut stats: ResMut<RadioLinkStats>,
    world: Option<Res<WorldConfig>>,
    mut reports: MessageWriter<TagReport>,
    mut scratch: Local<Vec<TagReport>>,
    mut frame: Local<Option<(GeoOrigin, EnuFrame)>>,
) {
    let enu = world.map(|w| *EnuFrame::cached(&mut frame, &w.base));
    for chunk in bytes.read() {
        receiver.receive(&chunk.bytes, chunk.stamp_s, enu.as_ref(), &mut scratch);
    }
    reports.write_batch(scratch.drain(..));
    if *stats != *receiver.stats() {
        *stats = receiver.stats().clone();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::tests::{key, sample};
    use crate::xbee::{ReceivePacket, TransmitStatus};
    use ehc_core::EhcCorePlugin;
    use ehc_core::world::{GeoOrigin, ProtectedArea};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const KEY1_HEX: &str = "0101010101010101010101010101010101010101010101010101010101010101";

    fn rx_frame(rf: &[u8]) -> Vec<u8> {
        XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: 0x0013_A200_4000_0001,
            src_addr16: 0x0001,
            options: 0x01,
            payload: rf.to_vec(),
        })
        .encode(ApiMode::Escaped)
        .unwrap()
    }

    fn config() -> TagRadioConfig {
        TagRadioConfig {
            keys: vec![TagKeyConfig { tag_id: 1, key_hex: KEY1_HEX.into() }],
            ..TagRadioConfig::default()
        }
    }

    #[derive(Resource, Default)]
    struct Collected(Vec<TagReport>);

    fn collect(mut r: MessageReader<TagReport>, mut out: ResMut<Collected>) {
        out.0.extend(r.read().cloned());
    }

    #[test]
    fn app_accepts_one_and_rejects_a_forgery_and_a_replay() {
        crate::test_log::install();
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1), TagRadioPlugin::new(config())));
        app.init_resource::<Collected>();
        app.add_systems(FixedUpdate, collect.in_set(EhcPhase::Decide));
        // The ground base 1 km south of the tag's fix (7.95 N 80.75 E).
        app.insert_resource(WorldConfig {
            base: GeoOrigin { lat_deg: 7.95 - 1000.0 / 110_580.0, lon_deg: 80.75, alt_m: 180.12 },
            home_m: [0.0, 0.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
        });
        let valid = rx_frame(&sample(1, 5).seal(&key(1)));
        let forged = rx_frame(&sample(1, 6).seal(&key(2)));
        let mut bytes = valid.clone();
        bytes.extend_from_slice(&forged);
        bytes.extend_from_slice(&valid); // replay
        app.world_mut().write_message(RadioBytes { stamp_s: 2.0, bytes: bytes[..7].to_vec() });
        app.world_mut().write_message(RadioBytes { stamp_s: 2.0, bytes: bytes[7..].to_vec() });
        for _ in 0..4 {
            app.update();
        }
        let reports = &app.world().resource::<Collected>().0;
        assert_eq!(reports.len(), 1, "{reports:?}");
        let r = &reports[0];
        assert_eq!((r.tag_id, r.sequence, r.stamp_s, r.battery_mv, r.hears_beacon), (1, 5, 2.0, 3712, true));
        assert_eq!(r.fix.source, GpsSource::Tag(1));
        assert_eq!(r.fix.quality, FixQuality::Gps);
        assert_eq!(r.fix.satellites, 9);
        assert!((r.fix.hdop - 0.95).abs() < 1e-6);
        assert!((r.fix.lat_deg - 7.95).abs() < 1e-12 && (r.fix.alt_m - 180.12).abs() < 1e-9);
        assert!(r.fix.enu_m.x.abs() < 0.01, "{:?}", r.fix.enu_m);
        assert!((r.fix.enu_m.y - 1000.0).abs() < 3.0, "{:?}", r.fix.enu_m);
        let stats = app.world().resource::<RadioLinkStats>();
        assert_eq!(stats.packets_received, 3);
        assert_eq!(stats.tag_reports, 1);
        assert_eq!(stats.rejected.bad_mac, 1);
        assert_eq!(stats.rejected.duplicate, 1);
        assert_eq!(stats.rejected.total(), 2);
        assert_eq!(stats.bytes_received, bytes.len() as u64);
        assert_eq!(stats.decoder.frames, 3);
        // The rejections were logged with their reasons.
        let logs = crate::test_log::lines();
        assert!(logs.iter().any(|l| l.contains("WARN") && l.contains("MAC does not verify")), "{logs:?}");
        assert!(logs.iter().any(|l| l.contains("WARN") && l.contains("already received")), "{logs:?}");
    }

    #[test]
    fn receiver_counts_statuses_noise_and_unknown_tags() {
        let mut rx = TagRadioReceiver::new(&config());
        let mut out = Vec::new();
        let delivered = XbeeFrame::TransmitStatus(TransmitStatus {
            frame_id: 1,
            dest_addr16: 0,
            retry_count: 0,
            delivery_status: 0,
            discovery_status: 0,
        });
        let failed = XbeeFrame::TransmitStatus(TransmitStatus {
            frame_id: 2,
            dest_addr16: 0,
            retry_count: 3,
            delivery_status: 0x21,
            discovery_status: 0,
        });
        let mut bytes = vec![0x00, 0x01, 0x02];
        bytes.extend(delivered.encode(ApiMode::Escaped).unwrap());
        bytes.extend(failed.encode(ApiMode::Escaped).unwrap());
        bytes.extend(rx_frame(&sample(7, 1).seal(&key(7))));
        bytes.extend(rx_frame(b"hello"));
        let mut no_fix = sample(1, 9);
        no_fix.fix = FixQuality::NoFix;
        no_fix.wake = WakeState::Asleep;
        bytes.extend(rx_frame(&no_fix.seal(&key(1))));
        let enu = EnuFrame::new(Geodetic::new(7.9, 80.7, 100.0));
        rx.receive(&bytes, 1.0, Some(&enu), &mut out);
        let s = rx.stats();
        assert_eq!((s.transmit_delivered, s.transmit_failed), (1, 1));
        assert_eq!(s.decoder.bytes_dropped, 3);
        assert_eq!(s.rejected.unknown_tag, 1);
        assert_eq!(s.rejected.unknown_version, 1, "'h' is read as version 0x68");
        // A packet without a fix is still a report (battery, wake state) but has no ENU position.
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].fix.quality, FixQuality::NoFix);
        assert_eq!(out[0].fix.enu_m, Vec3::ZERO);
        assert!(!out[0].hears_beacon);
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut rx = TagRadioReceiver::new(&config());
        let mut out = Vec::new();
        let good = rx_frame(&sample(1, 1).seal(&key(1)));
        for i in 0..5_000 {
            let mut chunk: Vec<u8> = (0..rng.random_range(0..80))
                .map(|_| if rng.random_bool(0.05) { 0x7E } else { rng.random() })
                .collect();
            if i % 50 == 0 {
                // Real frames with random corruption.
                let mut g = good.clone();
                let at = rng.random_range(0..g.len());
                g[at] = rng.random();
                chunk.extend(g);
            }
            rx.receive(&chunk, 0.0, None, &mut out);
        }
        assert!(out.len() <= 1, "only the one genuine sequence number can ever be accepted");
    }

    #[test]
    fn config_parses_strictly_and_validates() {
        let text = format!(
            "api_mode = 2\nmax_frame_data_bytes = 300\nkeys = [{{ tag_id = 1, key_hex = \"{KEY1_HEX}\" }}]\n\
             [serial]\npath = \"/dev/ttyUSB0\"\nbaud = 9600\nwrite_timeout_ms = 50\nmax_read_bytes_per_step = 4096\n"
        );
        let cfg: TagRadioConfig = toml::from_str(&text).unwrap();
        assert_eq!(cfg, config());
        let mut v = Validator::new();
        cfg.validate(&mut v);
        assert!(v.into_issues().is_empty());
        assert!(toml::from_str::<TagRadioConfig>(&text.replace("api_mode = 2", "api_mode = 3")).is_err());
        assert!(toml::from_str::<TagRadioConfig>(&text.replace("baud", "baudrate")).is_err());
        let bad = TagRadioConfig {
            keys: vec![
                TagKeyConfig { tag_id: 1, key_hex: KEY1_HEX.into() },
                TagKeyConfig { tag_id: 1, key_hex: "abcd".into() },
            ],
            serial: SerialXbeeConfig { baud: 9601, path: " ".into(), ..SerialXbeeConfig::default() },
            ..TagRadioConfig::default()
        };
        let mut v = Validator::new();
        v.section("tag_radio", &bad);
        let keys: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert_eq!(
            keys,
            [
                "tag_radio.keys[1].tag_id",
                "tag_radio.keys[1].key_hex",
                "tag_radio.serial.path",
                "tag_radio.serial.baud"
            ]
        );
        // A bad key is skipped (and logged) rather than panicking.
        assert_eq!(bad.authenticator().tag_ids().collect::<Vec<_>>(), [1]);
    }
}
