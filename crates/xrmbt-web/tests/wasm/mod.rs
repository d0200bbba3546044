//! What the wasm-bindgen-test suites share (`web_node.rs` in Node, `web_browser.rs` in headless
//! Chromium): the bundled model, input packing as `pkg/index.js` does it, reading the output
//! record, and the checks every backend must pass.

use js_sys::Error;
use wasm_bindgen::{JsError, JsValue};
use xrmbt_core::skeleton::NUM_JOINTS;
use xrmbt_web::tracker::out;
use xrmbt_web::{ModelFiles, WasmTracker};

/// The bundled default model, file by file, as the JS wrapper fetches it.
pub fn model_files() -> ModelFiles {
    macro_rules! file {
        ($name:literal) => {
            (
                $name,
                include_bytes!(concat!("../../../../pkg/models/default/", $name)).as_slice(),
            )
        };
    }
    let mut files = ModelFiles::new();
    for (name, bytes) in [
        file!("synthesis.json"),
        file!("synthesis.safetensors"),
        file!("spc.json"),
        file!("spc.safetensors"),
        file!("mpe.json"),
        file!("mpe.safetensors"),
    ] {
        files.add(name.to_string(), bytes.to_vec());
    }
    files
}

/// The message of an error returned across the wasm boundary.
pub fn message(e: JsError) -> String {
    let v: JsValue = e.into();
    Error::from(v).message().into()
}

/// The error of `result`, which must be one, as its message.
pub fn error_of<T>(result: Result<T, JsError>, what: &str) -> String {
    match result {
        Ok(_) => panic!("{what}: expected an error, the call succeeded"),
        Err(e) => message(e),
    }
}

pub const HEAD: [f32; 3] = [0.0, 1.65, 0.0];

/// The head, left and right poses packed as `pkg/index.js` packs them: a user standing at the
/// origin facing −Z, swinging the controllers (`t` in seconds) between 1.0 and 1.3 m, within
/// the reach of the default skeleton's arms (its straight arm and grip end about 0.59 m
/// from the shoulder; a controller at 0.9 m, 25 cm ahead, is 0.56 m away and out of reach as
/// soon as the torso leans back a little).
pub fn poses(t: f64) -> [f32; 21] {
    let s = (t * 3.0).sin() as f32 * 0.15;
    let identity = [0.0, 0.0, 0.0, 1.0];
    let mut p = [0.0; 21];
    for (k, position) in [HEAD, [-0.25, 1.15 + s, -0.25], [0.25, 1.15 - s, -0.25]]
        .iter()
        .enumerate()
    {
        p[7 * k..7 * k + 3].copy_from_slice(position);
        p[7 * k + 3..7 * k + 7].copy_from_slice(&identity);
    }
    p
}

/// A depth frame from the head looking 90° down: `width × height` float32 metres and the
/// three matrices (normDepthBufferFromNormView, projection, transform), column-major.
pub struct Depth {
    pub data: Vec<f32>,
    pub width: u32,
    pub height: u32,
    pub matrices: Vec<f32>,
}

impl Depth {
    /// Track the frame of `poses(t)` with this depth image (both controllers tracked).
    pub fn track(&self, tracker: &mut WasmTracker, t: f64) -> Result<(), JsError> {
        tracker.track_depth_f32(
            t,
            &poses(t),
            3,
            &self.data,
            self.width,
            self.height,
            1.0,
            &self.matrices,
        )
    }
}

pub fn depth(width: u32, height: u32) -> Depth {
    let data = (0..width * height)
        .map(|i| 1.5 + 0.01 * (i % 7) as f32)
        .collect();
    // glam is a dependency of xrmbt-core; the matrices are written out to keep this file
    // free of anything but the bindings.
    let f = 1.0; // cot(45°): a 90° field of view
    let (near, far) = (0.1f32, 100.0f32);
    let projection = [
        f,
        0.0,
        0.0,
        0.0, //
        0.0,
        f,
        0.0,
        0.0, //
        0.0,
        0.0,
        (far + near) / (near - far),
        -1.0, //
        0.0,
        0.0,
        2.0 * far * near / (near - far),
        0.0,
    ];
    // Rotation of −90° about X (looking down), at the head.
    let transform = [
        1.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, -1.0, 0.0, //
        0.0, 1.0, 0.0, 0.0, //
        HEAD[0], HEAD[1], HEAD[2], 1.0,
    ];
    let identity: [f32; 16] = std::array::from_fn(|i| if i % 5 == 0 { 1.0 } else { 0.0 });
    let mut matrices = identity.to_vec();
    matrices.extend_from_slice(&projection);
    matrices.extend_from_slice(&transform);
    Depth {
        data,
        width,
        height,
        matrices,
    }
}

/// A copy of the tracker's output record.
pub fn output(tracker: &WasmTracker) -> Vec<f32> {
    let len = out::LEN;
    let ptr = tracker.output_ptr().expect("output pointer");
    // SAFETY: the record is `len` floats owned by the tracker, which outlives this copy.
    unsafe { std::slice::from_raw_parts(ptr, len) }.to_vec()
}

/// (rotations, joints, evidence) of an output record.
pub fn body(o: &[f32]) -> (&[f32], &[f32], &[f32]) {
    let at = |offset: usize, n: usize| &o[offset..offset + n];
    let j = NUM_JOINTS;
    (
        at(out::ROTATIONS, j * 4),
        at(out::JOINTS, j * 3),
        at(out::EVIDENCE, j),
    )
}

fn joint(joints: &[f32], j: usize) -> [f32; 3] {
    [joints[3 * j], joints[3 * j + 1], joints[3 * j + 2]]
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// A plausible standing body for the input of `poses(t)`: finite, unit local rotations, the
/// head joint under the headset, the wrists on the controllers (when tracked), legs below
/// the pelvis.
pub fn assert_plausible(o: &[f32], t: f64, left_tracked: bool, what: &str) {
    let (rotations, joints, evidence) = body(o);
    assert!(
        o.iter().all(|v| v.is_finite()),
        "{what}: a value is not finite"
    );
    for q in rotations.chunks(4) {
        let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((n - 1.0).abs() < 1e-3, "{what}: rotation of length {n}");
    }
    assert!(
        evidence.iter().all(|e| (0.0..=1.0).contains(e)),
        "{what}: evidence out of [0, 1]"
    );
    let p = poses(t);
    // Canonical order: 0 pelvis, 1/2 hips, 4/5 knees, 7/8 ankles, 15 head, 20/21 wrists.
    let head = joint(joints, 15);
    assert!(
        distance(head, HEAD) < 0.2,
        "{what}: head joint {head:?}, headset {HEAD:?}"
    );
    let controllers = [[p[7], p[8], p[9]], [p[14], p[15], p[16]]];
    for (side, (wrist, c)) in [20, 21].iter().zip(controllers).enumerate() {
        if side == 0 && !left_tracked {
            continue;
        }
        let w = joint(joints, *wrist);
        // The grip pose is offset from the wrist; the wrist is pinned to it by arm IK.
        assert!(
            distance(w, c) < 0.15,
            "{what}: wrist {w:?}, controller {c:?}"
        );
    }
    let pelvis = joint(joints, 0);
    assert!(
        (0.6..1.3).contains(&pelvis[1]),
        "{what}: pelvis at {pelvis:?}"
    );
    for knee_ankle in [[4, 7], [5, 8]] {
        let [knee, ankle] = knee_ankle.map(|j| joint(joints, j));
        assert!(
            ankle[1] < knee[1] && knee[1] < pelvis[1] && ankle[1] < 0.4,
            "{what}: knee {knee:?}, ankle {ankle:?}, pelvis {pelvis:?}"
        );
    }
}

/// Display frames at 72 Hz: the model runs at 60 Hz, so some calls run no model frame.
pub fn time(frame: usize) -> f64 {
    frame as f64 / 72.0
}

/// A call that must fail.
type BadCall = Box<dyn Fn(&mut WasmTracker) -> Result<(), JsError>>;

/// Every input error the JS API documents, each naming its field, and the tracker still
/// tracking after each one.
pub fn check_bad_inputs(tracker: &mut WasmTracker) {
    let mut frame = 0;
    let mut ok = |tracker: &mut WasmTracker, what: &str| {
        tracker
            .track(time(frame), &poses(time(frame)), 3)
            .unwrap_or_else(|e| panic!("valid frame after {what}: {}", message(e)));
        assert_plausible(&output(tracker), time(frame), true, what);
        frame += 1;
    };
    for _ in 0..40 {
        ok(tracker, "warm-up");
    }
    let t = time(100);
    let cases: Vec<(&str, BadCall, &str)> = vec![
        (
            "NaN head position",
            Box::new(move |tr| {
                let mut p = poses(t);
                p[1] = f32::NAN;
                tr.track(t, &p, 3)
            }),
            "head.position[1] is NaN",
        ),
        (
            "infinite right orientation",
            Box::new(move |tr| {
                let mut p = poses(t);
                p[14 + 6] = f32::INFINITY;
                tr.track(t, &p, 3)
            }),
            "right.orientation[3] is inf",
        ),
        (
            "zero quaternion",
            Box::new(move |tr| {
                let mut p = poses(t);
                p[3..7].fill(0.0);
                tr.track(t, &p, 3)
            }),
            "head.orientation has length 0",
        ),
        (
            "far-away position",
            Box::new(move |tr| {
                let mut p = poses(t);
                p[7] = 1e9;
                tr.track(t, &p, 3)
            }),
            "left.position",
        ),
        (
            "wrong pose packing",
            Box::new(move |tr| tr.track(t, &poses(t)[..20], 3)),
            "packed poses have 20 values",
        ),
        (
            "NaN time",
            Box::new(move |tr| tr.track(f64::NAN, &poses(t), 3)),
            "time is NaN",
        ),
        (
            // Less than 0.5 s before the previous frame (about 0.6 s): out of order. Further
            // back would start a new session.
            "time going backwards",
            Box::new(|tr| tr.track(0.3, &poses(0.3), 3)),
            "before the previous frame",
        ),
        (
            "a time no clock gives",
            Box::new(|tr| tr.track(1e12, &poses(1.0), 3)),
            "time is 1000000000000 s, beyond",
        ),
        (
            "points not a multiple of 3",
            Box::new(move |tr| tr.track_points(t, &poses(t), 3, &[0.0; 7])),
            "depth.points has 7 values",
        ),
        (
            "depth of the wrong size",
            Box::new(move |tr| {
                let d = depth(8, 8);
                tr.track_depth_f32(t, &poses(t), 3, &d.data[..63], 8, 8, 1.0, &d.matrices)
            }),
            "depth.data has 63 values, but width × height = 8 × 8",
        ),
        (
            "bad rawValueToMeters",
            Box::new(move |tr| {
                let d = depth(8, 8);
                tr.track_depth_f32(t, &poses(t), 3, &d.data, 8, 8, -1.0, &d.matrices)
            }),
            "depth.rawValueToMeters is -1",
        ),
        (
            "singular projection",
            Box::new(move |tr| {
                let mut d = depth(8, 8);
                d.matrices[16..32].fill(0.0);
                tr.track_depth_f32(t, &poses(t), 3, &d.data, 8, 8, 1.0, &d.matrices)
            }),
            "depth.projectionMatrix is not invertible",
        ),
        (
            "NaN in a matrix",
            Box::new(move |tr| {
                let mut d = depth(8, 8);
                d.matrices[40] = f32::NAN;
                tr.track_depth_f32(t, &poses(t), 3, &d.data, 8, 8, 1.0, &d.matrices)
            }),
            "depth.transform[8] is NaN",
        ),
        (
            "wrong matrix packing",
            Box::new(move |tr| {
                let d = depth(8, 8);
                tr.track_depth_f32(t, &poses(t), 3, &d.data, 8, 8, 1.0, &d.matrices[..47])
            }),
            "packed depth matrices have 47 values",
        ),
        (
            "u16 depth of the wrong size",
            Box::new(move |tr| {
                let d = depth(8, 8);
                tr.track_depth_u16(t, &poses(t), 3, &[1000; 10], 8, 8, 0.001, &d.matrices)
            }),
            "depth.data has 10 values",
        ),
    ];
    for (what, call, expected) in cases {
        let before = output(tracker);
        let m = error_of(call(tracker), what);
        assert!(
            m.contains(expected),
            "{what}: message `{m}` lacks `{expected}`"
        );
        assert_eq!(
            output(tracker),
            before,
            "{what}: the error changed the output"
        );
        ok(tracker, what);
    }
}

/// The edge cases that are not errors: each gives a plausible body.
pub fn check_edge_inputs(tracker: &mut WasmTracker) {
    let mut frame = 0;
    let mut next = || {
        frame += 1;
        time(frame)
    };
    for _ in 0..40 {
        let t = next();
        tracker.track(t, &poses(t), 3).unwrap();
    }
    let t = next();
    tracker.track(t, &poses(t), 2).unwrap();
    assert_plausible(&output(tracker), t, false, "lost left controller");
    let t = next();
    tracker.track_points(t, &poses(t), 3, &[]).unwrap();
    assert_plausible(&output(tracker), t, true, "no depth points");
    let t = next();
    let d = depth(0, 0);
    d.track(tracker, t).unwrap();
    assert_plausible(&output(tracker), t, true, "an empty depth frame");
    let t = next();
    let d = depth(1000, 1000);
    d.track(tracker, t).unwrap();
    assert_plausible(&output(tracker), t, true, "1 000 000 depth pixels");
    let t = next();
    let raw: Vec<u16> = d.data[..160 * 160]
        .iter()
        .map(|m| (m * 1000.0) as u16)
        .collect();
    tracker
        .track_depth_u16(t, &poses(t), 3, &raw, 160, 160, 0.001, &d.matrices)
        .unwrap();
    assert_plausible(&output(tracker), t, true, "unsigned-short depth");
    tracker.reset().unwrap();
    // After a reset time may start again from zero.
    tracker.track(0.0, &poses(0.0), 3).unwrap();
    assert_plausible(&output(tracker), 0.0, true, "after reset");
}
