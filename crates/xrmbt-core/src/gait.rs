//! Which foot stands while the user walks, from the arms: people swing each arm with the
//! opposite leg, so while the left foot stands (the right leg swinging forward) the left hand
//! moves forward against the right one, and the other way round. The networks step at their
//! own moments, out of phase with the user about half the time; the arms' swing names the
//! standing foot in 98 % of the validation walks' frames where one foot stands (76–98 % on
//! the training walks; docs/RESULTS.md, "Feet in step"). Users who hold their arms still give
//! no cue, and the foot lock then keeps its own rules.
//!
//! How far the arms' swing runs ahead of the feet is the person's: 0–2 frames for most, 6–10
//! for some (docs/RESULTS.md, "Sixteenth round"). The head's sideways sway toward the standing
//! foot trails it by a lag that is nearly everyone's (10–16 frames), so how far the arms lead
//! the sway, measured over the last seconds, says how far they lead the feet
//! ([`CueLeadConfig`]), and the arms' cue is delayed by that much.

use crate::features::ThreePoint;
use crate::MODEL_RATE_HZ;
use glam::Vec3;
use std::collections::VecDeque;

/// When the arms count as a cue (model frames, m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitConfig {
    /// The walking direction is the head's horizontal motion over this many frames…
    pub heading_frames: usize,
    /// …and the user walks when the head moves faster than this along it…
    pub walk_speed: f32,
    /// …with both wrists at least this far below the head (a ladder climber's, a dancer's or
    /// a jumper's arms swing in turn too, up there; 0.2 chosen on validation, docs/RESULTS.md,
    /// twenty-sixth round: 0.3 stopped the cue on a walk with high-swinging arms)…
    pub hands_below_head: f32,
    /// …and the head rising or falling slower than this over the same frames (a jump; ∞, the
    /// default: any; 0.4 lost the walks' skating, docs/RESULTS.md, twenty-sixth round).
    pub max_rise_speed: f32,
    /// The hands' relative forward speed is measured over this many frames…
    pub swing_frames: usize,
    /// …and names a standing foot when it is faster than this; slower (around the swing's
    /// turning points), the last named foot stands for up to `hold_frames` more.
    pub swing_speed: f32,
    pub hold_frames: usize,
    pub lead: CueLeadConfig,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            heading_frames: 10,
            walk_speed: 0.3,
            hands_below_head: 0.2,
            max_rise_speed: f32::INFINITY,
            swing_frames: 6,
            swing_speed: 0.1,
            hold_frames: 10,
            lead: CueLeadConfig::default(),
        }
    }
}

impl GaitConfig {
    /// The speeds and the sway's dead zone multiplied by `size` (see
    /// [`crate::feet::FootLockConfig::scaled`]).
    pub fn scaled(self, size: f32) -> Self {
        Self {
            walk_speed: self.walk_speed * size,
            hands_below_head: self.hands_below_head * size,
            max_rise_speed: self.max_rise_speed * size,
            swing_speed: self.swing_speed * size,
            lead: CueLeadConfig {
                sway_dead_zone: self.lead.sway_dead_zone * size,
                ..self.lead
            },
            ..self
        }
    }
}

/// How the arms' lead over the feet is measured: against the head's sway, whose lag behind the
/// standing foot is taken as known (model frames unless said).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CueLeadConfig {
    /// The frames over which the arms' cue is compared with the sway's (0: never delayed).
    pub window: usize,
    /// The sway is the head's sideways offset from its own moving average of this time
    /// constant (s)…
    pub sway_time_s: f32,
    /// …when larger than this (m); it names the foot on the side the head is on.
    pub sway_dead_zone: f32,
    /// How many frames the sway trails the standing foot (13: the middle of the 10–16 of the
    /// training and validation walks).
    pub sway_lag: usize,
    /// The longest lag of the sway behind the arms searched (25: a lead of up to 12 frames,
    /// the most the training walks show; at 36 one of them matched at 23, spuriously).
    pub max_lag: usize,
    /// The best lag counts only over this many frames where both name a foot…
    pub min_frames: usize,
    /// …and where they agree on this share of them (else the cue is not delayed).
    pub min_agreement: f32,
}

impl Default for CueLeadConfig {
    fn default() -> Self {
        Self {
            window: 240,
            sway_time_s: 0.4,
            sway_dead_zone: 0.003,
            sway_lag: 13,
            max_lag: 25,
            min_frames: 60,
            min_agreement: 0.9,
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
    /// The head's moving average (the sway's centre).
    sway_centre: Option<Vec3>,
    /// Each recent frame's foot as the arms' swing and as the head's sway name it, newest last.
    cues: VecDeque<[Option<usize>; 2]>,
    /// How many frames the arms' cue is delayed by…
    delay: usize,
    /// …as measured this many frames ago.
    since_measured: usize,
}

impl GaitPhase {
    /// Forget the session (keeping the buffers: a warm tracker allocates nothing).
    pub fn reset(&mut self) {
        self.history.clear();
        self.last = None;
        self.sway_centre = None;
        self.cues.clear();
        self.delay = 0;
        self.since_measured = 0;
    }

    /// How many frames the arms' cue is currently delayed by (0 until their lead is measured).
    pub fn cue_delay(&self) -> usize {
        self.delay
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
        let swing = self.swing_cue(c);
        let sway = self.sway_cue(tp.head.position, c);
        let cue = self.delayed(swing, sway, &c.lead);
        self.last = match (cue, self.last) {
            (Some(foot), _) => Some((foot, 0)),
            (None, Some((foot, ago)))
                if ago < c.hold_frames && self.walking_direction(c).is_some() =>
            {
                Some((foot, ago + 1))
            }
            _ => None,
        };
        self.last.map(|(foot, _)| foot)
    }

    /// The walking direction (horizontal, unit) when the head moves fast enough along it, not
    /// much up or down, and the hands are low.
    pub fn walking_direction(&self, c: &GaitConfig) -> Option<Vec3> {
        let n = self.history.len();
        if c.heading_frames == 0 || n <= c.heading_frames {
            return None;
        }
        let [head, left, right] = self.history[n - 1];
        let moved = head - self.history[n - 1 - c.heading_frames][0];
        let seconds = c.heading_frames as f32 / MODEL_RATE_HZ;
        let walked = Vec3::new(moved.x, 0.0, moved.z);
        let hands_low = head.y - left.y.max(right.y) >= c.hands_below_head;
        (walked.length() >= c.walk_speed * seconds
            && moved.y.abs() < c.max_rise_speed * seconds
            && hands_low)
            .then(|| walked.normalize())
    }

    /// The foot the head's sideways sway names in this frame: the side it is on, against its
    /// moving average, across the walk.
    fn sway_cue(&mut self, head: Vec3, c: &GaitConfig) -> Option<usize> {
        if !head.is_finite() {
            return None; // (a bad frame must not poison the moving average for good)
        }
        let alpha = (1.0 / (c.lead.sway_time_s * MODEL_RATE_HZ)).min(1.0);
        let centre = self.sway_centre.map_or(head, |m| m + alpha * (head - m));
        self.sway_centre = Some(centre);
        let forward = self.walking_direction(c)?;
        let left = Vec3::new(forward.z, 0.0, -forward.x); // up × forward
        let side = (head - centre).dot(left);
        if side > c.lead.sway_dead_zone {
            Some(0)
        } else if side < -c.lead.sway_dead_zone {
            Some(1)
        } else {
            None
        }
    }

    /// The arms' cue of `delay` frames ago, the delay re-measured every 10 frames as the lag
    /// at which the sway best repeats the arms, less the sway's own lag.
    fn delayed(
        &mut self,
        swing: Option<usize>,
        sway: Option<usize>,
        c: &CueLeadConfig,
    ) -> Option<usize> {
        if c.window == 0 {
            self.cues.clear();
            self.delay = 0;
            return swing;
        }
        // All of it at once, on the first frame: a warm tracker allocates nothing.
        let keep = c.window + c.max_lag;
        if self.cues.capacity() <= keep {
            self.cues.reserve(keep + 1 - self.cues.len());
        }
        self.cues.push_back([swing, sway]);
        while self.cues.len() > keep {
            self.cues.pop_front();
        }
        self.since_measured += 1;
        if self.since_measured >= 10 {
            self.since_measured = 0;
            self.delay = self.measured_lead(c).unwrap_or(0);
        }
        let n = self.cues.len();
        (self.delay < n)
            .then(|| self.cues[n - 1 - self.delay][0])
            .flatten()
    }

    /// How far the arms lead the feet, when the sway repeats them clearly enough.
    fn measured_lead(&self, c: &CueLeadConfig) -> Option<usize> {
        let n = self.cues.len();
        let mut best: Option<(f32, usize)> = None;
        for lag in 0..=c.max_lag.min(n.saturating_sub(1)) {
            let (mut both, mut agree) = (0usize, 0usize);
            for u in lag.max(n.saturating_sub(c.window))..n {
                if let (Some(sway), Some(arms)) = (self.cues[u][1], self.cues[u - lag][0]) {
                    both += 1;
                    agree += usize::from(sway == arms);
                }
            }
            let share = agree as f32 / both.max(1) as f32;
            if both >= c.min_frames && best.is_none_or(|(s, _)| share > s) {
                best = Some((share, lag));
            }
        }
        let (share, lag) = best?;
        (share >= c.min_agreement).then(|| lag.saturating_sub(c.sway_lag))
    }

    /// The foot the arms' swing names in this frame alone.
    fn swing_cue(&self, c: &GaitConfig) -> Option<usize> {
        let n = self.history.len();
        if c.swing_frames == 0 || n <= c.swing_frames {
            return None;
        }
        let forward = self.walking_direction(c)?;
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
    fn arms_swinging_up_by_the_head_name_no_foot() {
        // The same walk with the wrists swinging at head height (a ladder, jumping jacks, a
        // dance): they name no foot; 0.25 m lower they do.
        let raised = |t: usize, y: f32| {
            let mut tp = walking(t, 1.2, 0.25);
            tp.left.position.y = y;
            tp.right.position.y = y;
            tp
        };
        let cues = |y: f32| {
            let mut gait = GaitPhase::default();
            (0..120)
                .map(|t| gait.update(&raised(t, y), &GaitConfig::default()))
                .collect::<Vec<_>>()
        };
        assert!(cues(1.5).iter().all(Option::is_none));
        assert_eq!(cues(1.25)[65], Some(0));
    }

    /// [`walking`] with the head swaying `sway` m toward the side of the foot the arms name,
    /// `late` frames after they name it.
    fn swaying(t: usize, sway: f32, late: usize) -> ThreePoint {
        let mut tp = walking(t, 1.2, 0.25);
        let s = (t as f32 - late as f32) / MODEL_RATE_HZ;
        // The arms name the left foot while cos(2π s) > 0; walking along −Z, left is −X.
        tp.head.position.x -= sway * (2.0 * std::f32::consts::PI * s).cos();
        tp
    }

    #[test]
    fn arms_that_run_ahead_of_the_sway_are_delayed_by_their_lead() {
        let c = GaitConfig::default();
        let undelayed = GaitConfig {
            lead: CueLeadConfig {
                window: 0,
                ..c.lead
            },
            ..c
        };
        // (late, sway, the delay measured). The sway's centre trails the walk, which puts the
        // sway as measured about 13 frames (`sway_lag`) after `late`: the arms lead by `late`.
        // A lead beyond the 12 frames searched (`max_lag` 25) is not taken (late 20; late 30:
        // half a stride, the sway opposite the arms), nor one without a sway.
        for (late, sway, delays) in [
            (0, 0.03, 0..=1),
            (8, 0.03, 7..=9),
            (12, 0.03, 11..=12),
            (20, 0.03, 0..=0),
            (30, 0.03, 0..=0),
            (8, 0.0, 0..=0),
        ] {
            let (mut gait, mut plain) = (GaitPhase::default(), GaitPhase::default());
            let mut cues = Vec::new();
            for t in 0..360 {
                let tp = swaying(t, sway, late);
                cues.push((gait.update(&tp, &c), plain.update(&tp, &undelayed)));
            }
            let d = gait.cue_delay();
            assert!(delays.contains(&d), "late {late}, sway {sway}: delay {d}");
            // Once measured, the cue is the undelayed one of `d` frames before.
            for t in 300..360 {
                assert_eq!(cues[t].0, cues[t - d].1, "late {late}: frame {t}");
            }
        }
    }

    #[test]
    fn a_bad_head_pose_does_not_stop_the_lead_being_measured() {
        let c = GaitConfig::default();
        let mut gait = GaitPhase::default();
        for t in 0..360 {
            let mut tp = swaying(t, 0.03, 8);
            if t == 100 {
                tp.head.position = Vec3::NAN;
            }
            gait.update(&tp, &c);
        }
        assert!((7..=9).contains(&gait.cue_delay()), "{}", gait.cue_delay());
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
