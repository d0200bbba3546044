//! `xrmbt track SEQUENCE_DIR --weights DIR --out FILE.json [--no-depth]
//! [--foot-lock name=value,…] [--size true|HEIGHT,ARM_SPAN] [--mirror-twin off|depth|all] [--no-depth-legs]`: runs the SDK's tracker natively over a sequence from `xrmbt data sequence`, exactly as the npm package
//! does in wasm (same code, same inputs): the reference the package's parity test compares
//! against, and the native per-stage timings.

use crate::cli_data::flag;
use crate::error::{self, Result};
use serde_json::Value;
use std::path::Path;
use xrmbt_core::glam::Vec3;
use xrmbt_core::metrics::foot_metrics;
use xrmbt_core::NUM_JOINTS;
use xrmbt_nn::model::load_networks_dir;
use xrmbt_web::tracker::{out, DepthData, DepthImage, DepthInput, PoseInput, TrackInput, Tracker};

fn floats<const N: usize>(v: &Value, field: &str) -> Result<[f32; N]> {
    let a = v
        .as_array()
        .filter(|a| a.len() == N)
        .ok_or(format!("{field}: expected {N} numbers"))?;
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64().ok_or(format!("{field}: not a number"))? as f32;
    }
    Ok(out)
}

fn pose(v: &Value, field: &str) -> Result<PoseInput> {
    Ok(PoseInput {
        position: floats(&v["position"], &format!("{field}.position"))?,
        orientation: floats(&v["orientation"], &format!("{field}.orientation"))?,
    })
}

pub fn track(args: &[&str]) -> Result<()> {
    let dir = Path::new(
        args.first()
            .filter(|a| !a.starts_with("--"))
            .ok_or("track needs a sequence folder (from `xrmbt data sequence`)")?,
    );
    let weights = flag(args, "--weights").unwrap_or("pkg/models/default");
    let out_path = flag(args, "--out").ok_or("track needs --out FILE.json")?;
    let with_depth = !args.contains(&"--no-depth");
    let seq: Value = error::read_json(&dir.join("sequence.json"))?;
    let bytes = error::read(&dir.join("depth.f32"))?;
    let depth: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let (w, h) = (
        seq["width"].as_u64().unwrap_or(0) as usize,
        seq["height"].as_u64().unwrap_or(0) as usize,
    );
    let projection: [f32; 16] = floats(&seq["projectionMatrix"], "projectionMatrix")?;
    let norm: [f32; 16] = floats(
        &seq["normDepthBufferFromNormView"],
        "normDepthBufferFromNormView",
    )?;
    let frames = seq["frames"].as_array().ok_or("sequence has no frames")?;
    if depth.len() != frames.len() * w * h {
        return Err(format!(
            "depth.f32 has {} values, expected {} frames × {w} × {h}",
            depth.len(),
            frames.len()
        )
        .into());
    }
    let nets = load_networks_dir(Path::new(weights), with_depth)?;
    let mut tracker = Tracker::new(nets, 1, xrmbt_web::clock_ms);
    tracker.set_foot_lock(crate::eval::foot_lock_config(flag(args, "--foot-lock"))?);
    // `--mirror-twin off|depth|all`: networks also run on the mirrored user, the poses averaged.
    tracker.set_mirror_twin(crate::eval::mirror_twin_flag(args)?);
    // `--no-depth-legs`: the legs stay the networks' where the depth sees them.
    tracker.set_depth_legs(!args.contains(&"--no-depth-legs"));
    // As an app that knows the user's size (`createBodyTracker({ height, armSpan })`):
    // the body's own (`true`), or given.
    if let Some(size) = flag(args, "--size") {
        let size = if size == "true" {
            let field = |k: &str| seq[k].as_f64().map(|v| v as f32);
            field("bodyHeight")
                .zip(field("bodyArmSpan"))
                .ok_or("--size true: the sequence names no bodyHeight and bodyArmSpan")?
        } else {
            size.split_once(',')
                .and_then(|(h, a)| Some((h.parse().ok()?, a.parse().ok()?)))
                .ok_or(format!(
                    "--size {size}: expected true or HEIGHT,ARM_SPAN in metres"
                ))?
        };
        tracker
            .set_body_size(Some(xrmbt_core::proportions::BodySize {
                height: size.0,
                arm_span: size.1,
            }))
            .map_err(|e| e.0)?;
    }
    let (mut joints, mut stage_ms, mut planted) = (Vec::new(), Vec::new(), Vec::new());
    for (t, f) in frames.iter().enumerate() {
        let input = TrackInput {
            time: f["time"].as_f64().ok_or("frame without time")?,
            head: pose(&f["head"], "head")?,
            left: Some(pose(&f["left"], "left")?),
            right: Some(pose(&f["right"], "right")?),
            depth: DepthInput::Image(DepthImage {
                data: DepthData::Float32(&depth[t * w * h..(t + 1) * w * h]),
                width: w,
                height: h,
                raw_value_to_meters: 1.0,
                norm_depth_buffer_from_norm_view: norm,
                projection_matrix: projection,
                transform: floats(&f["transform"], "transform")?,
            }),
        };
        let o = tracker.track(&input).map_err(|e| e.0)?;
        joints.push(o[out::JOINTS..out::JOINTS + 66].to_vec());
        planted.push(o[out::PLANTED..out::PLANTED + 2].to_vec());
        stage_ms.push(o[out::STAGE_MS..out::MODEL_FRAMES].to_vec());
    }
    let median = |k: usize| {
        let mut v: Vec<f32> = stage_ms.iter().map(|s| s[k]).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let medians: serde_json::Map<String, Value> = out::STAGE_NAMES
        .iter()
        .enumerate()
        .map(|(k, s)| (s.to_string(), Value::from(median(k))))
        .collect();
    eprintln!(
        "median ms per stage (native, one thread): {}",
        Value::Object(medians.clone())
    );
    // Against the sequence's ground truth: the feet as the user sees them, and the size.
    let as_joints = |v: &[f32]| -> [Vec3; NUM_JOINTS] {
        std::array::from_fn(|j| Vec3::new(v[3 * j], v[3 * j + 1], v[3 * j + 2]))
    };
    let predicted: Vec<[Vec3; NUM_JOINTS]> = joints.iter().map(|j| as_joints(j)).collect();
    let truth: Vec<[Vec3; NUM_JOINTS]> = frames
        .iter()
        .map(|f| floats::<{ NUM_JOINTS * 3 }>(&f["joints"], "joints").map(|j| as_joints(&j)))
        .collect::<Result<_>>()?;
    let fps = seq["fps"].as_f64().unwrap_or(60.0) as f32;
    let feet = foot_metrics(&predicted, &truth, fps);
    let truth_feet = foot_metrics(&truth, &truth, fps);
    let estimate = tracker.size_estimate();
    let body_height = seq["bodyHeight"].as_f64().map(|h| h as f32);
    eprintln!(
        "estimated height {:.3} m (body {}), arm span {:.3} m, confidence {:.2}; lowest foot \
         median {:.1} cm (ground truth {:.1}), in the floor {:.2} cm, skating while planted \
         {:.1} cm/s (ground truth {:.1})",
        estimate.size.height,
        body_height.map_or("unknown".into(), |h| format!("{h:.3} m")),
        estimate.size.arm_span,
        estimate.confidence,
        feet.lowest_foot_cm,
        truth_feet.lowest_foot_cm,
        feet.floor_penetration_cm,
        feet.foot_skating_cms,
        truth_feet.foot_skating_cms
    );
    let json = serde_json::json!({
        "joints": joints,
        "planted": planted,
        "median_ms": medians,
        "size": {
            "height": estimate.size.height,
            "arm_span": estimate.size.arm_span,
            "confidence": estimate.confidence,
            "body_height": body_height,
        },
        "feet": {
            "lowest_foot_cm": feet.lowest_foot_cm,
            "ground_truth_lowest_foot_cm": truth_feet.lowest_foot_cm,
            "lowest_foot_error_cm": feet.lowest_foot_error_cm,
            "floor_penetration_cm": feet.floor_penetration_cm,
            "foot_skating_cms": feet.foot_skating_cms,
            "ground_truth_foot_skating_cms": truth_feet.foot_skating_cms,
        },
    });
    error::write(Path::new(out_path), json.to_string())?;
    Ok(())
}
