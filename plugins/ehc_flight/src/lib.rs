//! # ehc_flight — the flight-controller interface
//!
//! The boundary between ehc's autonomy and whatever flies the airframe (the simulated inner loop
//! today, a PX4/ArduPilot autopilot over MAVLink in the hardware issue). It owns the *flight
//! envelope*: every `VelocityCommand` is checked once, here, before any backend applies it, so a
//! controller bug (a NaN, an absurd speed) can never reach the motors. A non-finite command
//! becomes "hold" and is reported as a `MissionEvent` with kind `invalid_command`.
//!
//! # Reads
//! `VelocityCommand` (mutated in place).
//!
//! # Writes
//! `VelocityCommand` (limited), `MissionEvent` (`invalid_command`).
//!
//! # Runs in
//! [`FlightSystems::Guard`], at the start of `EhcPhase::Act`: backends order their command
//! systems `.after(FlightSystems::Guard)`.
//!
//! # Configuration
//! `[flight]` ([`FlightEnvelope`]): `max_horizontal_speed_m_s = 15`, `max_climb_m_s = 5`,
//! `max_descent_m_s = 3`, `max_yaw_rate_deg_s = 90`.
//!
//! # Example
//! ```
//! use bevy::prelude::*;
//! use ehc_core::prelude::*;
//! use ehc_flight::{FlightEnvelope, FlightEnvelopePlugin};
//!
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
//!     .add_plugins(FlightEnvelopePlugin(FlightEnvelope::default()));
//! app.update();
//! ```
use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use serde::Deserialize;

/// `[flight]`: limits every command must respect.
#[derive(Resource, Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightEnvelope {
    /// Horizontal speed limit, m/s.
    pub max_horizontal_speed_m_s: f32,
    /// Climb rate limit, m/s.
    pub max_climb_m_s: f32,
    /// Descent rate limit, m/s.
    pub max_descent_m_s: f32,
    /// Yaw rate limit, degrees per second.
    pub max_yaw_rate_deg_s: f32,
}

impl Default for FlightEnvelope {
    fn default() -> Self {
        Self {
            max_horizontal_speed_m_s: 15.0,
            max_climb_m_s: 5.0,
            max_descent_m_s: 3.0,
            max_yaw_rate_deg_s: 90.0,
        }
    }
}

impl Validate for FlightEnvelope {
    fn validate(&self, v: &mut Validator) {
        v.range("max_horizontal_speed_m_s", self.max_horizontal_speed_m_s.into(), 0.1, 40.0);
        v.range("max_climb_m_s", self.max_climb_m_s.into(), 0.1, 20.0);
        v.range("max_descent_m_s", self.max_descent_m_s.into(), 0.1, 20.0);
        v.range("max_yaw_rate_deg_s", self.max_yaw_rate_deg_s.into(), 1.0, 720.0);
    }
}

impl FlightEnvelope {
    /// `cmd` limited to the envelope; `None` if it is not a finite command.
    pub fn limit(&self, cmd: &VelocityCommand) -> Option<VelocityCommand> {
        if !cmd.is_finite() {
            return None;
        }
        let horizontal =
            Vec2::new(cmd.forward_m_s, cmd.right_m_s).clamp_length_max(self.max_horizontal_speed_m_s);
        let yaw = self.max_yaw_rate_deg_s.to_radians();
        Some(VelocityCommand {
            forward_m_s: horizontal.x,
            right_m_s: horizontal.y,
            up_m_s: cmd.up_m_s.clamp(-self.max_descent_m_s, self.max_climb_m_s),
            yaw_rate_rad_s: cmd.yaw_rate_rad_s.clamp(-yaw, yaw),
        })
    }
}

/// Public sets of this crate.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightSystems {
    /// Commands are checked and limited (start of `Act`).
    Guard,
}

/// Adds the envelope guard.
pub struct FlightEnvelopePlugin(pub FlightEnvelope);

impl Plugin for FlightEnvelopePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.0.clone())
            .configure_sets(FixedUpdate, FlightSystems::Guard.in_set(EhcPhase::Act))
            .add_systems(FixedUpdate, guard_commands.in_set(FlightSystems::Guard));
    }
}

fn guard_commands(
    mut commands: MessageMutator<VelocityCommand>,
    envelope: Res<FlightEnvelope>,
    step: Res<ControlStep>,
    mut events: MessageWriter<MissionEvent>,
) {
    for cmd in commands.read() {
        *cmd = match envelope.limit(cmd) {
            Some(limited) => limited,
            None => {
                events.write(MissionEvent {
                    stamp_s: step.elapsed_s(),
                    kind: "invalid_command".into(),
                    reason: format!("non-finite velocity command {cmd:?} replaced by hold"),
                });
                VelocityCommand::HOLD
            }
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_and_rejects() {
        let env = FlightEnvelope::default();
        let fast = VelocityCommand { forward_m_s: 30.0, right_m_s: 40.0, up_m_s: -9.0, yaw_rate_rad_s: 5.0 };
        let l = env.limit(&fast).unwrap();
        assert!((Vec2::new(l.forward_m_s, l.right_m_s).length() - 15.0).abs() < 1e-4);
        assert!((l.forward_m_s / l.right_m_s - 0.75).abs() < 1e-4, "direction kept");
        assert_eq!(l.up_m_s, -3.0);
        assert!((l.yaw_rate_rad_s - 90f32.to_radians()).abs() < 1e-6);
        let nan = VelocityCommand { forward_m_s: f32::NAN, ..Default::default() };
        assert!(env.limit(&nan).is_none());
    }

    #[test]
    fn guard_replaces_nan_by_hold_in_the_app() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(FlightEnvelopePlugin(FlightEnvelope::default()));
        app.add_systems(
            FixedUpdate,
            (|mut w: MessageWriter<VelocityCommand>| {
                w.write(VelocityCommand { up_m_s: f32::INFINITY, ..Default::default() });
            })
            .in_set(EhcPhase::Control),
        );
        #[derive(Resource, Default)]
        struct Seen(Vec<VelocityCommand>, usize);
        app.init_resource::<Seen>();
        app.add_systems(
            FixedUpdate,
            (|mut r: MessageReader<VelocityCommand>,
              mut e: MessageReader<MissionEvent>,
              mut seen: ResMut<Seen>| {
                seen.0.extend(r.read().copied());
                seen.1 += e.read().filter(|e| e.kind == "invalid_command").count();
            })
            .in_set(EhcPhase::Act)
            .after(FlightSystems::Guard),
        );
        app.update();
        app.update();
        let seen = app.world().resource::<Seen>();
        assert_eq!(seen.0, vec![VelocityCommand::HOLD]);
        assert_eq!(seen.1, 1);
    }
}
