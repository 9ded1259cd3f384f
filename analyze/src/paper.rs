//! `analyze paper`: the seed paper's MRR-R1 simulation, with its reported steps beside ours.

use std::io::Write;

use std::path::PathBuf;

use nullstiff_model::paper::*;
use serde::Serialize;

use crate::error::Result;

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct PaperOptions {
    /// Print JSON instead of text.
    pub json: bool,
    /// Folder for the figures.
    pub out: PathBuf,
}

impl Default for PaperOptions {
    fn default() -> Self {
        Self {
            json: false,
            out: PathBuf::from(DEFAULT_OUT),
        }
    }
}

/// The default folder of `analyze paper --out`.
pub const DEFAULT_OUT: &str = "reports/paper-mrr-r1";

/// What the reproduction reached, beside what the paper reports.
#[derive(Debug, Clone, Serialize)]
pub struct PaperSummary {
    /// Start posture (rad).
    pub q0_rad: Vec<f64>,
    /// Start TCP x (m).
    pub x0_m: f64,
    /// Target TCP x (m).
    pub x_desired_m: f64,
    /// Gain of Δx.
    pub gain: f64,
    /// β of the adaptive scale.
    pub beta: f64,
    /// Step from which kx stays at kxd (relative 1e-3).
    pub stiffness_reached_at: usize,
    /// Step from which x stays at x_d (0.1 mm).
    pub position_reached_at: usize,
    /// The paper's stiffness step (241).
    pub paper_stiffness_step: usize,
    /// The paper's position step (359).
    pub paper_position_step: usize,
    /// Final joint posture (rad).
    pub q_final_rad: Vec<f64>,
    /// kx at the end by the paper's pseudo-inverse congruence of diag(Kq) (N/m).
    pub kx_final_pseudo_inverse_n_per_m: f64,
    /// kx at the end by series compliance of the same diagonal (N/m): kxd/2, see THEORY.md.
    pub kx_final_series_n_per_m: f64,
}

/// Runs the reproduction.
pub fn summarize() -> Result<PaperSummary> {
    let t = reproduce_mrr_r1()?;
    let last = t.steps.last().cloned().unwrap_or_else(|| t.steps[0].clone());
    let opts = mrr_r1_options();
    Ok(PaperSummary {
        q0_rad: mrr_r1_start_q().iter().copied().collect(),
        x0_m: mrr_r1_start_x_m(),
        x_desired_m: mrr_r1_target_x_m(),
        gain: opts.gain,
        beta: opts.beta,
        stiffness_reached_at: t.stiffness_reached_at.unwrap_or(usize::MAX),
        position_reached_at: t.position_reached_at.unwrap_or(usize::MAX),
        paper_stiffness_step: PAPER_STIFFNESS_STEP,
        paper_position_step: PAPER_POSITION_STEP,
        q_final_rad: last.q.clone(),
        kx_final_pseudo_inverse_n_per_m: last.kx_pseudo_inverse[0][0],
        kx_final_series_n_per_m: last.kx_series[0][0],
    })
}

/// `analyze paper`.
pub fn run(opts: &PaperOptions, out: &mut dyn Write) -> Result<()> {
    let s = summarize()?;
    let figures = nullstiff_reports::paper_figures(&opts.out)?;
    if opts.json {
        crate::commands::write_json(out, &s)?;
        return Ok(());
    }
    writeln!(out, "figures (Fig. 8a, 8b, 9) in {}", opts.out.display())?;
    for f in [&figures.fig8a, &figures.fig8b, &figures.fig9] {
        writeln!(out, "  {}: {} and {}", f.title, f.svg.display(), f.png.display())?;
    }
    writeln!(
        out,
        "  both stiffness-map conventions: {}",
        figures.readme.display()
    )?;
    writeln!(out, "MRR-R1 null-space simulation (Petrović et al. 2015, Fig. 9)")?;
    writeln!(
        out,
        "  from x0 = {:.3} m, q0 = ({:.4}, {:.4}) rad, to x_d = {:.3} m; gain {}, β = {}",
        s.x0_m, s.q0_rad[0], s.q0_rad[1], s.x_desired_m, s.gain, s.beta
    )?;
    writeln!(out, "                          ours    paper")?;
    writeln!(
        out,
        "  kx = kxd at step      {:>6}   {:>6}",
        s.stiffness_reached_at, s.paper_stiffness_step
    )?;
    writeln!(
        out,
        "  x  = x_d at step      {:>6}   {:>6}",
        s.position_reached_at, s.paper_position_step
    )?;
    writeln!(
        out,
        "  final q = ({:.4}, {:.4}) rad",
        s.q_final_rad[0], s.q_final_rad[1]
    )?;
    writeln!(
        out,
        "  final kx: {:.1} N/m by the paper's pseudo-inverse congruence J⁺ᵀ diag(Kq) J⁺ (= kxd = {:.0}),",
        s.kx_final_pseudo_inverse_n_per_m, MRR_R1_KXD_N_PER_M
    )?;
    writeln!(
        out,
        "            {:.1} N/m by series compliance (J diag(Kq)⁻¹ Jᵀ)⁻¹: the physical value is kxd/2 for n > m",
        s.kx_final_series_n_per_m
    )?;
    Ok(())
}
