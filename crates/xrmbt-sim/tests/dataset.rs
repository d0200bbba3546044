//! A real clip on a real body through the simulator into a dataset file and back, with
//! checks on what the headset would see. Skips without the mocap folder or the Anny wheel.

use xrmbt_core::glam::Vec3;
use xrmbt_core::points::NUM_POINTS;
use xrmbt_core::skeleton::{LOWER_BODY, NUM_JOINTS, PARENTS};
use xrmbt_core::Rng;
use xrmbt_sim::anny::find_wheel;
use xrmbt_sim::body::{BodyModel, BodyShape};
use xrmbt_sim::dataset::{field_offset, read_split, simulate_sequence, write_split, FRAME_FLOATS};
use xrmbt_sim::devices::{DeviceConfig, DevicePoses};
use xrmbt_sim::motion::load_clip;
use xrmbt_sim::sensor::{DepthMode, DepthSensor, SensorConfig, BACKGROUND};

mod common;

fn offset_of(name: &str) -> usize {
    field_offset(name).expect("a dataset field")
}

/// Distance from a point to the bone segments touching joint j.
fn distance_to_part(p: Vec3, joints: &[Vec3], j: usize) -> f32 {
    let seg = |a: Vec3, b: Vec3| {
        let t = ((p - a).dot(b - a) / (b - a).length_squared().max(1e-9)).clamp(0.0, 1.0);
        (a + (b - a) * t - p).length()
    };
    let mut best = (p - joints[j]).length();
    for c in 0..NUM_JOINTS {
        if PARENTS[c] == Some(j) {
            best = best.min(seg(joints[j], joints[c]));
        }
    }
    if let Some(parent) = PARENTS[j] {
        best = best.min(seg(joints[parent], joints[j]));
    }
    best
}

#[test]
fn climbing_clip_through_the_headset_into_a_dataset_and_back() {
    let Some(dir) = common::mocap_dir() else {
        return;
    };
    let Some(wheel) = find_wheel() else {
        eprintln!("SKIPPED: no Anny wheel (run scripts/fetch-anny.sh)");
        return;
    };
    let mut model = BodyModel::load(&wheel).unwrap();
    let clip = load_clip(&dir.join("cmu_asfamc/01/01_02.amc")).unwrap();
    // 8 s of climbing where the subject looks at hands and feet.
    let mut short = clip.clone();
    short.root = clip.root[240..720].to_vec();
    short.local = clip.local[240..720].to_vec();
    let mut rng = Rng::new(5);
    let shape = BodyShape::random_adult(&mut rng);
    let (seq, data) = simulate_sequence(
        &short,
        &mut model,
        &shape,
        &SensorConfig::default(),
        &DeviceConfig::default(),
        &mut rng,
    )
    .unwrap();
    assert_eq!(data.len(), seq.frames * FRAME_FLOATS);
    let path = std::env::temp_dir().join(format!("xrmbt-test-{}.bin", std::process::id()));
    write_split(&path, vec![(seq, data)]).unwrap();
    let (header, values) = read_split(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(header.sequences.len(), 1);
    assert!(values.iter().all(|v| v.is_finite()));

    let (mut frames_with_depth, mut lower, mut labelled, mut near_part, mut background) =
        (0, 0, 0, 0, 0);
    for f in values.chunks_exact(FRAME_FLOATS) {
        let n = f[offset_of("num_points")] as usize;
        assert!(n == 0 || n == NUM_POINTS);
        let joints: Vec<Vec3> = (0..NUM_JOINTS)
            .map(|j| Vec3::from_slice(&f[offset_of("joint_positions") + 3 * j..]))
            .collect();
        let head = Vec3::from_slice(&f[offset_of("three_point_world")..]);
        assert!(
            (head - joints[15]).length() < 0.03,
            "3-point head follows the head joint"
        );
        if n == 0 {
            continue;
        }
        frames_with_depth += 1;
        for k in 0..n {
            let p = Vec3::from_slice(&f[offset_of("points") + 3 * k..]);
            let l = f[offset_of("labels") + k] as u8;
            assert!(l <= BACKGROUND);
            assert!(p.y > 0.0 && (Vec3::new(p.x - head.x, 0.0, p.z - head.z)).length() < 0.85);
            if l == BACKGROUND {
                background += 1;
                continue;
            }
            labelled += 1;
            lower += usize::from(LOWER_BODY.contains(&(l as usize)));
            // A body point sits on (within a limb's radius + noise of) the part it is labelled with.
            near_part += usize::from(distance_to_part(p, &joints, l as usize) < 0.2);
        }
    }
    assert!(
        frames_with_depth > 100,
        "depth in {frames_with_depth} frames"
    );
    assert!(lower > labelled / 10, "legs seen: {lower} of {labelled}");
    assert!(
        near_part as f32 > 0.9 * labelled as f32,
        "{near_part} of {labelled} points near their part"
    );
    assert!(
        (background as f32) < 0.2 * (labelled + background) as f32,
        "{background} background points"
    );
}

#[test]
fn surface_sampling_covers_the_whole_body() {
    let Some(wheel) = find_wheel() else {
        eprintln!("SKIPPED: no Anny wheel (run scripts/fetch-anny.sh)");
        return;
    };
    let mut model = BodyModel::load(&wheel).unwrap();
    let body = model.body(&BodyShape::AVERAGE).unwrap().decimated(0.02);
    let parts = body.vertex_joint();
    let sensor = SensorConfig {
        mode: DepthMode::Surface { count: 3000 },
        ..Default::default()
    };
    let room = xrmbt_sim::sensor::Room::new(Vec3::ZERO, 2.5, 2.6);
    let devices = DeviceConfig::default().devices(&body.bind, None);
    let mut rng = Rng::new(9);
    let f =
        DepthSensor::new(sensor).simulate(&body, &body.vertices, &parts, &room, &devices, &mut rng);
    assert_eq!(f.points.len(), NUM_POINTS);
    let mut seen = [false; NUM_JOINTS];
    for &l in &f.all_labels {
        if (l as usize) < NUM_JOINTS {
            seen[l as usize] = true;
        }
    }
    assert!(
        seen.iter().filter(|s| **s).count() >= 20,
        "parts sampled: {seen:?}"
    );
}

#[test]
fn the_quest3_sensor_lags_repeats_frames_and_cuts_out_the_hands() {
    let Some(wheel) = find_wheel() else {
        eprintln!("SKIPPED: no Anny wheel (run scripts/fetch-anny.sh)");
        return;
    };
    let mut model = BodyModel::load(&wheel).unwrap();
    let body = model.body(&BodyShape::AVERAGE).unwrap().decimated(0.02);
    let parts = body.vertex_joint();
    let room = xrmbt_sim::sensor::Room::new(Vec3::ZERO, 2.5, 2.6);
    let config = SensorConfig::profile("quest3", Some(0.1)).unwrap();
    let stereo = config.stereo.unwrap();
    let mut sensor = DepthSensor::new(config);
    let mut rng = Rng::new(4);
    let mut rest = DeviceConfig::default().devices(&body.bind, None);
    // The head looks down at the body; the headset moves 1 cm a frame to the side.
    rest.headset.rotation = xrmbt_core::glam::Quat::from_rotation_x(-1.0);
    let devices = |rest: DevicePoses, t: usize| {
        let mut d = rest;
        d.headset.position.x += 0.01 * t as f32;
        d
    };
    // The controllers held where the sensor sees the body (two of its points).
    let mut uncut = DepthSensor::new(SensorConfig::quest3());
    let seen = uncut.simulate(&body, &body.vertices, &parts, &room, &rest, &mut rng);
    let on_body: Vec<Vec3> = seen
        .all_points
        .iter()
        .zip(&seen.all_labels)
        .filter(|(_, l)| **l != BACKGROUND)
        .map(|(p, _)| *p)
        .collect();
    rest.left.position = on_body[on_body.len() / 3];
    rest.right.position = on_body[2 * on_body.len() / 3];
    let devices = |t: usize| devices(rest, t);
    let frames: Vec<_> = (0..8)
        .map(|t| sensor.simulate(&body, &body.vertices, &parts, &room, &devices(t), &mut rng))
        .collect();
    for t in 0..8 {
        let f = &frames[t];
        assert!(!f.points.is_empty(), "frame {t} sees the body");
        if t % stereo.frame_interval != 0 {
            assert_eq!(f.points, frames[t - 1].points, "frame {t} repeats the last");
        }
        // The depth frame shows the headset as it was `latency_frames` earlier.
        let shown = (t - t % stereo.frame_interval).saturating_sub(stereo.latency_frames);
        assert_eq!(f.age, t - shown, "frame {t}: how old the scene it shows is");
        let at = f.sensor.unwrap().position.x;
        let expected = devices(shown).headset.position.x;
        assert!(
            (at - expected).abs() < 0.008,
            "frame {t}: sensor x {at}, expected {expected}"
        );
    }
    // No depth within the cut-out of either controller (the few outliers aside); without the
    // cut-out the body there is seen.
    let near_hands = |f: &xrmbt_sim::sensor::SensorFrame| {
        f.all_points
            .iter()
            .filter(|p| {
                [rest.left, rest.right]
                    .iter()
                    .any(|c| c.position.distance(**p) < 0.09)
            })
            .count()
    };
    let n = frames[0].all_points.len();
    assert!(
        near_hands(&frames[0]) * 100 < n,
        "{} of {n} points at the hands",
        near_hands(&frames[0])
    );
    uncut.reset();
    let f = uncut.simulate(&body, &body.vertices, &parts, &room, &devices(0), &mut rng);
    assert!(
        near_hands(&f) > 20,
        "{} points at the hands without the cut-out",
        near_hands(&f)
    );
}
