//! What several test files share: a small synthetic campaign made once per
//! test binary, and a folder copy.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use spaghetti::synth::{self, SynthConfig};

/// A two-run campaign (90 and 360 mm/s, 120 mm), made once.
pub fn template() -> &'static Path {
    static T: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &T.get_or_init(|| {
        let mut cfg = SynthConfig::default();
        cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
        cfg.campaign.repeats = 1;
        cfg.rig.extrusion_length_mm = 120.0;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("campaign");
        synth::write_campaign(&cfg, 9, "test", &root, &spaghetti::pipeline::Silent).unwrap();
        (dir, root)
    })
    .1
}

pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}
