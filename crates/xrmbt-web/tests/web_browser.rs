//! wasm-bindgen-test in headless Chromium (SwiftShader WebGPU): the bindings the npm package
//! calls, on the bundled model, on both backends, and WebGPU against the CPU within 1e-3.
//! `scripts/test.sh` runs it: `cargo test -p xrmbt-web --target wasm32-unknown-unknown --test
//! web_browser` with chromedriver and the flags in `tests/webdriver.json`.
#![cfg(target_arch = "wasm32")]

mod wasm;

use wasm::*;
use wasm_bindgen_futures::JsFuture;
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
use xrmbt_web::{create_webgpu_tracker, WasmTracker};

wasm_bindgen_test_configure!(run_in_browser);

async fn webgpu_tracker() -> WasmTracker {
    create_webgpu_tracker(model_files(), true, 1)
        .await
        .unwrap_or_else(|e| {
            panic!(
                "no WebGPU tracker (is --enable-unsafe-webgpu set?): {}",
                message(e)
            )
        })
}

/// One display frame on a WebGPU tracker: validate, then await the GPU work.
async fn gpu_frame(tracker: &mut WasmTracker, t: f64, d: &Depth) {
    d.track(tracker, t).unwrap();
    JsFuture::from(tracker.finish_gpu()).await.unwrap();
}

#[wasm_bindgen_test]
fn cpu_bad_inputs_are_errors_that_name_the_field() {
    check_bad_inputs(&mut WasmTracker::new(&model_files(), true, 1).unwrap());
}

#[wasm_bindgen_test]
fn cpu_edge_inputs_give_a_plausible_body() {
    check_edge_inputs(&mut WasmTracker::new(&model_files(), true, 1).unwrap());
}

#[wasm_bindgen_test]
async fn webgpu_matches_the_cpu() {
    let mut gpu = webgpu_tracker().await;
    assert!(gpu.gpu_adapter().is_some());
    let mut cpu = WasmTracker::new(&model_files(), true, 1).unwrap();
    assert!(cpu.gpu_adapter().is_none());
    let d = depth(160, 160);
    let mut largest = 0.0f32;
    for frame in 0..40 {
        let t = time(frame);
        gpu_frame(&mut gpu, t, &d).await;
        d.track(&mut cpu, t).unwrap();
        let (g, c) = (output(&gpu), output(&cpu));
        assert_plausible(&g, t, true, &format!("WebGPU frame {frame}"));
        let ((gr, gj, ge), (cr, cj, ce)) = (body(&g), body(&c));
        for (a, b) in [(gr, cr), (gj, cj), (ge, ce)] {
            for (x, y) in a.iter().zip(b) {
                largest = largest.max((x - y).abs());
            }
        }
    }
    wasm_bindgen_test::console_log!(
        "WebGPU ({:?}) against the CPU over 40 frames: largest difference {largest:e}",
        gpu.gpu_adapter()
    );
    assert!(largest < 1e-3, "WebGPU and CPU differ by {largest}");
}

#[wasm_bindgen_test]
async fn webgpu_rejects_bad_input_and_keeps_tracking() {
    let mut gpu = webgpu_tracker().await;
    let d = depth(64, 64);
    for frame in 0..5 {
        gpu_frame(&mut gpu, time(frame), &d).await;
    }
    let t = time(5);
    let mut p = poses(t);
    p[0] = f32::NAN;
    let m = error_of(gpu.track(t, &p, 3), "NaN on WebGPU");
    assert!(m.contains("head.position[0] is NaN"), "{m}");
    // Nothing was queued by the failed call: finishing is a no-op, then tracking goes on.
    JsFuture::from(gpu.finish_gpu()).await.unwrap();
    gpu_frame(&mut gpu, t, &d).await;
    assert_plausible(&output(&gpu), t, true, "WebGPU after an error");
    gpu.reset().unwrap();
    gpu_frame(&mut gpu, 0.0, &d).await;
    assert_plausible(&output(&gpu), 0.0, true, "WebGPU after reset");
}
