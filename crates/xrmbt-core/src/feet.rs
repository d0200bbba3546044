//! Planted feet after the networks: a foot that comes down low and slow is locked where it
//! landed, turned as it landed, until it lifts, turns or the body walks away from it; no foot
//! goes below the floor; the knee solves the difference (two-bone IK hip → ankle). While the
//! user walks swinging the arms, the arms say which foot stands ([`crate::gait`]): that one
//! is locked even where the networks swing it, and the other lifts.

use crate::features::{RigidPose, ThreePoint};
use crate::gait::{GaitConfig, GaitPhase};
use crate::ik::reach;
use crate::rotation::{rotation_between, wrap_angle, yaw_of, yaw_of_direction};
use crate::skeleton::{Joint, Skeleton, FOOT_CLEARANCE, LEGS, NUM_JOINTS};
use crate::MODEL_RATE_HZ;
use glam::{Quat, Vec3};

/// When a foot is in contact, when it lifts and how it steps (metres, m/s, model frames).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootLockConfig {
    /// false: no foot is locked, the legs keep the networks' pose (only lifted out of the
    /// floor, and turned in by `toe_in`).
    pub enabled: bool,
    /// false: the arms' swing does not say which foot stands (a user who carries something,
    /// or holds the arms still while walking, would plant the wrong foot).
    pub arms_cue: bool,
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
    /// the hip this many leg lengths (plus the foot's length, the heel lifted) from the locked
    /// toes (the leg stretched: toe-off; 1.4 chosen on the training and validation walks,
    /// docs/RESULTS.md "Twentieth round": at 1.03 the foot left the floor before the user's;
    /// past 1.15 the arms' cue or the networks lift it first).
    pub release_distance: f32,
    pub release_reach: f32,
    /// …or the predicted foot points this far (radians, about the vertical) from the held one
    /// (the user turned on the spot; the foot's pitch changes all through a stance).
    pub release_turn: f32,
    /// After a foot lifts, it goes to the prediction over this many model frames, on an arc
    /// this high (a step, not a slide along the floor); a foot locked above the floor comes
    /// down over as many.
    pub step_frames: f32,
    pub step_height: f32,
    /// A locked foot turns flat on the floor over this many model frames, about the heel or
    /// the toes it landed on, the sole kept on the floor (heel strike, then the foot flat; 0:
    /// held as it landed — the networks land a walker's foot toes up, so its toes hovered
    /// through the stance).
    pub flatten_frames: f32,
    /// A locked foot walks (horizontally) towards the networks' foot at up to this speed
    /// (m/s; 0: it stays where it landed).
    pub drift_speed: f32,
    /// A foot the arms say stands that the body walks out of its reach slides after the hip,
    /// still locked (false: it lifts and, the arms still saying it stands, lands again a frame
    /// later an eighth of a step on, over and over — a stutter).
    pub stance_drag: bool,
    /// The foot the arms say stands is locked when its sole is within this of the floor…
    pub stance_contact_height: f32,
    /// …and a locked foot the arms say swings lifts after this many model frames (both feet
    /// stand for a moment after each heel strike).
    pub swing_release_frames: f32,
    /// A foot the arms lock while the user walks lands this far ahead of the networks' foot
    /// along the walk (metres): the networks' foot trails the real one at heel strike.
    pub land_ahead: f32,
    /// The share (0–1) of each foot's turn away from the pelvis's heading that is taken back,
    /// about the vertical at the ankle, before anything is locked: the networks turn the feet
    /// out 10–15° further than people do (docs/RESULTS.md, twenty-fifth round; 1, chosen
    /// there: the feet point where the pelvis does).
    pub toe_in: f32,
    /// When the arms count as a cue.
    pub gait: GaitConfig,
    /// true: every length and speed above (and the gait cue's) is for a body of the default
    /// skeleton's size and scales with the user's leg length; a child's walk is an adult's
    /// made smaller, with the same timing, so its steps and speeds are smaller by as much.
    pub scale_with_size: bool,
}

impl Default for FootLockConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            arms_cue: true,
            contact_height: 0.05,
            contact_speed: 1.0,
            still_speed: 0.15,
            still_contact_height: 0.15,
            release_height: 0.08,
            release_rise: 0.04,
            release_distance: 0.2,
            release_reach: 1.4,
            release_turn: 0.5,
            step_frames: 8.0,
            step_height: 0.04,
            flatten_frames: 6.0,
            drift_speed: 0.0,
            stance_drag: true,
            stance_contact_height: 0.3,
            swing_release_frames: 6.0,
            land_ahead: 0.0,
            toe_in: 1.0,
            gait: GaitConfig::default(),
            scale_with_size: true,
        }
    }
}

impl FootLockConfig {
    /// The lengths and speeds (metres, m/s) multiplied by `size`; times, angles, leg lengths
    /// and switches kept.
    pub fn scaled(self, size: f32) -> Self {
        Self {
            contact_height: self.contact_height * size,
            contact_speed: self.contact_speed * size,
            still_speed: self.still_speed * size,
            still_contact_height: self.still_contact_height * size,
            release_height: self.release_height * size,
            release_rise: self.release_rise * size,
            release_distance: self.release_distance * size,
            step_height: self.step_height * size,
            drift_speed: self.drift_speed * size,
            stance_contact_height: self.stance_contact_height * size,
            land_ahead: self.land_ahead * size,
            gait: self.gait.scaled(size),
            ..self
        }
    }
}

/// A foot stepping back to the prediction after it lifted.
#[derive(Clone, Copy, Debug)]
struct Step {
    /// Where it was shown minus the prediction when it lifted, and the rotation it was held at.
    offset: Vec3,
    held: Quat,
    /// How much of the step is left (1 → 0).
    left: f32,
}

/// A locked foot.
#[derive(Clone, Copy, Debug)]
struct Plant {
    /// Where the ankle is locked, on the floor.
    at: Vec3,
    /// Its global rotation, held so the toes do not swing round the ankle with the networks';
    /// it turns from `landed` to flat (`landed`'s heading) over `flatten_frames`.
    rotation: Quat,
    landed: Quat,
    /// Model frames it has turned towards flat (it waits while the leg cannot reach).
    frames: f32,
    /// The predicted sole height when it was locked.
    sole: f32,
    /// How high above `at` the ankle still is, and how much it comes down per frame.
    drop: f32,
    drop_rate: f32,
    /// Frames in a row the arms have said this foot swings.
    swinging: f32,
    /// The ankle and its rotation as last shown (coming down, the heel lifted): where the
    /// step starts when it lifts.
    shown: (Vec3, Quat),
}

#[derive(Clone, Copy, Debug, Default)]
struct Foot {
    planted: Option<Plant>,
    /// The predicted ankle of the previous frame (for its speed).
    last: Option<Vec3>,
    /// The step back to the prediction after the foot lifted.
    release: Option<Step>,
}

/// Foot contact and locking for one tracking session.
#[derive(Clone, Debug, Default)]
pub struct FootLock {
    pub config: FootLockConfig,
    feet: [Foot; 2],
    gait: GaitPhase,
}

/// The lowest point of a foot above the floor: its toe-ball joint, or the sole under the
/// ankle (the ankle's rest height above the toe-ball joint lower), whichever is lower;
/// `FOOT_CLEARANCE` when standing flat.
fn sole_height(skeleton: &Skeleton, ankle: Vec3, ankle_rotation: Quat, toe: Joint) -> f32 {
    let to_toe = ankle_rotation * skeleton.offsets[toe.index()];
    (ankle.y + to_toe.y).min(ankle.y + skeleton.offsets[toe.index()].y)
}

/// A locked ankle at `ankle` (turned by `rotation`) the leg of length `leg` from `hip` cannot
/// reach: the foot pivots on its toe-ball joint, the heel lifting only as far as the leg
/// needs (toe-off), so the toes stay where they stand. Returns the ankle and its rotation.
fn heel_off(
    skeleton: &Skeleton,
    hip: Vec3,
    leg: f32,
    ankle: Vec3,
    rotation: Quat,
    toe: Joint,
) -> (Vec3, Quat) {
    // (A straight leg is in reach: the two-bone solve misses by a tenth of a millimetre.)
    let reach = leg;
    if hip.distance(ankle) <= reach + 1e-3 {
        return (ankle, rotation);
    }
    let toes = ankle + rotation * skeleton.offsets[toe.index()];
    let (from, to) = (
        ankle - toes,
        (hip - toes).normalize_or_zero() * (ankle - toes).length(),
    );
    let lifted = |s: f32| {
        let q = rotation_between(from, from.lerp(to, s));
        (toes + q * from, q * rotation)
    };
    // The least lift that reaches (bisection on the lift towards the hip).
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    if hip.distance(lifted(hi).0) > reach {
        return lifted(hi);
    }
    for _ in 0..12 {
        let mid = 0.5 * (lo + hi);
        if hip.distance(lifted(mid).0) > reach {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lifted(hi)
}

/// Turn each foot about the vertical at its ankle by `share` of its heading's angle from the
/// pelvis's (a foot pointing up or down, or a pelvis facing up or down — lying, crawling —
/// whose heading says little, is left as it is).
fn turn_feet_in(skeleton: &Skeleton, local: &mut [Quat; NUM_JOINTS], share: f32) {
    let pose = skeleton.forward(Vec3::ZERO, local);
    let pelvis = pose.rotations[Joint::Pelvis.index()];
    let forward = pelvis * Vec3::NEG_Z;
    if Vec3::new(forward.x, 0.0, forward.z).length() < 0.5 {
        return;
    }
    let heading = yaw_of_direction(forward);
    for [_, knee, ankle, toe] in LEGS {
        let rotation = pose.rotations[ankle.index()];
        let to_toe = rotation * skeleton.offsets[toe.index()];
        let flat = Vec3::new(to_toe.x, 0.0, to_toe.z);
        if flat.length() < 0.5 * to_toe.length() {
            continue;
        }
        let out = wrap_angle(yaw_of_direction(flat) - heading);
        let turned = Quat::from_rotation_y(-share * out) * rotation;
        local[ankle.index()] = (pose.rotations[knee.index()].inverse() * turned).normalize();
    }
}

/// The angle about the vertical between a foot turned by `a` and by `b` (radians, 0 – π).
fn yaw_between(skeleton: &Skeleton, a: Quat, b: Quat, toe: Joint) -> f32 {
    let flat = |q: Quat| {
        let v = q * skeleton.offsets[toe.index()];
        Vec3::new(v.x, 0.0, v.z).try_normalize()
    };
    match (flat(a), flat(b)) {
        (Some(u), Some(v)) => u.dot(v).clamp(-1.0, 1.0).acos(),
        _ => 0.0,
    }
}

impl FootLock {
    pub fn new(config: FootLockConfig) -> Self {
        Self {
            config,
            feet: Default::default(),
            gait: GaitPhase::default(),
        }
    }

    pub fn reset(&mut self) {
        self.feet = Default::default();
        self.gait.reset();
    }

    /// Whether each foot (left, right) is locked.
    pub fn planted(&self) -> [bool; 2] {
        self.feet.map(|f| f.planted.is_some())
    }

    /// Lock planted feet and lift feet out of the floor (y = 0), editing the legs of `local`
    /// (pelvis global) posed on `skeleton` at `root`; `three_point` is this frame's input
    /// (the arms' gait cue).
    pub fn apply(
        &mut self,
        skeleton: &Skeleton,
        local: &mut [Quat; NUM_JOINTS],
        root: Vec3,
        three_point: &ThreePoint,
    ) {
        let c = if self.config.scale_with_size {
            self.config
                .scaled(skeleton.leg_length() / Skeleton::default().leg_length())
        } else {
            self.config
        };
        // (Kept up to date while off, so it is ready when turned on.)
        let stance = self
            .gait
            .update(three_point, &c.gait)
            .filter(|_| c.arms_cue);
        if !c.enabled {
            self.feet = Default::default();
        }
        let walking = self.gait.walking_direction(&c.gait);
        if c.toe_in > 0.0 {
            turn_feet_in(skeleton, local, c.toe_in);
        }
        let pose = skeleton.forward(root, local);
        for (k, (foot, [hip, knee, ankle, toe])) in self.feet.iter_mut().zip(LEGS).enumerate() {
            // What the arms say of this foot: Some(true) it stands, Some(false) it swings.
            let arms = stance.map(|s| s == k);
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
            // Where a stepping foot is this frame: on its way from where it lifted to the
            // prediction, on an arc.
            let step = |s: &Step| {
                let arc = (std::f32::consts::PI * s.left).sin() * c.step_height;
                (
                    predicted + s.offset * s.left + Vec3::Y * arc,
                    rotation.slerp(s.held, s.left),
                )
            };
            let stepping = foot.release.as_ref().map(step);
            if let Some(plant) = &mut foot.planted {
                let p = plant.at;
                let away = Vec3::new(predicted.x - p.x, 0.0, predicted.z - p.z).length();
                // (The heel may lift: the leg reaches as far as the toes, pivoting on them.)
                let toes = p + plant.rotation * skeleton.offsets[toe.index()];
                let heel_lift = skeleton.offsets[toe.index()].length();
                let hip_at = pose.positions[hip.index()];
                let limit = c.release_reach * leg + heel_lift;
                let mut out_of_reach = hip_at.distance(toes) > limit;
                if out_of_reach && arms == Some(true) && c.stance_drag {
                    // Just far enough towards the hip that the toes are back in reach.
                    let d = hip_at - toes;
                    let flat = Vec3::new(d.x, 0.0, d.z);
                    let keep = (limit * limit - d.y * d.y).max(0.0).sqrt();
                    if let Some(dir) = flat.try_normalize() {
                        plant.at += dir * (flat.length() - keep).max(0.0);
                    }
                    out_of_reach = false;
                }
                let lifted = sole > c.release_height.max(plant.sole + c.release_rise);
                // (A walker's stance lasts half a second: the networks' foot turning then is
                // the networks', not the user's.)
                let turned = yaw_between(skeleton, plant.rotation, rotation, toe) > c.release_turn
                    && arms != Some(true);
                plant.swinging = if arms == Some(false) {
                    plant.swinging + 1.0
                } else {
                    0.0
                };
                // While the arms give a cue they time the lift, not the networks.
                let networks_lift = (lifted || away > c.release_distance) && arms.is_none();
                let arms_lift = plant.swinging >= c.swing_release_frames;
                if networks_lift || arms_lift || out_of_reach || turned {
                    let (ankle, held) = plant.shown;
                    foot.release = Some(Step {
                        offset: ankle - predicted,
                        held,
                        left: 1.0,
                    });
                    foot.planted = None;
                }
            } else if c.enabled {
                let (now, turn) = stepping.unwrap_or((predicted, rotation));
                let now_sole = sole_height(skeleton, now, turn, toe) - FOOT_CLEARANCE;
                // (A foot still stepping lands once it is back on the prediction.)
                let networks_contact = stepping.is_none()
                    && ((sole < c.contact_height && speed < c.contact_speed)
                        || (sole < c.still_contact_height && speed < c.still_speed));
                let arms_contact = arms == Some(true) && now_sole < c.stance_contact_height;
                // Land it on the floor under where it is: the sole at its standing clearance
                // (a foot the arms lock, a little ahead along the walk).
                let ahead = match (arms_contact, walking) {
                    (true, Some(dir)) => dir * c.land_ahead,
                    _ => Vec3::ZERO,
                };
                let landing = now - Vec3::Y * now_sole + ahead;
                if ((networks_contact && arms != Some(false)) || arms_contact)
                    && within(landing, 1.03)
                {
                    let drop = now_sole.max(0.0);
                    foot.planted = Some(Plant {
                        at: landing,
                        rotation: turn,
                        landed: turn,
                        frames: 0.0,
                        sole,
                        drop,
                        drop_rate: drop / c.step_frames.max(1.0),
                        swinging: 0.0,
                        shown: (landing + Vec3::Y * drop, turn),
                    });
                    foot.release = None;
                }
            }
            let (mut target, turn) = match (&mut foot.planted, &mut foot.release) {
                (Some(plant), _) => {
                    let hip = pose.positions[hip.index()];
                    if c.flatten_frames > 0.0 {
                        let flat = Quat::from_rotation_y(yaw_of(plant.landed));
                        let s = ((plant.frames + 1.0) / c.flatten_frames).min(1.0);
                        let rotation = plant.landed.slerp(flat, s);
                        // The foot turns about the point it stands on: the heel (under the
                        // ankle) after a heel strike, the toes after landing on them; the sole
                        // stays on the floor…
                        let to_toe = skeleton.offsets[toe.index()];
                        let mut at = plant.at;
                        if (plant.rotation * to_toe).y < to_toe.y {
                            at += plant.rotation * to_toe - rotation * to_toe;
                        }
                        at.y = FOOT_CLEARANCE - (rotation * to_toe).y.min(to_toe.y);
                        // …as far as the leg reaches its toes (a foot the body has left behind
                        // stays as it is and goes up on its toes).
                        if hip.distance(at + rotation * to_toe) <= leg + to_toe.length() {
                            plant.frames += 1.0;
                            plant.rotation = rotation;
                            plant.at = at;
                        }
                    }
                    if c.drift_speed > 0.0 {
                        let to = Vec3::new(predicted.x - plant.at.x, 0.0, predicted.z - plant.at.z);
                        plant.at += to.clamp_length_max(c.drift_speed / MODEL_RATE_HZ);
                    }
                    let t = plant.at + Vec3::Y * plant.drop;
                    plant.drop = (plant.drop - plant.drop_rate).max(0.0);
                    plant.shown = heel_off(skeleton, hip, leg, t, plant.rotation, toe);
                    plant.shown
                }
                (None, Some(release)) => {
                    let now = step(release);
                    release.left -= 1.0 / c.step_frames.max(1.0);
                    if release.left <= 0.0 {
                        foot.release = None;
                    }
                    now
                }
                (None, None) => (predicted, rotation),
            };
            // Nothing below the floor.
            let below = sole_height(skeleton, target, turn, toe) - FOOT_CLEARANCE;
            if below < 0.0 {
                target.y -= below;
            }
            if target.distance_squared(predicted) > 1e-10 || turn.angle_between(rotation) > 1e-4 {
                reach(
                    skeleton,
                    local,
                    root,
                    [hip, knee, ankle],
                    &RigidPose::new(target, turn),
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

    /// 3 points that never move: no gait cue.
    fn no_cue() -> ThreePoint {
        ThreePoint {
            head: RigidPose::new(Vec3::new(0.0, 1.6, 0.0), Quat::IDENTITY),
            left: RigidPose::new(Vec3::new(-0.3, 0.9, 0.0), Quat::IDENTITY),
            right: RigidPose::new(Vec3::new(0.3, 0.9, 0.0), Quat::IDENTITY),
        }
    }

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
        lock.apply(&s, &mut local, root, &no_cue());
        assert_eq!(lock.planted(), [true, true]);
        let ankle0 = s.forward(root, &local).positions[Joint::LAnkle.index()];
        // The whole body drifts 1 cm a frame (60 cm/s) for 10 frames: the feet stay.
        for k in 1..=10 {
            let r = root + Vec3::new(0.01 * k as f32, 0.0, 0.0);
            let mut l = standing();
            lock.apply(&s, &mut l, r, &no_cue());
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
            lock.apply(&s, &mut l, far, &no_cue());
        }
        let mut l = standing();
        lock.apply(&s, &mut l, far, &no_cue());
        let rest = s.forward(far, &standing()).positions;
        let now = s.forward(far, &l).positions;
        let d = now[Joint::LAnkle.index()] - rest[Joint::LAnkle.index()];
        assert!(Vec3::new(d.x, 0.0, d.z).length() < 0.01, "{d}");
    }

    #[test]
    fn a_foot_that_lands_toes_up_turns_flat_on_the_floor_about_its_ankle() {
        let s = Skeleton::default();
        // The networks hold both feet toes up (as they land a walker's heel) under a pelvis
        // 3 cm low, frame after frame.
        let root = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE - 0.03, 0.0);
        let mut toes_up = standing();
        toes_up[Joint::LAnkle.index()] = Quat::from_rotation_x(0.4);
        toes_up[Joint::RAnkle.index()] = Quat::from_rotation_x(0.4);
        let track = |config: FootLockConfig| {
            let mut lock = FootLock::new(config);
            let mut out = Vec::new();
            for _ in 0..12 {
                let mut l = toes_up;
                lock.apply(&s, &mut l, root, &no_cue());
                assert_eq!(lock.planted(), [true, true]);
                let p = s.forward(root, &l).positions;
                out.push((p[Joint::LAnkle.index()], p[Joint::LFoot.index()]));
            }
            out
        };
        // Held as it landed, the toes hover all through the stance.
        let held = track(FootLockConfig {
            flatten_frames: 0.0,
            ..Default::default()
        });
        let (_, toe) = held[11];
        assert!(toe.y > FOOT_CLEARANCE + 0.03, "toe at {toe}");
        // Flattened: down on the floor after `flatten_frames`, the ankle where it was locked.
        let flat = track(FootLockConfig::default());
        let (ankle0, toe0) = flat[0];
        assert!(toe0.y > FOOT_CLEARANCE + 0.02, "first frame: toe at {toe0}");
        let (ankle, toe) = flat[11];
        assert!((toe.y - FOOT_CLEARANCE).abs() < 2e-3, "toe at {toe}");
        let moved = ankle - ankle0;
        assert!(Vec3::new(moved.x, 0.0, moved.z).length() < 2e-3, "{moved}");
        // (The heel stays on the floor: the ankle at its standing height.)
        let rest = s.forward(root, &standing()).positions;
        let stand = rest[Joint::LAnkle.index()].y - rest[Joint::LFoot.index()].y + FOOT_CLEARANCE;
        assert!(
            (ankle.y - stand).abs() < 2e-3,
            "ankle at {ankle}, standing {stand}"
        );
    }

    #[test]
    fn a_drifting_lock_walks_the_foot_to_the_prediction_no_faster_than_its_speed() {
        let s = Skeleton::default();
        let mut lock = FootLock::new(FootLockConfig {
            drift_speed: 0.3,
            ..Default::default()
        });
        let root = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE - 0.03, 0.0);
        let ankle = |root: Vec3, local: &[Quat; NUM_JOINTS]| {
            s.forward(root, local).positions[Joint::LAnkle.index()]
        };
        let mut l = standing();
        lock.apply(&s, &mut l, root, &no_cue());
        assert_eq!(lock.planted(), [true, true]);
        // The networks put the body 6 cm to the side from now on (too little to lift a foot).
        let moved = root + Vec3::new(0.06, 0.0, 0.0);
        let mut last = ankle(root, &l);
        for k in 1..=30 {
            let mut l = standing();
            lock.apply(&s, &mut l, moved, &no_cue());
            assert_eq!(lock.planted(), [true, true], "frame {k}");
            let now = ankle(moved, &l);
            let step = Vec3::new(now.x - last.x, 0.0, now.z - last.z).length();
            assert!(step <= 0.3 / MODEL_RATE_HZ + 1e-4, "frame {k}: {step}");
            last = now;
        }
        // 0.5 s at 0.3 m/s is room for 15 cm: the locked foot is over the prediction (on the
        // floor; the prediction is 3 cm in it).
        let target = ankle(moved, &standing());
        let off = Vec3::new(last.x - target.x, 0.0, last.z - target.z).length();
        assert!(off < 1e-3, "{last} vs {target}");
    }

    #[test]
    fn no_foot_goes_below_the_floor_and_a_lifted_leg_is_left_alone() {
        let s = Skeleton::default();
        let mut lock = FootLock::default();
        // The body hangs 6 cm too low: both feet would be in the floor.
        let low = Vec3::new(0.0, s.leg_length() + FOOT_CLEARANCE - 0.06, 0.0);
        let mut l = standing();
        lock.apply(&s, &mut l, low, &no_cue());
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
        lock.apply(&s, &mut l, root, &no_cue());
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
        // Planted at once, on the floor after `step_frames` (it comes down, not jumps).
        let mut heights = Vec::new();
        for _ in 0..10 {
            l = bent;
            lock.apply(&s, &mut l, root, &no_cue());
            assert_eq!(lock.planted(), [true, true]);
            heights.push(foot_y(&s, &l, root)[0]);
        }
        assert!(heights[0] > FOOT_CLEARANCE + 0.04, "{heights:?}");
        assert!(
            heights.windows(2).all(|w| w[1] <= w[0] + 1e-4),
            "{heights:?}"
        );
        for y in foot_y(&s, &l, root) {
            assert!((y - FOOT_CLEARANCE).abs() < 0.02, "foot at {y}");
        }
        // The pelvis 10 cm above standing: the floor is out of reach, nothing is planted and
        // the legs keep the networks' pose (no flicker between locked and free).
        let mut lock = FootLock::default();
        let high = Vec3::new(0.0, stand + 0.1, 0.0);
        for _ in 0..20 {
            let mut l = standing();
            lock.apply(&s, &mut l, high, &no_cue());
            assert_eq!(lock.planted(), [false, false]);
            assert!(l.iter().all(|q| q.angle_between(Quat::IDENTITY) < 1e-4));
        }
    }

    #[test]
    fn turned_off_no_foot_is_locked_and_without_the_arms_cue_both_feet_follow_one_rule() {
        let s = Skeleton::default();
        let stand = s.leg_length() + FOOT_CLEARANCE;
        let mut lock = FootLock::default();
        let root = Vec3::new(0.0, stand, 0.0);
        lock.apply(&s, &mut standing(), root, &no_cue());
        assert_eq!(lock.planted(), [true, true]);
        // Off: the standing feet are let go at once and the body drifting 1 cm a frame takes
        // them along; a body hanging low still has its feet lifted out of the floor.
        lock.config.enabled = false;
        for k in 1..=10 {
            let r = root + Vec3::new(0.01 * k as f32, 0.0, 0.0);
            let mut l = standing();
            lock.apply(&s, &mut l, r, &no_cue());
            assert_eq!(lock.planted(), [false, false], "frame {k}");
            assert!(l.iter().all(|q| q.angle_between(Quat::IDENTITY) < 1e-4));
        }
        let low = Vec3::new(0.0, stand - 0.08, 0.0);
        let mut l = standing();
        lock.apply(&s, &mut l, low, &no_cue());
        for y in foot_y(&s, &l, low) {
            assert!(y >= FOOT_CLEARANCE - 1e-3, "foot at {y}");
        }
        // Without the arms cue, a walk swinging the arms is treated as one with the arms still
        // (the networks' rule, both sliding feet alike), though the cue is there.
        let mut lock = FootLock::new(FootLockConfig {
            arms_cue: false,
            ..Default::default()
        });
        for t in 0..120 {
            let tp = crate::gait::tests::walking(t, 0.6, 0.25);
            let root = Vec3::new(0.0, stand - 0.03, tp.head.position.z);
            lock.apply(&s, &mut standing(), root, &tp);
            let [left, right] = lock.planted();
            assert_eq!(left, right, "frame {t}");
        }
    }

    #[test]
    fn the_arms_plant_the_foot_that_stands_while_the_networks_slide_it() {
        let s = Skeleton::default();
        // The networks' legs hang straight under a body walking at 0.6 m/s: both feet slide
        // along the floor with it, side by side.
        let stand = s.leg_length() + FOOT_CLEARANCE - 0.03;
        let walk = |t: usize, swing: f32| {
            let tp = crate::gait::tests::walking(t, 0.6, swing);
            (tp, Vec3::new(0.0, stand, tp.head.position.z))
        };
        // Arms still: the networks' own rule treats both feet alike.
        let mut lock = FootLock::default();
        for t in 0..120 {
            let (tp, root) = walk(t, 0.0);
            lock.apply(&s, &mut standing(), root, &tp);
            let [left, right] = lock.planted();
            assert_eq!(left, right, "arms still, frame {t}");
        }
        // Swinging arms: the left foot stands from about frame 48 to 78 (`gait`'s test), the
        // right one from 78 to 108.
        let mut lock = FootLock::default();
        let (mut planted, mut toes) = (Vec::new(), Vec::new());
        for t in 0..120 {
            let (tp, root) = walk(t, 0.25);
            let mut l = standing();
            lock.apply(&s, &mut l, root, &tp);
            assert!(l.iter().all(|q| q.is_finite()));
            planted.push(lock.planted());
            let p = s.forward(root, &l).positions;
            toes.push([p[Joint::LFoot.index()], p[Joint::RFoot.index()]]);
        }
        assert_eq!(planted[62], [true, false]);
        assert_eq!(planted[95], [false, true]);
        // A locked foot's toes do not move (horizontally) while it stays locked: the heel may
        // lift as the body walks on.
        for t in 1..120 {
            for k in 0..2 {
                if planted[t][k] && planted[t - 1][k] {
                    let d = toes[t][k] - toes[t - 1][k];
                    assert!(
                        Vec3::new(d.x, 0.0, d.z).length() < 1e-3,
                        "frame {t} foot {k}: {d}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_foot_the_arms_lock_lands_ahead_along_the_walk_by_land_ahead() {
        let s = Skeleton::default();
        // The walk of the test above (along −Z): where does the left foot lock first?
        let stand = s.leg_length() + FOOT_CLEARANCE - 0.03;
        let first_lock = |land_ahead: f32| {
            let mut lock = FootLock::new(FootLockConfig {
                land_ahead,
                ..Default::default()
            });
            let mut was = true;
            for t in 0..120 {
                let tp = crate::gait::tests::walking(t, 0.6, 0.25);
                let root = Vec3::new(0.0, stand, tp.head.position.z);
                let mut l = standing();
                lock.apply(&s, &mut l, root, &tp);
                let [left, _] = lock.planted();
                if left && !was && t > 20 {
                    let ankle = s.forward(root, &l).positions[Joint::LAnkle.index()];
                    let networks = s.forward(root, &standing()).positions[Joint::LAnkle.index()];
                    // (Horizontally: the lock also lifts the foot out of the floor.)
                    return (t, (ankle - networks) * Vec3::new(1.0, 0.0, 1.0));
                }
                was = left;
            }
            panic!("the left foot never locked");
        };
        let (t0, at0) = first_lock(0.0);
        let (t1, at1) = first_lock(0.1);
        assert_eq!(t0, t1);
        assert!(at0.length() < 1e-3, "{at0}");
        assert!((at1 - Vec3::new(0.0, 0.0, -0.1)).length() < 0.01, "{at1}");
    }

    #[test]
    fn feet_turned_out_from_the_pelvis_are_turned_back_by_toe_in() {
        let s = Skeleton::default();
        // The pelvis faces 90° to the left; the left foot turns 20° out (to the left), the right
        // one points straight down (its heading says nothing).
        let mut local = standing();
        local[0] = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        local[Joint::LAnkle.index()] = Quat::from_rotation_y(20f32.to_radians());
        local[Joint::RAnkle.index()] = Quat::from_rotation_x(-1.2);
        let heading = |l: &[Quat; NUM_JOINTS], ankle: Joint, toe: Joint| {
            let p = s.forward(Vec3::ZERO, l).positions;
            let d = p[toe.index()] - p[ankle.index()];
            ((-d.x).atan2(-d.z) - std::f32::consts::FRAC_PI_2).to_degrees()
        };
        for (share, left) in [(0.0, 20.0), (0.5, 10.0), (1.0, 0.0)] {
            let mut l = local;
            turn_feet_in(&s, &mut l, share);
            let h = heading(&l, Joint::LAnkle, Joint::LFoot);
            assert!((h - left).abs() < 0.1, "share {share}: {h}°");
            assert_eq!(l[Joint::RAnkle.index()], local[Joint::RAnkle.index()]);
            assert_eq!(l[Joint::LKnee.index()], local[Joint::LKnee.index()]);
        }
        // Lying on the back (the pelvis facing up): no heading, the feet are left alone.
        let mut lying = local;
        lying[0] = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
        let mut l = lying;
        turn_feet_in(&s, &mut l, 1.0);
        assert_eq!(l, lying);
    }

    #[test]
    fn a_smaller_user_walking_the_same_walk_has_the_same_feet_locked() {
        // The walk of the test above at 0.5 m/s, and the same walk by a user 0.6 × as large in
        // every length (so 0.6 × as fast: 0.3 m/s, the adult's threshold for walking).
        let planted = |size: f32, config: FootLockConfig| {
            let s = Skeleton {
                offsets: Skeleton::default().offsets.map(|o| o * size),
            };
            let stand = s.leg_length() + FOOT_CLEARANCE - 0.03 * size;
            let mut lock = FootLock::new(config);
            (0..150)
                .map(|t| {
                    let mut tp = crate::gait::tests::walking(t, 0.5, 0.25);
                    for p in [&mut tp.head, &mut tp.left, &mut tp.right] {
                        p.position *= size;
                    }
                    let root = Vec3::new(0.0, stand, tp.head.position.z);
                    lock.apply(&s, &mut standing(), root, &tp);
                    lock.planted()
                })
                .collect::<Vec<_>>()
        };
        let scaled = FootLockConfig::default();
        assert!(scaled.scale_with_size);
        let adult = planted(1.0, scaled);
        assert!(adult.contains(&[true, false]) && adult.contains(&[false, true]));
        assert_eq!(planted(0.6, scaled), adult);
        // With thresholds for an adult, the smaller user walks too slowly for the arms' cue.
        let fixed = FootLockConfig {
            scale_with_size: false,
            ..scaled
        };
        assert_eq!(planted(1.0, fixed), adult);
        assert_ne!(planted(0.6, fixed), adult);
    }

    #[test]
    fn a_standing_foot_the_body_walks_out_of_reach_of_slides_after_it_still_locked() {
        let s = Skeleton::default();
        // A fast walk (2 m/s) with the arms swinging: the left foot stands from about frame 48
        // to 78, and the body walks a metre in that time, out of the leg's reach (1.03 legs
        // and the foot: the default reach lets the arms' cue lift the foot before it).
        let stand = s.leg_length() + FOOT_CLEARANCE - 0.03;
        let config = |stance_drag: bool| FootLockConfig {
            stance_drag,
            release_reach: 1.03,
            ..Default::default()
        };
        let track = |stance_drag: bool| {
            let mut lock = FootLock::new(config(stance_drag));
            let mut out = Vec::new();
            for t in 0..78 {
                let tp = crate::gait::tests::walking(t, 2.0, 0.25);
                let root = Vec3::new(0.0, stand, tp.head.position.z);
                let mut l = standing();
                lock.apply(&s, &mut l, root, &tp);
                let p = s.forward(root, &l).positions;
                out.push((
                    lock.planted()[0],
                    p[Joint::LHip.index()],
                    p[Joint::LFoot.index()],
                ));
            }
            out
        };
        let dragged = track(true);
        // (Where the left foot lands as the arms name it: it stands at the start too.)
        let first = (40..78)
            .find(|&t| dragged[t].0 && !dragged[t - 1].0)
            .expect("the left foot is locked");
        assert!((44..56).contains(&first), "locked at frame {first}");
        let leg =
            s.offsets[Joint::LKnee.index()].length() + s.offsets[Joint::LAnkle.index()].length();
        let limit = config(true).release_reach * leg + s.offsets[Joint::LFoot.index()].length();
        let mut slid = false;
        for t in first + 1..78 {
            let (planted, hip, toes) = dragged[t];
            assert!(planted, "frame {t}: the standing foot lifted");
            // No faster than the body walks (2 m/s), and never further than the leg reaches.
            let d = toes - dragged[t - 1].2;
            let step = Vec3::new(d.x, 0.0, d.z).length();
            assert!(step <= 2.0 / MODEL_RATE_HZ + 1e-3, "frame {t}: {step} m");
            slid |= step > 1e-3;
            assert!(
                hip.distance(toes) <= limit + 0.02,
                "frame {t}: out of reach"
            );
        }
        assert!(slid, "the body never left the foot behind");
        // Not dragged: the foot lifts and lands again, frame after frame.
        let stutter = track(false);
        assert!((first..78).any(|t| !stutter[t].0), "it never lifted");
    }
}
