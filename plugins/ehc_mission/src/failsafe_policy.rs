//! The failsafe policy: one pure function from the conditions of a control step to the one
//! action the mission takes, PX4's commander failsafe framework as the model
//! (`src/modules/commander/failsafe/framework.h`).
//!
//! **Law.** Each [`FailsafeRule`] pairs a [`FailsafeCause`] with a [`ClearCondition`] and an
//! optional delay; what it asks for depends on the [`MissionPhase`] ([`rule_action`]). A rule
//! is *active* while its condition holds, and after that until its clear condition is met. The
//! selected action is the most severe among the active rules ([`FailsafeAction`] is ordered
//! None < Warn < Hold < Return < Land < Disarm < Yield); between rules of equal severity the
//! one earlier in [`FailsafeRule::table`] wins. A rule with a delay asks only for `Hold` until
//! its condition has held for the delay (PX4: "hold, then the action"), and keeps its action
//! once the delay has run out.
//!
//! **Invariants.**
//! * [`select`] is pure: the same memory, inputs and time give the same result; nothing but its
//!   return value changes.
//! * Exactly one cause is selected (or none): the mission applies the effects of that one only,
//!   and reports it; a cause that never wins a step is never reported.
//! * A selection is reported ([`Selection::changed`]) when its cause or its action changes, so
//!   a delayed rule reports its hold and then its action.
use serde::Serialize;

use crate::herd_config::FailsafeConfig;

/// What the mission does about a failsafe, ordered by severity (the most severe active wins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// Nothing.
    #[default]
    None,
    /// Carry on; report it.
    Warn,
    /// Hover where the drone is; the mission's own logic waits.
    Hold,
    /// Fly home and land there.
    Return,
    /// Land where the drone is.
    Land,
    /// On the ground: stay (or become) disarmed; a sortie in preparation is aborted and no
    /// dispatch is taken.
    Disarm,
    /// The flight controller flies by itself (its link is down, or a pilot took its mode): the
    /// mission stops commanding.
    Yield,
}

/// Why a failsafe acted. Its snake-case name is the `MissionEvent` kind and the report's entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeCause {
    /// The flight controller's link is down (the backend says so, or no vehicle state for
    /// `fc_link_timeout_s`).
    FcLinkLost,
    /// The flight controller left the companion's mode (a pilot, or its own failsafe).
    FcModeLost,
    /// The flight controller refused to arm `arming_attempts` times.
    TakeoffAborted,
    /// The battery is under `battery_critical`.
    LandCriticalBattery,
    /// What the battery would hold after the flight home is under `battery_reserve`.
    ReturnLowBattery,
    /// Farther from home than `max_distance_from_home_m`.
    GeofenceDistance,
    /// Outside the altitude band.
    GeofenceAltitude,
    /// Inside a no-fly zone.
    GeofenceNoFly,
    /// The drone's GPS has given no fix for `gps_timeout_s`.
    GpsLost,
    /// The drone's GPS fix has an HDOP over `gps_max_hdop`, or disagrees with the flight
    /// controller's position by more than `gps_jump_m`.
    GpsDegraded,
    /// The camera has delivered no frame for `camera_timeout_s` while it should.
    CameraLost,
}

impl FailsafeCause {
    /// Every cause, in the policy's priority order (earlier wins a tie of severity).
    pub const ALL: [FailsafeCause; 11] = [
        FailsafeCause::FcModeLost,
        FailsafeCause::FcLinkLost,
        FailsafeCause::TakeoffAborted,
        FailsafeCause::LandCriticalBattery,
        FailsafeCause::GeofenceNoFly,
        FailsafeCause::GeofenceDistance,
        FailsafeCause::GeofenceAltitude,
        FailsafeCause::ReturnLowBattery,
        FailsafeCause::GpsLost,
        FailsafeCause::GpsDegraded,
        FailsafeCause::CameraLost,
    ];

    /// The snake-case name (event kind, report entry).
    pub fn name(self) -> &'static str {
        match self {
            FailsafeCause::FcLinkLost => "fc_link_lost",
            FailsafeCause::FcModeLost => "fc_mode_lost",
            FailsafeCause::TakeoffAborted => "takeoff_aborted",
            FailsafeCause::LandCriticalBattery => "land_critical_battery",
            FailsafeCause::ReturnLowBattery => "return_low_battery",
            FailsafeCause::GeofenceDistance => "geofence_distance",
            FailsafeCause::GeofenceAltitude => "geofence_altitude",
            FailsafeCause::GeofenceNoFly => "geofence_no_fly",
            FailsafeCause::GpsLost => "gps_lost",
            FailsafeCause::GpsDegraded => "gps_degraded",
            FailsafeCause::CameraLost => "camera_lost",
        }
    }

    fn index(self) -> usize {
        Self::ALL.iter().position(|c| *c == self).unwrap_or(0)
    }
}

/// When an active rule stops being active (PX4's `ClearCondition`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClearCondition {
    /// As soon as its condition no longer holds.
    WhenConditionClears,
    /// Once its condition no longer holds and the vehicle is disarmed on the ground (the
    /// sortie is over): a return is not undone in the air.
    OnDisarm,
    /// Never, for the rest of the run.
    Never,
}

/// Where the sortie is, as the policy sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionPhase {
    /// On the ground, disarmed or arming: waiting for a dispatch, or preparing to take off.
    OnPad,
    /// Climbing out over home.
    Takeoff,
    /// Away from home on the task (transit, acquire, herd; a waypoint leg).
    Mission,
    /// Flying home.
    Returning,
    /// Descending to land.
    Landing,
    /// The flight controller flies by itself; the mission commands nothing.
    FlightControllerFlies,
}

/// One rule of the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailsafeRule {
    /// Its cause.
    pub cause: FailsafeCause,
    /// When it clears.
    pub clear: ClearCondition,
    /// Hold this long before its action (0: at once), seconds.
    pub delay_s: f32,
}

impl FailsafeRule {
    /// The rules, in priority order, with `config`'s delays.
    pub fn table(config: &FailsafeConfig) -> [FailsafeRule; 11] {
        FailsafeCause::ALL.map(|cause| {
            let (clear, delay_s) = match cause {
                FailsafeCause::FcModeLost | FailsafeCause::LandCriticalBattery => {
                    (ClearCondition::Never, 0.0)
                }
                FailsafeCause::FcLinkLost
                | FailsafeCause::TakeoffAborted
                | FailsafeCause::GpsDegraded
                | FailsafeCause::CameraLost => (ClearCondition::WhenConditionClears, 0.0),
                FailsafeCause::GeofenceNoFly
                | FailsafeCause::GeofenceDistance
                | FailsafeCause::GeofenceAltitude => (ClearCondition::OnDisarm, config.hold_before_return_s),
                FailsafeCause::ReturnLowBattery | FailsafeCause::GpsLost => (ClearCondition::OnDisarm, 0.0),
            };
            FailsafeRule { cause, clear, delay_s }
        })
    }
}

/// What `cause` asks for in `phase` (before any delay).
pub fn rule_action(cause: FailsafeCause, phase: MissionPhase) -> FailsafeAction {
    use FailsafeAction as A;
    use MissionPhase as P;
    if phase == P::FlightControllerFlies {
        // Nothing the mission commands reaches the vehicle, or may: it only reports.
        return match cause {
            FailsafeCause::FcModeLost | FailsafeCause::FcLinkLost => A::Yield,
            _ => A::None,
        };
    }
    match cause {
        FailsafeCause::FcModeLost => A::Yield,
        // On the pad the vehicle just stays there; in the air its own failsafe flies.
        FailsafeCause::FcLinkLost => match phase {
            P::OnPad => A::Disarm,
            _ => A::Yield,
        },
        FailsafeCause::TakeoffAborted => match phase {
            P::OnPad => A::Disarm,
            _ => A::None,
        },
        FailsafeCause::LandCriticalBattery => match phase {
            P::OnPad => A::Disarm,
            _ => A::Land,
        },
        FailsafeCause::ReturnLowBattery => match phase {
            P::OnPad => A::Disarm,
            P::Takeoff | P::Mission => A::Return,
            _ => A::None,
        },
        FailsafeCause::GeofenceNoFly | FailsafeCause::GeofenceDistance | FailsafeCause::GeofenceAltitude => {
            match phase {
                P::Takeoff | P::Mission => A::Return,
                _ => A::None,
            }
        }
        FailsafeCause::GpsLost => match phase {
            P::OnPad => A::Disarm,
            P::Takeoff | P::Mission => A::Return,
            _ => A::Warn,
        },
        FailsafeCause::GpsDegraded => match phase {
            P::OnPad => A::None,
            _ => A::Warn,
        },
        FailsafeCause::CameraLost => match phase {
            P::Mission => A::Warn,
            _ => A::None,
        },
    }
}

/// The conditions of one step (true: the condition holds now).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FailsafeConditions {
    /// [`FailsafeCause::FcLinkLost`].
    pub fc_link_lost: bool,
    /// [`FailsafeCause::FcModeLost`]: the flight controller said so (this step or before).
    pub fc_mode_lost: bool,
    /// [`FailsafeCause::TakeoffAborted`].
    pub arming_refused: bool,
    /// [`FailsafeCause::LandCriticalBattery`].
    pub battery_critical: bool,
    /// [`FailsafeCause::ReturnLowBattery`] (the prediction of the charge left at home).
    pub battery_low: bool,
    /// [`FailsafeCause::GeofenceDistance`].
    pub geofence_distance: bool,
    /// [`FailsafeCause::GeofenceAltitude`].
    pub geofence_altitude: bool,
    /// [`FailsafeCause::GeofenceNoFly`].
    pub geofence_no_fly: bool,
    /// [`FailsafeCause::GpsLost`].
    pub gps_lost: bool,
    /// [`FailsafeCause::GpsDegraded`].
    pub gps_degraded: bool,
    /// [`FailsafeCause::CameraLost`].
    pub camera_lost: bool,
}

impl FailsafeConditions {
    /// Whether `cause`'s condition holds.
    pub fn holds(&self, cause: FailsafeCause) -> bool {
        match cause {
            FailsafeCause::FcLinkLost => self.fc_link_lost,
            FailsafeCause::FcModeLost => self.fc_mode_lost,
            FailsafeCause::TakeoffAborted => self.arming_refused,
            FailsafeCause::LandCriticalBattery => self.battery_critical,
            FailsafeCause::ReturnLowBattery => self.battery_low,
            FailsafeCause::GeofenceDistance => self.geofence_distance,
            FailsafeCause::GeofenceAltitude => self.geofence_altitude,
            FailsafeCause::GeofenceNoFly => self.geofence_no_fly,
            FailsafeCause::GpsLost => self.gps_lost,
            FailsafeCause::GpsDegraded => self.gps_degraded,
            FailsafeCause::CameraLost => self.camera_lost,
        }
    }

    /// The conditions with `cause`'s set.
    pub fn with(mut self, cause: FailsafeCause) -> Self {
        let flag = match cause {
            FailsafeCause::FcLinkLost => &mut self.fc_link_lost,
            FailsafeCause::FcModeLost => &mut self.fc_mode_lost,
            FailsafeCause::TakeoffAborted => &mut self.arming_refused,
            FailsafeCause::LandCriticalBattery => &mut self.battery_critical,
            FailsafeCause::ReturnLowBattery => &mut self.battery_low,
            FailsafeCause::GeofenceDistance => &mut self.geofence_distance,
            FailsafeCause::GeofenceAltitude => &mut self.geofence_altitude,
            FailsafeCause::GeofenceNoFly => &mut self.geofence_no_fly,
            FailsafeCause::GpsLost => &mut self.gps_lost,
            FailsafeCause::GpsDegraded => &mut self.gps_degraded,
            FailsafeCause::CameraLost => &mut self.camera_lost,
        };
        *flag = true;
        self
    }
}

/// The inputs of one step: where the sortie is, the vehicle on the ground or not, and the
/// conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailsafeInputs {
    /// The sortie's phase.
    pub phase: MissionPhase,
    /// Landed and disarmed (clears the `OnDisarm` rules whose condition is gone).
    pub disarmed_on_ground: bool,
    /// The conditions.
    pub conditions: FailsafeConditions,
}

/// One rule's memory between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RuleMemory {
    /// Active since then (`None`: not active), seconds.
    pub active_since_s: Option<f64>,
}

/// The policy's memory between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FailsafeMemory {
    /// Per cause, in [`FailsafeCause::ALL`] order.
    pub rules: [RuleMemory; 11],
    /// The latest selection.
    pub selected: Option<(FailsafeCause, FailsafeAction)>,
}

/// The policy's answer for one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Selection {
    /// The action to apply.
    pub action: FailsafeAction,
    /// The cause of that action (`None` when the action is `None`).
    pub cause: Option<FailsafeCause>,
    /// The cause or the action differs from the previous step's: report it.
    pub changed: bool,
    /// The selected rule's delay is still running (it holds before its action).
    pub delayed: bool,
}

/// One step of the policy: the memory after `inputs` at `now_s`, and the selected action.
pub fn select(
    rules: &[FailsafeRule; 11],
    memory: &FailsafeMemory,
    inputs: &FailsafeInputs,
    now_s: f64,
) -> (FailsafeMemory, Selection) {
    let mut next = *memory;
    let mut best: Option<(FailsafeAction, FailsafeCause, bool)> = None;
    for rule in rules {
        let i = rule.cause.index();
        let holds = inputs.conditions.holds(rule.cause);
        let was = memory.rules[i].active_since_s;
        let active_since = match (holds, was, rule.clear) {
            (true, Some(t), _) => Some(t),
            (true, None, _) => Some(now_s),
            (false, None, _) => None,
            (false, Some(_), ClearCondition::WhenConditionClears) => None,
            (false, Some(_), ClearCondition::OnDisarm) if inputs.disarmed_on_ground => None,
            (false, Some(t), _) => Some(t),
        };
        next.rules[i].active_since_s = active_since;
        let Some(since) = active_since else { continue };
        let wanted = rule_action(rule.cause, inputs.phase);
        let delayed = wanted > FailsafeAction::Hold && now_s - since < f64::from(rule.delay_s);
        let action = if delayed { FailsafeAction::Hold } else { wanted };
        if action == FailsafeAction::None {
            continue;
        }
        // Strictly more severe only: the earlier rule keeps a tie.
        if best.is_none_or(|(a, _, _)| action > a) {
            best = Some((action, rule.cause, delayed));
        }
    }
    let selected = best.map(|(a, c, _)| (c, a));
    next.selected = selected;
    let selection = Selection {
        action: best.map_or(FailsafeAction::None, |b| b.0),
        cause: best.map(|b| b.1),
        changed: selected.is_some() && selected != memory.selected,
        delayed: best.is_some_and(|b| b.2),
    };
    (next, selection)
}

#[cfg(test)]
mod tests {
    use super::*;
    use FailsafeAction as A;
    use FailsafeCause as C;
    use MissionPhase as P;

    fn rules() -> [FailsafeRule; 11] {
        FailsafeRule::table(&FailsafeConfig { hold_before_return_s: 3.0, ..Default::default() })
    }

    fn conditions(causes: &[C]) -> FailsafeConditions {
        causes.iter().fold(FailsafeConditions::default(), |c, cause| c.with(*cause))
    }

    fn one_step(phase: P, causes: &[C]) -> Selection {
        let inputs = FailsafeInputs { phase, disarmed_on_ground: false, conditions: conditions(causes) };
        select(&rules(), &FailsafeMemory::default(), &inputs, 10.0).1
    }

    /// One row per rule and phase: the action it asks for on its own (after its delay).
    #[test]
    fn each_rule_alone() {
        #[rustfmt::skip]
        let rows: [(C, [A; 5]); 11] = [
            //                       OnPad      Takeoff    Mission    Returning  Landing
            (C::FcModeLost,          [A::Yield,  A::Yield,  A::Yield,  A::Yield,  A::Yield]),
            (C::FcLinkLost,          [A::Disarm, A::Yield,  A::Yield,  A::Yield,  A::Yield]),
            (C::TakeoffAborted,      [A::Disarm, A::None,   A::None,   A::None,   A::None]),
            (C::LandCriticalBattery, [A::Disarm, A::Land,   A::Land,   A::Land,   A::Land]),
            (C::GeofenceNoFly,       [A::None,   A::Return, A::Return, A::None,   A::None]),
            (C::GeofenceDistance,    [A::None,   A::Return, A::Return, A::None,   A::None]),
            (C::GeofenceAltitude,    [A::None,   A::Return, A::Return, A::None,   A::None]),
            (C::ReturnLowBattery,    [A::Disarm, A::Return, A::Return, A::None,   A::None]),
            (C::GpsLost,             [A::Disarm, A::Return, A::Return, A::Warn,   A::Warn]),
            (C::GpsDegraded,         [A::None,   A::Warn,   A::Warn,   A::Warn,   A::Warn]),
            (C::CameraLost,          [A::None,   A::None,   A::Warn,   A::None,   A::None]),
        ];
        let phases = [P::OnPad, P::Takeoff, P::Mission, P::Returning, P::Landing];
        for (cause, actions) in rows {
            for (phase, want) in phases.into_iter().zip(actions) {
                let rule = rules()[cause.index()];
                let inputs =
                    FailsafeInputs { phase, disarmed_on_ground: false, conditions: conditions(&[cause]) };
                // After any delay.
                let (_, s) = select(&rules(), &FailsafeMemory::default(), &inputs, 0.0);
                let mem = FailsafeMemory {
                    rules: std::array::from_fn(|i| RuleMemory {
                        active_since_s: (i == cause.index()).then_some(0.0),
                    }),
                    selected: None,
                };
                let (_, late) = select(&rules(), &mem, &inputs, f64::from(rule.delay_s) + 0.01);
                assert_eq!(late.action, want, "{cause:?} in {phase:?}");
                assert_eq!(late.cause, (want != A::None).then_some(cause), "{cause:?} in {phase:?}");
                if rule.delay_s > 0.0 && want > A::Hold {
                    assert_eq!((s.action, s.delayed), (A::Hold, true), "{cause:?} holds first in {phase:?}");
                } else {
                    assert_eq!(s.action, want, "{cause:?} in {phase:?} at once");
                }
            }
            // With the flight controller flying, only the link and mode rules say anything.
            let fc = one_step(P::FlightControllerFlies, &[cause]);
            let want = if matches!(cause, C::FcModeLost | C::FcLinkLost) { A::Yield } else { A::None };
            assert_eq!(fc.action, want, "{cause:?}");
        }
    }

    /// Every pair of rules that can be active together, in every phase: the more severe action
    /// wins, a tie goes to the earlier rule in the table, and only the winner is reported.
    #[test]
    fn every_pair_of_rules_the_most_severe_wins() {
        let phases = [P::OnPad, P::Takeoff, P::Mission, P::Returning, P::Landing, P::FlightControllerFlies];
        let mut pairs = 0;
        for (i, a) in C::ALL.iter().enumerate() {
            for b in &C::ALL[i + 1..] {
                for phase in phases {
                    // Both past their delays.
                    let mem = FailsafeMemory {
                        rules: std::array::from_fn(|k| RuleMemory {
                            active_since_s: (k == a.index() || k == b.index()).then_some(0.0),
                        }),
                        selected: None,
                    };
                    let inputs = FailsafeInputs {
                        phase,
                        disarmed_on_ground: false,
                        conditions: conditions(&[*a, *b]),
                    };
                    let (_, s) = select(&rules(), &mem, &inputs, 100.0);
                    let (aa, ab) = (rule_action(*a, phase), rule_action(*b, phase));
                    let want = aa.max(ab);
                    assert_eq!(s.action, want, "{a:?} + {b:?} in {phase:?}");
                    let winner = if want == A::None {
                        None
                    } else if aa >= ab {
                        Some(*a)
                    } else {
                        Some(*b)
                    };
                    assert_eq!(s.cause, winner, "{a:?} + {b:?} in {phase:?}");
                    pairs += 1;
                }
            }
        }
        assert_eq!(pairs, 55 * 6);
    }

    /// The conflict of the critical battery and a geofence breach in one step: the landing is
    /// the action, the geofence neither holds nor is reported.
    #[test]
    fn critical_battery_and_geofence_in_one_step_land_and_report_only_the_battery() {
        let s = one_step(P::Mission, &[C::GeofenceDistance, C::LandCriticalBattery]);
        assert_eq!((s.action, s.cause, s.changed), (A::Land, Some(C::LandCriticalBattery), true));
        // Low battery and a geofence breach: both return; the geofence rule, earlier in the table,
        // holds first (its delay), then returns.
        let s = one_step(P::Mission, &[C::ReturnLowBattery, C::GeofenceDistance]);
        assert_eq!((s.action, s.cause), (A::Return, Some(C::ReturnLowBattery)));
    }

    #[test]
    fn a_delayed_rule_holds_then_acts_and_reports_both() {
        let r = rules();
        let inputs = FailsafeInputs {
            phase: P::Mission,
            disarmed_on_ground: false,
            conditions: conditions(&[C::GeofenceNoFly]),
        };
        let (m1, s1) = select(&r, &FailsafeMemory::default(), &inputs, 50.0);
        assert_eq!((s1.action, s1.changed, s1.delayed), (A::Hold, true, true));
        let (m2, s2) = select(&r, &m1, &inputs, 52.0);
        assert_eq!((s2.action, s2.changed), (A::Hold, false));
        // Back outside the zone during the hold: the breach is latched (clears on disarm).
        let outside = FailsafeInputs { conditions: FailsafeConditions::default(), ..inputs };
        let (m3, s3) = select(&r, &m2, &outside, 53.1);
        assert_eq!((s3.action, s3.cause, s3.changed), (A::Return, Some(C::GeofenceNoFly), true));
        // Returning: nothing more to do; on the ground disarmed it clears.
        let home = FailsafeInputs { phase: P::Returning, ..outside };
        assert_eq!(select(&r, &m3, &home, 60.0).1.action, A::None);
        let landed = FailsafeInputs { phase: P::OnPad, disarmed_on_ground: true, ..outside };
        let (m4, _) = select(&r, &m3, &landed, 90.0);
        assert_eq!(m4.rules[C::GeofenceNoFly.index()].active_since_s, None);
    }

    #[test]
    fn clear_conditions() {
        let r = rules();
        let on =
            |c: C, phase| FailsafeInputs { phase, disarmed_on_ground: false, conditions: conditions(&[c]) };
        let off = |phase, disarmed| FailsafeInputs {
            phase,
            disarmed_on_ground: disarmed,
            conditions: FailsafeConditions::default(),
        };
        // When the condition clears: the link comes back.
        let (m, _) = select(&r, &FailsafeMemory::default(), &on(C::FcLinkLost, P::Mission), 1.0);
        assert_eq!(select(&r, &m, &off(P::Mission, false), 2.0).1.action, A::None);
        // On disarm: a low battery still returns once the prediction recovers in the air.
        let (m, _) = select(&r, &FailsafeMemory::default(), &on(C::ReturnLowBattery, P::Mission), 1.0);
        let (m, s) = select(&r, &m, &off(P::Mission, false), 2.0);
        assert_eq!(s.action, A::Return);
        let (m, _) = select(&r, &m, &off(P::OnPad, true), 3.0);
        assert_eq!(select(&r, &m, &off(P::Mission, false), 4.0).1.action, A::None);
        // Never: a mode taken away stays taken, disarmed or not.
        let (m, _) = select(&r, &FailsafeMemory::default(), &on(C::FcModeLost, P::OnPad), 1.0);
        let (_, s) = select(&r, &m, &off(P::OnPad, true), 2.0);
        assert_eq!((s.action, s.cause), (A::Yield, Some(C::FcModeLost)));
    }

    #[test]
    fn no_conditions_select_nothing_and_report_nothing() {
        let s = one_step(P::Mission, &[]);
        assert_eq!((s.action, s.cause, s.changed), (A::None, None, false));
        // A warning that does not change is reported once.
        let r = rules();
        let inputs = FailsafeInputs {
            phase: P::Mission,
            disarmed_on_ground: false,
            conditions: conditions(&[C::CameraLost]),
        };
        let (m, s) = select(&r, &FailsafeMemory::default(), &inputs, 1.0);
        assert!(s.changed);
        assert!(!select(&r, &m, &inputs, 2.0).1.changed);
    }

    #[test]
    fn causes_serialise_as_their_names() {
        for c in C::ALL {
            assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{}\"", c.name()));
        }
        assert_eq!(serde_json::to_string(&A::Return).unwrap(), "\"return\"");
    }
}
