//! Closed loop in simulation: an elephant's collar wakes near the farm, reports over the lossy
//! XBee link, the ground base raises one intrusion when it enters and one when it leaves; forged
//! and replayed packets are rejected.
use crate::common;

use bevy::prelude::*;
use ehc::run::Simulation;
use ehc_core::prelude::*;
use ehc_mission::GroundBase;
use ehc_sim::SimSystems;
use ehc_sim::SimTags;
use ehc_tag_radio::xbee::ReceivePacket;
use ehc_tag_radio::{ApiMode, RadioLinkStats, TagKey, TagPayload, WakeState, XbeeFrame};

/// One elephant walking due east at 3 m/s straight across the 500 m farm.
fn crossing_scenario(base_loss: f32) -> String {
    format!(
        "
[scenario]
name = 'crossing'
description = 'a collared elephant walks across the farm'
duration_s = 600.0
stop_when_landed = false
[sim.radio]
base_loss = {base_loss}
[sim.elephants]
wander_speed_m_s = 3.0
heading_noise_rad_sqrt_s = 0.0
[[sim.herds]]
size = 1
center_m = [-800.0, 0.0]
heading_deg = 90.0
drive = 'wander'
spread_m = 0.0
"
    )
}

#[derive(Resource, Default)]
struct Tamper {
    latest: Option<Vec<u8>>,
    replayed: bool,
    forged: bool,
}

/// Keeps the latest frame delivered; at 200 s replays it, at 210 s sends a forged report that
/// puts tag 1 sixty kilometres north.
fn capture(mut tamper: ResMut<Tamper>, mut bytes: MessageReader<RadioBytes>, step: Res<ControlStep>) {
    if let Some(last) = bytes.read().last() {
        if step.elapsed_s() < 200.0 {
            tamper.latest = Some(last.bytes.clone());
        }
    }
}

fn tamper(mut tamper: ResMut<Tamper>, mut bytes: MessageWriter<RadioBytes>, step: Res<ControlStep>) {
    let now = step.elapsed_s();
    if now >= 200.0 && !tamper.replayed {
        if let Some(b) = tamper.latest.clone() {
            bytes.write(RadioBytes { stamp_s: now, bytes: b });
            tamper.replayed = true;
        }
    }
    if now >= 210.0 && !tamper.forged {
        let forged = TagPayload {
            tag_id: 1,
            sequence: 1_000_000,
            gps_time_unix_s: 0,
            lat_e7: 85_000_000,
            lon_e7: 807_600_000,
            alt_cm: 18_000,
            hdop_centi: 90,
            satellites: 9,
            fix: FixQuality::Gps,
            battery_mv: 4000,
            wake: WakeState::Awake,
        };
        let wrong_key = TagKey::from_hex("00112233445566778899aabbccddeeff").unwrap();
        let frame = XbeeFrame::ReceivePacket(ReceivePacket {
            src_addr64: 0x0013_A200_0000_0001,
            src_addr16: 0xFFFE,
            options: 1,
            payload: forged.seal(&wrong_key).to_vec(),
        });
        bytes.write(RadioBytes { stamp_s: now, bytes: frame.encode(ApiMode::Escaped).unwrap() });
        tamper.forged = true;
    }
}

struct Crossing {
    entered_gt_s: f64,
    left_gt_s: f64,
    events: Vec<(IntrusionKind, f64, Vec3)>,
    sim: Simulation,
}

fn run_crossing(tag: &str, base_loss: f32, tampering: bool) -> Crossing {
    let cfg = common::config_from(tag, &crossing_scenario(base_loss));
    let mut app = ehc::app::sim_app(&cfg);
    if tampering {
        app.init_resource::<Tamper>().add_systems(
            FixedUpdate,
            (capture, tamper).chain().in_set(EhcPhase::Sense).after(SimSystems::PublishSensors),
        );
    }
    let mut sim = Simulation::from_app(app, &cfg);
    // Collars are fitted at the first step that has ground truth.
    sim.step();
    sim.step();
    let tags = sim.app.world().resource::<SimTags>();
    assert!(!tags.collars.as_ref().unwrap()[0].device.is_awake(), "asleep 800 m out");
    let (mut entered_gt_s, mut left_gt_s) = (None, None);
    while sim.time_s() < 560.0 {
        sim.step();
        let e = sim.truth().elephants[0];
        let d = cfg.world.protected_area.signed_distance(e.position_m.truncate());
        if entered_gt_s.is_none() && d < 0.0 {
            entered_gt_s = Some(sim.time_s());
        }
        if entered_gt_s.is_some() && left_gt_s.is_none() && d >= cfg.ground_base.exit_margin_m {
            left_gt_s = Some(sim.time_s());
        }
    }
    let events = sim
        .app
        .world()
        .resource::<GroundBase>()
        .events
        .iter()
        .map(|e| (e.kind, e.stamp_s, e.position_m))
        .collect();
    Crossing { entered_gt_s: entered_gt_s.unwrap(), left_gt_s: left_gt_s.unwrap(), events, sim }
}

fn check_one_entry_one_exit(c: &Crossing, bound_s: f64) {
    assert_eq!(c.events.len(), 2, "events: {:?}", c.events);
    let (k0, t0, p0) = c.events[0];
    let (k1, t1, _) = c.events[1];
    assert_eq!((k0, k1), (IntrusionKind::Entered, IntrusionKind::Left));
    // GPS noise (σ ≈ 2.5 m) may decide a second early; the link and the 1 Hz rate make it later.
    assert!(
        t0 - c.entered_gt_s > -3.0 && t0 - c.entered_gt_s < bound_s,
        "entered {:.1} s after crossing",
        t0 - c.entered_gt_s
    );
    assert!(t1 - c.left_gt_s > -3.0 && t1 - c.left_gt_s < bound_s, "left {:.1} s after", t1 - c.left_gt_s);
    assert!((p0.length() - 500.0).abs() < 30.0, "entry reported at {p0}");
    let tags = c.sim.app.world().resource::<SimTags>();
    assert!(tags.collars.as_ref().unwrap()[0].device.wakes >= 1);
}

#[test]
fn an_elephant_crossing_the_farm_raises_one_entry_and_one_exit() {
    let c = run_crossing("crossing", 0.02, false);
    check_one_entry_one_exit(&c, 10.0);
    let link = c.sim.app.world().resource::<RadioLinkStats>();
    assert!(link.tag_reports > 300, "{} reports", link.tag_reports);
    assert_eq!(link.decoder.bytes_dropped, 0);
}

#[test]
fn the_intrusion_still_comes_through_thirty_percent_packet_loss() {
    let c = run_crossing("lossy", 0.3, false);
    check_one_entry_one_exit(&c, 20.0);
    let tags = c.sim.app.world().resource::<SimTags>();
    let delivered = tags.delivered as f64 / tags.sent as f64;
    assert!(delivered < 0.75 && delivered > 0.5, "delivered {:.0}%", 100.0 * delivered);
}

#[test]
fn forged_and_replayed_packets_are_rejected() {
    let c = run_crossing("tamper", 0.02, true);
    let world = c.sim.app.world();
    let tamper = world.resource::<Tamper>();
    assert!(tamper.replayed && tamper.forged);
    let link = world.resource::<RadioLinkStats>();
    assert_eq!(link.rejected.bad_mac, 1, "{:?}", link.rejected);
    assert_eq!(link.rejected.duplicate, 1, "{:?}", link.rejected);
    // The forged position never reached the ground base.
    let base = world.resource::<GroundBase>();
    assert!(!base.track.is_empty() && base.track.iter().all(|f| f.lat_deg < 8.0));
    check_one_entry_one_exit(&c, 10.0);
}
