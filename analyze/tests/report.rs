//! `analyze report`: the files it writes beside `report.html`.

mod common;

use common::{keep, trial_file};
use nullstiff_analyze::commands::ReportOptions;
use nullstiff_analyze::report;
use nullstiff_datasets::TrialConfig;
use nullstiff_reports::foxglove_layout::{FoxgloveLayout, PanelConfig};

#[test]
fn the_report_writes_a_foxglove_layout_for_the_recordings_topics_beside_the_html() {
    let (path, _) = trial_file(
        "report-layout",
        "mrr-r1",
        TrialConfig {
            postures: 3,
            ..TrialConfig::default()
        },
        keep,
    );
    let out_dir = path.with_extension("report");
    let opts = ReportOptions {
        files: vec![path.clone()],
        out: out_dir.clone(),
        force: true,
        ..ReportOptions::default()
    };
    let mut printed = Vec::new();
    report::run(&opts, &mut printed).unwrap();
    let printed = String::from_utf8(printed).unwrap();
    assert!(out_dir.join("report.html").exists());
    let layout_path = out_dir.join("foxglove-layout.json");
    assert!(
        printed.contains(&format!("foxglove layout: {}", layout_path.display())),
        "{printed}"
    );
    let layout: FoxgloveLayout =
        serde_json::from_str(&std::fs::read_to_string(&layout_path).unwrap()).unwrap();
    let Some(PanelConfig::Plot(force)) = layout.config_by_id.get("Plot!force") else {
        panic!("no force plot in {:?}", layout.config_by_id.keys());
    };
    assert_eq!(force.paths[0].value, "/wrench.wrench.force.x");
    assert!(layout.config_by_id.contains_key("Plot!tcp_position"));
    assert!(layout.config_by_id.contains_key("RawMessages!trial_events"));
    // The synthetic trial has neither a displacement topic nor the recorder's counters.
    assert!(!layout.config_by_id.contains_key("Plot!tcp_displacement"));
    assert!(!layout.config_by_id.contains_key("RawMessages!recorder_stats"));
    let summary = std::fs::read_to_string(out_dir.join("summary.md")).unwrap();
    assert!(
        summary.contains("[foxglove-layout.json](foxglove-layout.json)"),
        "{summary}"
    );
    // A second report without --force refuses the folder, the layout included.
    std::fs::remove_file(out_dir.join("report.html")).unwrap();
    std::fs::remove_file(out_dir.join("summary.md")).unwrap();
    std::fs::remove_file(out_dir.join("report.json")).unwrap();
    let again = ReportOptions { force: false, ..opts };
    let err = report::run(&again, &mut Vec::new()).unwrap_err().to_string();
    assert!(err.contains("foxglove-layout.json"), "{err}");
    std::fs::remove_dir_all(&out_dir).unwrap();
}
