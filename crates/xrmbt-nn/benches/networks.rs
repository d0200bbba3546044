//! Criterion benchmarks of the three networks with the bundled model, one thread, CPU
//! backend: one model frame of each (synthesis: the DDIM steps over the whole window; SPC:
//! encoder, decoder and feature on P points; MPE: the streaming newest-frame path).
//! `cargo bench -p xrmbt-nn --bench networks`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::PathBuf;
use xrmbt_core::features::FEATURE_DIM;
use xrmbt_core::Rng;
use xrmbt_nn::config::{MOTION_DIM, NUM_CLASSES};
use xrmbt_nn::model::load_networks_dir;

fn networks(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    let nets = load_networks_dir(&dir, true).expect("the bundled model");
    let mut rng = Rng::new(1);
    let mut normal = |n: usize| -> Vec<f32> { (0..n).map(|_| 0.3 * rng.normal()).collect() };

    let synthesis = &nets.synthesis;
    let w = synthesis.config.window;
    let (sparse, noise) = (normal(w * FEATURE_DIM), normal(w * MOTION_DIM));
    let mut scratch = synthesis.scratch();
    let mut motion = vec![0.0; w * MOTION_DIM];
    c.bench_function("synthesis (one model frame)", |b| {
        b.iter(|| synthesis.sample_from(black_box(&sparse), &noise, &mut scratch, &mut motion))
    });

    let spc = nets.spc.as_ref().expect("the bundled model has SPC");
    let p = spc.config.points;
    let (points, three_point) = (normal(p * 3), normal(FEATURE_DIM));
    let mut s = spc.scratch();
    let mut global = vec![0.0; spc.config.global_dim()];
    let mut logits = vec![0.0; p * NUM_CLASSES];
    let mut feature = vec![0.0; spc.config.feature];
    c.bench_function("spc (one model frame)", |b| {
        b.iter(|| {
            global.copy_from_slice(spc.encode(black_box(&points), &mut s));
            spc.decode(&global, &three_point, &mut s, &mut logits);
            spc.feature(&global, &mut feature);
        })
    });

    let mpe = nets.mpe.as_ref().expect("the bundled model has MPE");
    let input = normal(w * mpe.config.input_dim());
    let y = normal(w * MOTION_DIM);
    let mut s = mpe.scratch();
    let mut z = vec![0.0; MOTION_DIM];
    c.bench_function("mpe (one model frame)", |b| {
        b.iter(|| mpe.forward_last(black_box(&input), &y, &mut s, &mut z))
    });
}

criterion_group!(benches, networks);
criterion_main!(benches);
