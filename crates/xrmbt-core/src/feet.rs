//! Planted feet after the networks: a foot that comes down low and slow is locked where it
//! landed until it lifts or the body walks away from it; no foot goes below the floor; the
//! knee solves the difference (two-bone IK hip → ankle, the ankle keeping its rotation).

use crate::features::RigidPose;
use crate::ik::reach;
use crate::skeleton::{Joint, Skeleton, FOOT_CLEARANCE, NUM_JOINTS};
use glam::{Quat, Vec3};

/// A foot is in contact when its sole is within this of the floor…
pub const CONTACT_HEIGHT_M: f32 = 0.05;
/// …and its ankle moves slower than this (horizontally; the networks' planted feet drift).
pub const CONTACT_SPEED_MS: f32 = 1.0;
/// A foot that stands still (slower than this) is in contact up to this high: the networks
/// leave a standing user's feet hovering a few centimetres when the posture is unusual.
pub const STILL_SPEED_MS: f32 = 0.15;
pub const STILL_CONTACT_HEIGHT_M: f32 = 0.15;
/// A locked foot lifts when its sole is predicted this high, or this much higher than when
/// it was locked…
pub const RELEASE_HEIGHT_M: f32 = 0.08;
pub const RELEASE_RISE_M: f32 = 0.04;
/// …or the predicted ankle is this far (horizontally) from where the foot is locked.
pub const RELEASE_DISTANCE_M: f32 = 0.2;
/// After a foot lifts, its offset from the prediction fades over this many model frames.
const RELEASE_BLEND_FRAMES: f32 = 8.0;
const MODEL_RATE_HZ: f32 = 60.0;

const LEGS: [[Joint; 4]; 2] = [
    [Joint::LHip, Joint::LKnee, Joint::LAnkle, Joint::LFoot],
    [Joint::RHip, Joint::RKnee, Joint::RAnkle, Joint::RFoot],
];

#[derive(Clone, Copy, Debug, Default)]
struct Foot {
    /// Where the ankle is locked while the foot is planted, and the predicted sole height
    /// when it was locked.
    planted: Option<(Vec3, f32)>,
    /// The predicted ankle of the previous frame (for its speed).
    last: Option<Vec3>,
    /// Output minus prediction when the foot lifted, and how much of it is left (1 → 0).
    release: Option<(Vec3, f32)>,
}

/// Foot contact and locking for one tracking session.
#[derive(Clone, Debug, Default)]
pub struct FootLock {
    feet: [Foot; 2],
}

/// The lowest point of a foot above the floor: its toe-ball joint, or the sole under the
/// ankle (the ankle's rest height above the toe-ball joint lower), whichever is lower;
/// `FOOT_CLEARANCE` when standing flat.
fn sole_height(skeleton: &Skeleton, ankle: Vec3, ankle_rotation: Quat, toe: Joint) -> f32 {
    let to_toe = ankle_rotation * skeleton.offsets[toe.index()];
    (ankle.y + to_toe.y).min(ankle.y + skeleton.offsets[toe.index()].y)
}

impl FootLock {
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Whether each foot (left, right) is locked.
    pub fn planted(&self) -> [bool; 2] {
        self.feet.map(|f| f.planted.is_some())
    }

    /// Lock planted feet and lift feet out of the floor (y = 0), editing the legs of `local`
    /// (pelvis global) posed on `skeleton` at `root`.
    pub fn apply(&mut self, skeleton: &Skeleton, local: &mut [Quat; NUM_JOINTS], root: Vec3) {
        let pose = skeleton.forward(root, local);
        for (foot, [hip, knee, ankle, toe]) in self.feet.iter_mut().zip(LEGS) {
            let predicted = pose.positions[ankle.index()];
            let rotation = pose.rotations[ankle.index()];
            let sole = sole_height(skeleton, predicted, rotation, toe) - FOOT_CLEARANCE;
            let speed = foot.last.map_or(0.0, |l| {
                MODEL_RATE_HZ * Vec3::new(predicted.x - l.x, 0.0, predicted.z - l.z).length()
            });
            foot.last = Some(predicted);
            let leg =
                skeleton.offsets[knee.index()].length() + skeleton.offsets[ankle.index()].length();
            // A little past full stretch the ankle misses its lock by a centimetre or two.
            let reachable = |p: Vec3| pose.positions[hip.index()].distance(p) <= 1.03 * leg;
            let landing = predicted - Vec3::Y * sole;
            if let Some((p, landed)) = foot.planted {
                let away = Vec3::new(predicted.x - p.x, 0.0, predicted.z - p.z).length();
                let out_of_reach = !reachable(p);
                let lifted = sole > RELEASE_HEIGHT_M.max(landed + RELEASE_RISE_M);
                if lifted || away > RELEASE_DISTANCE_M || out_of_reach {
                    foot.planted = None;
                    foot.release = Some((p - predicted, 1.0));
                }
            } else if foot.release.is_none() && sole < CONTACT_HEIGHT_M && speed < CONTACT_SPEED_MS
            {
                // (A foot still blending back to the prediction lands once it is there.)
                // Land it on the floor: the sole exactly at its standing clearance.
                foot.planted = Some((landing, sole));
            }
            let mut target = match (foot.planted, &mut foot.release) {
                (Some((p, _)), _) => p,
                (None, Some((offset, left))) => {
                    let t = predicted + *offset * *left;
                    *left -= 1.0 / RELEASE_BLEND_FRAMES;
                    if *left <= 0.0 {
                        foot.release = None;
                    }
                    t
                }
                (None, None) => predicted,
            };
            // Nothing below the floor.
            let below = sole_height(skeleton, target, rotation, toe) - FOOT_CLEARANCE;
            if below < 0.0 {
                target.y -= below;
            }
            if target.distance_squared(predicted) > 1e-10 {
                reach(
                    skeleton,
                    local,
                    root,
                    [hip, knee, ankle],
                    &RigidPose::new(target, rotation),
                    None,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::LOWER_BODY;

    /// The rest pose with the pelvis at `root` (feet flat on the floor at root.y = 0.97).
    fn standing() -> [Quat; NUM_JOINTS] {
        [Quat::IDENTITY; NUM_JOINTS]
    }

    fn foot_y(s: &Skeleton, local: &[Quat; NUM_JOINTS], root: Vec3) -> [f32; 2] {
        let p = s.forward(root, local).positions;
        [p[Joint::LFoot.index()].y, p[Joint::RFoot.index()].y]
    }

    #[test]
    fn a_planted_foot_stays_while_the_prediction_slides() {
        let s = Skeleton::default();
        let mut lock = FootLock::default();
        // Knees slightly bent (the pelvis 3 cm low), so the legs have room to reach.
        let root = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE - 0.03, 0.0);
        let mut local = standing();
        lock.apply(&s, &mut local, root);
        assert_eq!(lock.planted(), [true, true]);
        let ankle0 = s.forward(root, &local).positions[Joint::LAnkle.index()];
        // The whole body drifts 1 cm a frame (60 cm/s) for 10 frames: the feet stay.
        for k in 1..=10 {
            let r = root + Vec3::new(0.01 * k as f32, 0.0, 0.0);
            let mut l = standing();
            lock.apply(&s, &mut l, r);
            let ankle = s.forward(r, &l).positions[Joint::LAnkle.index()];
            assert!(
                ankle.distance(ankle0) < 1e-3,
                "frame {k}: {ankle} vs {ankle0}"
            );
            assert!(l.iter().all(|q| q.is_finite()));
        }
        // Walked 0.25 m away: the foot lifts and, over a few frames, follows the prediction.
        let far = root + Vec3::new(0.3, 0.0, 0.0);
        for _ in 0..12 {
            let mut l = standing();
            lock.apply(&s, &mut l, far);
        }
        let mut l = standing();
        lock.apply(&s, &mut l, far);
        let rest = s.forward(far, &standing()).positions;
        let now = s.forward(far, &l).positions;
        let d = now[Joint::LAnkle.index()] - rest[Joint::LAnkle.index()];
        assert!(Vec3::new(d.x, 0.0, d.z).length() < 0.01, "{d}");
    }

    #[test]
    fn no_foot_goes_below_the_floor_and_a_lifted_leg_is_left_alone() {
        let s = Skeleton::default();
        let mut lock = FootLock::default();
        // The body hangs 6 cm too low: both feet would be in the floor.
        let low = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE - 0.06, 0.0);
        let mut l = standing();
        lock.apply(&s, &mut l, low);
        for y in foot_y(&s, &l, low) {
            assert!(y >= FOOT_CLEARANCE - 1e-3, "foot at {y}");
        }
        // A knee raised high: the foot is far above the floor and keeps the network's pose.
        let mut lock = FootLock::default();
        let root = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE, 0.0);
        let mut raised = standing();
        raised[Joint::LHip.index()] = Quat::from_rotation_x(1.2);
        raised[Joint::LKnee.index()] = Quat::from_rotation_x(-1.4);
        let mut l = raised;
        lock.apply(&s, &mut l, root);
        assert_eq!(lock.planted(), [false, true]);
        for j in LOWER_BODY {
            assert!(l[j].angle_between(raised[j]) < 1e-4, "joint {j}");
        }
    }
}
