//! Native benchmark of the tracker with the bundled model: median milliseconds per stage and
//! per whole frame over a synthetic 60 Hz session with a 160 × 160 depth frame every frame (a
//! user looking down at a floor patch 10 cm up, which the body filter keeps), once for each
//! mirror twin (`off`, `depth`: the default, `all`). One thread.
//! `cargo bench -p xrmbt-web [-- FRAMES]`.

use std::path::PathBuf;
use std::time::Instant;
use xrmbt_core::glam::{Mat4, Quat, Vec3};
use xrmbt_core::points::gl_projection;
use xrmbt_nn::model::load_networks_dir;
use xrmbt_nn::pipeline::MirrorTwin;
use xrmbt_web::tracker::{out, DepthData, DepthImage, DepthInput, PoseInput, TrackInput, Tracker};

fn main() {
    let frames: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1000);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    for (name, twin) in MirrorTwin::NAMES {
        let mut tracker = Tracker::new(
            load_networks_dir(&dir, true).unwrap(),
            1,
            xrmbt_web::clock_ms,
        );
        tracker.set_mirror_twin(twin);
        session(&mut tracker, frames, name);
    }
}

/// `frames` measured frames (after 100 to warm up) of the synthetic session; prints the medians.
fn session(tracker: &mut Tracker, frames: usize, twin: &str) {
    let (w, h) = (160usize, 160usize);
    let depth: Vec<f32> = (0..w * h).map(|i| 1.5 + 0.01 * ((i % 7) as f32)).collect();
    let quarter = std::f32::consts::FRAC_PI_2;
    let projection = gl_projection(quarter, quarter, 0.1, 100.0).to_cols_array();
    let transform = Mat4::from_rotation_translation(
        Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        Vec3::new(0.0, 1.6, 0.0),
    )
    .to_cols_array();
    let pose = |p: [f32; 3]| PoseInput {
        position: p,
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let (mut whole, mut stages) = (Vec::new(), vec![Vec::new(); out::STAGE_NAMES.len()]);
    for t in 0..frames + 100 {
        let s = (t as f32 * 0.05).sin() * 0.2;
        let input = TrackInput {
            time: t as f64 / 60.0,
            head: pose([0.0, 1.65, 0.0]),
            left: Some(pose([-0.25, 1.1 + s, -0.25])),
            right: Some(pose([0.25, 1.1 - s, -0.25])),
            depth: DepthInput::Image(DepthImage {
                data: DepthData::Float32(&depth),
                width: w,
                height: h,
                raw_value_to_meters: 1.0,
                norm_depth_buffer_from_norm_view: Mat4::IDENTITY.to_cols_array(),
                projection_matrix: projection,
                transform,
            }),
        };
        let start = Instant::now();
        let o = tracker.track(&input).unwrap();
        if t >= 100 {
            whole.push(start.elapsed().as_secs_f64() * 1e3);
            for (k, s) in stages.iter_mut().enumerate() {
                s.push(o[out::STAGE_MS + k] as f64);
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let macs = tracker.macs_per_frame();
    println!(
        "tracker, native, one thread, {frames} frames with depth, mirror twin {twin} (median ms):"
    );
    for (name, s) in out::STAGE_NAMES.iter().zip(stages.iter_mut()) {
        if *name != "gpu" {
            println!("  {name:<15} {:>8.3}", median(s));
        }
    }
    println!("  {:<15} {:>8.3}", "whole frame", median(&mut whole));
    println!(
        "MFLOP per frame: synthesis {:.1}, spc {:.1}, mpe {:.1}",
        2.0 * macs[0] as f64 / 1e6,
        2.0 * macs[1] as f64 / 1e6,
        2.0 * macs[2] as f64 / 1e6
    );
}
