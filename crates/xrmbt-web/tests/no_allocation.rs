//! A warm tracker allocates nothing per frame (DESIGN.md, "Runtime"): a counting global
//! allocator watches 300 frames with a 160 × 160 depth image each, after a warm-up.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use xrmbt_core::glam::{Mat4, Quat, Vec3};
use xrmbt_core::points::gl_projection;
use xrmbt_nn::model::load_networks_dir;
use xrmbt_web::tracker::{DepthData, DepthImage, DepthInput, PoseInput, TrackInput, Tracker};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

// Every buffer is sized at construction or by the first frames (depth scratch grows to the
// largest image seen), and the matrix product is our own packing-free kernel, so a warm
// tracker's frames touch the allocator not once — not even to format a field name.
#[test]
fn a_warm_tracker_allocates_nothing_per_frame() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pkg/models/default");
    let mut tracker = Tracker::new(load_networks_dir(&dir, true).unwrap(), 1, || 0.0);
    let (w, h) = (160, 160);
    let depth: Vec<f32> = (0..w * h).map(|i| 1.5 + 0.01 * ((i % 7) as f32)).collect();
    let quarter = std::f32::consts::FRAC_PI_2;
    let projection = gl_projection(quarter, quarter, 0.1, 100.0).to_cols_array();
    let transform =
        Mat4::from_rotation_translation(Quat::from_rotation_x(-quarter), Vec3::new(0.0, 1.6, 0.0))
            .to_cols_array();
    let pose = |p: [f32; 3]| PoseInput {
        position: p,
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let mut run = |t: usize, with_depth: bool| {
        let s = (t as f32 * 0.05).sin() * 0.2;
        let image = DepthImage {
            data: DepthData::Float32(&depth),
            width: w,
            height: h,
            raw_value_to_meters: 1.0,
            norm_depth_buffer_from_norm_view: Mat4::IDENTITY.to_cols_array(),
            projection_matrix: projection,
            transform,
        };
        let input = TrackInput {
            // 72 Hz display: some calls run a model frame, some do not.
            time: t as f64 / 72.0,
            head: pose([0.0, 1.65, 0.0]),
            left: (!t.is_multiple_of(50)).then(|| pose([-0.25, 1.1 + s, -0.25])),
            right: Some(pose([0.25, 1.1 - s, -0.25])),
            depth: if with_depth {
                DepthInput::Image(image)
            } else {
                DepthInput::None
            },
        };
        tracker.track(&input).unwrap();
    };
    for t in 0..200 {
        run(t, !t.is_multiple_of(5));
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for t in 200..500 {
        run(t, !t.is_multiple_of(5));
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(
        allocations, 0,
        "{allocations} allocations in 300 warm frames"
    );
}
