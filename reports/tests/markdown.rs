//! Snapshot of the Markdown summary (dates and paths redacted).

mod common;

#[test]
fn summary_markdown_snapshot() {
    let (input, _) = common::fixture("sia10f-planar");
    let md = nullstiff_reports::markdown(&input);
    insta::with_settings!({filters => vec![
        (r"(/[\w.\-]+)+\.mcap", "[path]"),
        (r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z?", "[date]"),
    ]}, {
        insta::assert_snapshot!(md);
    });
}
