//! Hostile input by volume, deterministically (a fixed seed): 6,000 generated frames with
//! NaN / ±∞ / 1e30 in every numeric field, non-unit and zero quaternions, times repeating,
//! going back, jumping by 1e12 s, controllers dropping in and out, point lists of every length
//! (up to 2,000,000 points), depth images from 0 × 0 to 4096 × 4096 with wrong lengths, odd
//! scales and singular matrices. No input may panic; a rejected one is an error naming its
//! field; after every one the tracker returns a finite body for the next valid frame.

use std::path::PathBuf;
use xrmbt_core::glam::{Mat4, Quat, Vec3};
use xrmbt_core::points::gl_projection;
use xrmbt_core::Rng;
use xrmbt_nn::model::load_networks_dir;
use xrmbt_web::tracker::{out, DepthData, DepthImage, DepthInput, PoseInput, TrackInput, Tracker};

const CASES: usize = 6_000;

/// A number that is sometimes hostile.
fn number(rng: &mut Rng, good: f32) -> f32 {
    match rng.below(12) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::NEG_INFINITY,
        3 => 1e30,
        4 => -1e30,
        5 => 0.0,
        6 => f32::MIN_POSITIVE / 2.0, // subnormal
        7 => good * 1e4,
        _ => good,
    }
}

fn pose(rng: &mut Rng, position: [f32; 3], hostile: bool) -> PoseInput {
    let mut p = PoseInput {
        position,
        orientation: Quat::from_rotation_y(rng.normal()).to_array(),
    };
    if hostile {
        match rng.below(4) {
            0 => p.position = position.map(|v| number(rng, v)),
            1 => p.orientation = p.orientation.map(|v| number(rng, v)),
            2 => p.orientation = [0.0; 4],
            _ => p.orientation = p.orientation.map(|v| v * (0.1 + 3.0 * rng.uniform())),
        }
    }
    p
}

fn matrix(rng: &mut Rng, good: [f32; 16]) -> [f32; 16] {
    match rng.below(6) {
        0 => [0.0; 16],
        1 => good.map(|v| number(rng, v)),
        2 => [f32::NAN; 16],
        _ => good,
    }
}

/// A frame time relative to the previous valid one.
fn time(rng: &mut Rng, previous: f64) -> f64 {
    match rng.below(10) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => previous,        // repeated
        3 => previous - 0.01, // slightly back: rejected
        4 => previous - 10.0, // far back: a new session
        5 => previous + 1e12, // far ahead: a new session
        6 => previous + 3.0,  // a pause: a new session
        7 => -1e300,          // far back
        _ => previous + 1.0 / 90.0,
    }
}

#[test]
fn thousands_of_hostile_frames_never_panic_and_never_end_the_session() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    let mut tracker = Tracker::new(load_networks_dir(&dir, true).unwrap(), 1, || 0.0);
    let mut rng = Rng::new(0x5EED_F022);
    let quarter = std::f32::consts::FRAC_PI_2;
    let projection = gl_projection(quarter, quarter, 0.1, 100.0).to_cols_array();
    let transform =
        Mat4::from_rotation_translation(Quat::from_rotation_x(-quarter), Vec3::new(0.0, 1.6, 0.0))
            .to_cols_array();
    let identity = Mat4::IDENTITY.to_cols_array();
    let mut floats = vec![1.5f32; 4096 * 4096];
    let shorts = vec![1500u16; 4096 * 4096];
    let mut t = 0.0f64;
    let (mut rejected, mut restarts, mut depth_tracked) = (0usize, 0usize, 0usize);
    for case in 0..CASES {
        // A hostile frame: which part is bad varies, sometimes several are.
        let head_bad = rng.below(6) == 0;
        let head = pose(&mut rng, [0.0, 1.65, 0.0], head_bad);
        let (left_bad, right_bad) = (rng.below(6) == 0, rng.below(6) == 0);
        let left = (rng.below(5) != 0).then(|| pose(&mut rng, [-0.3, 1.1, -0.3], left_bad));
        let right = (rng.below(5) != 0).then(|| pose(&mut rng, [0.3, 1.1, -0.3], right_bad));
        let hostile_time = if rng.below(4) == 0 {
            time(&mut rng, t)
        } else {
            t + 1.0 / 90.0
        };
        let n_points = match rng.below(60) {
            0 => 2_000_000,
            1..=8 => rng.below(7),
            _ => rng.below(3000),
        };
        let (width, height) = match rng.below(10) {
            0 => (0, 0),
            1 => (4096, 4096),
            2 => (1, rng.below(5000)),
            _ => (1 + rng.below(320), 1 + rng.below(240)),
        };
        // The buffer length: mostly right, sometimes one short or long, or empty.
        let pixels = width * height;
        let len = match rng.below(6) {
            0 => pixels.saturating_sub(1),
            1 => (pixels + 1).min(floats.len()),
            2 => 0,
            _ => pixels,
        };
        for v in floats[..len.min(4096)].iter_mut() {
            *v = number(&mut rng, 1.5);
        }
        let mut points: Vec<f32> = (0..(3 * n_points).min(30_000))
            .map(|_| {
                let v = rng.normal();
                number(&mut rng, v)
            })
            .collect();
        points.resize(3 * n_points, 1.0);
        if rng.below(4) == 0 {
            points.push(0.5); // not a whole number of points
        }
        let data = if rng.below(2) == 0 {
            DepthData::Float32(&floats[..len])
        } else {
            DepthData::Uint16(&shorts[..len])
        };
        let depth = match rng.below(4) {
            0 => DepthInput::None,
            1 => DepthInput::Points(&points),
            _ => DepthInput::Image(DepthImage {
                data,
                width,
                height,
                raw_value_to_meters: number(&mut rng, 0.001),
                norm_depth_buffer_from_norm_view: matrix(&mut rng, identity),
                projection_matrix: matrix(&mut rng, projection),
                transform: matrix(&mut rng, transform),
            }),
        };
        let input = TrackInput {
            time: hostile_time,
            head,
            left,
            right,
            depth,
        };
        match tracker.track(&input) {
            Ok(o) => {
                assert!(
                    o[..out::POINTS].iter().all(|v| v.is_finite()),
                    "case {case}: an accepted frame gave a non-finite body"
                );
                restarts += (o[out::SESSION_START] > 0.0) as usize;
                depth_tracked += (o[out::DEPTH_SAMPLES] > 0.0) as usize;
                t = hostile_time;
            }
            Err(e) => {
                rejected += 1;
                let named = ["time", "head", "left", "right", "depth"]
                    .iter()
                    .any(|field| e.0.contains(field));
                assert!(named, "case {case}: the error names no field: {e}");
            }
        }
        // The next valid frame always tracks.
        t += 1.0 / 90.0;
        let valid = TrackInput {
            time: t,
            head: pose(&mut rng, [0.0, 1.65, 0.0], false),
            left: Some(pose(&mut rng, [-0.3, 1.1, -0.3], false)),
            right: Some(pose(&mut rng, [0.3, 1.1, -0.3], false)),
            depth: DepthInput::None,
        };
        let o = tracker
            .track(&valid)
            .unwrap_or_else(|e| panic!("case {case}: a valid frame after it was rejected: {e}"));
        assert!(
            o[..out::POINTS].iter().all(|v| v.is_finite()),
            "case {case}: non-finite body after it"
        );
    }
    eprintln!(
        "{CASES} hostile frames: {rejected} rejected, {restarts} started a new session, \
         {depth_tracked} tracked with depth"
    );
    assert!(
        rejected > CASES / 10 && rejected < CASES,
        "{rejected} rejected"
    );
}
