//! The simulated drone GPS, end to end: NMEA GGA sentences from the simulator, parsed by
//! `ehc_gps` into `GpsFix` messages that agree with the ground truth within the receiver's noise.

use bevy::prelude::*;
use ehc::run::Simulation;
use ehc_core::prelude::*;
use ehc_gps::GpsSystems;
use ehc_sim::GroundTruth;

#[derive(Resource, Default)]
struct Errors(Vec<(f64, f32)>);

fn compare(mut fixes: MessageReader<GpsFix>, truth: Res<GroundTruth>, mut errors: ResMut<Errors>) {
    for f in fixes.read().filter(|f| f.source == GpsSource::Drone) {
        // The sentence was made from the truth at the end of the previous step: the one we see.
        let e = (f.enu_m - truth.drone.position_m).truncate().length();
        errors.0.push((f.stamp_s, e));
    }
}

#[test]
fn drone_gps_fixes_follow_the_truth_after_the_cold_start() {
    let cfg = ehc::config::load_scenario(None).unwrap();
    let mut app = ehc::app::sim_app(&cfg);
    app.init_resource::<Errors>()
        .add_systems(FixedUpdate, compare.in_set(EhcPhase::Perceive).after(GpsSystems));
    let mut sim = Simulation::from_app(app, &cfg);
    sim.run_for(90.0);
    let errors = &sim.app.world().resource::<Errors>().0;
    let cold_start = f64::from(cfg.sim.drone_gps.receiver.cold_start_s);
    assert!(errors.iter().all(|(t, _)| *t >= cold_start), "a fix before the cold start ended");
    // 5 Hz from the end of the cold start.
    let expected = ((90.0 - cold_start) * cfg.sim.drone_gps.rate_hz) as usize;
    assert!(errors.len().abs_diff(expected) <= 2, "{} fixes, expected {expected}", errors.len());
    let rms = (errors.iter().map(|(_, e)| e * e).sum::<f32>() / errors.len() as f32).sqrt();
    // Horizontal RMS = HDOP·UERE = 1.8 m.
    let r = &cfg.sim.drone_gps.receiver;
    assert!((rms - r.hdop * r.uere_m).abs() < 0.4, "horizontal RMS error {rms:.2} m");
}
