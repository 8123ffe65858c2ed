//! What the failsafe policy ([`crate::failsafe_policy`]) is fed: the news of a step gathered
//! into its conditions, with a reason for each, and the policy's memory between steps.
//!
//! Both missions keep one [`FailsafeMonitor`]: they pass it the flight controller's events, the
//! drone's GPS fixes and the camera's frames as they come, then once per step ask it for the
//! [`FailsafeConditions`] of the vehicle's state ([`FailsafeMonitor::conditions`]) and for the
//! policy's selection ([`FailsafeMonitor::decide`]). Every cause the mission acted on is kept in
//! order ([`FailsafeMonitor::acted`]), each once per activation.
use bevy::math::{Vec2, Vec3};
use ehc_core::messages::{
    FixQuality, FlightControllerEvent, FlightControllerEventKind, GpsFix, GpsSource, VehicleState,
};

use crate::failsafe::{charge_left_after_return, geofence_breach};
use crate::failsafe_policy::{
    FailsafeCause, FailsafeConditions, FailsafeInputs, FailsafeMemory, FailsafeRule, MissionPhase, Selection,
    select,
};
use crate::herd_config::FailsafeConfig;

/// The failsafe inputs of a mission, accumulated step by step.
#[derive(Debug, Clone, Default)]
pub struct FailsafeMonitor {
    /// The policy's memory.
    pub memory: FailsafeMemory,
    /// The backend's latest word on the flight controller's link (`Some(reason)`: down).
    pub fc_link_down: Option<String>,
    /// The flight controller left the companion's mode, and why (kept: it never gives it back
    /// by itself).
    pub fc_mode_lost: Option<String>,
    /// The drone's latest GPS fix: when, where (ENU), its HDOP.
    pub drone_fix: Option<(f64, Vec3, f32)>,
    /// When the latest camera frame's tracks came, seconds.
    pub last_frame_s: Option<f64>,
    /// The causes acted on, in order.
    pub acted: Vec<FailsafeCause>,
    /// Why each condition holds (by [`FailsafeCause::ALL`] index), for the event's reason.
    details: [String; 11],
}

/// What a mission tells the monitor about its step beyond the vehicle's state.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a> {
    /// `[mission.failsafe]`.
    pub config: &'a FailsafeConfig,
    /// The step's time, seconds.
    pub now_s: f64,
    /// The home pad, ENU metres.
    pub home: Vec2,
    /// Cruise and landing speeds of the flight home, m/s.
    pub cruise_m_s: f32,
    /// Landing speed, m/s.
    pub landing_m_s: f32,
    /// The drone's filtered current, A.
    pub current_a: f32,
    /// The sortie's phase.
    pub phase: MissionPhase,
    /// The altitude floor applies (well clear of the take-off climb).
    pub above_floor: bool,
    /// The battery is judged (away from the pad, or on it with a dispatch to take).
    pub judge_battery: bool,
    /// The camera should deliver frames (acquiring, herding) since then, seconds.
    pub camera_expected_since_s: Option<f64>,
    /// The flight controller refused to arm often enough to give up, with its reasons.
    pub arming_refused: Option<&'a str>,
}

impl FailsafeMonitor {
    /// Take the flight controller's events of a step.
    pub fn observe_flight_controller(&mut self, events: &[FlightControllerEvent]) {
        for e in events {
            match e.kind {
                FlightControllerEventKind::LinkLost => self.fc_link_down = Some(e.reason.clone()),
                FlightControllerEventKind::LinkRestored | FlightControllerEventKind::Connected => {
                    self.fc_link_down = None
                }
                FlightControllerEventKind::ModeLost => {
                    self.fc_mode_lost.get_or_insert_with(|| e.reason.clone());
                }
                _ => {}
            }
        }
    }

    /// Take the GPS fixes of a step (the drone's only).
    pub fn observe_gps<'a>(&mut self, fixes: impl IntoIterator<Item = &'a GpsFix>) {
        for f in fixes {
            if f.source == GpsSource::Drone && f.quality != FixQuality::NoFix {
                self.drone_fix = Some((f.stamp_s, f.enu_m, f.hdop));
            }
        }
    }

    /// A camera frame's tracks came at `now_s`.
    pub fn observe_frame(&mut self, now_s: f64) {
        self.last_frame_s = Some(now_s);
    }

    fn set(&mut self, cause: FailsafeCause, why: String) -> bool {
        let i = FailsafeCause::ALL.iter().position(|c| *c == cause).unwrap_or(0);
        self.details[i] = why;
        true
    }

    /// Why `cause` holds (as last found).
    pub fn detail(&self, cause: FailsafeCause) -> &str {
        let i = FailsafeCause::ALL.iter().position(|c| *c == cause).unwrap_or(0);
        &self.details[i]
    }

    /// The conditions of the step for a vehicle last heard as `vs`.
    pub fn conditions(&mut self, vs: &VehicleState, cx: &StepContext) -> FailsafeConditions {
        let f = cx.config;
        let mut c = FailsafeConditions::default();
        let silent_s = cx.now_s - vs.stamp_s;
        if let Some(why) = self.fc_link_down.clone() {
            c.fc_link_lost = self.set(FailsafeCause::FcLinkLost, why);
        } else if silent_s > f64::from(f.fc_link_timeout_s) {
            c.fc_link_lost =
                self.set(FailsafeCause::FcLinkLost, format!("no vehicle state for {silent_s:.1} s"));
        }
        if let Some(why) = self.fc_mode_lost.clone() {
            c.fc_mode_lost = self.set(FailsafeCause::FcModeLost, why);
        }
        if let Some(reasons) = cx.arming_refused {
            c.arming_refused = self.set(
                FailsafeCause::TakeoffAborted,
                format!("the flight controller would not arm ({reasons}): sortie aborted on the pad"),
            );
        }
        if cx.judge_battery {
            let b = &vs.battery;
            if b.remaining < f.battery_critical {
                c.battery_critical = self.set(
                    FailsafeCause::LandCriticalBattery,
                    format!(
                        "{:.0}% left, under the critical {:.0}%: landing here",
                        b.remaining * 100.0,
                        f.battery_critical * 100.0
                    ),
                );
            }
            let left = charge_left_after_return(
                f,
                b,
                cx.current_a,
                vs.position_m,
                cx.home,
                cx.cruise_m_s,
                cx.landing_m_s,
            );
            if left < f.battery_reserve {
                c.battery_low = self.set(
                    FailsafeCause::ReturnLowBattery,
                    format!(
                        "{:.0}% left, {:.0}% after the flight home: reserve is {:.0}%",
                        b.remaining * 100.0,
                        left * 100.0,
                        f.battery_reserve * 100.0
                    ),
                );
            }
        }
        if cx.phase != MissionPhase::OnPad
            && let Some((kind, why)) = geofence_breach(f, vs.position_m, cx.home, cx.above_floor)
        {
            let cause = match kind {
                "geofence_distance" => FailsafeCause::GeofenceDistance,
                "geofence_altitude" => FailsafeCause::GeofenceAltitude,
                _ => FailsafeCause::GeofenceNoFly,
            };
            let holds = self.set(cause, format!("{why}: hold, then return"));
            c = c.with(cause);
            debug_assert!(holds);
        }
        if let Some((at, p, hdop)) = self.drone_fix {
            let age = cx.now_s - at;
            if age > f64::from(f.gps_timeout_s) {
                c.gps_lost =
                    self.set(FailsafeCause::GpsLost, format!("no fix from the drone's GPS for {age:.1} s"));
            } else if hdop > f.gps_max_hdop {
                c.gps_degraded = self.set(
                    FailsafeCause::GpsDegraded,
                    format!("the drone's GPS has an HDOP of {hdop:.1}, over {:.1}", f.gps_max_hdop),
                );
            } else {
                let off = p.truncate().distance(vs.position_m.truncate());
                if off > f.gps_jump_m {
                    c.gps_degraded = self.set(
                        FailsafeCause::GpsDegraded,
                        format!(
                            "the drone's GPS is {off:.0} m from the flight controller's position (over {:.0} m)",
                            f.gps_jump_m
                        ),
                    );
                }
            }
        }
        if let Some(since) = cx.camera_expected_since_s {
            let last = self.last_frame_s.unwrap_or(since).max(since);
            let age = cx.now_s - last;
            if age > f64::from(f.camera_timeout_s) {
                c.camera_lost =
                    self.set(FailsafeCause::CameraLost, format!("no camera frame for {age:.1} s"));
            }
        }
        c
    }

    /// The policy's selection for `conditions` in `phase`; the memory moves on, and a newly
    /// selected cause is added to [`Self::acted`].
    pub fn decide(
        &mut self,
        config: &FailsafeConfig,
        phase: MissionPhase,
        disarmed_on_ground: bool,
        conditions: FailsafeConditions,
        now_s: f64,
    ) -> Selection {
        let inputs = FailsafeInputs { phase, disarmed_on_ground, conditions };
        let previous = self.memory.selected.map(|(c, _)| c);
        let (memory, selection) = select(&FailsafeRule::table(config), &self.memory, &inputs, now_s);
        self.memory = memory;
        if let Some(cause) = selection.cause
            && previous != Some(cause)
        {
            self.acted.push(cause);
        }
        selection
    }

    /// The names of the causes acted on, in order (the report's `failsafes`).
    pub fn acted_names(&self) -> Vec<String> {
        self.acted.iter().map(|c| c.name().to_string()).collect()
    }
}
