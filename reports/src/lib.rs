//! Figures and HTML/Markdown validation reports from nullstiff analysis results, including the seed
//! paper's figures.
//!
//! Main items:
//! - [`ReportInput`] (module [`input`]): what `analyze` fills — postures, measured and predicted Kx, loads,
//!   joint stiffness, the null-space optimum, metadata, recorder statistics and warnings.
//! - [`render`]: writes `report.html` (self-contained, inline SVG), `summary.md` and every figure as
//!   `figures/<name>.svg` and `.png`; returns the [`ReportFiles`].
//! - [`markdown`]: the Markdown summary alone.
//! - [`paper_figures`]: the paper's MRR-R1 Fig. 8a, 8b and 9 with both stiffness-map conventions
//!   ([`PaperFigures`]).
//!
//! ```no_run
//! use nullstiff_model::Robot;
//! use nullstiff_reports::{ReportInput, render};
//!
//! let input: ReportInput = serde_json::from_str(&std::fs::read_to_string("report-input.json")?)?;
//! let robot = Robot::preset(&input.robot)?;
//! let files = render(&input, &robot, std::path::Path::new("report"))?;
//! println!("{} with {} figures", files.html.display(), files.figures.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod error;
mod escape;
mod figure;
mod html;
pub mod input;
mod markdown;
mod paper;
mod plots;
mod report;
mod summary;

use std::path::Path;

pub use error::{ReportError, Result};
pub use input::{
    CriterionReport, JointStiffnessReport, LoadReport, OptimumInput, PostureReport, RecorderRow, ReportInput,
};
pub use markdown::markdown;
pub use paper::{PaperFigures, paper_figures};
pub use report::{FigureFiles, ReportFiles};

/// Renders the report of `input` for `robot` into `out_dir`: `report.html`, `summary.md` and
/// `figures/<name>.svg|png`. Figures the input cannot support (no optimum, redundancy > 1) are left out
/// with a note in the report.
pub fn render(input: &ReportInput, robot: &nullstiff_model::Robot, out_dir: &Path) -> Result<ReportFiles> {
    let (figures, notes) = report::figures(input, robot)?;
    report::create_dir(out_dir)?;
    let written = report::write_figures(out_dir, &figures)?;
    let html = out_dir.join("report.html");
    report::write(&html, html::page(input, &figures, &notes).as_bytes())?;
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
    let markdown_path = out_dir.join("summary.md");
    report::write(&markdown_path, md.as_bytes())?;
    Ok(ReportFiles {
        html,
        markdown: markdown_path,
        figures: written,
    })
}
