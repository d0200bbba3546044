//! The `xrmbt` command line as a user (and the issue's checks) call it.

use std::path::{Path, PathBuf};
use std::process::Command;

fn xrmbt(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_xrmbt"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn mocap() -> Option<PathBuf> {
    let dir = xrmbt_sim::motion::shared_mocap_dir();
    if dir.is_none() {
        eprintln!("SKIPPED: no motion capture at ../shared/data/mocap (set XRMBT_MOCAP_DIR)");
    }
    dir
}

/// The motion capture and the Anny body model, or `None` with the test's reason to skip.
fn mocap_and_body_model() -> Option<PathBuf> {
    let dir = mocap()?;
    if xrmbt_sim::anny::find_wheel().is_none() {
        eprintln!("SKIPPED: no Anny wheel");
        return None;
    }
    Some(dir)
}

#[test]
fn malformed_input_is_a_clear_error_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("xrmbt-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        (
            "cut.bvh",
            "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition",
            "truncated",
        ),
        (
            "humanoid3d_bad.txt",
            "{\"Frames\": [[0.03, 1, 2]]}",
            "3 values",
        ),
        ("x.amc", "1\nroot 0 0 0 0 0 0\n", "no .asf"),
        ("clip.fbx", "", "unknown motion format"),
    ];
    for (name, text, expect) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let (ok, _, err) = xrmbt(&["data", "inspect", path.to_str().unwrap()]);
        assert!(!ok, "{name} should fail");
        assert!(err.contains(expect) && err.contains(name), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
    let (ok, _, err) = xrmbt(&["data", "inspect", "/no/such/file.bvh"]);
    assert!(!ok && err.contains("No such file"), "{err}");
    let out = dir.join("built");
    let build = |flag: &str, value: &str| {
        let (dir, out) = (dir.to_str().unwrap(), out.to_str().unwrap());
        xrmbt(&["data", "build", dir, "--out", out, flag, value])
    };
    let (ok, _, err) = build("--speeds", "1,-0.5");
    assert!(!ok && err.contains("--speeds: `-0.5`"), "{err}");
    let (ok, _, err) = build("--body-radius", "-1");
    assert!(!ok && err.contains("--body-radius: `-1`"), "{err}");
    let (ok, _, err) = build("--sensor", "kinect");
    assert!(!ok && err.contains("--sensor: sensor `kinect`"), "{err}");
    let (ok, _, err) = build("--hand-cutout", "0.05");
    assert!(!ok && err.contains("only cut out of the quest3"), "{err}");
    for speed in ["0", "-1", "fast"] {
        let (ok, _, err) = xrmbt(&[
            "data",
            "sequence",
            "/no/such/clip.bvh",
            "--out",
            out.to_str().unwrap(),
            "--speed",
            speed,
        ]);
        assert!(!ok && err.contains(&format!("--speed: `{speed}`")), "{err}");
    }
    let run = dir.join("run");
    let (ok, _, err) = xrmbt(&[
        "train",
        "synthesis",
        "--data",
        "d",
        "--out",
        run.to_str().unwrap(),
        "--weight-decay",
        "-1",
    ]);
    assert!(!ok && err.contains("--weight-decay must be ≥ 0"), "{err}");
    let synthesis = |flags: &[&str]| {
        let run = run.to_str().unwrap();
        xrmbt(&[&["train", "synthesis", "--data", "d", "--out", run], flags].concat())
    };
    let (ok, _, err) = synthesis(&["--pos-distance-weight", "-1"]);
    assert!(
        !ok && err.contains("--pos-distance-weight must be a number ≥ 0"),
        "{err}"
    );
    let (ok, _, err) = synthesis(&["--init", "pkg/models/default", "--latent", "64"]);
    assert!(
        !ok && err.contains("--init takes the shape") && err.contains("--latent"),
        "{err}"
    );
    let (ok, _, err) = xrmbt(&[
        "train",
        "spc-mpe",
        "--data",
        "d",
        "--synthesis",
        "s",
        "--out",
        run.to_str().unwrap(),
        "--pos-weight",
        "-1",
    ]);
    assert!(
        !ok && err.contains("--pos-weight must be a number ≥ 0"),
        "{err}"
    );
    let split = dir.join("split.json");
    std::fs::write(&split, r#"{"train":["a"],"validation":["a"],"test":["b"]}"#).unwrap();
    let (ok, _, err) = build("--split", split.to_str().unwrap());
    assert!(!ok && err.contains("subject a is in two parts"), "{err}");
    let (ok, _, err) = xrmbt(&[
        "eval",
        "--weights",
        "w",
        "--mocap",
        "m",
        "--out",
        "o.json",
        "--split",
        "dev",
    ]);
    assert!(
        !ok && err.contains("--split: `dev` is not a split"),
        "{err}"
    );
    let (ok, _, err) = xrmbt(&["data", "frobnicate"]);
    assert!(!ok && err.contains("usage"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn inspect_prints_the_checks_as_json() {
    let Some(m) = mocap() else { return };
    for clip in [
        "deepmimic/humanoid3d_walk.txt",
        "cmu_asfamc/02/02_01.amc",
        "cmu_bvh_iclone/007/007_01.bvh",
    ] {
        let (ok, out, err) = xrmbt(&["data", "inspect", m.join(clip).to_str().unwrap()]);
        assert!(ok, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for key in [
            "frames",
            "fps",
            "duration_s",
            "height_m",
            "foot_floor_median_cm",
            "stance_foot_speed_mps",
            "max_joint_speed_mps",
            "bone_length_cv_max",
            "action",
        ] {
            assert!(v.get(key).is_some(), "{clip}: no {key} in {out}");
        }
        assert_eq!(v["joints"], 22);
        assert_eq!(v["action"], "walking");
        assert_eq!(v["fps"], 60.0);
    }
}

#[test]
fn render_writes_a_two_panel_png() {
    let Some(m) = mocap_and_body_model() else {
        return;
    };
    let out = std::env::temp_dir().join(format!("xrmbt-render-{}.png", std::process::id()));
    let clip = m.join("deepmimic/humanoid3d_kick.txt");
    let (ok, _, err) = xrmbt(&[
        "data",
        "render",
        clip.to_str().unwrap(),
        "--frame",
        "40",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let bytes = std::fs::read(&out).unwrap();
    std::fs::remove_file(&out).ok();
    assert_eq!(&bytes[1..4], b"PNG");
    let (w, h) = (
        u32::from_be_bytes(bytes[16..20].try_into().unwrap()),
        u32::from_be_bytes(bytes[20..24].try_into().unwrap()),
    );
    assert_eq!((w, h), (1280, 640));
    let (ok, _, err) = xrmbt(&[
        "data",
        "render",
        clip.to_str().unwrap(),
        "--frame",
        "9999",
        "--out",
        "/tmp/x.png",
    ]);
    assert!(!ok && err.contains("past the clip"), "{err}");
}

/// `data build --refit`: the validation subjects train too (the chosen recipe refit on every
/// person but the test subjects); `val.bin` keeps them; the training split's other sequences
/// are the plain build's, the same bodies in the same order. `--sensor quest3`: the same
/// people and motions, other depth points.
#[test]
fn a_refit_build_trains_on_the_validation_subjects_too() {
    let Some(m) = mocap_and_body_model() else {
        return;
    };
    let root = std::env::temp_dir().join(format!("xrmbt-refit-{}", std::process::id()));
    // A training walk, a validation walk and a test walk.
    for (dir, file) in [
        ("cmu_asfamc/03", "03.asf"),
        ("cmu_asfamc/03", "03_02.amc"),
        ("cmu_bvh_daz/08", "08_01.bvh"),
        ("cmu_bvh_iclone/007", "007_01.bvh"),
    ] {
        let folder = root.join("mocap").join(dir);
        std::fs::create_dir_all(&folder).unwrap();
        std::os::unix::fs::symlink(m.join(dir).join(file), folder.join(file)).unwrap();
    }
    type Split = (Vec<String>, Vec<f32>);
    let build = |name: &str, extra: &[&str]| -> (Split, Split) {
        let (mocap, out) = (root.join("mocap"), root.join(name));
        let mut args = vec!["data", "build", mocap.to_str().unwrap()];
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(extra);
        let (ok, _, err) = xrmbt(&args);
        assert!(ok, "{err}");
        let read = |file: &str| {
            let (header, data) = xrmbt_sim::dataset::read_split(&out.join(file)).unwrap();
            (header.sequences.into_iter().map(|s| s.clip).collect(), data)
        };
        (read("train.bin"), read("val.bin"))
    };
    let ((plain_clips, plain_train), (val_clips, plain_val)) = build("plain", &[]);
    let ((refit_clips, refit_train), (refit_val_clips, refit_val)) = build("refit", &["--refit"]);
    let ((quest3_clips, quest3_train), _) = build("quest3", &["--sensor", "quest3"]);
    let quest3_record = std::fs::read_to_string(root.join("quest3/split.json")).unwrap();
    std::fs::remove_dir_all(&root).ok();
    // `--sensor quest3`: the same people and motions, seen through the other sensor.
    let quest3_record: serde_json::Value = serde_json::from_str(&quest3_record).unwrap();
    assert_eq!(quest3_record["sensor"], "quest3");
    assert_eq!(quest3_clips, plain_clips);
    assert_eq!(quest3_train.len(), plain_train.len());
    let field = |name: &str, frames: &[f32]| -> Vec<f32> {
        use xrmbt_sim::dataset::{field_offset, FRAME_FLOATS, LAYOUT};
        let start = field_offset(name).unwrap();
        let len = LAYOUT.iter().find(|(n, _)| *n == name).unwrap().1;
        frames
            .chunks(FRAME_FLOATS)
            .flat_map(|f| f[start..start + len].to_vec())
            .collect()
    };
    assert!(field("joint_positions", &quest3_train) == field("joint_positions", &plain_train));
    assert!(field("points", &quest3_train) != field("points", &plain_train));
    assert_eq!(plain_clips, ["03_02", "03_02_mirror"]);
    assert_eq!(val_clips, ["08_01", "08_01_mirror"]);
    assert_eq!(
        refit_clips,
        ["03_02", "03_02_mirror", "08_01", "08_01_mirror"]
    );
    assert_eq!((refit_val_clips, &refit_val), (val_clips, &plain_val));
    // Frame for frame the plain build's training split, then its validation split.
    assert!(refit_train == [plain_train, plain_val].concat());
}

/// Fit first: the whole chain (features, standardisation, the regression synthesis, FK and
/// the position loss, the export the runtime loads) learns one short walk of a training
/// subject — MPJRE ≤ 3° and hand PE ≤ 1 cm on the windows of that walk, on the body it was
/// simulated with, measured by the trainer's probe on the exported network.
/// `column` of the last line of `run`'s training log.
fn last_logged(run: &Path, column: &str) -> f64 {
    let log = std::fs::read_to_string(run.join("log.csv")).unwrap();
    let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    let last: Vec<&str> = log.lines().last().unwrap().split(',').collect();
    last[header.iter().position(|h| *h == column).unwrap()]
        .parse()
        .unwrap()
}

#[test]
fn the_synthesis_overfits_one_clip() {
    let Some(m) = mocap_and_body_model() else {
        return;
    };
    let root = std::env::temp_dir().join(format!("xrmbt-overfit-{}", std::process::id()));
    // One walk of training subject 03 (3 s), and one validation clip so the run has a
    // validation split.
    let clips = [
        ("cmu_asfamc/03", "03.asf"),
        ("cmu_asfamc/03", "03_02.amc"),
        ("cmu_bvh_daz/08", "08_01.bvh"),
    ];
    for (dir, file) in clips {
        let folder = root.join("mocap").join(dir);
        std::fs::create_dir_all(&folder).unwrap();
        std::os::unix::fs::symlink(m.join(dir).join(file), folder.join(file)).unwrap();
    }
    let (data, run) = (root.join("data"), root.join("run"));
    let (ok, _, err) = xrmbt(&[
        "data",
        "build",
        root.join("mocap").to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let iters = "1200";
    let (ok, _, err) = xrmbt(&[
        "train",
        "synthesis",
        "--data",
        data.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--preset",
        "regression",
        "--latent",
        "96",
        "--blocks",
        "4",
        "--window",
        "31",
        "--batch",
        "32",
        "--lr",
        "1e-3",
        "--lr-schedule",
        "cosine",
        "--normalize",
        "on",
        "--pos-weight",
        "10",
        "--hand-weight",
        "10",
        "--iters",
        iters,
        "--eval-every",
        iters,
    ]);
    assert!(ok, "{err}");
    let (mpjre, hand) = (
        last_logged(&run, "train_mpjre_deg"),
        last_logged(&run, "train_hand_cm"),
    );
    eprintln!("one clip after {iters} steps: MPJRE {mpjre:.2}°, hand {hand:.2} cm");
    // `--init`: a run continued from the exported weights starts where they are. One step at a
    // learning rate too small to move them fits the clip as they do; from random weights it
    // would be 10°+ off.
    let continued = root.join("continued");
    let (ok, _, err) = xrmbt(&[
        "train",
        "synthesis",
        "--data",
        data.to_str().unwrap(),
        "--out",
        continued.to_str().unwrap(),
        "--init",
        run.to_str().unwrap(),
        "--pos-distance-weight",
        "1",
        "--lr",
        "1e-12",
        "--iters",
        "1",
        "--eval-every",
        "1",
    ]);
    assert!(ok, "{err}");
    let continued_mpjre = last_logged(&continued, "train_mpjre_deg");
    std::fs::remove_dir_all(&root).ok();
    assert!(
        mpjre <= 3.0,
        "MPJRE {mpjre:.2}° on the clip it was trained on"
    );
    assert!(
        hand <= 1.0,
        "hand PE {hand:.2} cm on the clip it was trained on"
    );
    assert!(
        (continued_mpjre - mpjre).abs() <= 0.02,
        "continued from the weights: MPJRE {continued_mpjre:.2}°, the weights {mpjre:.2}°"
    );
}
