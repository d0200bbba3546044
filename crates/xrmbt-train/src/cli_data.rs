//! `xrmbt data …` and `xrmbt demo`.

use crate::error::{self, Result};
use crate::recording::{RecordedFrame, RecordedPose, Recording};
use crate::render::{depth_panel, third_person, Image, ViewCamera};
use std::path::Path;
use xrmbt_core::glam::Vec3;
use xrmbt_core::points::BodyFilter;
use xrmbt_core::skeleton::{Pose, Skeleton, LOWER_BODY};
use xrmbt_core::Rng;
use xrmbt_sim::anny::find_wheel;
use xrmbt_sim::body::{Body, BodyModel, BodyShape};
use xrmbt_sim::devices::{DeviceConfig, DevicePoses};
use xrmbt_sim::labels::label_for;
use xrmbt_sim::motion::{find_clips, load_clip};
use xrmbt_sim::sensor::{DepthMode, DepthSensor, Room, SensorConfig, SensorFrame};
use xrmbt_sim::split::{Part, SubjectSplit};

/// Value of `--name VALUE` in `args`.
pub fn flag<'a>(args: &[&'a str], name: &str) -> Option<&'a str> {
    args.windows(2).find(|w| w[0] == name).map(|w| w[1])
}

pub fn inspect(file: &str) -> Result<()> {
    let clip = load_clip(Path::new(file))?;
    let json = serde_json::to_string_pretty(&clip.stats()).map_err(|e| e.to_string())?;
    println!("{json}");
    Ok(())
}

pub fn table(args: &[&str]) -> Result<()> {
    let dir = args.first().ok_or("data table needs a folder")?;
    let clips = find_clips(Path::new(dir))?;
    let mut out = String::from(
        "| clip | format | subject | action | frames | duration s | height m | foot-floor median cm | standing foot speed m/s | max joint speed m/s | bone-length CV max | repaired frames | floor levelled ° | ok |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut failures = 0;
    for path in &clips {
        let s = match load_clip(path) {
            Ok(c) => c.stats(),
            Err(e) => {
                failures += 1;
                out.push_str(&format!("| {} | error: {e} |\n", path.display()));
                continue;
            }
        };
        let walking = s.action == "walking";
        let ok = (1.45..=2.05).contains(&s.height_m)
            && s.bone_length_cv_max < 0.01
            && s.max_joint_speed_mps < 20.0
            && (!walking || (0.0..=6.0).contains(&s.foot_floor_median_cm));
        failures += usize::from(!ok);
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.3} | {:.1} | {:.2} | {:.2} | {:.5} | {} | {:.1} | {} |\n",
            s.name,
            s.format,
            s.subject,
            s.action,
            s.frames,
            s.duration_s,
            s.height_m,
            s.foot_floor_median_cm,
            s.stance_foot_speed_mps,
            s.max_joint_speed_mps,
            s.bone_length_cv_max,
            s.repaired_frames,
            s.floor_tilt_deg,
            if ok { "yes" } else { "**no**" }
        ));
    }
    out.push_str(&format!(
        "\n{} clips, {} outside the acceptance ranges.\n",
        clips.len(),
        failures
    ));
    match flag(args, "--out") {
        Some(p) => error::write(Path::new(p), &out)?,
        None => print!("{out}"),
    }
    eprintln!("{} clips, {failures} failing", clips.len());
    Ok(())
}

/// `--sensor default|quest3` with `--hand-cutout METRES` (quest3 only): the simulated depth,
/// its points kept within `body_radius` of the head column (`--body-radius` overrides it).
pub fn sensor_config(args: &[&str], body_radius: f32) -> Result<SensorConfig> {
    let cutout = flag(args, "--hand-cutout")
        .map(|v| {
            v.parse::<f32>()
                .map_err(|_| format!("--hand-cutout: `{v}` is not a number (metres)"))
        })
        .transpose()?;
    let name = flag(args, "--sensor").unwrap_or("default");
    let mut sensor = SensorConfig::profile(name, cutout).map_err(|e| format!("--sensor: {e}"))?;
    sensor.filter.radius = body_radius_flag(args)?.unwrap_or(body_radius);
    Ok(sensor)
}

/// `--body-radius METRES`: how far from the head column depth points still count as the user's.
pub fn body_radius_flag(args: &[&str]) -> Result<Option<f32>> {
    flag(args, "--body-radius")
        .map(|v| match v.parse::<f32>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
            _ => Err(format!("--body-radius: `{v}` is not a positive number (metres)").into()),
        })
        .transpose()
}

/// Everything needed to simulate a clip on one body.
pub struct Scene {
    pub clip: xrmbt_sim::MotionClip,
    pub body: Body,
    pub parts: Vec<u8>,
    pub room: Room,
    pub devices: DeviceConfig,
    pub sensor: SensorConfig,
}

impl Scene {
    /// The clip on the average adult, or the random adult of `body_seed`; `height` (metres)
    /// resizes that body's build to stand so tall.
    pub fn new(clip_path: &Path, body_seed: Option<u64>, height: Option<f32>) -> Result<Scene> {
        let clip = load_clip(clip_path)?;
        let wheel = find_wheel()
            .ok_or("no Anny wheel: run scripts/fetch-anny.sh (or set XRMBT_ANNY_WHEEL)")?;
        let mut model = BodyModel::load(&wheel)?;
        let shape = match body_seed {
            Some(seed) => BodyShape::random_adult(&mut Rng::new(seed)),
            None => BodyShape::AVERAGE,
        };
        let body = match height {
            Some(h) => model.body_of_height(&shape, h)?,
            None => model.body(&shape)?,
        }
        .decimated(0.015);
        let clip = clip.on_skeleton(&body.skeleton);
        let parts = body.vertex_joint();
        let room = Room::around(&clip);
        Ok(Scene {
            clip,
            body,
            parts,
            room,
            devices: DeviceConfig::default(),
            sensor: SensorConfig::default(),
        })
    }

    /// The scene the data commands take from their flags: `--height M` (the body's build made
    /// so tall), `--speed S` (the clip played S times as fast: a slower or brisker walk by the
    /// same person), `--sensor` and `--hand-cutout`; the random adult of `seed`.
    pub fn from_flags(clip_path: &Path, args: &[&str], seed: u64) -> Result<Scene> {
        let height = flag(args, "--height")
            .map(|h| {
                h.parse::<f32>()
                    .map_err(|_| format!("--height: `{h}` is not a number (metres)"))
            })
            .transpose()?;
        let speed = flag(args, "--speed")
            .map(|s| {
                s.parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or(format!(
                        "--speed: `{s}` is not a positive number (times the clip's speed)"
                    ))
            })
            .transpose()?;
        let mut scene = Scene::new(clip_path, Some(seed), height)?;
        scene.sensor = sensor_config(args, BodyFilter::default().radius)?;
        if let Some(speed) = speed {
            scene.clip = scene.clip.played_at(speed)?;
        }
        Ok(scene)
    }

    /// Play the clip's first `frames` frames through the headset and the sensor (one sensor
    /// over the whole clip, noise from `rng`), handing each frame's pose, devices and sensor
    /// frame to `each`.
    pub fn play(
        &self,
        frames: usize,
        rng: &mut Rng,
        mut each: impl FnMut(usize, &Pose, &DevicePoses, SensorFrame) -> Result<()>,
    ) -> Result<()> {
        let mut sensor = DepthSensor::new(self.sensor);
        let mut skinned = Vec::new();
        for t in 0..frames {
            let pose = self.clip.pose(t);
            self.body.skin(&pose, &mut skinned);
            let d = self.devices.devices(&pose, Some(rng));
            let sensed = sensor.simulate(&self.body, &skinned, &self.parts, &self.room, &d, rng);
            each(t, &pose, &d, sensed)?;
        }
        Ok(())
    }

    /// The frame where the headset looks down the most (legs in view).
    pub fn most_downward_frame(&self) -> usize {
        (0..self.clip.frames())
            .map(|t| {
                let p = self.clip.pose(t);
                let d = self.devices.devices(&p, None);
                (t, (d.headset.rotation * Vec3::NEG_Z).y)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |x| x.0)
    }

    /// Simulate one frame: skinned vertices and the sensor frame.
    pub fn simulate(&self, frame: usize, seed: u64) -> (Vec<Vec3>, SensorFrame) {
        let pose = self.clip.pose(frame);
        let mut skinned = Vec::new();
        self.body.skin(&pose, &mut skinned);
        let mut rng = Rng::new(seed);
        let devices = self.devices.devices(&pose, Some(&mut rng));
        let sensed = DepthSensor::new(self.sensor).simulate(
            &self.body,
            &skinned,
            &self.parts,
            &self.room,
            &devices,
            &mut rng,
        );
        (skinned, sensed)
    }

    /// The frame (of every 10th) whose sampled points fall most on the legs.
    pub fn most_legs_frame(&self) -> usize {
        (0..self.clip.frames())
            .step_by(10)
            .map(|t| {
                let (_, f) = self.simulate(t, 7);
                (
                    t,
                    f.labels
                        .iter()
                        .filter(|l| LOWER_BODY.contains(&(**l as usize)))
                        .count(),
                )
            })
            .max_by_key(|x| x.1)
            .map_or(0, |x| x.0)
    }

    pub fn picture(&self, frame: usize, seed: u64) -> Result<Image> {
        if frame >= self.clip.frames() {
            return Err(format!(
                "frame {frame} is past the clip's {} frames",
                self.clip.frames()
            )
            .into());
        }
        let pose = self.clip.pose(frame);
        let (skinned, sensed) = self.simulate(frame, seed);
        let facing = xrmbt_core::rotation::yaw_of(pose.rotations[0]);
        let cam = ViewCamera::orbit(pose.positions[0], facing + 0.6, 3.4, 1.5, 640);
        let left = third_person(&cam, &self.body, &skinned, &pose, &self.sensor, &sensed);
        let right = depth_panel(&self.sensor, &sensed, 640);
        let mut img = Image::new(1280, 640, [0, 0, 0]);
        img.blit(&left, 0, 0);
        img.blit(&right, 640, 0);
        Ok(img)
    }
}

pub fn render(args: &[&str]) -> Result<()> {
    let file = args
        .first()
        .filter(|a| !a.starts_with("--"))
        .ok_or("data render needs a clip file")?;
    let out = flag(args, "--out").ok_or("data render needs --out OUT.png")?;
    let seed = flag(args, "--body-seed")
        .map(|s| {
            s.parse::<u64>()
                .map_err(|_| format!("--body-seed: `{s}` is not a number"))
        })
        .transpose()?;
    let scene = Scene::new(Path::new(file), seed, None)?;
    let frame = match flag(args, "--frame") {
        None | Some("down") => scene.most_downward_frame(),
        Some("legs") => scene.most_legs_frame(),
        Some(n) => n
            .parse::<usize>()
            .map_err(|_| format!("--frame: `{n}` is not a frame number"))?,
    };
    scene.picture(frame, 7)?.save_png(Path::new(out))?;
    eprintln!("wrote {out} (frame {frame} of {})", scene.clip.frames());
    Ok(())
}

pub fn build(args: &[&str]) -> Result<()> {
    use xrmbt_sim::dataset::{simulate_sequence, write_split, FRAME_FLOATS};
    let dir = args
        .first()
        .filter(|a| !a.starts_with("--"))
        .ok_or("data build needs a mocap folder")?;
    let out = Path::new(flag(args, "--out").ok_or("data build needs --out OUT_DIR")?);
    let parse = |name: &str, default: u64| -> Result<u64> {
        flag(args, name).map_or(Ok(default), |v| {
            v.parse()
                .map_err(|_| format!("{name}: `{v}` is not a number").into())
        })
    };
    let shapes = parse("--shapes", 1)? as usize;
    // `--speeds 0.8,1,1.25`: every clip also played slower and faster (default: as captured).
    let speeds: Vec<f32> = flag(args, "--speeds")
        .unwrap_or("1")
        .split(',')
        .map(|v| match v.trim().parse::<f32>() {
            Ok(s) if s.is_finite() && s > 0.0 => Ok(s),
            _ => Err(format!("--speeds: `{v}` is not a positive playback speed").into()),
        })
        .collect::<Result<_>>()?;
    let seed = parse("--seed", 1)?;
    let threads = parse("--threads", 2)?.max(1) as usize;
    // `--sensor quest3`: the labelled data seen through the Quest-like sensor, the one the
    // unlabeled recordings use (a bound on what fine-tuning on them can reach).
    let sensor = sensor_config(args, BodyFilter::default().radius)?;
    // The depth-simulation ablation: the paper's plain surface sampling instead of the
    // headset-rendered depth (same noise, body filter and P points after it).
    let sensor = match flag(args, "--depth").unwrap_or("rendered") {
        "rendered" => sensor,
        "surface" if sensor.stereo.is_some() => {
            return Err("--depth surface samples the default sensor, not --sensor quest3".into())
        }
        "surface" => SensorConfig {
            mode: DepthMode::Surface {
                count: parse("--surface-points", 1000)? as usize,
            },
            ..sensor
        },
        other => return Err(format!("--depth: `{other}` is not rendered or surface").into()),
    };
    // Validation subjects go to val.bin; test subjects are left out of the dataset altogether.
    let split = match flag(args, "--split") {
        Some(file) => SubjectSplit::load(Path::new(file))?,
        None => SubjectSplit::standard(),
    };
    let wheel =
        find_wheel().ok_or("no Anny wheel: run scripts/fetch-anny.sh (or set XRMBT_ANNY_WHEEL)")?;
    error::create_dir_all(out)?;
    let mut paths = find_clips(Path::new(dir))?;
    if paths.is_empty() {
        return Err(format!("no clips under {dir}").into());
    }
    paths.retain(|p| !split.contains(Part::Test, &label_for(p).subject));
    let started = std::time::Instant::now();
    // Jobs: every clip, as captured and mirrored, at every speed, on `shapes` random bodies
    // each. With the default single speed the jobs (and their seeds) are those of before.
    let per_clip = shapes * speeds.len();
    let jobs: Vec<(usize, bool, usize)> = (0..paths.len())
        .flat_map(|c| {
            [false, true]
                .into_iter()
                .flat_map(move |m| (0..per_clip).map(move |k| (c, m, k)))
        })
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| -> Result<()> {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| -> Result<()> {
                    let mut model = BodyModel::load(&wheel)?;
                    let devices = DeviceConfig::default();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        let Some(&(c, mirrored, k)) = jobs.get(i) else {
                            return Ok(());
                        };
                        let clip = load_clip(&paths[c])?;
                        let clip = if mirrored { clip.mirrored() } else { clip };
                        let clip = clip.played_at(speeds[k / shapes])?;
                        let mut rng = Rng::new(
                            seed.wrapping_mul(1_000_003) ^ (i as u64).wrapping_mul(0x9E37_79B9),
                        );
                        let shape = BodyShape::random_adult(&mut rng);
                        let seq = simulate_sequence(
                            &clip, &mut model, &shape, &sensor, &devices, &mut rng,
                        )?;
                        let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                        let elapsed = started.elapsed().as_secs_f32();
                        eprintln!(
                            "[{n:>3}/{}] {:<28} {:>5} frames  {:>6.1} s elapsed, ETA {:>6.1} s",
                            jobs.len(),
                            seq.0.clip,
                            seq.0.frames,
                            elapsed,
                            elapsed / n as f32 * (jobs.len() - n) as f32
                        );
                        results
                            .lock()
                            .expect("no poisoned lock")
                            .push(((c, mirrored, k), seq));
                    }
                })
            })
            .collect();
        for w in workers {
            w.join()
                .map_err(|_| "a build worker panicked".to_string())??;
        }
        Ok(())
    })?;
    let mut results = results.into_inner().expect("no poisoned lock");
    results.sort_by_key(|r| r.0);
    let results: Vec<_> = results.into_iter().map(|r| r.1).collect();
    let in_validation = |(s, _): &(xrmbt_sim::dataset::Sequence, Vec<f32>)| {
        split.contains(Part::Validation, &s.subject)
    };
    // `--refit`: the validation subjects train too, for the recipe chosen on them refit on every
    // person but the test subjects (in the jobs' order, as one split would hold them); `val.bin`
    // still holds them, so the trainers' validation column is then one more training column.
    let refit = args.contains(&"--refit");
    let (val_seqs, train_seqs): (Vec<_>, Vec<_>) = if refit {
        (
            results
                .iter()
                .filter(|r| in_validation(r))
                .cloned()
                .collect(),
            results,
        )
    } else {
        results.into_iter().partition(in_validation)
    };
    let subjects = |v: &[(xrmbt_sim::dataset::Sequence, Vec<f32>)]| {
        let mut s: Vec<String> = v.iter().map(|x| x.0.subject.clone()).collect();
        s.sort();
        s.dedup();
        s
    };
    let record = serde_json::json!({ "train": subjects(&train_seqs), "validation": subjects(&val_seqs), "refit": refit, "test_left_out": split.test, "seed": seed, "shapes_per_clip": shapes, "speeds": speeds, "mirrored": true, "depth": format!("{:?}", sensor.mode), "sensor": flag(args, "--sensor").unwrap_or("default"), "hand_cutout": sensor.stereo.map(|s| s.hand_cutout), "body_radius": sensor.filter.radius });
    error::write_json(&out.join("split.json"), &record)?;
    let train_frames = write_split(&out.join("train.bin"), train_seqs)?;
    let val_frames = write_split(&out.join("val.bin"), val_seqs)?;
    let bytes = (train_frames + val_frames) * FRAME_FLOATS * 4;
    eprintln!(
        "built {} + {} frames (train + val) from {} clips in {:.1} s, {:.1} MB",
        train_frames,
        val_frames,
        paths.len(),
        started.elapsed().as_secs_f32(),
        bytes as f32 / 1e6
    );
    Ok(())
}

/// `xrmbt data sequence CLIP --out DIR [--frames N] [--body-seed S] [--height M] [--speed S] [--depth-u16]`: what a
/// WebXR page would see while the clip plays, for the SDK's own tests and benchmarks — `DIR/sequence.json`
/// (per frame: time, viewer and grip poses, the depth view's transform, ground-truth joints)
/// and `DIR/depth.f32` (per frame the sensor's width × height view depths, little-endian f32,
/// 0 = no reading, row 0 at the top, as `XRCPUDepthInformation` `float32` data; with
/// `--depth-u16`, `DIR/depth.u16`: millimetres as `unsigned-short` data, half the size).
pub fn sequence(args: &[&str]) -> Result<()> {
    let file = args
        .first()
        .filter(|a| !a.starts_with("--"))
        .ok_or("data sequence needs a clip file")?;
    let out = Path::new(flag(args, "--out").ok_or("data sequence needs --out DIR")?);
    let seed: u64 = crate::train::number(args, "--body-seed", 1)?;
    let u16_depth = args.contains(&"--depth-u16");
    let scene = Scene::from_flags(Path::new(file), args, seed)?;
    let frames = crate::train::number(args, "--frames", usize::MAX)?.min(scene.clip.frames());
    error::create_dir_all(out)?;
    let mut rng = Rng::new(seed);
    let (mut depth, mut list) = (Vec::new(), Vec::new());
    let pose_json = |p: &xrmbt_core::features::RigidPose| serde_json::json!({ "position": p.position.to_array(), "orientation": p.rotation.to_array() });
    scene.play(frames, &mut rng, |t, pose, d, sensed| {
        let view = sensed.sensor.unwrap_or(d.headset);
        let pixels = scene.sensor.width * scene.sensor.height;
        if sensed.depth.len() != pixels {
            return Err(format!("sensor gave {} depths, not {pixels}", sensed.depth.len()).into());
        }
        if u16_depth {
            let mm = |v: f32| (v * 1000.0).round().clamp(0.0, u16::MAX as f32) as u16;
            depth.extend(sensed.depth.iter().flat_map(|v| mm(*v).to_le_bytes()));
        } else {
            depth.extend(sensed.depth.iter().flat_map(|v| v.to_le_bytes()));
        }
        list.push(serde_json::json!({
            "time": t as f64 / scene.clip.fps as f64,
            "head": pose_json(&d.headset),
            "left": pose_json(&d.left),
            "right": pose_json(&d.right),
            "transform": xrmbt_core::glam::Mat4::from_rotation_translation(view.rotation, view.position).to_cols_array(),
            "joints": pose.positions.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>(),
            "rotations": scene.clip.local[t].iter().flat_map(|q| q.to_array()).collect::<Vec<f32>>(),
        }));
        Ok(())
    })?;
    let c = &scene.sensor;
    // The OpenGL projection WebXR reports for this field of view.
    let projection =
        xrmbt_core::points::gl_projection(c.fov_x, c.fov_y, c.near, 100.0).to_cols_array();
    let json = serde_json::json!({
        "clip": scene.clip.name,
        "action": scene.clip.action,
        "fps": scene.clip.fps,
        "offsets": scene.body.skeleton.offsets.iter().flat_map(|o| o.to_array()).collect::<Vec<f32>>(),
        "bodyHeight": scene.body.height,
        "bodyArmSpan": scene.body.arm_span(),
        "width": c.width,
        "height": c.height,
        "projectionMatrix": projection,
        "normDepthBufferFromNormView": xrmbt_core::glam::Mat4::IDENTITY.to_cols_array(),
        "depthFormat": if u16_depth { "unsigned-short" } else { "float32" },
        "rawValueToMeters": if u16_depth { 0.001 } else { 1.0 },
        "frames": list,
    });
    error::write(&out.join("sequence.json"), json.to_string())?;
    let name = if u16_depth { "depth.u16" } else { "depth.f32" };
    error::write(&out.join(name), &depth)?;
    eprintln!("wrote {frames} frames of {file} to {}", out.display());
    Ok(())
}

/// `xrmbt data record CLIP --out FILE.xrmbtrec [--sensor default|quest3] [--hand-cutout M]
/// [--frames N] [--body-seed S] [--height M] [--speed S]`: the clip played through the simulated headset
/// and sensor, written as the demo's recorder writes a session (per frame the viewer and grip
/// poses and the P body points the tracker samples; no labels, no ground truth), so training
/// reads simulated and real recordings through the same code. `xrmbt data record --mocap DIR
/// --split PART --out DIR …` records every clip of that part of the split, each on its own
/// body (the clip's index is added to `--body-seed`), to `DIR/CLIP.xrmbtrec`.
pub fn record(args: &[&str]) -> Result<()> {
    let out = Path::new(flag(args, "--out").ok_or("data record needs --out FILE.xrmbtrec")?);
    let seed: u64 = crate::train::number(args, "--body-seed", 1)?;
    let Some(file) = args.first().filter(|a| !a.starts_with("--")) else {
        let mocap = flag(args, "--mocap")
            .ok_or("data record needs a clip file, or --mocap DIR --split PART")?;
        let part =
            Part::parse(flag(args, "--split").ok_or("data record --mocap needs --split PART")?)
                .map_err(|e| format!("--split: {e}"))?;
        let split = SubjectSplit::standard();
        let clips: Vec<_> = find_clips(Path::new(mocap))?
            .into_iter()
            .filter(|p| split.contains(part, &label_for(p).subject))
            .collect();
        for (k, clip) in clips.iter().enumerate() {
            let name = clip
                .file_stem()
                .map_or("clip".into(), |s| s.to_string_lossy());
            record_clip(
                args,
                clip,
                &out.join(format!("{name}.xrmbtrec")),
                seed + k as u64,
            )?;
        }
        eprintln!(
            "recorded {} clips of the {} subjects to {}",
            clips.len(),
            part.name(),
            out.display()
        );
        return Ok(());
    };
    record_clip(args, Path::new(file), out, seed)
}

/// One clip as a recording at `out` on the random adult of `seed` (see [`record`]).
fn record_clip(args: &[&str], file: &Path, out: &Path, seed: u64) -> Result<()> {
    let scene = Scene::from_flags(file, args, seed)?;
    let frames = crate::train::number(args, "--frames", usize::MAX)?.min(scene.clip.frames());
    let mut rng = Rng::new(seed);
    let recorded = |p: &xrmbt_core::features::RigidPose| RecordedPose {
        position: p.position,
        orientation: p.rotation,
    };
    let mut recording = Recording { frames: Vec::new() };
    scene.play(frames, &mut rng, |t, _, d, sensed| {
        recording.frames.push(RecordedFrame {
            time: t as f64 / scene.clip.fps as f64,
            head: recorded(&d.headset),
            left: Some(recorded(&d.left)),
            right: Some(recorded(&d.right)),
            points: sensed.points,
        });
        Ok(())
    })?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        error::create_dir_all(dir)?;
    }
    error::write(out, recording.to_bytes()?)?;
    let with_points = recording
        .frames
        .iter()
        .filter(|f| !f.points.is_empty())
        .count();
    eprintln!(
        "wrote {frames} frames of {} through the {} sensor to {} ({with_points} with body points)",
        file.display(),
        flag(args, "--sensor").unwrap_or("default"),
        out.display()
    );
    Ok(())
}

/// `xrmbt data avatar --out FILE.glb [--body-seed S] [--decimate CELL_M]`: the Anny body (the
/// average adult, or the random adult of `--body-seed` as `data sequence` draws it) as a
/// skinned glTF on the canonical skeleton, for the demo page.
pub fn avatar(args: &[&str]) -> Result<()> {
    let out = flag(args, "--out").ok_or("data avatar needs --out FILE.glb")?;
    let wheel =
        find_wheel().ok_or("no Anny wheel: run scripts/fetch-anny.sh (or set XRMBT_ANNY_WHEEL)")?;
    let mut model = BodyModel::load(&wheel)?;
    let shape = match flag(args, "--body-seed") {
        Some(s) => {
            let seed = s
                .parse()
                .map_err(|_| format!("--body-seed: `{s}` is not a number"))?;
            BodyShape::random_adult(&mut Rng::new(seed))
        }
        None => BodyShape::AVERAGE,
    };
    let mut body = model.body(&shape)?;
    let cell: f32 = crate::train::number(args, "--decimate", 0.0)?;
    if cell > 0.0 {
        body = body.decimated(cell);
    }
    // A light, warm grey: the demo tints it per joint by evidence.
    let glb = xrmbt_sim::gltf::body_glb(&body, [0.62, 0.58, 0.55]);
    if let Some(dir) = Path::new(out).parent() {
        error::create_dir_all(dir)?;
    }
    error::write(Path::new(out), &glb)?;
    eprintln!(
        "{out}: {} vertices, {} triangles, {} bytes",
        body.vertices.len(),
        body.triangles.len(),
        glb.len()
    );
    Ok(())
}

/// `xrmbt data proportions --out FILE.json [--bodies N] [--seed S]`: fits the map from height
/// and arm span to the skeleton's 21 bone offsets over N random adults of the body model
/// (every height it reaches), checks it on as many other bodies, and writes
/// `proportions.json` for a model directory.
pub fn proportions(args: &[&str]) -> Result<()> {
    use xrmbt_core::proportions::{standing_head_height, BodySize, ProportionMap};
    let out = Path::new(flag(args, "--out").ok_or("data proportions needs --out FILE.json")?);
    let n: usize = crate::train::number(args, "--bodies", 200)?;
    let seed: u64 = crate::train::number(args, "--seed", 1)?;
    let wheel =
        find_wheel().ok_or("no Anny wheel: run scripts/fetch-anny.sh (or set XRMBT_ANNY_WHEEL)")?;
    let mut model = BodyModel::load(&wheel)?;
    let mut rng = Rng::new(seed);
    let mut draw = |count: usize| -> Result<Vec<(BodySize, Skeleton)>> {
        let mut bodies = Vec::with_capacity(count);
        for _ in 0..count {
            let shape = BodyShape {
                height: rng.uniform(),
                ..BodyShape::random_adult(&mut rng)
            };
            let body = model.body(&shape)?;
            let size = BodySize {
                height: body.height,
                arm_span: body.arm_span(),
            };
            bodies.push((size, body.skeleton));
        }
        Ok(bodies)
    };
    let fit_bodies = draw(n)?;
    let check_bodies = draw(n)?;
    let map = ProportionMap::fit(&fit_bodies)?;
    // On bodies the fit did not see: offset error, and the standing head height the runtime
    // places the body by.
    let m = check_bodies.len() as f64;
    let errors = |map: &ProportionMap| {
        let (mut offset_sq, mut head_abs, mut worst) = (0.0f64, 0.0f64, 0.0f32);
        for (size, truth) in &check_bodies {
            let k = map.skeleton(*size);
            for (a, b) in k.offsets.iter().zip(&truth.offsets).skip(1) {
                offset_sq += a.distance_squared(*b) as f64;
                worst = worst.max(a.distance(*b));
            }
            head_abs += (standing_head_height(&k) - standing_head_height(truth)).abs() as f64;
        }
        (
            100.0 * (offset_sq / (m * 21.0)).sqrt(),
            100.0 * worst,
            100.0 * head_abs / m,
        )
    };
    let mut map = map;
    let mut posture = String::new();
    if let Some(mocap) = flag(args, "--mocap") {
        let (ratio, check) = fit_observed_head_ratio(&mut model, &map, Path::new(mocap))?;
        map.observed_head_ratio = ratio;
        posture = format!(
            "; the estimator sees {ratio:.4} of the standing head height (median over the \
             training subjects' clips of {mocap}), which on the validation subjects' clips \
             puts the estimated height {check}"
        );
    }
    let (rms, worst, head) = errors(&map);
    let (u_rms, u_worst, u_head) = errors(&ProportionMap::uniform());
    let heights: Vec<f32> = fit_bodies.iter().map(|(s, _)| s.height).collect();
    let (lo, hi) = heights
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), h| (a.min(*h), b.max(*h)));
    let note = format!(
        "xrmbt data proportions --bodies {n} --seed {seed}: {n} random adults of heights \
         {lo:.2}-{hi:.2} m; on {n} other bodies the offsets are off by {rms:.2} cm RMS \
         ({worst:.2} cm at worst) and the standing head height by {head:.2} cm on average \
         (the canonical skeleton scaled by height: {u_rms:.2} cm RMS, {u_worst:.2} cm, \
         {u_head:.2} cm){posture}"
    );
    eprintln!("{note}");
    eprintln!(
        "reference {:.3} m tall, arm span {:.3} m; arm span per metre of height {:.3}",
        map.reference.height, map.reference.arm_span, map.arm_span_per_height
    );
    if let Some(dir) = out.parent() {
        error::create_dir_all(dir)?;
    }
    error::write_json(out, &xrmbt_nn::model::ProportionsFile::from_map(&map, note))?;
    Ok(())
}

/// The size estimator's head-height quantile over each clip as a fraction of the body's
/// standing head height (the clip through the simulated headset and controllers): the
/// median over the training subjects' clips, and on the validation subjects' clips what the
/// estimated height is then off by.
fn fit_observed_head_ratio(
    model: &mut BodyModel,
    map: &xrmbt_core::proportions::ProportionMap,
    mocap: &Path,
) -> Result<(f32, String)> {
    use xrmbt_core::proportions::{standing_head_height, SizeEstimator};
    let split = SubjectSplit::standard();
    let devices = DeviceConfig::default();
    // Per clip: the head height the estimator saw, the standing head height, the height.
    let (mut train, mut validation) = (Vec::new(), Vec::new());
    for path in find_clips(mocap)? {
        let subject = label_for(&path).subject;
        let part = if split.contains(Part::Train, &subject) {
            &mut train
        } else if split.contains(Part::Validation, &subject) {
            &mut validation
        } else {
            continue;
        };
        let clip = load_clip(&path)?;
        let mut rng = Rng::new(part.len() as u64 + 1);
        let body = model.body(&BodyShape::random_adult(&mut rng))?;
        let clip = clip.on_skeleton(&body.skeleton);
        let mut estimator = SizeEstimator::default();
        for t in 0..clip.frames() {
            let d = devices.devices(&clip.pose(t), Some(&mut rng));
            estimator.observe(&devices.three_point(&d), map);
        }
        if let Some(seen) = estimator.observed_head_height() {
            part.push((seen, standing_head_height(&body.skeleton), body.height));
        }
    }
    if train.is_empty() || validation.is_empty() {
        return Err(format!("{}: no training or no validation clips", mocap.display()).into());
    }
    let mut ratios: Vec<f32> = train.iter().map(|(seen, head, _)| seen / head).collect();
    ratios.sort_by(f32::total_cmp);
    let ratio = ratios[ratios.len() / 2];
    let mut errors: Vec<f32> = validation
        .iter()
        .map(|(seen, _, height)| 100.0 * (map.size_for(seen / ratio, None).height - height).abs())
        .collect();
    errors.sort_by(f32::total_cmp);
    let check = format!(
        "{:.1} cm off on average (median {:.1}, worst {:.1}; {} clips; {} training clips)",
        errors.iter().sum::<f32>() / errors.len() as f32,
        errors[errors.len() / 2],
        errors[errors.len() - 1],
        errors.len(),
        train.len()
    );
    Ok((ratio, check))
}
