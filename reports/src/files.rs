//! Writing the report's and the paper's files: folders, bytes, and each figure as SVG and PNG.

use std::path::{Path, PathBuf};

use crate::error::{ReportError, Result};
use crate::figure::Figure;

/// The files of one figure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FigureFiles {
    /// File stem, e.g. `robot`.
    pub name: String,
    /// Heading in the report.
    pub title: String,
    /// The SVG file.
    pub svg: PathBuf,
    /// The PNG file.
    pub png: PathBuf,
}

/// What [`render`](crate::render) wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportFiles {
    /// `report.html`.
    pub html: PathBuf,
    /// `summary.md`.
    pub markdown: PathBuf,
    /// Every figure, in report order (each also inline in the HTML).
    pub figures: Vec<FigureFiles>,
    /// `foxglove-layout.json`, when the input names the recording's topics.
    pub foxglove_layout: Option<PathBuf>,
}

/// Writes the figures' SVG and PNG files under `dir/figures/`.
pub(crate) fn write_figures(dir: &Path, figures: &[Figure]) -> Result<Vec<FigureFiles>> {
    figures.iter().map(|f| write_figure(dir, f)).collect()
}

/// Writes one figure's SVG and PNG files under `dir/figures/`.
pub(crate) fn write_figure(dir: &Path, f: &Figure) -> Result<FigureFiles> {
    let fig_dir = dir.join("figures");
    create_dir(&fig_dir)?;
    let svg = fig_dir.join(format!("{}.svg", f.name));
    let png = fig_dir.join(format!("{}.png", f.name));
    write(&svg, f.svg.as_bytes())?;
    write(&png, &f.png)?;
    Ok(FigureFiles {
        name: f.name.clone(),
        title: f.title.clone(),
        svg,
        png,
    })
}

/// Creates a folder and its parents.
pub(crate) fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a whole file.
pub(crate) fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}
