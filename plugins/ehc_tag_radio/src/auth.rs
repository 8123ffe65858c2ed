//! Accepting tag packets: per-tag keys, MAC verification and one replay window per tag.
use std::collections::HashMap;

use crate::payload::{self, PayloadError, TagKey, TagPayload};
use crate::replay::{ReplayError, ReplayWindow};

/// Why a tag packet was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TagRejection {
    /// Not a well-formed, authentic payload.
    #[error(transparent)]
    Payload(#[from] PayloadError),
    /// No key configured for the tag id the packet claims.
    #[error("tag {0} has no key configured")]
    UnknownTag(u16),
    /// Authentic but already received or too old.
    #[error("tag {tag_id}: replay: {reason}")]
    Replay {
        /// Tag id.
        tag_id: u16,
        /// Which check failed.
        reason: ReplayError,
    },
}

/// Rejections by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RejectionCounts {
    /// Empty, wrong length for its version.
    pub wrong_length: u64,
    /// Unknown payload version.
    pub unknown_version: u64,
    /// Tag id without a key.
    pub unknown_tag: u64,
    /// MAC did not verify: forged or corrupted.
    pub bad_mac: u64,
    /// Sequence number already received.
    pub duplicate: u64,
    /// Sequence number below the replay window.
    pub too_old: u64,
    /// Authentic, but a field has an undefined value.
    pub bad_field: u64,
}

impl RejectionCounts {
    /// Count one rejection.
    pub fn record(&mut self, r: &TagRejection) {
        match r {
            TagRejection::Payload(PayloadError::Empty | PayloadError::WrongLength { .. }) => {
                self.wrong_length += 1
            }
            TagRejection::Payload(PayloadError::UnknownVersion(_)) => self.unknown_version += 1,
            TagRejection::Payload(PayloadError::BadMac { .. }) => self.bad_mac += 1,
            TagRejection::Payload(PayloadError::BadField { .. }) => self.bad_field += 1,
            TagRejection::UnknownTag(_) => self.unknown_tag += 1,
            TagRejection::Replay { reason: ReplayError::Duplicate { .. }, .. } => self.duplicate += 1,
            TagRejection::Replay { reason: ReplayError::TooOld { .. }, .. } => self.too_old += 1,
        }
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.wrong_length
            + self.unknown_version
            + self.unknown_tag
            + self.bad_mac
            + self.duplicate
            + self.too_old
            + self.bad_field
    }
}

/// The keys of the tags ehc listens to and each tag's replay window.
#[derive(Debug, Clone, Default)]
pub struct TagAuthenticator {
    keys: HashMap<u16, TagKey>,
    windows: HashMap<u16, ReplayWindow>,
}

impl TagAuthenticator {
    /// An authenticator that knows `keys`.
    pub fn new(keys: impl IntoIterator<Item = (u16, TagKey)>) -> Self {
        Self { keys: keys.into_iter().collect(), windows: HashMap::new() }
    }

    /// Tag ids with a key.
    pub fn tag_ids(&self) -> impl Iterator<Item = u16> + '_ {
        self.keys.keys().copied()
    }

    /// Check a packet's RF data: version and length, key, MAC, fields, then the replay window;
    /// the window moves only for packets that pass everything.
    pub fn accept(&mut self, rf_data: &[u8]) -> Result<TagPayload, TagRejection> {
        let tag_id = payload::claimed_tag_id(rf_data)?;
        let key = self.keys.get(&tag_id).ok_or(TagRejection::UnknownTag(tag_id))?;
        let p = payload::open(rf_data, key)?;
        let window = self.windows.entry(tag_id).or_default();
        window.check(p.sequence).map_err(|reason| TagRejection::Replay { tag_id, reason })?;
        window.commit(p.sequence);
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::tests::{key, sample};

    #[test]
    fn accepts_once_and_counts_every_reason() {
        let mut auth = TagAuthenticator::new([(1, key(1)), (2, key(2))]);
        let mut counts = RejectionCounts::default();
        let mut run = |auth: &mut TagAuthenticator, bytes: &[u8]| {
            let r = auth.accept(bytes);
            if let Err(e) = &r {
                counts.record(e);
            }
            r
        };
        let good = sample(1, 10).seal(&key(1));
        assert_eq!(run(&mut auth, &good), Ok(sample(1, 10)));
        assert_eq!(
            run(&mut auth, &good),
            Err(TagRejection::Replay { tag_id: 1, reason: ReplayError::Duplicate { sequence: 10 } })
        );
        // A forgery with a fresh sequence number must not move the window: the genuine
        // packet 11 is still accepted afterwards.
        let forged = sample(1, 11).seal(&key(9));
        assert_eq!(run(&mut auth, &forged), Err(PayloadError::BadMac { tag_id: 1 }.into()));
        assert!(run(&mut auth, &sample(1, 11).seal(&key(1))).is_ok());
        // Tag 2's key does not work for tag 1 and vice versa.
        assert!(run(&mut auth, &sample(2, 1).seal(&key(1))).is_err());
        assert!(run(&mut auth, &sample(2, 1).seal(&key(2))).is_ok());
        // Windows are per tag: tag 2's sequence 10 is new.
        assert!(run(&mut auth, &sample(2, 10).seal(&key(2))).is_ok());
        assert_eq!(run(&mut auth, &sample(3, 1).seal(&key(3))), Err(TagRejection::UnknownTag(3)));
        assert!(run(&mut auth, &sample(1, 200).seal(&key(1))).is_ok());
        assert!(matches!(
            run(&mut auth, &sample(1, 12).seal(&key(1))),
            Err(TagRejection::Replay { reason: ReplayError::TooOld { .. }, .. })
        ));
        assert!(run(&mut auth, &good[..20]).is_err());
        let mut v9 = good;
        v9[0] = 9;
        assert!(run(&mut auth, &v9).is_err());
        assert_eq!(
            counts,
            RejectionCounts {
                wrong_length: 1,
                unknown_version: 1,
                unknown_tag: 1,
                bad_mac: 2,
                duplicate: 1,
                too_old: 1,
                bad_field: 0,
            }
        );
        assert_eq!(counts.total(), 7);
        let msg =
            TagRejection::Replay { tag_id: 1, reason: ReplayError::Duplicate { sequence: 10 } }.to_string();
        assert!(msg.contains("tag 1") && msg.contains("replay") && msg.contains("10"), "{msg}");
    }
}
