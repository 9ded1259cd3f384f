//! The Markdown summary.

use std::fmt::Write as _;

use crate::escape::markdown as esc;
use crate::input::ReportInput;
use crate::summary::{Table, sections};

fn table(out: &mut String, t: &Table) {
    if !t.caption.is_empty() {
        let _ = writeln!(out, "**{}**\n", esc(&t.caption));
    }
    let cells = |row: &[String]| row.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" | ");
    let _ = writeln!(out, "| {} |", cells(&t.headers));
    let _ = writeln!(out, "|{}", "---|".repeat(t.headers.len()));
    for row in &t.rows {
        let _ = writeln!(out, "| {} |", cells(row));
    }
    out.push('\n');
}

/// The Markdown summary of a report: the same tables as the HTML, without figures.
pub fn markdown(input: &ReportInput) -> String {
    let mut out = String::new();
    let title = if input.title.is_empty() {
        "Stiffness validation report"
    } else {
        &input.title
    };
    let _ = writeln!(out, "# {}\n", esc(title));
    for s in sections(input) {
        let _ = writeln!(out, "## {}\n", esc(&s.title));
        for p in &s.paragraphs {
            let _ = writeln!(out, "{}\n", esc(p));
        }
        for i in &s.items {
            let marker = if s.warn { "⚠ " } else { "" };
            let _ = writeln!(out, "- {marker}{}", esc(i));
        }
        if !s.items.is_empty() {
            out.push('\n');
        }
        for t in &s.tables {
            table(&mut out, t);
        }
    }
    out
}
