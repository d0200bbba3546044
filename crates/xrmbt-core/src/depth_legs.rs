//! Legs where the depth sees them, by geometry: after the networks, the frame's points below
//! the hips (or beside the body: a raised leg) and away from the hands and arms are given to
//! the nearer posed leg, and each leg with
//! enough of them is moved onto them — a few ICP steps on its bones as capsules (the hip
//! stays, the knee and ankle move, damped towards the networks' leg), then two-bone IK keeps
//! the bone lengths. It needs no labels: the SPC labels too few of the lower legs' points right
//! to place a leg by them (the label-driven feet it replaces did not help: `docs/RESULTS.md`).

use crate::features::RigidPose;
use crate::ik::reach;
use crate::skeleton::{Joint, Skeleton, LEGS, NUM_JOINTS};
use glam::{Quat, Vec3};

/// Which points are a leg's and how hard they pull (metres, unless said).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthLegsConfig {
    /// The capsules' radii as shares of the leg's length (hip → ankle): thigh, shin, foot.
    pub thigh_radius: f32,
    pub shin_radius: f32,
    pub foot_radius: f32,
    /// Points less than this below the lower hip joint are the pelvis's (or a hand's)…
    pub below_hips: f32,
    /// …unless they are at most this far above it, beyond `torso_clearance` from the spine
    /// (pelvis → chest) and beyond `arm_clearance` from the arms: a kick's raised leg.
    pub above_hips: f32,
    pub torso_clearance: f32,
    pub arm_clearance: f32,
    /// Points within this of a controller are the hand's.
    pub hand_clearance: f32,
    /// A point farther than this from both legs' surfaces is neither leg's.
    pub max_distance: f32,
    /// A point farther than this from the plane between the hip joints is its side's leg's
    /// (the legs rarely cross it, the networks' legs do when they swap); nearer, the nearer
    /// leg's. Negative: always the nearer leg's.
    pub midline: f32,
    /// Fewest points that move a leg.
    pub min_points: usize,
    /// The pull back to the networks' knee and ankle, in points' worth (more: a few points
    /// move the leg less).
    pub damping: f32,
    /// ICP steps per frame.
    pub iterations: usize,
    /// Per frame, the share of the way the applied correction moves towards this frame's
    /// (1 = at once); an unseen leg's correction decays at the same rate.
    pub follow: f32,
    /// The same for a seen leg whose fitted ankle is higher than `raised_height` above the
    /// floor (a kick, a knee raised): a standing foot's points come late on a Quest-like
    /// sensor, and pulling onto them fast slides the foot; a raised leg's do not stand.
    /// `None` (the default): `follow`.
    pub raised_follow: Option<f32>,
    pub raised_height: f32,
    /// A larger correction of the ankle is taken for a wrong fit and left to the networks.
    pub max_correction: f32,
}

impl Default for DepthLegsConfig {
    /// Chosen on the validation subjects with the shipped weights (`docs/RESULTS.md`).
    fn default() -> Self {
        Self {
            thigh_radius: 0.06,
            shin_radius: 0.045,
            foot_radius: 0.04,
            below_hips: 0.04,
            above_hips: 0.5,
            torso_clearance: 0.2,
            arm_clearance: 0.1,
            hand_clearance: 0.22,
            max_distance: 0.5,
            midline: 0.03,
            min_points: 3,
            damping: 2.0,
            iterations: 3,
            follow: 0.1,
            raised_follow: None,
            raised_height: 0.2,
            max_correction: 0.5,
        }
    }
}

/// One leg's joints (world) and its capsules' radii.
#[derive(Clone, Copy, Debug)]
struct Leg {
    hip: Vec3,
    knee: Vec3,
    ankle: Vec3,
    toe: Vec3,
    radius: [f32; 3],
}

/// Where a point meets a leg: its distance to the surface, and the axis point it pulls as a
/// share `[knee, ankle]` of the knee's and the ankle's motion.
#[derive(Clone, Copy, Debug)]
struct Contact {
    distance: f32,
    axis: Vec3,
    radius: f32,
    share: [f32; 2],
}

impl Leg {
    fn bones(&self) -> [(Vec3, Vec3, [f32; 2], [f32; 2]); 3] {
        // (start, end, the start's and the end's share [knee, ankle]); the foot moves with the
        // ankle, the hip not at all.
        [
            (self.hip, self.knee, [0.0, 0.0], [1.0, 0.0]),
            (self.knee, self.ankle, [1.0, 0.0], [0.0, 1.0]),
            (self.ankle, self.toe, [0.0, 1.0], [0.0, 1.0]),
        ]
    }

    /// The bone whose surface is nearest to `p`.
    fn contact(&self, p: Vec3) -> Contact {
        let mut best: Option<Contact> = None;
        for ((a, b, sa, sb), r) in self.bones().into_iter().zip(self.radius) {
            let (axis, t) = closest_on_segment(p, a, b);
            let distance = (p.distance(axis) - r).abs();
            if best.is_none_or(|c| distance < c.distance) {
                best = Some(Contact {
                    distance,
                    axis,
                    radius: r,
                    share: [sa[0] + (sb[0] - sa[0]) * t, sa[1] + (sb[1] - sa[1]) * t],
                });
            }
        }
        best.expect("a leg has bones")
    }
}

/// The point of the segment `a → b` nearest to `p`, and how far along it lies (0 at `a`).
fn closest_on_segment(p: Vec3, a: Vec3, b: Vec3) -> (Vec3, f32) {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-8)).clamp(0.0, 1.0);
    (a + ab * t, t)
}

fn distance_to_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    p.distance(closest_on_segment(p, a, b).0)
}

/// The per-leg state of one tracking session.
#[derive(Clone, Debug, Default)]
pub struct DepthLegs {
    pub config: DepthLegsConfig,
    /// The knee and ankle corrections (world, metres) applied in the last frame, per leg.
    correction: [[Vec3; 2]; 2],
    seen: [bool; 2],
    /// Per leg, the indices of the last frame's points given to it (kept to reuse).
    assigned: [Vec<usize>; 2],
}

impl DepthLegs {
    pub fn new(config: DepthLegsConfig) -> Self {
        Self {
            config,
            ..Default::default()
        }
    }

    pub fn reset(&mut self) {
        self.correction = [[Vec3::ZERO; 2]; 2];
        self.seen = [false; 2];
        self.assigned.iter_mut().for_each(Vec::clear);
    }

    /// Whether each leg (left, right) was fitted to points in the last frame.
    pub fn seen(&self) -> [bool; 2] {
        self.seen
    }

    /// The joints the last frame's points placed: knee, ankle and foot of each fitted leg.
    pub fn seen_joints(&self) -> impl Iterator<Item = Joint> + '_ {
        LEGS.into_iter()
            .zip(self.seen)
            .filter(|(_, seen)| *seen)
            .flat_map(|([_, knee, ankle, foot], _)| [knee, ankle, foot])
    }

    /// Move the legs of `local` (pelvis global, posed on `skeleton` at `root`) onto this
    /// frame's `points` (world) seen from `sensor`, with the controllers at `hands`; `None`:
    /// no depth this frame.
    pub fn apply(
        &mut self,
        skeleton: &Skeleton,
        local: &mut [Quat; NUM_JOINTS],
        root: Vec3,
        depth: Option<(&[Vec3], Vec3)>,
        hands: [Vec3; 2],
    ) {
        let c = self.config;
        let pose = skeleton.forward(root, local);
        let at = |j: Joint| pose.positions[j.index()];
        let legs = LEGS.map(|[hip, knee, ankle, toe]| {
            let length =
                skeleton.offsets[knee.index()].length() + skeleton.offsets[ankle.index()].length();
            Leg {
                hip: at(hip),
                knee: at(knee),
                ankle: at(ankle),
                toe: at(toe),
                radius: [c.thigh_radius, c.shin_radius, c.foot_radius].map(|r| r * length),
            }
        });
        let mut wanted = [[Vec3::ZERO; 2]; 2];
        self.seen = [false; 2];
        self.assigned.iter_mut().for_each(Vec::clear);
        if let Some((points, sensor)) = depth {
            let hips = legs[0].hip.y.min(legs[1].hip.y);
            let spine = [at(Joint::Pelvis), at(Joint::Spine3)];
            let arms = [
                [at(Joint::LShoulder), at(Joint::LElbow), hands[0]],
                [at(Joint::RShoulder), at(Joint::RElbow), hands[1]],
            ];
            let beside_the_body = |p: Vec3| {
                p.y <= hips + c.above_hips
                    && distance_to_segment(p, spine[0], spine[1]) >= c.torso_clearance
                    && arms.iter().all(|[s, e, h]| {
                        distance_to_segment(p, *s, *e).min(distance_to_segment(p, *e, *h))
                            >= c.arm_clearance
                    })
            };
            // Each point below the hips or beside the body, and not the hands', to its side's
            // leg (or the nearer one near the middle) when it is near enough.
            let middle = (legs[0].hip + legs[1].hip) * 0.5;
            let lateral = (legs[0].hip - legs[1].hip).normalize_or_zero();
            for (i, &p) in points.iter().enumerate() {
                if !(p.y <= hips - c.below_hips || beside_the_body(p))
                    || hands.iter().any(|h| h.distance(p) < c.hand_clearance)
                {
                    continue;
                }
                let d = legs.map(|l| l.contact(p).distance);
                let side = (p - middle).dot(lateral);
                let leg = if c.midline >= 0.0 && side.abs() > c.midline {
                    usize::from(side < 0.0)
                } else {
                    usize::from(d[1] < d[0])
                };
                if d[leg] <= c.max_distance {
                    self.assigned[leg].push(i);
                }
            }
            let lengths = LEGS.map(|[_, knee, ankle, _]| {
                [knee, ankle].map(|j| skeleton.offsets[j.index()].length())
            });
            let mut fits = legs;
            for _ in 0..c.iterations {
                for (leg, fit) in fits.iter_mut().enumerate() {
                    let mine = &self.assigned[leg];
                    if mine.len() < c.min_points {
                        continue;
                    }
                    let step = icp_step(fit, mine.iter().map(|&i| points[i]), sensor, c.damping);
                    // Each joint where the step puts it, kept at its bone's length from the
                    // joint above (the hip does not move).
                    let [thigh, shin] = lengths[leg];
                    let knee_at =
                        fit.hip + (fit.knee + step[0] - fit.hip).normalize_or_zero() * thigh;
                    let ankle_at =
                        knee_at + (fit.ankle + step[1] - knee_at).normalize_or_zero() * shin;
                    fit.toe += ankle_at - fit.ankle;
                    fit.knee = knee_at;
                    fit.ankle = ankle_at;
                }
            }
            for leg in 0..2 {
                let correction = [
                    fits[leg].knee - legs[leg].knee,
                    fits[leg].ankle - legs[leg].ankle,
                ];
                if self.assigned[leg].len() >= c.min_points
                    && correction[1].length() <= c.max_correction
                {
                    wanted[leg] = correction;
                    self.seen[leg] = true;
                }
            }
        }
        for (leg, [hip, knee, ankle, _]) in LEGS.into_iter().enumerate() {
            let applied = &mut self.correction[leg];
            let raised = self.seen[leg] && legs[leg].ankle.y + wanted[leg][1].y > c.raised_height;
            let follow = c.raised_follow.filter(|_| raised).unwrap_or(c.follow);
            for (a, w) in applied.iter_mut().zip(wanted[leg]) {
                *a += (w - *a) * follow.clamp(0.0, 1.0);
            }
            if applied[1].length_squared() < 1e-10 && applied[0].length_squared() < 1e-10 {
                continue;
            }
            let l = legs[leg];
            reach(
                skeleton,
                local,
                root,
                [hip, knee, ankle],
                &RigidPose::new(l.ankle + applied[1], pose.rotations[ankle.index()]),
                Some(l.knee + applied[0] - l.hip),
            );
        }
    }
}

/// One damped Gauss–Newton step for the knee's and the ankle's motion `[knee, ankle]` that
/// brings each point's capsule axis to where the point says it is: `radius` beyond the point
/// along the sensor's ray (the sensor sees the near skin).
fn icp_step(
    leg: &Leg,
    points: impl Iterator<Item = Vec3>,
    sensor: Vec3,
    damping: f32,
) -> [Vec3; 2] {
    let (mut kk, mut ka, mut aa) = (damping, 0.0, damping);
    let (mut rk, mut ra) = (Vec3::ZERO, Vec3::ZERO);
    for p in points {
        let contact = leg.contact(p);
        let inside = p + (p - sensor).normalize_or_zero() * contact.radius;
        let r = inside - contact.axis;
        // Huber: a point far from its bone (an outlier, another limb) pulls at most 10 cm's worth.
        let w = (0.1 / r.length().max(1e-6)).min(1.0);
        let [k, a] = contact.share;
        kk += w * k * k;
        ka += w * k * a;
        aa += w * a * a;
        rk += r * (w * k);
        ra += r * (w * a);
    }
    let det = kk * aa - ka * ka;
    if det.abs() < 1e-9 {
        return [Vec3::ZERO; 2];
    }
    [(rk * aa - ra * ka) / det, (ra * kk - rk * ka) / det]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing() -> [Quat; NUM_JOINTS] {
        [Quat::IDENTITY; NUM_JOINTS]
    }

    /// The points a sensor at `sensor` sees on the near side of the left shin of a standing
    /// body at `root`, the shin moved 15 cm forward.
    fn points_on_the_left_shin(skeleton: &Skeleton, root: Vec3, sensor: Vec3) -> Vec<Vec3> {
        let pose = skeleton.forward(root, &standing());
        let (knee, ankle) = (
            pose.positions[Joint::LKnee.index()],
            pose.positions[Joint::LAnkle.index()],
        );
        let leg_length = skeleton.offsets[Joint::LKnee.index()].length()
            + skeleton.offsets[Joint::LAnkle.index()].length();
        let radius = DepthLegsConfig::default().shin_radius * leg_length;
        (1..8)
            .map(|i| {
                let axis = knee.lerp(ankle, i as f32 / 8.0) + Vec3::new(0.0, 0.0, 0.15);
                axis - (axis - sensor).normalize() * radius
            })
            .collect()
    }

    /// Points on the front of a shin posed 15 cm forward: the fitted ankle moves most of the
    /// way there, the other leg stays, and with no depth the correction decays.
    #[test]
    fn a_leg_moves_onto_its_points_and_back_without_them() {
        let skeleton = Skeleton::default();
        let root = Vec3::new(0.0, 1.0, 0.0);
        let pose = skeleton.forward(root, &standing());
        let ankle = pose.positions[Joint::LAnkle.index()];
        // The sensor in front of the body.
        let sensor = Vec3::new(0.0, 1.6, 1.0);
        let points = points_on_the_left_shin(&skeleton, root, sensor);
        let mut legs = DepthLegs::new(DepthLegsConfig {
            follow: 1.0,
            ..Default::default()
        });
        let mut local = standing();
        let hands = [Vec3::new(-0.5, 1.0, 0.0), Vec3::new(0.5, 1.0, 0.0)];
        legs.apply(&skeleton, &mut local, root, Some((&points, sensor)), hands);
        assert_eq!(legs.seen(), [true, false]);
        let moved = skeleton.forward(root, &local);
        let a = moved.positions[Joint::LAnkle.index()];
        assert!(
            a.z - ankle.z > 0.08,
            "the ankle moved only {} towards its points",
            a.z - ankle.z
        );
        let right = Joint::RAnkle.index();
        assert!(moved.positions[right].distance(pose.positions[right]) < 1e-5);
        // Bone lengths stay.
        let shin = moved.positions[Joint::LKnee.index()].distance(a);
        assert!((shin - skeleton.offsets[Joint::LAnkle.index()].length()).abs() < 1e-4);
        // No depth: the correction decays to nothing with follow = 1.
        let mut again = standing();
        legs.apply(&skeleton, &mut again, root, None, hands);
        assert_eq!(legs.seen(), [false, false]);
        assert_eq!(again, standing());
    }

    /// The same shin points with the body lifted so the ankle is off the floor: a raised leg
    /// eases onto them at `raised_follow`, a standing one at `follow`.
    #[test]
    fn a_raised_leg_follows_its_points_faster() {
        let skeleton = Skeleton::default();
        let moved_by = |root_height: f32| {
            let root = Vec3::new(0.0, root_height, 0.0);
            let ankle = skeleton.forward(root, &standing()).positions[Joint::LAnkle.index()];
            let sensor = Vec3::new(0.0, root_height + 0.6, 1.0);
            let points = points_on_the_left_shin(&skeleton, root, sensor);
            let mut legs = DepthLegs::new(DepthLegsConfig {
                follow: 0.1,
                raised_follow: Some(1.0),
                ..Default::default()
            });
            let mut local = standing();
            let hands = [Vec3::new(-0.5, 1.0, 0.0), Vec3::new(0.5, 1.0, 0.0)];
            legs.apply(&skeleton, &mut local, root, Some((&points, sensor)), hands);
            skeleton.forward(root, &local).positions[Joint::LAnkle.index()].z - ankle.z
        };
        let (standing_leg, raised_leg) = (moved_by(1.0), moved_by(1.4));
        assert!(
            standing_leg < 0.02,
            "the standing ankle moved {standing_leg}"
        );
        assert!(
            raised_leg > 0.08,
            "the raised ankle moved only {raised_leg}"
        );
    }

    /// Points at the hands, above the hips or far from both legs move nothing.
    #[test]
    fn points_that_are_not_a_legs_are_ignored() {
        let skeleton = Skeleton::default();
        let root = Vec3::new(0.0, 1.0, 0.0);
        let hands = [Vec3::new(-0.2, 0.6, 0.2), Vec3::new(0.5, 1.0, 0.0)];
        let points = vec![
            Vec3::new(-0.2, 0.6, 0.22),  // at the left hand
            Vec3::new(-0.19, 0.61, 0.2), // at the left hand
            Vec3::new(-0.21, 0.59, 0.2), // at the left hand
            Vec3::new(0.0, 1.3, 0.1),    // the chest
            Vec3::new(0.0, 1.2, 0.1),    // the belly
            Vec3::new(0.0, 1.1, 0.12),   // the pelvis
            Vec3::new(1.0, 0.3, 1.0),    // the room
            Vec3::new(1.0, 0.35, 1.0),   // the room
            Vec3::new(1.0, 0.4, 1.0),    // the room
        ];
        let mut legs = DepthLegs::new(DepthLegsConfig::default());
        let mut local = standing();
        legs.apply(
            &skeleton,
            &mut local,
            root,
            Some((&points, Vec3::new(0.0, 1.6, 0.0))),
            hands,
        );
        assert_eq!(legs.seen(), [false, false]);
        assert_eq!(local, standing());
    }
}
