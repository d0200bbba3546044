//! Planted feet after the networks: a foot that comes down low and slow is locked where it
//! landed until it lifts or the body walks away from it; no foot goes below the floor; the
//! knee solves the difference (two-bone IK hip → ankle, the ankle keeping its rotation).

use crate::features::RigidPose;
use crate::ik::reach;
use crate::skeleton::{Joint, Skeleton, FOOT_CLEARANCE, NUM_JOINTS};
use crate::MODEL_RATE_HZ;
use glam::{Quat, Vec3};

/// When a foot is in contact, when it lifts and how it steps (metres, m/s, model frames).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootLockConfig {
    /// A foot is in contact when its sole is within this of the floor…
    pub contact_height: f32,
    /// …and its ankle moves slower than this (horizontally; the networks' planted feet drift).
    pub contact_speed: f32,
    /// A foot that stands still (slower than `still_speed`) is in contact up to
    /// `still_contact_height`: the networks leave a standing user's feet hovering a few
    /// centimetres when the posture is unusual.
    pub still_speed: f32,
    pub still_contact_height: f32,
    /// A locked foot lifts when its sole is predicted `release_height` high, or `release_rise`
    /// higher than when it was locked…
    pub release_height: f32,
    pub release_rise: f32,
    /// …or the predicted ankle is this far (horizontally) from where the foot is locked, or
    /// the hip this many leg lengths from the locked ankle (the leg stretched: toe-off).
    pub release_distance: f32,
    pub release_reach: f32,
    /// After a foot lifts, it goes to the prediction over this many model frames, on an arc
    /// this high (a step, not a slide along the floor).
    pub step_frames: f32,
    pub step_height: f32,
}

impl Default for FootLockConfig {
    fn default() -> Self {
        Self {
            contact_height: 0.05,
            contact_speed: 1.0,
            still_speed: 0.15,
            still_contact_height: 0.15,
            release_height: 0.08,
            release_rise: 0.04,
            release_distance: 0.2,
            release_reach: 1.03,
            step_frames: 8.0,
            step_height: 0.04,
        }
    }
}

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
    pub config: FootLockConfig,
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
    pub fn new(config: FootLockConfig) -> Self {
        Self {
            config,
            feet: Default::default(),
        }
    }

    pub fn reset(&mut self) {
        self.feet = Default::default();
    }

    /// Whether each foot (left, right) is locked.
    pub fn planted(&self) -> [bool; 2] {
        self.feet.map(|f| f.planted.is_some())
    }

    /// Lock planted feet and lift feet out of the floor (y = 0), editing the legs of `local`
    /// (pelvis global) posed on `skeleton` at `root`.
    pub fn apply(&mut self, skeleton: &Skeleton, local: &mut [Quat; NUM_JOINTS], root: Vec3) {
        let pose = skeleton.forward(root, local);
        let c = self.config;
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
            let within = |p: Vec3, legs: f32| pose.positions[hip.index()].distance(p) <= legs * leg;
            let reachable = |p: Vec3| within(p, 1.03);
            let landing = predicted - Vec3::Y * sole;
            if let Some((p, landed)) = foot.planted {
                let away = Vec3::new(predicted.x - p.x, 0.0, predicted.z - p.z).length();
                let out_of_reach = !within(p, c.release_reach);
                let lifted = sole > c.release_height.max(landed + c.release_rise);
                if lifted || away > c.release_distance || out_of_reach {
                    foot.planted = None;
                    foot.release = Some((p - predicted, 1.0));
                }
            } else if foot.release.is_none()
                && ((sole < c.contact_height && speed < c.contact_speed)
                    || (sole < c.still_contact_height && speed < c.still_speed))
                && reachable(landing)
            {
                // (A foot still stepping lands once it is back on the prediction.)
                // Land it on the floor: the sole exactly at its standing clearance.
                foot.planted = Some((landing, sole));
            }
            let mut target = match (foot.planted, &mut foot.release) {
                (Some((p, _)), _) => p,
                (None, Some((offset, left))) => {
                    let arc = (std::f32::consts::PI * *left).sin() * c.step_height;
                    let t = predicted + *offset * *left + Vec3::Y * arc;
                    *left -= 1.0 / c.step_frames.max(1.0);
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

    #[test]
    fn a_still_hovering_foot_lands_and_an_unreachable_floor_is_left_alone() {
        let s = Skeleton::default();
        let stand = s.leg_length() + FOOT_CLEARANCE;
        // Knees bent, the pelvis 10 cm low and the feet tucked up 7 cm: still, so planted on
        // the floor (the knees straighten a little).
        let mut bent = standing();
        bent[Joint::LHip.index()] = Quat::from_rotation_x(0.6);
        bent[Joint::LKnee.index()] = Quat::from_rotation_x(-1.2);
        bent[Joint::RHip.index()] = Quat::from_rotation_x(0.6);
        bent[Joint::RKnee.index()] = Quat::from_rotation_x(-1.2);
        let root = Vec3::new(0.0, stand - 0.02, 0.0);
        let before = foot_y(&s, &bent, root);
        assert!(
            before
                .iter()
                .all(|y| *y > FOOT_CLEARANCE + 0.05 && *y < 0.15),
            "{before:?}"
        );
        let mut lock = FootLock::default();
        let mut l = bent;
        for _ in 0..3 {
            l = bent;
            lock.apply(&s, &mut l, root);
        }
        assert_eq!(lock.planted(), [true, true]);
        for y in foot_y(&s, &l, root) {
            assert!((y - FOOT_CLEARANCE).abs() < 0.02, "foot at {y}");
        }
        // The pelvis 10 cm above standing: the floor is out of reach, nothing is planted and
        // the legs keep the networks' pose (no flicker between locked and free).
        let mut lock = FootLock::default();
        let high = Vec3::new(0.0, stand + 0.1, 0.0);
        for _ in 0..20 {
            let mut l = standing();
            lock.apply(&s, &mut l, high);
            assert_eq!(lock.planted(), [false, false]);
            assert!(l.iter().all(|q| q.angle_between(Quat::IDENTITY) < 1e-4));
        }
    }
}
