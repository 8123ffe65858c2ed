//! What the herding mission can sense of its herd, and so how it herds: the **sensing mode**.
//!
//! * **camera and tag**: the visual servo on the herd's tracks, the collar gating which track is
//!   the collared elephant;
//! * **tag only** (the camera sees nothing of the family): the stand-off is held from the fused
//!   estimate ([`crate::herd_estimate`]: the collar less the offset learnt from the camera), the
//!   bee sound stays on and the camera keeps looking;
//! * **camera only** (the collar is stale, or the family wears none): the visual servo alone —
//!   the paper's "tag stale → stay on the visual target";
//! * **neither**: the drone holds, then climbs to search, then returns.
//!
//! The camera counts while the herd was seen within `camera_fresh_s`, the tag while its latest
//! fix is younger than `tag_fresh_s`. The mode is a pure function of those two ages; each change
//! is reported with the ages that caused it.

/// What is available of the herd.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sensing {
    /// The camera sees the herd and the collar reports.
    CameraAndTag,
    /// The collar reports; the camera sees nothing of the family.
    TagOnly,
    /// The camera sees the herd; no fresh collar fix.
    CameraOnly,
    /// Neither.
    Neither,
}

impl Sensing {
    /// The mode for a herd last seen `camera_age_s` ago whose collar's latest fix is
    /// `tag_age_s` old (infinite: never).
    pub fn from_ages(camera_age_s: f64, tag_age_s: f64, camera_fresh_s: f32, tag_fresh_s: f32) -> Self {
        let camera = camera_age_s <= f64::from(camera_fresh_s);
        let tag = tag_age_s <= f64::from(tag_fresh_s);
        match (camera, tag) {
            (true, true) => Sensing::CameraAndTag,
            (false, true) => Sensing::TagOnly,
            (true, false) => Sensing::CameraOnly,
            (false, false) => Sensing::Neither,
        }
    }

    /// Short name, for events.
    pub fn name(self) -> &'static str {
        match self {
            Sensing::CameraAndTag => "camera_and_tag",
            Sensing::TagOnly => "tag_only",
            Sensing::CameraOnly => "camera_only",
            Sensing::Neither => "neither",
        }
    }

    /// Whether the camera sees the herd.
    pub fn camera(self) -> bool {
        matches!(self, Sensing::CameraAndTag | Sensing::CameraOnly)
    }

    /// Whether the collar reports.
    pub fn tag(self) -> bool {
        matches!(self, Sensing::CameraAndTag | Sensing::TagOnly)
    }

    /// Why the mode changed from `from` to `self`: what was lost or regained, with its age.
    pub fn reason(self, from: Sensing, camera_age_s: f64, tag_age_s: f64) -> String {
        let age = |a: f64| if a.is_finite() { format!("{a:.1} s") } else { "ever".to_string() };
        let mut parts = Vec::new();
        match (from.camera(), self.camera()) {
            (true, false) => parts.push(format!("camera: herd unseen for {}", age(camera_age_s))),
            (false, true) => parts.push("camera: herd in view".to_string()),
            _ => {}
        }
        match (from.tag(), self.tag()) {
            (true, false) => parts.push(format!("collar: no fix for {}", age(tag_age_s))),
            (false, true) => parts.push(format!("collar: fix {} old", age(tag_age_s))),
            _ => {}
        }
        let what = match self {
            Sensing::CameraAndTag => "herding on the camera, the collar gating the target",
            Sensing::TagOnly => "holding the stand-off from the collar's estimate, sound on, camera looking",
            Sensing::CameraOnly => "herding on the visual target",
            Sensing::Neither => "holding, then climbing to search",
        };
        format!("{} → {}: {}; {what}", from.name(), self.name(), parts.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mode_follows_what_is_fresh() {
        let m = |c, t| Sensing::from_ages(c, t, 8.0, 15.0);
        assert_eq!(m(0.0, 1.0), Sensing::CameraAndTag);
        assert_eq!(m(8.1, 1.0), Sensing::TagOnly);
        assert_eq!(m(8.0, 15.0), Sensing::CameraAndTag, "the limits themselves are still fresh");
        assert_eq!(m(2.0, 16.0), Sensing::CameraOnly);
        assert_eq!(m(f64::INFINITY, f64::INFINITY), Sensing::Neither);
        assert!(Sensing::TagOnly.tag() && !Sensing::TagOnly.camera());
        assert!(Sensing::CameraOnly.camera() && !Sensing::CameraOnly.tag());
    }

    #[test]
    fn a_change_says_what_was_lost_and_how_long_ago() {
        let r = Sensing::TagOnly.reason(Sensing::CameraAndTag, 8.2, 0.4);
        assert!(r.starts_with("camera_and_tag → tag_only: camera: herd unseen for 8.2 s;"), "{r}");
        let r = Sensing::Neither.reason(Sensing::TagOnly, f64::INFINITY, 15.5);
        assert!(r.contains("collar: no fix for 15.5 s") && !r.contains("camera:"), "{r}");
        let r = Sensing::CameraAndTag.reason(Sensing::Neither, 0.0, 0.5);
        assert!(r.contains("camera: herd in view") && r.contains("collar: fix 0.5 s old"), "{r}");
    }
}
