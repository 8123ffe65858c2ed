//! Herd members the camera has lost sight of, kept where the herd says they are.
//!
//! From the stand-off point (18 m behind the centre of a family that flees 20–30 m deep) the
//! family's rear members walk beside and under the drone, out of a forward camera's view, so
//! the mean of the members *seen* lies metres beyond the family's centre and the drone closes
//! in on the rear ones. A family keeps its formation while it flees, so a member that leaves the
//! view is remembered by its offsets from the members seen with it at that moment, and its
//! position is predicted from where those members are now (the rigid-formation assumption); when
//! none of them is seen it moves with the herd's velocity.
//!
//! A remembered member is forgotten when it is seen again (its track returns, or a track new to
//! the herd appears within `merge_radius_m` of the prediction: the tracker gave it a new id),
//! when its predicted point has been in the camera's clear view for `in_view_timeout_s` with
//! nothing new there (the prediction is wrong, the member left, or the prediction sits on a
//! member already counted: the caller's `in_clear_view` says so; a duplicate track that died on
//! an elephant leaves such a twin), when it strays beyond
//! `herd_radius_m` of the herd's centre, or after `max_age_s`.
use bevy::math::Vec2;

/// When a remembered member is forgotten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryLimits {
    /// Longest a member is remembered, seconds (0: no memory).
    pub max_age_s: f64,
    /// A track new to the herd this close to a prediction is that member, metres.
    pub merge_radius_m: f32,
    /// A prediction in clear view with nothing there for this long is dropped, seconds.
    pub in_view_timeout_s: f64,
    /// A prediction farther than this from the herd's centre is dropped, metres.
    pub herd_radius_m: f32,
}

/// One member out of view.
#[derive(Debug, Clone, PartialEq)]
pub struct RememberedMember {
    /// Its track when it was lost.
    pub track_id: u64,
    /// Where it is predicted to be now, ENU metres on the ground.
    pub position_m: Vec2,
    /// When it was lost, seconds.
    pub lost_at_s: f64,
    /// Its position minus each member's seen with it when it was lost.
    offsets: Vec<(u64, Vec2)>,
    /// How long its prediction has been in clear view with nothing there, seconds.
    unmatched_in_view_s: f64,
}

/// A herd member in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// Its track.
    pub track_id: u64,
    /// Its ground point, ENU metres.
    pub point_m: Vec2,
    /// Whether its box is whole (not cut by the frame's edge).
    pub whole: bool,
}

/// The members out of view and the members seen in the previous frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HerdMemory {
    members: Vec<RememberedMember>,
    /// Each member's offsets from the others at its last whole sighting (both boxes whole).
    whole_offsets: Vec<(u64, Vec<(u64, Vec2)>)>,
    last_seen: Vec<(u64, Vec2)>,
    last_s: Option<f64>,
    formation_velocity_m_s: Option<Vec2>,
}

impl HerdMemory {
    /// Members out of view now.
    pub fn members(&self) -> &[RememberedMember] {
        &self.members
    }

    /// Their predicted positions.
    pub fn points(&self) -> impl Iterator<Item = Vec2> + '_ {
        self.members.iter().map(|m| m.position_m)
    }

    /// The mean velocity of the members seen in both of the last two frames, m/s (`None` when
    /// none was): the herd's own motion, which a change of who is in view does not disturb as
    /// it does the centre's.
    pub fn formation_velocity_m_s(&self) -> Option<Vec2> {
        self.formation_velocity_m_s
    }

    /// Forget everything (the herd is lost or the herding is over).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// One frame at `now_s`: `seen` are the herd's members in it (track id, ground point),
    /// `herd_velocity_m_s` the herd's estimated velocity, `centre_m` its estimated centre, and
    /// `in_clear_view` says whether a ground point would be seen if a member stood there (inside
    /// the frame, not behind a nearer elephant).
    pub fn update(
        &mut self,
        now_s: f64,
        sightings: &[Sighting],
        herd_velocity_m_s: Vec2,
        centre_m: Vec2,
        in_clear_view: impl Fn(Vec2) -> bool,
        limits: &MemoryLimits,
    ) {
        let dt = self.last_s.map_or(0.0, |t| (now_s - t).max(0.0));
        self.last_s = Some(now_s);
        let seen: Vec<(u64, Vec2)> = sightings.iter().map(|s| (s.track_id, s.point_m)).collect();
        let seen = &seen[..];
        for a in sightings.iter().filter(|s| s.whole) {
            let offsets: Vec<(u64, Vec2)> = sightings
                .iter()
                .filter(|b| b.whole && b.track_id != a.track_id)
                .map(|b| (b.track_id, a.point_m - b.point_m))
                .collect();
            match self.whole_offsets.iter_mut().find(|(id, _)| *id == a.track_id) {
                Some(entry) => entry.1 = offsets,
                None => self.whole_offsets.push((a.track_id, offsets)),
            }
        }
        let is_seen = |id: u64| seen.iter().any(|(j, _)| *j == id);
        let (moved, n) = seen
            .iter()
            .filter_map(|(id, p)| self.last_seen.iter().find(|(j, _)| j == id).map(|(_, q)| *p - *q))
            .fold((Vec2::ZERO, 0.0f32), |(s, n), d| (s + d, n + 1.0));
        self.formation_velocity_m_s = (n > 0.0 && dt > 0.0).then(|| moved / (n * dt as f32));
        if limits.max_age_s > 0.0 {
            for &(id, p) in &self.last_seen {
                if is_seen(id) || self.members.iter().any(|m| m.track_id == id) {
                    continue;
                }
                let whole = self
                    .whole_offsets
                    .iter()
                    .find(|(j, _)| *j == id)
                    .map(|(_, o)| o.iter().filter(|(k, _)| is_seen(*k)).copied().collect::<Vec<_>>())
                    .filter(|o| !o.is_empty());
                let offsets = whole.unwrap_or_else(|| {
                    self.last_seen.iter().filter(|(j, _)| is_seen(*j)).map(|&(j, q)| (j, p - q)).collect()
                });
                self.members.push(RememberedMember {
                    track_id: id,
                    position_m: p,
                    lost_at_s: now_s - dt,
                    offsets,
                    unmatched_in_view_s: 0.0,
                });
            }
        }
        self.members.retain_mut(|m| {
            if is_seen(m.track_id) {
                return false;
            }
            let (sum, n) = m
                .offsets
                .iter()
                .filter_map(|(j, off)| seen.iter().find(|(k, _)| k == j).map(|(_, q)| *q + *off))
                .fold((Vec2::ZERO, 0.0f32), |(s, n), p| (s + p, n + 1.0));
            m.position_m = if n > 0.0 { sum / n } else { m.position_m + herd_velocity_m_s * dt as f32 };
            let refound = seen.iter().any(|(j, q)| {
                !m.offsets.iter().any(|(k, _)| k == j) && q.distance(m.position_m) <= limits.merge_radius_m
            });
            if in_clear_view(m.position_m) {
                m.unmatched_in_view_s += dt;
            } else {
                m.unmatched_in_view_s = 0.0;
            }
            !refound
                && m.unmatched_in_view_s < limits.in_view_timeout_s
                && now_s - m.lost_at_s <= limits.max_age_s
                && m.position_m.distance(centre_m) <= limits.herd_radius_m
        });
        self.last_seen = seen.to_vec();
        let members = &self.members;
        self.whole_offsets.retain(|(id, _)| is_seen(*id) || members.iter().any(|m| m.track_id == *id));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(points: &[(u64, Vec2)]) -> Vec<Sighting> {
        points.iter().map(|&(track_id, point_m)| Sighting { track_id, point_m, whole: true }).collect()
    }

    const LIMITS: MemoryLimits =
        MemoryLimits { max_age_s: 60.0, merge_radius_m: 3.0, in_view_timeout_s: 1.0, herd_radius_m: 40.0 };

    /// Three members walking north at 1 m/s in formation; member 3 leaves the view at t = 1.
    fn walk(memory: &mut HerdMemory, from_s: f64, to_s: f64, with_3: impl Fn(f64) -> bool) {
        let (from, to) = ((from_s * 10.0).round() as u32, (to_s * 10.0).round() as u32);
        for k in from..=to {
            let t = f64::from(k) / 10.0;
            let y = t as f32;
            let mut seen = vec![(1, Vec2::new(0.0, 20.0 + y)), (2, Vec2::new(5.0, 25.0 + y))];
            if with_3(t) {
                seen.push((3, Vec2::new(-6.0, 2.0 + y)));
            }
            memory.update(
                t,
                &self::seen(&seen),
                Vec2::new(0.0, 1.0),
                Vec2::new(0.0, 15.0 + y),
                |_| false,
                &LIMITS,
            );
        }
    }

    #[test]
    fn a_member_out_of_view_moves_with_its_formation() {
        let mut memory = HerdMemory::default();
        walk(&mut memory, 0.0, 10.0, |t| t < 1.0);
        let [m] = memory.members() else { panic!("{memory:?}") };
        // The formation walks north at 1 m/s whoever is in view.
        let v = memory.formation_velocity_m_s().unwrap();
        assert!(v.distance(Vec2::Y) < 1e-3, "{v}");
        assert_eq!(m.track_id, 3);
        // At t = 10 member 3 walks at (-6, 12).
        assert!(m.position_m.distance(Vec2::new(-6.0, 12.0)) < 1e-3, "{m:?}");
        // It comes back into view under its own track: forgotten.
        walk(&mut memory, 10.1, 10.3, |_| true);
        assert!(memory.members().is_empty());
    }

    #[test]
    fn a_member_seen_again_under_a_new_track_is_forgotten() {
        let mut memory = HerdMemory::default();
        walk(&mut memory, 0.0, 3.0, |t| t < 1.0);
        assert_eq!(memory.members().len(), 1);
        let seen = [(1, Vec2::new(0.0, 23.1)), (2, Vec2::new(5.0, 28.1)), (9, Vec2::new(-5.0, 5.5))];
        memory.update(3.1, &self::seen(&seen), Vec2::Y, Vec2::new(0.0, 18.0), |_| false, &LIMITS);
        assert!(memory.members().is_empty(), "{memory:?}");
    }

    #[test]
    fn a_prediction_in_clear_view_with_nothing_there_is_dropped() {
        let mut memory = HerdMemory::default();
        walk(&mut memory, 0.0, 1.5, |t| t < 1.0);
        assert_eq!(memory.members().len(), 1);
        let seen = [(1, Vec2::new(0.0, 21.6)), (2, Vec2::new(5.0, 26.6))];
        let mut t = 1.6;
        // Out of view: kept; in view: dropped after the timeout, not before.
        memory.update(t, &self::seen(&seen), Vec2::Y, Vec2::new(0.0, 16.6), |_| true, &LIMITS);
        for _ in 0..8 {
            t += 0.1;
            memory.update(t, &self::seen(&seen), Vec2::Y, Vec2::new(0.0, 16.6), |_| true, &LIMITS);
        }
        assert_eq!(memory.members().len(), 1, "dropped before the timeout");
        for _ in 0..3 {
            t += 0.1;
            memory.update(t, &self::seen(&seen), Vec2::Y, Vec2::new(0.0, 16.6), |_| true, &LIMITS);
        }
        assert!(memory.members().is_empty());
    }

    #[test]
    fn without_references_it_moves_with_the_herd_and_ages_out() {
        let mut memory = HerdMemory::default();
        walk(&mut memory, 0.0, 1.0, |t| t < 1.0);
        let start = memory.members()[0].position_m;
        let limits = MemoryLimits { max_age_s: 5.0, ..LIMITS };
        // Nothing seen: it moves at the herd's velocity.
        memory.update(3.0, &[], Vec2::new(2.0, 0.0), start, |_| false, &limits);
        let m = &memory.members()[0];
        assert!(m.position_m.distance(start + Vec2::new(4.0, 0.0)) < 1e-3, "{m:?}");
        memory.update(7.0, &[], Vec2::ZERO, start, |_| false, &limits);
        assert!(memory.members().is_empty(), "older than max_age_s");
        // And with no memory configured nothing is remembered.
        let mut off = HerdMemory::default();
        let none = MemoryLimits { max_age_s: 0.0, ..LIMITS };
        off.update(0.0, &seen(&[(1, Vec2::ZERO), (2, Vec2::X)]), Vec2::ZERO, Vec2::ZERO, |_| false, &none);
        off.update(0.1, &seen(&[(1, Vec2::ZERO)]), Vec2::ZERO, Vec2::ZERO, |_| false, &none);
        assert!(off.members().is_empty());
    }

    #[test]
    fn a_member_is_remembered_from_its_last_whole_sighting() {
        let mut memory = HerdMemory::default();
        let whole = |id, y: f32, w| Sighting { track_id: id, point_m: Vec2::new(0.0, y), whole: w };
        memory.update(
            0.0,
            &[whole(1, 20.0, true), whole(2, 5.0, true)],
            Vec2::ZERO,
            Vec2::ZERO,
            |_| false,
            &LIMITS,
        );
        // Member 2 slips out at the bottom: cut by the edge, its ground point reads 2 m too far.
        memory.update(
            0.1,
            &[whole(1, 20.0, true), whole(2, 7.0, false)],
            Vec2::ZERO,
            Vec2::ZERO,
            |_| false,
            &LIMITS,
        );
        memory.update(0.2, &[whole(1, 20.0, true)], Vec2::ZERO, Vec2::ZERO, |_| false, &LIMITS);
        let [m] = memory.members() else { panic!("{memory:?}") };
        assert!(m.position_m.distance(Vec2::new(0.0, 5.0)) < 1e-4, "{m:?}");
    }
}
