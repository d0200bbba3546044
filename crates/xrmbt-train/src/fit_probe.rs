//! What a synthesis run measures as it trains: its exported network, run as the runtime runs
//! it (`xrmbt_nn::Synthesis`, the same initial noise for every window), on fixed training and
//! validation windows. The last frame of each window is posed on the window's own body and
//! hung from the observed head, then compared with the ground truth — the learning curve that
//! shows under- or over-fitting in centimetres instead of in loss.

use crate::windows::{Batch, Split};
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::glam::{Quat, Vec3};
use xrmbt_core::metrics::{evaluate_sequence, SequenceMetrics};
use xrmbt_core::rotation::quat_from_6d;
use xrmbt_core::skeleton::NUM_JOINTS;
use xrmbt_core::{Rng, MODEL_RATE_HZ};
use xrmbt_nn::config::MOTION_DIM;
use xrmbt_nn::synthesis::Synthesis;

/// Fixed windows of both splits, drawn once per run.
pub struct FitProbe {
    train: Batch,
    val: Batch,
}

impl FitProbe {
    /// `train_starts` and `val_starts` are the windows to measure (at most a few hundred each:
    /// every measurement runs the network once per window).
    pub fn new(
        train: &Split,
        train_starts: &[usize],
        val: &Split,
        val_starts: &[usize],
        window: usize,
    ) -> Self {
        Self {
            train: train.batch(train_starts, window),
            val: val.batch(val_starts, window),
        }
    }

    /// Errors on the training and on the validation windows.
    pub fn measure(&self, net: &Synthesis) -> (SequenceMetrics, SequenceMetrics) {
        (
            last_frame_errors(net, &self.train),
            last_frame_errors(net, &self.val),
        )
    }
}

/// The network's last frame of every window of `batch` against the ground truth, in the
/// eval's metrics (`jitter` and the foot figures mean nothing here: the frames are not
/// consecutive).
pub fn last_frame_errors(net: &Synthesis, batch: &Batch) -> SequenceMetrics {
    let w = batch.window;
    assert_eq!(w, net.config.window, "the probe's windows fit the network");
    let mut scratch = net.scratch();
    let mut rng = Rng::new(7);
    let noise: Vec<f32> = (0..w * MOTION_DIM).map(|_| rng.normal()).collect();
    let mut out = vec![0.0; w * MOTION_DIM];
    let n = batch.size;
    let (mut pred_pos, mut gt_pos) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut pred_local, mut gt_local) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let rotations =
        |m: &[f32]| -> [Quat; NUM_JOINTS] { std::array::from_fn(|j| quat_from_6d(&m[6 * j..])) };
    for b in 0..n {
        let sparse = &batch.sparse[b * w * FEATURE_DIM..(b + 1) * w * FEATURE_DIM];
        net.sample_from(sparse, &noise, &mut scratch, &mut out);
        let local = rotations(&out[(w - 1) * MOTION_DIM..]);
        let body = batch.skeleton(b);
        let pose = body.forward(Vec3::ZERO, &local);
        let row = b * w + w - 1;
        let shift = Vec3::from_slice(&batch.head[row * 3..]) - pose.positions[15];
        pred_pos.push(pose.positions.map(|p| p + shift));
        gt_pos.push(std::array::from_fn(|j| {
            Vec3::from_slice(&batch.positions[(row * NUM_JOINTS + j) * 3..])
        }));
        pred_local.push(local);
        gt_local.push(rotations(&batch.motion[row * MOTION_DIM..]));
    }
    evaluate_sequence(&pred_pos, &gt_pos, &pred_local, &gt_local, MODEL_RATE_HZ).unwrap_or_default()
}
