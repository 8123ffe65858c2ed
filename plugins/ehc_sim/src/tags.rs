//! Collars on the simulated elephants, talking to the ground base over the simulated XBee link:
//! the bytes delivered are exactly what the base's XBee would put on its serial line (0x90
//! Receive Packet frames in the configured API mode, carrying sealed tag payloads), published as
//! `RadioBytes` in `Sense` and decoded by `ehc_tag_radio` like real ones.
use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_gps::EnuFrame;
use ehc_tag_radio::xbee::ReceivePacket;
use ehc_tag_radio::{ApiMode, TagKey, TagPayload, WakeState, XbeeFrame};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::SimSystems;
use crate::ground_truth::GroundTruth;
use crate::radio_channel::{RadioChannel, RadioChannelConfig};
use crate::tag_device::{Collared, TagDevice, TagFixReport, TagsConfig};

/// XBee 64-bit addresses of Digi modules start with the OUI 0013A2.
const DIGI_OUI_ADDR64: u64 = 0x0013_A200_0000_0000;

/// Collar ids are elephant ids + 1 (0 is not a valid XBee node id in ehc).
pub fn tag_id_of_elephant(elephant_id: u32) -> u16 {
    (elephant_id + 1) as u16
}

/// The collars and their link.
pub struct SimTagsPlugin {
    /// `[sim.tags]`.
    pub tags: TagsConfig,
    /// `[sim.radio]`.
    pub radio: RadioChannelConfig,
    /// The base XBee's API mode (`[tag_radio].api_mode`).
    pub api_mode: ApiMode,
    /// Keys the collars seal with (the ones provisioned in `[tag_radio].keys`).
    pub keys: Vec<(u16, TagKey)>,
    /// Unix time at the start of the run, seconds (the collars' GPS time).
    pub start_unix_s: u64,
    /// The injected faults (`[[sim.faults]]`: `collar_radio`, `serial_disconnect`).
    pub faults: crate::config::FaultsConfig,
}

/// One collar on one elephant.
#[derive(Debug, Clone)]
pub struct Collar {
    /// Elephant id.
    pub elephant_id: u32,
    /// Tag id.
    pub tag_id: u16,
    /// Firmware state.
    pub device: TagDevice,
}

/// The collars' state, the link and packets in flight.
#[derive(Resource)]
pub struct SimTags {
    config: TagsConfig,
    api_mode: ApiMode,
    keys: Vec<(u16, TagKey)>,
    /// A key no ground base knows, for collars that were never provisioned.
    unprovisioned_key: TagKey,
    start_unix_s: u64,
    /// The collars, created at the first step from the ground truth.
    pub collars: Option<Vec<Collar>>,
    channel: RadioChannel,
    in_flight: Vec<(f64, Vec<u8>)>,
    rng: ChaCha8Rng,
    /// Packets sent and delivered.
    pub sent: u64,
    /// Packets delivered.
    pub delivered: u64,
    faults: crate::config::FaultsConfig,
    /// The base's serial line was unplugged in the latest step.
    serial_was_down: bool,
}

impl Plugin for SimTagsPlugin {
    fn build(&self, app: &mut App) {
        let seeds = *app.world().resource::<SeededRng>();
        app.insert_resource(SimTags {
            config: self.tags.clone(),
            api_mode: self.api_mode,
            keys: self.keys.clone(),
            unprovisioned_key: TagKey::new(&[0xA5; 16]).expect("16 bytes is a valid key length"),
            start_unix_s: self.start_unix_s,
            collars: None,
            channel: RadioChannel::new(self.radio.clone(), seeds.stream("sim.radio")),
            in_flight: Vec::new(),
            rng: seeds.stream("sim.tags"),
            sent: 0,
            delivered: 0,
            faults: self.faults.clone(),
            serial_was_down: false,
        })
        .add_systems(FixedUpdate, run_collars.in_set(SimSystems::PublishSensors));
    }
}

/// `Sense`: step every collar, send its reports over the link, deliver what has arrived.
fn run_collars(
    mut tags: ResMut<SimTags>,
    truth: Res<GroundTruth>,
    world: Res<ehc_core::world::WorldConfig>,
    step: Res<ControlStep>,
    mut out: MessageWriter<RadioBytes>,
    mut frame_cache: Local<Option<(ehc_core::world::GeoOrigin, EnuFrame)>>,
) {
    let now = step.elapsed_s();
    let tags = &mut *tags;
    if tags.collars.is_none() {
        if truth.steps == 0 {
            return;
        }
        tags.collars = Some(
            truth
                .elephants
                .iter()
                .filter(|e| match tags.config.collared {
                    Collared::All => true,
                    Collared::Matriarchs => e.is_matriarch,
                    Collared::None => false,
                })
                .filter(|e| !(e.is_matriarch && tags.config.matriarch_collars_dead))
                .map(|e| Collar {
                    elephant_id: e.id,
                    tag_id: tag_id_of_elephant(e.id),
                    device: TagDevice::new(
                        &tags.config,
                        now + tags.rng.random::<f64>() * f64::from(tags.config.listen_period_s),
                    ),
                })
                .collect(),
        );
    }
    let frame = EnuFrame::cached(&mut frame_cache, &world.base);
    let collars = tags.collars.as_mut().expect("created above");
    for collar in collars.iter_mut() {
        let Some(e) = truth.elephants.iter().find(|e| e.id == collar.elephant_id) else { continue };
        // The collar sits on the neck, at the top of the body.
        let position = e.position_m + Vec3::Z * e.position_m.z;
        let distance = position.length();
        let Some(report) =
            collar.device.step(&tags.config, now, step.dt_s, position, distance, &mut tags.rng)
        else {
            continue;
        };
        let key =
            tags.keys.iter().find(|(id, _)| *id == collar.tag_id).map_or(&tags.unprovisioned_key, |(_, k)| k);
        let payload = payload_of(collar.tag_id, &report, frame, tags.start_unix_s);
        let packet = XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: DIGI_OUI_ADDR64 | u64::from(collar.tag_id),
            src_addr16: 0xFFFE,
            options: 0x01,
            payload: payload.seal(key).to_vec(),
        });
        let Ok(bytes) = packet.encode(tags.api_mode) else { continue };
        tags.sent += 1;
        if let Some(latency) = tags.channel.transmit(bytes.len(), distance) {
            let at = now + latency;
            let index = tags.in_flight.partition_point(|(t, _)| *t <= at);
            tags.in_flight.insert(index, (at, bytes));
        }
    }
    let due = tags.in_flight.partition_point(|(t, _)| *t <= now);
    use crate::config::FaultKind;
    let radio_down = tags.faults.active(FaultKind::CollarRadio, now).is_some();
    let serial_down = tags.faults.active(FaultKind::SerialDisconnect, now).is_some();
    if radio_down || serial_down {
        // The link (or the base's serial line) is down: what was on the way is lost.
        tags.in_flight.drain(..due);
        tags.serial_was_down |= serial_down;
        return;
    }
    let cut_first = std::mem::take(&mut tags.serial_was_down);
    for (i, (at, mut bytes)) in tags.in_flight.drain(..due).enumerate() {
        if cut_first && i == 0 {
            // Plugged back in mid-frame: the line carries the frame's second half only.
            bytes.drain(..bytes.len() / 2);
        } else {
            tags.delivered += 1;
        }
        out.write(RadioBytes { stamp_s: at, bytes });
    }
}

fn payload_of(tag_id: u16, r: &TagFixReport, frame: &EnuFrame, start_unix_s: u64) -> TagPayload {
    let (fix, lat_e7, lon_e7, alt_cm) = match r.position_m {
        Some(p) => {
            let g = frame.enu_to_geodetic(Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
            (
                FixQuality::Gps,
                (g.lat_deg * 1e7).round() as i32,
                (g.lon_deg * 1e7).round() as i32,
                (g.alt_m * 100.0).round() as i32,
            )
        }
        None => (FixQuality::NoFix, 0, 0, 0),
    };
    TagPayload {
        tag_id,
        sequence: r.sequence,
        gps_time_unix_s: (start_unix_s as f64 + r.time_s) as u32,
        lat_e7,
        lon_e7,
        alt_cm,
        hdop_centi: (r.hdop * 100.0).round() as u16,
        satellites: if r.position_m.is_some() { r.satellites } else { 0 },
        fix,
        battery_mv: r.battery_mv,
        wake: if r.hears_beacon { WakeState::Awake } else { WakeState::Asleep },
    }
}
