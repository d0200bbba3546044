//! The WebGPU backend against the CPU backend, natively (lavapipe: Debian's
//! `mesa-vulkan-drivers`; `WGPU_BACKEND=gl` also works): the same pipeline outputs within 1e-3
//! on random networks and on the bundled model, over sessions with and without depth.

use std::path::PathBuf;
use xrmbt_core::features::{RigidPose, ThreePoint};
use xrmbt_core::glam::{Quat, Vec3, Vec4};
use xrmbt_core::points::NUM_POINTS;
use xrmbt_core::Rng;
use xrmbt_nn::gpu::GpuNetworks;
use xrmbt_nn::pipeline::{FrameInput, FrameOutput, MirrorTwin, Pipeline};
use xrmbt_nn::Networks;
use xrmbt_nn::{MpeConfig, SpcConfig, SynthesisConfig};

const TOLERANCE: f32 = 1e-3;

fn random_networks(
    seed: u64,
    depth: bool,
    diffusion: bool,
    reference_head_height: Option<f32>,
    label_centroids: bool,
) -> Networks {
    let mut rng = Rng::new(seed);
    let sc = SynthesisConfig {
        latent: 48,
        blocks: 3,
        window: 12,
        diffusion_steps: 1000,
        sampling_steps: 3,
        diffusion,
        reference_head_height,
    };
    let spc_c = SpcConfig {
        encoder: vec![16, 32, 48],
        decoder: vec![24, 20],
        feature: 8,
        temporal_frames: 4,
        ..Default::default()
    };
    let mpe_c = MpeConfig {
        latent: 32,
        blocks: 2,
        window: 12,
        feature: 8,
        ik_legs: true,
        label_centroids,
    };
    Networks::random(&sc, depth.then_some((&spc_c, &mpe_c)), &mut rng)
}

fn gpu(nets: &Networks) -> GpuNetworks {
    pollster::block_on(GpuNetworks::new(nets)).unwrap_or_else(|e| {
        panic!(
            "{e}. The GPU tests need a WebGPU-capable adapter: without a GPU install Mesa's \
             lavapipe (Debian: mesa-vulkan-drivers libvulkan1)"
        )
    })
}

fn three_point(t: usize) -> ThreePoint {
    let x = t as f32 * 0.02;
    let s = (t as f32 * 0.2).sin() * 0.15;
    ThreePoint {
        head: RigidPose::new(Vec3::new(x, 1.6, -1.0), Quat::from_rotation_y(0.3 + x)),
        left: RigidPose::new(Vec3::new(x - 0.3, 1.1 + s, -1.2), Quat::IDENTITY),
        right: RigidPose::new(Vec3::new(x + 0.3, 1.1 - s, -1.2), Quat::IDENTITY),
    }
}

fn max_difference(a: &FrameOutput, b: &FrameOutput) -> f32 {
    let joints = a
        .joints
        .iter()
        .zip(&b.joints)
        .map(|(p, q)| (*p - *q).abs().max_element());
    // q and −q are the same rotation.
    let rotations = a.local.iter().zip(&b.local).map(|(p, q)| {
        let (p, q) = (Vec4::from(*p), Vec4::from(*q));
        (p - q).abs().max_element().min((p + q).abs().max_element())
    });
    let evidence = a
        .evidence
        .iter()
        .zip(&b.evidence)
        .map(|(p, q)| (p - q).abs());
    joints.chain(rotations).chain(evidence).fold(0.0, f32::max)
}

/// Frames 0..n through both backends (depth on two frames of three, a reset half-way), each
/// pipeline with the mirror twin `twin` (it runs on the CPU; a `DepthNetworks` twin reads the
/// synthesis window back from the GPU); returns the largest difference.
fn compare(make: impl Fn() -> Networks, frames: usize, twin: MirrorTwin) -> f32 {
    let nets = make();
    let mut gpu = gpu(&nets);
    let mut on_gpu = Pipeline::new(nets, Default::default(), 7);
    let mut on_cpu = Pipeline::new(make(), Default::default(), 7);
    on_gpu.set_mirror_twin(twin);
    on_cpu.set_mirror_twin(twin);
    let mut rng = Rng::new(3);
    let mut worst = 0.0f32;
    for t in 0..frames {
        if t == frames / 2 {
            on_gpu.reset();
            on_cpu.reset();
        }
        let points: Vec<Vec3> = (0..NUM_POINTS)
            .map(|_| {
                Vec3::new(
                    0.4 * rng.uniform() - 0.2,
                    1.7 * rng.uniform(),
                    -1.5 - 0.3 * rng.uniform(),
                )
            })
            .collect();
        let tp = three_point(t);
        let input = FrameInput {
            three_point: tp,
            depth: (t % 3 != 0).then_some((points.as_slice(), tp.head.position)),
        };
        let expected = on_cpu.step(&input);
        let got = pollster::block_on(on_gpu.step_gpu(&mut gpu, &input)).unwrap();
        assert!(got.joints.iter().all(|j| j.is_finite()));
        let d = max_difference(&expected, &got);
        assert!(d < TOLERANCE, "frame {t}: GPU differs from CPU by {d}");
        worst = worst.max(d);
    }
    worst
}

#[test]
fn gpu_matches_cpu_on_random_networks() {
    // A size-invariant synthesis reads its own scaled copy of the features while SPC and MPE
    // read them as measured; the last MPE also reads the label centroids.
    for (depth, diffusion, reference, centroids) in [
        (true, true, None, false),
        (false, true, None, false),
        (true, false, None, false),
        (true, false, Some(1.5), false),
        (true, false, Some(1.5), true),
    ] {
        let make = || random_networks(11, depth, diffusion, reference, centroids);
        for twin in [MirrorTwin::Off, MirrorTwin::DepthNetworks] {
            let worst = compare(make, 30, twin);
            println!(
                "depth {depth}, diffusion {diffusion}, reference {reference:?}, label \
                 centroids {centroids}, twin {twin:?}: max difference {worst:e}"
            );
        }
    }
}

#[test]
fn gpu_matches_cpu_on_the_bundled_model() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    for twin in [
        MirrorTwin::Off,
        MirrorTwin::DepthNetworks,
        MirrorTwin::AllNetworks,
    ] {
        let worst = compare(
            || xrmbt_nn::model::load_networks_dir(&dir, true).unwrap(),
            40,
            twin,
        );
        println!("bundled model, twin {twin:?}: max difference {worst:e}");
    }
}
