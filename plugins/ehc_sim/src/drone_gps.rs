//! The drone's GPS receiver: NMEA GGA sentences of its true position plus receiver noise,
//! published as `NmeaSentence` in `Sense` at the receiver's rate, exactly as a serial GPS would
//! deliver them, and decoded by `ehc_gps` like real ones.
use bevy::prelude::*;
use ehc_core::prelude::*;
use ehc_gps::EnuFrame;
use ehc_gps::nmea::with_checksum;
use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;

use crate::SimSystems;
use crate::gps_receiver::{GpsReceiver, GpsReceiverConfig};
use crate::ground_truth::GroundTruth;

/// The drone's GPS.
pub struct SimDroneGpsPlugin {
    /// Receiver parameters.
    pub receiver: GpsReceiverConfig,
    /// Sentences per second, Hz.
    pub rate_hz: f64,
    /// Unix time at the start of the run, seconds (the sentences' UTC time).
    pub start_unix_s: u64,
    /// The injected faults (`gps_dropout`, `gps_degraded`, `gps_jump`).
    pub faults: crate::config::FaultsConfig,
}

/// The HDOP a `gps_degraded` fault reports without its own `hdop`.
const DEFAULT_DEGRADED_HDOP: f32 = 8.0;

/// The offset of a `gps_jump` fault without its own `offset_m`, ENU metres.
const DEFAULT_JUMP_M: [f32; 2] = [60.0, 0.0];

/// Horizontal error per unit of HDOP of a degraded receiver, metres (about the user range error
/// of a single-frequency receiver).
const ERROR_PER_HDOP_M: f32 = 1.0;

#[derive(Resource)]
struct DroneGps {
    receiver: GpsReceiver,
    period_s: f64,
    next_s: f64,
    start_unix_s: u64,
    rng: ChaCha8Rng,
    faults: crate::config::FaultsConfig,
}

impl Plugin for SimDroneGpsPlugin {
    fn build(&self, app: &mut App) {
        let seeds = *app.world().resource::<SeededRng>();
        let mut receiver = GpsReceiver::new(self.receiver.clone());
        receiver.power_on(0.0);
        app.insert_resource(DroneGps {
            receiver,
            period_s: 1.0 / self.rate_hz,
            next_s: 0.0,
            start_unix_s: self.start_unix_s,
            rng: seeds.stream("sim.drone_gps"),
            faults: self.faults.clone(),
        })
        .add_systems(FixedUpdate, emit_gga.in_set(SimSystems::PublishSensors));
    }
}

fn emit_gga(
    mut gps: ResMut<DroneGps>,
    truth: Res<GroundTruth>,
    world: Res<ehc_core::world::WorldConfig>,
    step: Res<ControlStep>,
    mut out: MessageWriter<NmeaSentence>,
    mut frame_cache: Local<Option<(ehc_core::world::GeoOrigin, EnuFrame)>>,
) {
    let now = step.elapsed_s();
    if truth.steps == 0 || now < gps.next_s {
        return;
    }
    let gps = &mut *gps;
    gps.next_s += gps.period_s;
    use crate::config::FaultKind;
    use rand_distr::{Distribution, Normal};
    let mut measured = gps.receiver.measure(truth.drone.position_m, now, &mut gps.rng);
    let mut hdop = gps.receiver.hdop();
    if gps.faults.active(FaultKind::GpsDropout, now).is_some() {
        measured = None;
    }
    if let Some(w) = gps.faults.active(FaultKind::GpsDegraded, now) {
        let degraded = w.hdop.unwrap_or(DEFAULT_DEGRADED_HDOP).max(hdop);
        let extra = ((degraded * degraded - hdop * hdop).max(0.0)).sqrt() * ERROR_PER_HDOP_M;
        if let (Some(p), Ok(n)) = (measured.as_mut(), Normal::new(0.0, extra)) {
            p.x += n.sample(&mut gps.rng);
            p.y += n.sample(&mut gps.rng);
        }
        hdop = degraded;
    }
    if let (Some(w), Some(p)) = (gps.faults.active(FaultKind::GpsJump, now), measured.as_mut()) {
        let [e, n] = w.offset_m.unwrap_or(DEFAULT_JUMP_M);
        *p += Vec3::new(e, n, 0.0);
    }
    let frame = EnuFrame::cached(&mut frame_cache, &world.base);
    let text = gga_sentence(measured, frame, gps.start_unix_s as f64 + now, hdop, gps.receiver.satellites());
    out.write(NmeaSentence { source: GpsSource::Drone, stamp_s: now, text });
}

/// A `$GPGGA` sentence for `position` (None: no fix, quality 0) at Unix time `unix_s`.
pub fn gga_sentence(
    position: Option<Vec3>,
    frame: &EnuFrame,
    unix_s: f64,
    hdop: f32,
    satellites: u8,
) -> String {
    let day_s = unix_s.rem_euclid(86_400.0);
    let (h, m, s) = ((day_s / 3600.0) as u32, ((day_s % 3600.0) / 60.0) as u32, day_s % 60.0);
    let time = format!("{h:02}{m:02}{s:05.2}");
    let Some(p) = position else {
        return with_checksum(&format!("GPGGA,{time},,,,,0,00,99.9,,M,,M,,"));
    };
    let g = frame.enu_to_geodetic(Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
    let (lat, ns) = (g.lat_deg.abs(), if g.lat_deg >= 0.0 { 'N' } else { 'S' });
    let (lon, ew) = (g.lon_deg.abs(), if g.lon_deg >= 0.0 { 'E' } else { 'W' });
    let lat_field = format!("{:02}{:08.5}", lat.trunc() as u32, lat.fract() * 60.0);
    let lon_field = format!("{:03}{:08.5}", lon.trunc() as u32, lon.fract() * 60.0);
    // Geoid separation 0: the altitude field carries the ellipsoidal height.
    with_checksum(&format!(
        "GPGGA,{time},{lat_field},{ns},{lon_field},{ew},1,{satellites:02},{hdop:.1},{:.2},M,0.0,M,,",
        g.alt_m
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehc_core::world::GeoOrigin;

    #[test]
    fn gga_parses_back_to_the_position() {
        let origin = GeoOrigin { lat_deg: 7.957, lon_deg: 80.76, alt_m: 180.0 };
        let frame = EnuFrame::at_origin(&origin);
        let text = gga_sentence(Some(Vec3::new(1000.0, -2000.0, 30.0)), &frame, 1_765_000_000.5, 1.2, 9);
        let ehc_gps::NmeaMessage::Gga(gga) = ehc_gps::parse_sentence(&text).unwrap() else {
            panic!("not a GGA: {text}");
        };
        let fix = ehc_gps::fix_from_gga(&gga, &Default::default(), Some(&frame), GpsSource::Drone, 0.0);
        let enu = fix.expect("a valid fix").enu_m;
        // GGA carries 1e-5 arc-minutes: about 2 cm.
        assert!((enu - Vec3::new(1000.0, -2000.0, 30.0)).length() < 0.05, "{enu}");
        let no_fix = gga_sentence(None, &frame, 0.0, 1.2, 9);
        assert!(ehc_gps::parse_sentence(&no_fix).is_ok());
    }
}
