//! The seed paper's MRR-R1 study: Fig. 8a, Fig. 8b (with the series-compliance map beside it) and Fig. 9.

use std::path::{Path, PathBuf};

use nullstiff_model::paper::{PAPER_POSITION_STEP, PAPER_STIFFNESS_STEP, mrr_r1_kxd};
use nullstiff_model::{Robot, SchemeTrajectory};

use crate::error::Result;
use crate::files::{FigureFiles, create_dir, write, write_figure};
use crate::paper_figures::{PAPER_GRID, potential_field, stiffness_maps, trajectory_figure};

/// What [`paper_figures`](crate::paper_figures) wrote, and where the reproduction converged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PaperFigures {
    /// Fig. 8a: the potential field u(q₁, q₂) with stream lines of −∇u.
    pub fig8a: FigureFiles,
    /// Fig. 8b: the TCP stiffness map by pseudo-inverse congruence, beside series compliance.
    pub fig8b: FigureFiles,
    /// Fig. 9: the null-space trajectory.
    pub fig9: FigureFiles,
    /// `README.md` of the folder, stating both stiffness-map conventions and the convergence steps.
    pub readme: PathBuf,
    /// Step from which kx stays at kxd (the paper reports 241).
    pub stiffness_reached_at: Option<usize>,
    /// Step from which x stays at x_d (the paper reports 359).
    pub position_reached_at: Option<usize>,
}

/// Reproduces the paper's MRR-R1 figures into `out_dir` (usually `reports/paper-mrr-r1/`): Fig. 8a, 8b
/// and 9 as SVG and PNG under `figures/`, and a `README.md` that states both stiffness-map conventions.
pub fn paper_figures(out_dir: &Path) -> Result<PaperFigures> {
    let robot = Robot::preset("mrr-r1")?;
    let kxd = mrr_r1_kxd();
    let fig8a = potential_field(&robot, &kxd, PAPER_GRID, Vec::new(), "fig8a-potential-field")?;
    let fig8b = stiffness_maps(&robot, &kxd, PAPER_GRID, Vec::new(), "fig8b-stiffness-map")?;
    let (fig9, traj) = trajectory_figure()?;
    create_dir(out_dir)?;
    let (fig8a, fig8b, fig9) = (
        write_figure(out_dir, &fig8a)?,
        write_figure(out_dir, &fig8b)?,
        write_figure(out_dir, &fig9)?,
    );
    let readme = out_dir.join("README.md");
    write(&readme, readme_text(&traj).as_bytes())?;
    Ok(PaperFigures {
        fig8a,
        fig8b,
        fig9,
        readme,
        stiffness_reached_at: traj.stiffness_reached_at,
        position_reached_at: traj.position_reached_at,
    })
}

fn readme_text(traj: &SchemeTrajectory) -> String {
    let step = |s: Option<usize>| s.map_or_else(|| "not reached".to_string(), |s| s.to_string());
    format!(
        "# The seed paper's MRR-R1 figures, reproduced\n\n\
Petrović, Lukić & Danilov (2015), planar 2R arm, task x only, l₁ = l₂ = 0.306 m, kxd = {kxd} N/m.\n\
Written by `nullstiff_reports::paper_figures` (regenerate rather than edit).\n\n\
| figure | files | content |\n|---|---|---|\n\
| Fig. 8a | `figures/fig8a-potential-field.svg`, `.png` | u(q₁, q₂) = kxd·\\|J₁₁ J₁₂\\| over [−π, π]², stream lines of −∇u |\n\
| Fig. 8b | `figures/fig8b-stiffness-map.svg`, `.png` | TCP stiffness from K_j = diag(Jᵀ kxd J): pseudo-inverse congruence (left), series compliance (right) |\n\
| Fig. 9 | `figures/fig9-nullspace-trajectory.svg`, `.png` | TCP motion, position and stiffness against step, joint-space path over isolines of u |\n\n\
## Two stiffness-map conventions\n\n\
- **Pseudo-inverse congruence** (the paper's eq. 17, used for its Fig. 8b and 9): Kx = J⁺ᵀ K_j J⁺. With \
K_j = diag(Jᵀ kxd J) it gives kx = kxd·(J₁₁⁴ + J₁₂⁴)/(J₁₁² + J₁₂²)², which equals kxd exactly where the \
off-diagonal term J₁₁J₁₂ vanishes and kxd/2 where |J₁₁| = |J₁₂|.\n\
- **Series compliance** (physical: rigid links, elastic joints): Cx = J K_j⁻¹ Jᵀ, Kx = Cx⁻¹. With the same \
K_j it gives kxd/2 at almost every posture (undefined where a Jacobian column vanishes).\n\
- The two coincide only when n = m. Fig. 8b draws both on one colour scale; Fig. 9(c) draws both along \
the trajectory. The paper's convergence claim (kx → kxd) holds for the pseudo-inverse form only.\n\n\
## Convergence\n\n\
| quantity | this reproduction | paper |\n|---|---|---|\n\
| kx reaches kxd (pseudo-inverse congruence) | step {} | step {PAPER_STIFFNESS_STEP} |\n\
| x reaches x_d | step {} | step {PAPER_POSITION_STEP} |\n\n\
The paper leaves the start posture on x = x₀ and the primary-task gain open; see \
`nullstiff_model::paper` for the values used.\n",
        step(traj.stiffness_reached_at),
        step(traj.position_reached_at),
        kxd = crate::escape::num(nullstiff_model::paper::MRR_R1_KXD_N_PER_M),
    )
}
