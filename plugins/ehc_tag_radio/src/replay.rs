//! Anti-replay: a sliding window over packet sequence numbers.
//!
//! The scheme of IPsec (RFC 4303 §3.4.3, RFC 6479): remember the highest sequence number accepted
//! and a bitmap of which of the [`WINDOW`] numbers at and below it were seen. A number above the
//! highest is new; one inside the window is new unless its bit is set; one below the window is
//! too old to tell and is rejected. Reordering within the window (XBee mesh retries deliver out of
//! order) is accepted, duplicates and old packets are not.
//!
//! [`check`](ReplayWindow::check) does not change the window; call
//! [`commit`](ReplayWindow::commit) only after the packet's MAC verified, so forged packets can
//! never move the window.
//!
//! Sequence numbers are u32 and never wrap: at one packet a second a tag needs 136 years. A tag
//! keeps its counter across reboots (non-volatile memory), or gets a new key.

/// Window length, packets.
pub const WINDOW: u32 = 64;

/// Why a sequence number is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReplayError {
    /// Already accepted.
    #[error("sequence {sequence} was already received")]
    Duplicate {
        /// The packet's sequence number.
        sequence: u32,
    },
    /// Below the window.
    #[error("sequence {sequence} is {WINDOW} or more behind the newest accepted ({highest})")]
    TooOld {
        /// The packet's sequence number.
        sequence: u32,
        /// Highest accepted.
        highest: u32,
    },
}

/// The replay window of one sender.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayWindow {
    /// Highest accepted sequence number; `None` before the first packet.
    highest: Option<u32>,
    /// Bit `i` set: `highest − i` was accepted.
    seen: u64,
}

impl ReplayWindow {
    /// A window that has accepted nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Highest accepted sequence number.
    pub fn highest(&self) -> Option<u32> {
        self.highest
    }

    /// Whether `sequence` would be accepted.
    pub fn check(&self, sequence: u32) -> Result<(), ReplayError> {
        let Some(highest) = self.highest else { return Ok(()) };
        if sequence > highest {
            return Ok(());
        }
        let behind = highest - sequence;
        if behind >= WINDOW {
            return Err(ReplayError::TooOld { sequence, highest });
        }
        if self.seen & (1u64 << behind) != 0 {
            return Err(ReplayError::Duplicate { sequence });
        }
        Ok(())
    }

    /// Record `sequence` as accepted. Call after [`check`](Self::check) passed.
    pub fn commit(&mut self, sequence: u32) {
        match self.highest {
            None => {
                self.highest = Some(sequence);
                self.seen = 1;
            }
            Some(highest) if sequence > highest => {
                let ahead = sequence - highest;
                self.seen = if ahead >= WINDOW { 0 } else { self.seen << ahead };
                self.seen |= 1;
                self.highest = Some(sequence);
            }
            Some(highest) => {
                let behind = highest - sequence;
                if behind < WINDOW {
                    self.seen |= 1u64 << behind;
                }
            }
        }
    }

    /// [`check`](Self::check), then [`commit`](Self::commit) if it passed.
    pub fn check_and_commit(&mut self, sequence: u32) -> Result<(), ReplayError> {
        self.check(sequence)?;
        self.commit(sequence);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashSet;

    #[test]
    fn in_order_duplicates_and_old() {
        let mut w = ReplayWindow::new();
        assert_eq!(w.check_and_commit(0), Ok(()));
        assert_eq!(w.check_and_commit(0), Err(ReplayError::Duplicate { sequence: 0 }));
        for s in 1..200 {
            assert_eq!(w.check_and_commit(s), Ok(()));
        }
        assert_eq!(w.highest(), Some(199));
        assert_eq!(w.check(199), Err(ReplayError::Duplicate { sequence: 199 }));
        assert_eq!(w.check(136), Err(ReplayError::Duplicate { sequence: 136 }));
        assert_eq!(w.check(135), Err(ReplayError::TooOld { sequence: 135, highest: 199 }));
        assert_eq!(w.check(0), Err(ReplayError::TooOld { sequence: 0, highest: 199 }));
    }

    #[test]
    fn reordering_within_the_window_is_accepted_once() {
        let mut w = ReplayWindow::new();
        w.commit(100);
        // Late arrivals inside the window.
        for s in [99, 50, 37, 98] {
            assert_eq!(w.check_and_commit(s), Ok(()), "{s}");
        }
        assert_eq!(w.check(50), Err(ReplayError::Duplicate { sequence: 50 }));
        assert_eq!(w.check(36), Err(ReplayError::TooOld { sequence: 36, highest: 100 }));
        // A jump keeps the bits that still fit and forgets the rest.
        w.commit(130);
        assert_eq!(w.check(99), Err(ReplayError::Duplicate { sequence: 99 }));
        assert_eq!(w.check(97), Ok(()));
        assert_eq!(w.check(50), Err(ReplayError::TooOld { sequence: 50, highest: 130 }));
        w.commit(1000);
        assert_eq!(w.check(999), Ok(()));
        assert_eq!(w.check(937), Ok(()));
        assert_eq!(w.check(936), Err(ReplayError::TooOld { sequence: 936, highest: 1000 }));
        // The extremes of u32.
        w.commit(u32::MAX);
        assert_eq!(w.check(u32::MAX), Err(ReplayError::Duplicate { sequence: u32::MAX }));
        assert_eq!(w.check(u32::MAX - 63), Ok(()));
    }

    #[test]
    fn check_does_not_change_the_window() {
        let mut w = ReplayWindow::new();
        w.commit(10);
        let before = w;
        let _ = w.check(11);
        let _ = w.check(5);
        assert_eq!(w, before);
    }

    #[test]
    fn matches_a_reference_model_on_random_traffic() {
        // Reference: accept iff never seen and within WINDOW of the max accepted so far.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..50 {
            let mut seqs: Vec<u32> = (0..300).collect();
            // Local shuffles (reordering) plus duplicates.
            for chunk in seqs.chunks_mut(rng.random_range(2..90)) {
                chunk.shuffle(&mut rng);
            }
            let dups: Vec<u32> = (0..60).map(|_| seqs[rng.random_range(0..seqs.len())]).collect();
            for d in dups {
                let at = rng.random_range(0..seqs.len());
                seqs.insert(at, d);
            }
            let mut w = ReplayWindow::new();
            let mut seen = HashSet::new();
            let mut max: Option<u32> = None;
            for s in seqs {
                let want_ok = !seen.contains(&s) && max.is_none_or(|m| s > m || m - s < WINDOW);
                let got = w.check_and_commit(s);
                assert_eq!(got.is_ok(), want_ok, "seq {s}, max {max:?}: {got:?}");
                if want_ok {
                    seen.insert(s);
                    max = Some(max.map_or(s, |m| m.max(s)));
                }
            }
        }
    }
}
