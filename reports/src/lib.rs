//! Figures and HTML/Markdown validation reports from nullstiff analysis results, including the seed
//! paper's figures.
//!
//! Main items:
//! - [`ReportInput`] (module [`input`]): what `analyze` fills — the analysis results
//!   ([`nullstiff_schemas::results::Comparison`]: postures, measured and predicted Kx, loads, joint
//!   stiffness, the null-space optimum, warnings) and what only the report shows (title, files, trial
//!   metadata, recorder statistics, joint names, nominal and true joint stiffness).
//! - [`render`]: writes `report.html` (self-contained, inline SVG), `summary.md`, every figure as
//!   `figures/<name>.svg` and `.png`, and `foxglove-layout.json` for the recording; returns the
//!   [`ReportFiles`].
//! - [`foxglove_layout`]: the Foxglove layout ([`FoxgloveLayout`]) of a recording's topics
//!   ([`RecordingTopics`]).
//! - [`markdown`]: the Markdown summary alone.
//! - [`paper_figures`]: the paper's MRR-R1 Fig. 8a, 8b and 9 with both stiffness-map conventions
//!   ([`PaperFigures`]).
//!
//! ```no_run
//! use nullstiff_model::Robot;
//! use nullstiff_reports::{ReportInput, render};
//!
//! let input: ReportInput = serde_json::from_str(&std::fs::read_to_string("report-input.json")?)?;
//! let robot = Robot::preset(&input.comparison.robot)?;
//! let files = render(&input, &robot, std::path::Path::new("report"))?;
//! println!("{} with {} figures", files.html.display(), files.figures.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod error;
mod escape;
mod figure;
mod files;
pub mod foxglove_layout;
mod html;
pub mod input;
mod markdown;
mod paper;
mod paper_figures;
mod plots;
mod report;
mod summary;

use std::path::Path;

pub use error::{ReportError, Result};
pub use files::{FigureFiles, ReportFiles};
pub use foxglove_layout::{FoxgloveLayout, RecordingTopics};
pub use input::{RecorderRow, ReportInput};
pub use markdown::markdown;
pub use paper::{PaperFigures, paper_figures};

/// Renders the report of `input` for `robot` into `out_dir`: `report.html`, `summary.md`,
/// `figures/<name>.svg|png` and, when `input` has the recording's topics, `foxglove-layout.json`. Figures the input cannot support (no optimum, redundancy > 1) are left out
/// with a note in the report.
pub fn render(input: &ReportInput, robot: &nullstiff_model::Robot, out_dir: &Path) -> Result<ReportFiles> {
    let (figures, notes) = report::figures(input, robot)?;
    files::create_dir(out_dir)?;
    let written = files::write_figures(out_dir, &figures)?;
    let html = out_dir.join("report.html");
    files::write(&html, html::page(input, &figures, &notes).as_bytes())?;
    let mut md = markdown(input);
    md.push_str("## Figures\n\n");
    for f in &written {
        md.push_str(&format!(
            "- {}: [SVG](figures/{}.svg), [PNG](figures/{}.png)\n",
            f.title, f.name, f.name
        ));
    }
    for n in &notes {
        md.push_str(&format!("\n{n}\n"));
    }
    let foxglove_layout = match &input.recording_topics {
        Some(topics) => {
            md.push_str(&foxglove_layout::summary(topics));
            Some(foxglove_layout::write(out_dir, topics)?)
        }
        None => None,
    };
    let markdown_path = out_dir.join("summary.md");
    files::write(&markdown_path, md.as_bytes())?;
    Ok(ReportFiles {
        html,
        markdown: markdown_path,
        figures: written,
        foxglove_layout,
    })
}
