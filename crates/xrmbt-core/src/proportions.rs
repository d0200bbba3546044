//! The user's size: a skeleton from height and arm span (a linear map fitted to the body
//! model's shape space and shipped with the weights), and an online estimate of both from the
//! 3 points in `local-floor` — the standing head height and the widest wrist spread seen.

use crate::features::ThreePoint;
use crate::skeleton::{Joint, Skeleton, FOOT_CLEARANCE, NUM_JOINTS};
use glam::{Mat3, Vec3};

/// Height (floor to the top of the head) and arm span (fingertip to fingertip in a T-pose),
/// metres: the two numbers a person knows of their size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySize {
    pub height: f32,
    pub arm_span: f32,
}

impl BodySize {
    /// The sizes a skeleton is made for; outside them the map extrapolates too far.
    pub const HEIGHT_RANGE: (f32, f32) = (1.0, 2.4);
    pub const ARM_SPAN_RANGE: (f32, f32) = (0.9, 2.6);

    pub fn is_valid(&self) -> bool {
        let within = |v: f32, (lo, hi): (f32, f32)| v.is_finite() && (lo..=hi).contains(&v);
        within(self.height, Self::HEIGHT_RANGE) && within(self.arm_span, Self::ARM_SPAN_RANGE)
    }
}

/// Every bone offset as a linear function of height and arm span around a reference size,
/// and the arm span people of a height have on average (the prior while no T-pose is seen).
#[derive(Clone, Debug, PartialEq)]
pub struct ProportionMap {
    pub reference: BodySize,
    pub offsets: [Vec3; NUM_JOINTS],
    /// Change of each offset per metre of height, and per metre of arm span.
    pub per_height: [Vec3; NUM_JOINTS],
    pub per_arm_span: [Vec3; NUM_JOINTS],
    /// Arm span ≈ reference.arm_span + this × (height − reference.height).
    pub arm_span_per_height: f32,
    /// The estimator's head-height quantile over a session of everyday motion, as a fraction
    /// of the standing head height (people walk and play a little lower than they stand).
    pub observed_head_ratio: f32,
}

/// The head joint's height above the floor when `skeleton` stands straight.
pub fn standing_head_height(skeleton: &Skeleton) -> f32 {
    skeleton.rest_positions(Vec3::ZERO)[Joint::Head.index()].y
        + skeleton.leg_length()
        + FOOT_CLEARANCE
}

/// The farthest a wrist can get from the head joint: the rest distance from the head to the
/// shoulder (the torso barely bends between them) and the straight arm, 0.47 of the standing
/// head height for the reference body. Over the training sequences the wrists reached 0.32–0.48
/// of it (one-off, `docs/RESULTS.md`, eighteenth round).
pub fn arm_reach(skeleton: &Skeleton) -> f32 {
    let p = skeleton.rest_positions(Vec3::ZERO);
    let head = p[Joint::Head.index()];
    [
        (Joint::LShoulder, Joint::LElbow, Joint::LWrist),
        (Joint::RShoulder, Joint::RElbow, Joint::RWrist),
    ]
    .map(|(s, e, w)| {
        let (s, e, w) = (p[s.index()], p[e.index()], p[w.index()]);
        head.distance(s) + s.distance(e) + e.distance(w)
    })
    .into_iter()
    .fold(0.0, f32::max)
}

/// The distance between the wrist joints in the T-pose (the widest the controllers can go).
pub fn wrist_span(skeleton: &Skeleton) -> f32 {
    let p = skeleton.rest_positions(Vec3::ZERO);
    p[Joint::LWrist.index()].distance(p[Joint::RWrist.index()])
}

impl ProportionMap {
    /// The canonical skeleton scaled uniformly with height (a 1.75 m adult at scale 1), for
    /// models shipped without a fitted map.
    pub fn uniform() -> Self {
        let offsets = Skeleton::default().offsets;
        Self {
            reference: BodySize {
                height: 1.75,
                arm_span: 1.75,
            },
            offsets,
            per_height: offsets.map(|o| o / 1.75),
            per_arm_span: [Vec3::ZERO; NUM_JOINTS],
            arm_span_per_height: 1.0,
            observed_head_ratio: 1.0,
        }
    }

    /// Least squares over bodies of known size: offset = a + b (h − h̄) + c (s − s̄) for every
    /// coordinate, and s = s̄ + k (h − h̄). Needs at least three bodies of different sizes.
    pub fn fit(bodies: &[(BodySize, Skeleton)]) -> Result<Self, String> {
        let n = bodies.len() as f32;
        if bodies.len() < 3 {
            return Err(format!(
                "fitting needs at least 3 bodies, got {}",
                bodies.len()
            ));
        }
        let mean = |f: fn(&BodySize) -> f32| bodies.iter().map(|(s, _)| f(s)).sum::<f32>() / n;
        let reference = BodySize {
            height: mean(|s| s.height),
            arm_span: mean(|s| s.arm_span),
        };
        let centred = |s: &BodySize| {
            Vec3::new(
                1.0,
                s.height - reference.height,
                s.arm_span - reference.arm_span,
            )
        };
        let mut normal = Mat3::ZERO;
        for (s, _) in bodies {
            let x = centred(s);
            normal += Mat3::from_cols(x * x.x, x * x.y, x * x.z);
        }
        if normal.determinant().abs() < 1e-9 {
            return Err("the bodies' heights and arm spans do not vary independently".into());
        }
        let inverse = normal.inverse();
        let (mut offsets, mut per_height, mut per_arm_span) = (
            [Vec3::ZERO; NUM_JOINTS],
            [Vec3::ZERO; NUM_JOINTS],
            [Vec3::ZERO; NUM_JOINTS],
        );
        for j in 0..NUM_JOINTS {
            for axis in 0..3 {
                let rhs: Vec3 = bodies
                    .iter()
                    .map(|(s, k)| centred(s) * k.offsets[j][axis])
                    .sum();
                let c = inverse * rhs;
                offsets[j][axis] = c.x;
                per_height[j][axis] = c.y;
                per_arm_span[j][axis] = c.z;
            }
        }
        let (mut hh, mut hs) = (0.0, 0.0);
        for (s, _) in bodies {
            let x = centred(s);
            hh += x.y * x.y;
            hs += x.y * x.z;
        }
        Ok(Self {
            reference,
            offsets,
            per_height,
            per_arm_span,
            arm_span_per_height: if hh > 0.0 { hs / hh } else { 1.0 },
            observed_head_ratio: 1.0,
        })
    }

    /// The skeleton of a person of this size.
    pub fn skeleton(&self, size: BodySize) -> Skeleton {
        let dh = size.height - self.reference.height;
        let ds = size.arm_span - self.reference.arm_span;
        Skeleton {
            offsets: std::array::from_fn(|j| {
                self.offsets[j] + self.per_height[j] * dh + self.per_arm_span[j] * ds
            }),
        }
    }

    /// The size of an average build whose standing head joint is at `head_height`, and its
    /// skeleton's wrist span (what a T-pose of that build would spread the controllers to).
    pub fn typical_size(&self, head_height: f32) -> (BodySize, f32) {
        let size = self.size_for(head_height, None);
        (size, wrist_span(&self.skeleton(size)))
    }

    /// The arm span of an average person of `height`.
    pub fn typical_arm_span(&self, height: f32) -> f32 {
        self.reference.arm_span + self.arm_span_per_height * (height - self.reference.height)
    }

    /// The size whose skeleton stands with its head joint at `head_height` and, when given,
    /// spreads its wrists `wrist_span` apart (otherwise the typical arm span for its height).
    /// Both measures are linear in the size, so Newton converges in a step or two.
    pub fn size_for(&self, head_height: f32, wrist_span: Option<f32>) -> BodySize {
        let measure = |s: BodySize| {
            let k = self.skeleton(s);
            (standing_head_height(&k), self::wrist_span(&k))
        };
        let mut size = self.reference;
        for _ in 0..3 {
            let (h0, w0) = measure(size);
            let e = 0.01;
            let (hh, wh) = measure(BodySize {
                height: size.height + e,
                ..size
            });
            let (hs, ws) = measure(BodySize {
                arm_span: size.arm_span + e,
                ..size
            });
            match wrist_span {
                Some(w) => {
                    // Solve the 2 × 2 system J · d = (target − current).
                    let (a, b, c, d) = ((hh - h0) / e, (hs - h0) / e, (wh - w0) / e, (ws - w0) / e);
                    let det = a * d - b * c;
                    if det.abs() < 1e-6 {
                        break;
                    }
                    let (rh, rw) = (head_height - h0, w - w0);
                    size.height += (d * rh - b * rw) / det;
                    size.arm_span += (a * rw - c * rh) / det;
                }
                None => {
                    // Arm span follows height: one unknown along the typical-span line.
                    let slope = (hh - h0) / e + (hs - h0) / e * self.arm_span_per_height;
                    if slope.abs() < 1e-6 {
                        break;
                    }
                    size.height += (head_height - h0) / slope;
                    size.arm_span = self.typical_arm_span(size.height);
                }
            }
        }
        size
    }
}

/// Head heights are binned at 1 cm from here…
const HISTOGRAM_FLOOR_M: f32 = 0.5;
const HISTOGRAM_BINS: usize = 200;
/// …and the standing height is this quantile of them: sitting and crouching lie below it
/// (the arms' reach makes up for a user who sits most of the time), the odd jump, tiptoe or
/// a few steps climbed above. Chosen on the validation subjects with 0.5 and 0.9.
const STANDING_QUANTILE: f32 = 0.75;
/// Frames with the head pitched more than this do not count: a user looking at the feet, or
/// down at the steps they climb. Chosen on the validation subjects with 35°.
const MAX_HEAD_TILT_COS: f32 = 0.906; // 25°
/// A frame counts towards the T-pose spread when both wrists are this close to shoulder
/// height (head height − 0.25 m).
const SPREAD_HEIGHT_TOLERANCE_M: f32 = 0.2;
/// The standing height is fully trusted after this many model frames (3 s).
const CONFIDENT_FRAMES: f32 = 3.0 * crate::MODEL_RATE_HZ;
/// Wrist-to-head distances are binned at 1 cm up to 1.5 m, beyond any arm…
const REACH_BINS: usize = 150;
/// …and count once this many frames got at least as far, so a glitch cannot grow the body.
const REACH_MIN_FRAMES: u32 = 15;

/// The estimate and how far to trust it (0 = a guess from the first frame, 1 = settled or
/// set by the app).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeEstimate {
    pub size: BodySize,
    pub confidence: f32,
    /// The arm span was seen (a T-pose or a wide reach), not inferred from height.
    pub arm_span_seen: bool,
}

/// An online estimate of the user's size from the 3 points, or a size the app set. Fixed size,
/// no allocation: it runs every model frame.
#[derive(Clone, Debug)]
pub struct SizeEstimator {
    histogram: [u32; HISTOGRAM_BINS],
    frames: u32,
    /// Frames by how far the farther wrist was from the head, in 1 cm bins.
    reach: [u32; REACH_BINS],
    widest_spread: f32,
    /// Set by the app (or a calibration): the estimate is this, with confidence 1.
    fixed: Option<BodySize>,
    /// Frames left of a calibration, and what it has seen so far.
    calibrating: Option<Calibration>,
}

#[derive(Clone, Copy, Debug)]
struct Calibration {
    frames_left: u32,
    frames: u32,
    head_sum: f32,
    widest_spread: f32,
}

impl Default for SizeEstimator {
    fn default() -> Self {
        Self {
            histogram: [0; HISTOGRAM_BINS],
            frames: 0,
            reach: [0; REACH_BINS],
            widest_spread: 0.0,
            fixed: None,
            calibrating: None,
        }
    }
}

impl SizeEstimator {
    /// Forget what was seen; a size the app set stays.
    pub fn reset(&mut self) {
        *self = Self {
            fixed: self.fixed,
            ..Self::default()
        };
    }

    /// Use this size from now on (`None`: estimate again from what the headset sees).
    pub fn set_size(&mut self, size: Option<BodySize>) {
        self.fixed = size;
        self.calibrating = None;
    }

    /// Take the next `frames` model frames as the user standing straight (arms out, if they
    /// are, for the arm span) and fix the size from them.
    pub fn calibrate(&mut self, frames: u32) {
        self.calibrating = Some(Calibration {
            frames_left: frames.max(1),
            frames: 0,
            head_sum: 0.0,
            widest_spread: 0.0,
        });
    }

    pub fn is_calibrating(&self) -> bool {
        self.calibrating.is_some()
    }

    /// One model frame of 3 points (joint poses in `local-floor`).
    pub fn observe(&mut self, tp: &ThreePoint, map: &ProportionMap) {
        let head = tp.head.position;
        let spread = tp.left.position.distance(tp.right.position);
        let shoulder_y = head.y - 0.25;
        let arms_out = [tp.left.position.y, tp.right.position.y]
            .iter()
            .all(|y| (y - shoulder_y).abs() < SPREAD_HEIGHT_TOLERANCE_M);
        if let Some(c) = &mut self.calibrating {
            c.frames += 1;
            c.head_sum += head.y;
            if arms_out {
                c.widest_spread = c.widest_spread.max(spread);
            }
            c.frames_left -= 1;
            if c.frames_left == 0 {
                let head_height = c.head_sum / c.frames as f32;
                let (_, typical_span) = map.typical_size(head_height);
                // Wrists spread near the typical span: a T-pose, take its span.
                let span = (c.widest_spread > 0.9 * typical_span).then_some(c.widest_spread);
                self.fixed = Some(clamp_size(map.size_for(head_height, span)));
                self.calibrating = None;
            }
            return;
        }
        let up = tp.head.rotation * Vec3::Y;
        if up.y > MAX_HEAD_TILT_COS {
            let bin = ((head.y - HISTOGRAM_FLOOR_M) * 100.0).floor();
            if (0.0..HISTOGRAM_BINS as f32).contains(&bin) {
                self.histogram[bin as usize] += 1;
                self.frames += 1;
            }
        }
        if arms_out && spread.is_finite() {
            self.widest_spread = self.widest_spread.max(spread);
        }
        let reach = tp
            .left
            .position
            .distance(head)
            .max(tp.right.position.distance(head));
        let bin = (reach * 100.0).floor();
        if (0.0..REACH_BINS as f32).contains(&bin) {
            self.reach[bin as usize] += 1;
        }
    }

    /// The farthest the wrists got from the head on at least `REACH_MIN_FRAMES` frames, m.
    pub fn reach(&self) -> f32 {
        let mut frames = 0;
        for k in (0..REACH_BINS).rev() {
            frames += self.reach[k];
            if frames >= REACH_MIN_FRAMES {
                return k as f32 / 100.0;
            }
        }
        0.0
    }

    /// The head-height quantile seen so far (interpolated within its bin); the map's
    /// `observed_head_ratio` of the standing head height.
    pub fn observed_head_height(&self) -> Option<f32> {
        if self.frames == 0 {
            return None;
        }
        let target = STANDING_QUANTILE * self.frames as f32;
        let mut below = 0.0;
        for (k, &count) in self.histogram.iter().enumerate() {
            let c = count as f32;
            if below + c >= target && c > 0.0 {
                let within = ((target - below) / c).clamp(0.0, 1.0);
                return Some(HISTOGRAM_FLOOR_M + (k as f32 + within) / 100.0);
            }
            below += c;
        }
        None
    }

    /// The current estimate (the map's reference size before any frame).
    pub fn estimate(&self, map: &ProportionMap) -> SizeEstimate {
        if let Some(size) = self.fixed {
            return SizeEstimate {
                size,
                confidence: 1.0,
                arm_span_seen: true,
            };
        }
        let Some(observed) = self.observed_head_height() else {
            return SizeEstimate {
                size: map.reference,
                confidence: 0.0,
                arm_span_seen: false,
            };
        };
        let head_height = observed / map.observed_head_ratio;
        // The widest spread seen is a lower bound on the wrist span: wider than the typical
        // span, the arms are longer than typical.
        let (_, typical_span) = map.typical_size(head_height);
        let seen = self.widest_spread > typical_span;
        let size_at = |head_height: f32| {
            if seen {
                map.size_for(head_height, Some(self.widest_spread))
            } else {
                map.typical_size(head_height).0
            }
        };
        let mut size = size_at(head_height);
        // No body of that size reaches as far as the wrists went: the user sits (head low and
        // upright, arms as long as ever) and is as tall as the arms say.
        let can_reach = arm_reach(&map.skeleton(size));
        let reached = self.reach();
        if reached > can_reach {
            size = size_at(head_height * reached / can_reach);
        }
        SizeEstimate {
            size: clamp_size(size),
            confidence: (self.frames as f32 / CONFIDENT_FRAMES).min(1.0),
            arm_span_seen: seen,
        }
    }
}

fn clamp_size(s: BodySize) -> BodySize {
    let (h, a) = (BodySize::HEIGHT_RANGE, BodySize::ARM_SPAN_RANGE);
    BodySize {
        height: s.height.clamp(h.0, h.1),
        arm_span: s.arm_span.clamp(a.0, a.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::RigidPose;
    use glam::Quat;

    /// Bodies whose offsets are known linear functions of their size.
    fn synthetic_bodies() -> (ProportionMap, Vec<(BodySize, Skeleton)>) {
        let truth = ProportionMap {
            per_arm_span: Skeleton::default()
                .offsets
                .map(|o| Vec3::new(o.x * 0.3, 0.0, 0.0)),
            ..ProportionMap::uniform()
        };
        let mut bodies = Vec::new();
        for (h, s) in [
            (1.5, 1.52),
            (1.6, 1.58),
            (1.7, 1.75),
            (1.85, 1.9),
            (2.0, 1.98),
        ] {
            let size = BodySize {
                height: h,
                arm_span: s,
            };
            bodies.push((size, truth.skeleton(size)));
        }
        (truth, bodies)
    }

    #[test]
    fn fit_recovers_a_linear_map_and_its_span_prior() {
        let (truth, bodies) = synthetic_bodies();
        let fitted = ProportionMap::fit(&bodies).unwrap();
        let size = BodySize {
            height: 1.93,
            arm_span: 1.7,
        };
        let (a, b) = (truth.skeleton(size), fitted.skeleton(size));
        for j in 0..NUM_JOINTS {
            assert!((a.offsets[j] - b.offsets[j]).length() < 1e-4, "joint {j}");
        }
        assert!((fitted.arm_span_per_height - 0.9).abs() < 0.2);
        assert!(ProportionMap::fit(&bodies[..2]).is_err());
        let same = vec![bodies[0].clone(); 4];
        assert!(ProportionMap::fit(&same).is_err());
    }

    #[test]
    fn size_for_inverts_the_head_height_and_wrist_span() {
        let (map, _) = synthetic_bodies();
        let size = BodySize {
            height: 1.62,
            arm_span: 1.7,
        };
        let k = map.skeleton(size);
        let found = map.size_for(standing_head_height(&k), Some(wrist_span(&k)));
        assert!((found.height - size.height).abs() < 1e-3, "{found:?}");
        assert!((found.arm_span - size.arm_span).abs() < 1e-3, "{found:?}");
        let typical = map.size_for(standing_head_height(&k), None);
        assert!((typical.arm_span - map.typical_arm_span(typical.height)).abs() < 1e-4);
        // The uniform map: a head at the canonical skeleton's height is the reference size.
        let uniform = ProportionMap::uniform();
        let h = standing_head_height(&Skeleton::default());
        assert!((uniform.size_for(h, None).height - 1.75).abs() < 1e-3);
    }

    fn standing(head_y: f32, spread: f32, arms_y: f32) -> ThreePoint {
        ThreePoint {
            head: RigidPose::new(Vec3::new(0.0, head_y, 0.0), Quat::IDENTITY),
            left: RigidPose::new(Vec3::new(-spread / 2.0, arms_y, 0.0), Quat::IDENTITY),
            right: RigidPose::new(Vec3::new(spread / 2.0, arms_y, 0.0), Quat::IDENTITY),
        }
    }

    #[test]
    fn the_estimate_is_the_standing_height_not_the_crouch_or_the_jump() {
        let map = ProportionMap::uniform();
        let truth = BodySize {
            height: 1.9,
            arm_span: map.typical_arm_span(1.9),
        };
        let head = standing_head_height(&map.skeleton(truth));
        let mut e = SizeEstimator::default();
        assert_eq!(e.estimate(&map).confidence, 0.0);
        for t in 0..600 {
            // Mostly standing, a crouch for a fifth of the time, a few jumps.
            let y = match t % 100 {
                0..=19 => head - 0.5,
                20..=22 => head + 0.3,
                _ => head - 0.003 * ((t % 7) as f32),
            };
            e.observe(&standing(y, 0.4, y - 0.8), &map);
        }
        let est = e.estimate(&map);
        assert!((est.size.height - 1.9).abs() < 0.02, "{est:?}");
        assert_eq!(est.confidence, 1.0);
        assert!(!est.arm_span_seen);
        // Looking at the feet does not count: the head is lower then.
        let mut tilted = standing(head - 0.2, 0.4, head - 1.0);
        tilted.head.rotation = Quat::from_rotation_x(-1.0);
        for _ in 0..2000 {
            e.observe(&tilted, &map);
        }
        assert!((e.estimate(&map).size.height - 1.9).abs() < 0.02);
    }

    #[test]
    fn a_seated_user_is_as_tall_as_the_arms_reach_and_a_glitch_grows_no_one() {
        let map = ProportionMap::uniform();
        let truth = map.typical_size(1.6).0;
        let k = map.skeleton(truth);
        let (seated_head, reach) = (0.7 * standing_head_height(&k), arm_reach(&k));
        // Seated upright the whole time; the right arm now and then reaches out sideways at
        // shoulder height, not quite straight.
        let frame = |out: bool| {
            let mut tp = standing(seated_head, 0.4, seated_head - 0.5);
            if out {
                let r = 0.97 * reach;
                tp.right.position =
                    Vec3::new((r * r - 0.25 * 0.25).sqrt(), seated_head - 0.25, 0.0);
            }
            tp
        };
        let mut e = SizeEstimator::default();
        for t in 0..600 {
            e.observe(&frame(t % 100 < 10), &map);
        }
        let est = e.estimate(&map).size.height;
        assert!(
            (est - truth.height).abs() < 0.06,
            "{est} for {}",
            truth.height
        );
        // Seen only by its head, the same user would be 30 % short.
        let mut head_only = SizeEstimator::default();
        for _ in 0..600 {
            head_only.observe(&frame(false), &map);
        }
        assert!(head_only.estimate(&map).size.height < 0.8 * truth.height);
        // A controller that jumps a metre from the head for 10 frames makes no one taller.
        let mut glitched = head_only.clone();
        let mut far = frame(false);
        far.left.position = Vec3::new(-1.0, seated_head, 0.0);
        for _ in 0..10 {
            glitched.observe(&far, &map);
        }
        assert_eq!(glitched.estimate(&map).size, head_only.estimate(&map).size);
    }

    #[test]
    fn a_wide_t_pose_raises_the_arm_span_and_calibration_fixes_the_size() {
        let (map, _) = synthetic_bodies();
        let truth = BodySize {
            height: 1.7,
            arm_span: 1.85,
        };
        let k = map.skeleton(truth);
        let (head, span) = (standing_head_height(&k), wrist_span(&k));
        let mut e = SizeEstimator::default();
        for t in 0..300 {
            let spread = if t < 250 { 0.5 } else { span };
            e.observe(&standing(head, spread, head - 0.25), &map);
        }
        let est = e.estimate(&map);
        assert!(est.arm_span_seen);
        assert!((est.size.arm_span - 1.85).abs() < 0.02, "{est:?}");
        assert!((est.size.height - 1.7).abs() < 0.02, "{est:?}");

        let mut e = SizeEstimator::default();
        e.calibrate(30);
        assert!(e.is_calibrating());
        for _ in 0..30 {
            e.observe(&standing(head, span, head - 0.25), &map);
        }
        assert!(!e.is_calibrating());
        let est = e.estimate(&map);
        assert_eq!(est.confidence, 1.0);
        assert!((est.size.height - 1.7).abs() < 0.01, "{est:?}");
        assert!((est.size.arm_span - 1.85).abs() < 0.01, "{est:?}");
        // reset() keeps a calibrated or set size; set_size(None) estimates again.
        e.reset();
        assert_eq!(e.estimate(&map).size, est.size);
        e.set_size(None);
        assert_eq!(e.estimate(&map).confidence, 0.0);
    }
}
