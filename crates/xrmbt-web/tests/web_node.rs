//! wasm-bindgen-test in Node: the bindings the npm package calls, on the bundled model, CPU
//! backend. `scripts/test.sh` runs it: `cargo test -p xrmbt-web --target wasm32-unknown-unknown
//! --test web_node` (the runner is set in `.cargo/config.toml`).
#![cfg(target_arch = "wasm32")]

mod wasm;

use wasm::*;
use wasm_bindgen_test::wasm_bindgen_test;
use xrmbt_web::{create_webgpu_tracker, has_webgpu, WasmTracker};

#[wasm_bindgen_test]
fn tracks_a_session_with_depth() {
    let mut tracker = WasmTracker::new(&model_files(), true, 1).unwrap();
    assert!(tracker.uses_depth().unwrap());
    let d = depth(160, 160);
    for frame in 0..120 {
        let t = time(frame);
        d.track(&mut tracker, t).unwrap();
        assert_plausible(&output(&tracker), t, true, &format!("frame {frame}"));
    }
}

#[wasm_bindgen_test]
fn bad_inputs_are_errors_that_name_the_field() {
    check_bad_inputs(&mut WasmTracker::new(&model_files(), true, 1).unwrap());
}

#[wasm_bindgen_test]
fn edge_inputs_give_a_plausible_body() {
    check_edge_inputs(&mut WasmTracker::new(&model_files(), true, 1).unwrap());
}

#[wasm_bindgen_test]
fn a_broken_model_is_an_error() {
    let mut files = model_files();
    files.add("mpe.safetensors".into(), b"not safetensors".to_vec());
    let m = error_of(WasmTracker::new(&files, true, 1), "corrupt mpe.safetensors");
    assert!(m.contains("mpe"), "{m}");
    // Without depth the MPE is not needed, so the same files still make a 3-point tracker.
    let tracker = WasmTracker::new(&files, false, 1).unwrap();
    assert!(!tracker.uses_depth().unwrap());
}

/// Node has no WebGPU: creating a WebGPU tracker fails with an error (the JS wrapper's
/// `backend: 'auto'` then falls back to the CPU), never a panic.
#[wasm_bindgen_test]
async fn webgpu_without_an_adapter_is_an_error() {
    assert!(has_webgpu());
    let m = error_of(
        create_webgpu_tracker(model_files(), true, 1).await,
        "WebGPU in Node",
    );
    assert!(m.contains("no WebGPU"), "{m}");
}
