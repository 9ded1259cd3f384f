//! A `--robot` file from disk, as every binary reads it: a robot file (TOML) or a bare URDF (by its
//! name or its XML start), and the robot built from it, link inertials included.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let dir = std::env::temp_dir().join(format!("nullstiff-fuzz-robot-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    for name in ["arm.urdf", "arm.toml"] {
        let path = dir.join(name);
        if std::fs::write(&path, bytes).is_ok() {
            let _ = nullstiff_model::RobotDescription::read(&path.to_string_lossy());
        }
    }
});
