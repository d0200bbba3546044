//! Where the integration tests find the shared motion capture.

use std::path::PathBuf;

/// `$XRMBT_MOCAP_DIR`, else `../shared/data/mocap` beside the checkout; `None` (with a
/// message saying the test is skipped) where it is absent.
pub fn mocap_dir() -> Option<PathBuf> {
    let dir = std::env::var("XRMBT_MOCAP_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/mocap")
        });
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: no motion capture at {} (set XRMBT_MOCAP_DIR)",
            dir.display()
        );
        None
    }
}
