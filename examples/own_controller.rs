//! Fly the simulated hexacopter with a controller of your own: the simulated world and the flight
//! envelope from ehc, one system of yours in `EhcPhase::Control` writing `VelocityCommand`s.
//!
//! `cargo run --release --example own_controller`
use bevy::prelude::*;
use ehc::app::sim_world_app;
use ehc::config::load_scenario;
use ehc::run::Simulation;
use ehc_core::prelude::*;

/// Climb to 20 m, then fly a square of 100 m sides, 25 s per side at 4 m/s, turning right.
fn square(
    step: Res<ControlStep>,
    mut states: MessageReader<VehicleState>,
    mut out: MessageWriter<VelocityCommand>,
) {
    let Some(state) = states.read().last() else { return };
    let t = step.elapsed_s();
    let up = (20.0 - state.position_m.z).clamp(-2.0, 2.0);
    let side = (t / 25.0) as u32 % 4;
    // Point the nose along the side being flown (compass heading 0, 90, 180, 270 degrees).
    let wanted = side as f32 * std::f32::consts::FRAC_PI_2;
    let error = (wanted - state.heading_rad + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
        - std::f32::consts::PI;
    let forward = if state.position_m.z > 15.0 && error.abs() < 0.2 { 4.0 } else { 0.0 };
    out.write(VelocityCommand {
        forward_m_s: forward,
        right_m_s: 0.0,
        up_m_s: up,
        yaw_rate_rad_s: 1.5 * error,
    });
}

fn main() {
    let cfg = match load_scenario(None) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let mut app = sim_world_app(&cfg);
    app.add_systems(FixedUpdate, square.in_set(EhcPhase::Control));
    let mut sim = Simulation::from_app(app, &cfg);
    for _ in 0..12 {
        sim.run_for(10.0);
        let d = &sim.truth().drone;
        println!(
            "t = {:5.0} s  position ({:7.1}, {:7.1}, {:5.1}) m  battery {:4.1}%",
            sim.time_s(),
            d.position_m.x,
            d.position_m.y,
            d.position_m.z,
            100.0 * d.battery.remaining
        );
    }
}
