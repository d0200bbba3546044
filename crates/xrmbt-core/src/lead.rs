//! Legs carried ahead: the networks' legs trail the real ones by a few frames (they see a step
//! only once the headset has moved with it; on the validation walks the avatar's legs match
//! the truth of 3–5 frames earlier best), so each leg joint's rotation is carried a little
//! further along its recent turn per frame.

use crate::rotation::{quat_from_axis_angle, quat_to_axis_angle};
use crate::skeleton::{Joint, NUM_JOINTS};
use glam::Quat;

/// The joints carried ahead: hips, knees, ankles and toes (the pelvis and the upper body
/// follow the measured headset and controllers).
const LEG_JOINTS: [Joint; 8] = [
    Joint::LHip,
    Joint::RHip,
    Joint::LKnee,
    Joint::RKnee,
    Joint::LAnkle,
    Joint::RAnkle,
    Joint::LFoot,
    Joint::RFoot,
];

/// How far ahead, and how smoothly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegLeadConfig {
    /// Model frames ahead (0: the legs as the networks pose them).
    pub frames: f32,
    /// α of the exponential smoothing of each joint's turn per frame (1 = none): the turn of
    /// one frame is noisy, and carrying it ahead multiplies the noise.
    pub turn_smoothing: f32,
}

impl Default for LegLeadConfig {
    /// Chosen on validation (docs/RESULTS.md, "Sixteenth round"): the lower body 16.34 →
    /// 16.13 cm, the walks' 14.44 → 13.81, jitter 1.70 → 1.86 × the ground truth's.
    fn default() -> Self {
        Self {
            frames: 2.0,
            turn_smoothing: 0.3,
        }
    }
}

/// The legs carried ahead over one tracking session.
#[derive(Clone, Debug, Default)]
pub struct LegLead {
    pub config: LegLeadConfig,
    /// The leg joints' rotations as given in the previous frame (`None` at a session's start).
    last: Option<[Quat; LEG_JOINTS.len()]>,
    /// Each joint's smoothed turn per frame, in its own frame.
    turns: [Quat; LEG_JOINTS.len()],
}

impl LegLead {
    pub fn new(config: LegLeadConfig) -> Self {
        Self {
            config,
            last: None,
            turns: [Quat::IDENTITY; LEG_JOINTS.len()],
        }
    }

    pub fn reset(&mut self) {
        self.last = None;
        self.turns = [Quat::IDENTITY; LEG_JOINTS.len()];
    }

    /// Carry the leg joints of `local` (parent-relative rotations) ahead.
    pub fn apply(&mut self, local: &mut [Quat; NUM_JOINTS]) {
        let now = LEG_JOINTS.map(|j| local[j.index()].normalize());
        if let (Some(before), true) = (self.last, self.config.frames > 0.0) {
            let alpha = self.config.turn_smoothing.clamp(0.0, 1.0);
            for (k, joint) in LEG_JOINTS.iter().enumerate() {
                // (The short way round: a sign flip of the quaternion is no turn.)
                let step = quat_from_axis_angle(quat_to_axis_angle(before[k].inverse() * now[k]));
                self.turns[k] = self.turns[k].slerp(step, alpha).normalize();
                let ahead =
                    quat_from_axis_angle(quat_to_axis_angle(self.turns[k]) * self.config.frames);
                local[joint.index()] = (now[k] * ahead).normalize();
            }
        }
        self.last = Some(now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::angle_between;

    /// A pose whose left knee is bent `angle` (about X) and whose right hip points sideways.
    fn pose(angle: f32) -> [Quat; NUM_JOINTS] {
        let mut local = [Quat::IDENTITY; NUM_JOINTS];
        local[Joint::LKnee.index()] = Quat::from_rotation_x(angle);
        local[Joint::RHip.index()] = Quat::from_rotation_z(0.3);
        local
    }

    #[test]
    fn a_steadily_bending_knee_is_carried_ahead_and_a_still_one_catches_up() {
        let mut lead = LegLead::new(LegLeadConfig::default());
        let knee = Joint::LKnee.index();
        // The first frame of a session is as given.
        let mut first = pose(0.0);
        lead.apply(&mut first);
        assert_eq!(first, pose(0.0));
        // Bending 0.01 rad a frame: once the smoothing has settled, 2 frames (0.02 rad) ahead.
        let mut out = pose(0.0);
        for t in 1..=40 {
            out = pose(0.01 * t as f32);
            lead.apply(&mut out);
        }
        let ahead = angle_between(out[knee], pose(0.40)[knee]);
        assert!((ahead - 0.02).abs() < 1e-3, "{ahead} rad ahead");
        // Joints that do not move, and the upper body, are left as they are.
        assert!(angle_between(out[Joint::RHip.index()], pose(0.0)[Joint::RHip.index()]) < 1e-5);
        assert_eq!(out[Joint::Spine1.index()], Quat::IDENTITY);
        // The knee stops: it comes back to where it is, no overshoot left after 30 frames.
        for _ in 0..30 {
            out = pose(0.40);
            lead.apply(&mut out);
        }
        assert!(angle_between(out[knee], pose(0.40)[knee]) < 1e-4);
        // Off (0 frames): as the networks pose it.
        let mut off = LegLead::new(LegLeadConfig {
            frames: 0.0,
            ..Default::default()
        });
        for t in 0..10 {
            let mut p = pose(0.01 * t as f32);
            off.apply(&mut p);
            assert_eq!(p, pose(0.01 * t as f32));
        }
    }
}
