//! Where the integration tests find the shared motion capture.

use std::path::PathBuf;

/// The shared mocap folder, or `None` with a message saying the test is skipped.
pub fn mocap_dir() -> Option<PathBuf> {
    let dir = xrmbt_sim::motion::shared_mocap_dir();
    if dir.is_none() {
        eprintln!("SKIPPED: no motion capture at ../shared/data/mocap (set XRMBT_MOCAP_DIR)");
    }
    dir
}
