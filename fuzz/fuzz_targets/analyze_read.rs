//! The analysis read path on a whole file: walk, decode, columns, then the robot from its
//! attachments and the alignment and segmentation that follow, as `analyze fit` does.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_analyze::read::{TopicMap, read_bytes};

fuzz_target!(|bytes: &[u8]| {
    let Ok(recording) = read_bytes(bytes, "fuzz.mcap", &TopicMap::default()) else {
        return;
    };
    let _ = recording.extras.trial();
    let _ = recording.extras.ground_truth();
    let _ = recording.extras.recorder_summary();
    let _ = nullstiff_analyze::analysis::fit_recording(&recording, &Default::default());
});
