//! Which foot stands while the user walks, from the arms: people swing each arm with the
//! opposite leg, so while the left foot stands (the right leg swinging forward) the left hand
//! moves forward against the right one, and the other way round. The networks step at their
//! own moments, out of phase with the user about half the time; the arms' swing names the
//! standing foot in 98 % of the validation walks' frames where one foot stands (76–98 % on
//! the training walks; docs/RESULTS.md, "Feet in step"). Users who hold their arms still give
//! no cue, and the foot lock then keeps its own rules.

use crate::features::ThreePoint;
use crate::MODEL_RATE_HZ;
use glam::Vec3;
use std::collections::VecDeque;

/// When the arms count as a cue (model frames, m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitConfig {
    /// The walking direction is the head's horizontal motion over this many frames…
    pub heading_frames: usize,
    /// …and the user walks when the head moves faster than this along it.
    pub walk_speed: f32,
    /// The hands' relative forward speed is measured over this many frames…
    pub swing_frames: usize,
    /// …and names a standing foot when it is faster than this; slower (around the swing's
    /// turning points), the last named foot stands for up to `hold_frames` more.
    pub swing_speed: f32,
    pub hold_frames: usize,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            heading_frames: 10,
            walk_speed: 0.3,
            swing_frames: 6,
            swing_speed: 0.1,
            hold_frames: 10,
        }
    }
}

/// The arms' gait cue over one tracking session (its thresholds are the caller's
/// [`GaitConfig`], given each frame).
#[derive(Clone, Debug, Default)]
pub struct GaitPhase {
    /// Recent frames' head, left and right wrist positions, newest last.
    history: VecDeque<[Vec3; 3]>,
    /// The last foot named, and how many frames ago.
    last: Option<(usize, usize)>,
}

impl GaitPhase {
    pub fn reset(&mut self) {
        self.history.clear();
        self.last = None;
    }

    /// Add this frame's 3 points; the standing foot (0 = left, 1 = right) when the user walks
    /// and swings the arms, `None` otherwise.
    pub fn update(&mut self, tp: &ThreePoint, c: &GaitConfig) -> Option<usize> {
        let keep = c.heading_frames.max(c.swing_frames) + 1;
        self.history
            .push_back([tp.head.position, tp.left.position, tp.right.position]);
        while self.history.len() > keep {
            self.history.pop_front();
        }
        let cue = self.swing_cue(c);
        self.last = match (cue, self.last) {
            (Some(foot), _) => Some((foot, 0)),
            (None, Some((foot, ago))) if ago < c.hold_frames && self.walking(c).is_some() => {
                Some((foot, ago + 1))
            }
            _ => None,
        };
        self.last.map(|(foot, _)| foot)
    }

    /// The walking direction (horizontal, unit) when the head moves fast enough along it.
    fn walking(&self, c: &GaitConfig) -> Option<Vec3> {
        let n = self.history.len();
        if c.heading_frames == 0 || n <= c.heading_frames {
            return None;
        }
        let walked = self.history[n - 1][0] - self.history[n - 1 - c.heading_frames][0];
        let walked = Vec3::new(walked.x, 0.0, walked.z);
        (walked.length() >= c.walk_speed * c.heading_frames as f32 / MODEL_RATE_HZ)
            .then(|| walked.normalize())
    }

    /// The foot the arms' swing names in this frame alone.
    fn swing_cue(&self, c: &GaitConfig) -> Option<usize> {
        let n = self.history.len();
        if c.swing_frames == 0 || n <= c.swing_frames {
            return None;
        }
        let forward = self.walking(c)?;
        let [_, left, right] = self.history[n - 1];
        let [_, left0, right0] = self.history[n - 1 - c.swing_frames];
        // How fast the right hand moves forward against the left one, along the walk.
        let swing = ((right - left) - (right0 - left0)).dot(forward) * MODEL_RATE_HZ
            / c.swing_frames as f32;
        if swing < -c.swing_speed {
            Some(0)
        } else if swing > c.swing_speed {
            Some(1)
        } else {
            None
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::features::RigidPose;
    use glam::Quat;

    /// Frame `t` of a walk along −Z at `speed` m/s with the arms swinging ±`swing` m at
    /// 1 Hz: the left hand furthest ahead at 0.25 s, furthest back at 0.75 s.
    pub(crate) fn walking(t: usize, speed: f32, swing: f32) -> ThreePoint {
        let s = t as f32 / MODEL_RATE_HZ;
        let z = -speed * s;
        let arm = swing * (2.0 * std::f32::consts::PI * s).sin();
        let pose =
            |x: f32, y: f32, dz: f32| RigidPose::new(Vec3::new(x, y, z + dz), Quat::IDENTITY);
        ThreePoint {
            head: pose(0.0, 1.6, 0.0),
            left: pose(-0.3, 0.9, -arm),
            right: pose(0.3, 0.9, arm),
        }
    }

    #[test]
    fn the_arms_name_the_standing_foot_of_a_walk() {
        let mut gait = GaitPhase::default();
        let cues: Vec<Option<usize>> = (0..120)
            .map(|t| gait.update(&walking(t, 1.2, 0.25), &GaitConfig::default()))
            .collect();
        // No cue until the window is full.
        assert!(cues[..10].iter().all(Option::is_none));
        // The left hand moves forward against the right from 0.75 s to 1.25 s (frames 45–75,
        // seen three frames late, the swing being measured over six): the left foot stands.
        for t in [55, 65, 72, 115] {
            assert_eq!(cues[t], Some(0), "frame {t}");
        }
        for t in [25, 35, 85, 100] {
            assert_eq!(cues[t], Some(1), "frame {t}");
        }
    }

    #[test]
    fn no_cue_when_standing_or_when_the_arms_hang_still() {
        let mut gait = GaitPhase::default();
        for t in 0..60 {
            let mut tp = walking(t, 1.2, 0.25);
            tp.head.position.z = 0.0; // the arms swing, the user does not walk
            assert_eq!(gait.update(&tp, &GaitConfig::default()), None, "frame {t}");
        }
        let mut gait = GaitPhase::default();
        for t in 0..60 {
            let tp = walking(t, 1.2, 0.0);
            assert_eq!(gait.update(&tp, &GaitConfig::default()), None, "frame {t}");
        }
    }
}
