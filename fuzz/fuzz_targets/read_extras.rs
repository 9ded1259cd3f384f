//! Metadata records and attachments of a whole file, and the typed views and robot built from them.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Ok(extras) = nullstiff_schemas::file::read_extras(bytes) else {
        return;
    };
    let _ = extras.trial();
    let _ = extras.ground_truth();
    let _ = extras.recorder_summary();
    let _ = nullstiff_model::RobotDescription::from_files(extras.robot_description_files());
});
