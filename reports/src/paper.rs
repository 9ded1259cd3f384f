//! The seed paper's MRR-R1 study: Fig. 8a, Fig. 8b (with the series-compliance map beside it) and Fig. 9.

use std::path::{Path, PathBuf};

use nalgebra::DVector;
use nullstiff_model::paper::{
    PAPER_POSITION_STEP, PAPER_STIFFNESS_STEP, mrr_r1_kxd, mrr_r1_start_x_m, mrr_r1_target_x_m,
    reproduce_mrr_r1,
};
use nullstiff_model::{Robot, SchemeTrajectory, offdiag_cost};

use crate::error::Result;
use crate::figure::{Figure, padded_range};
use crate::plots::landscape::Field;
use crate::plots::trajectory::{self, Trajectory};
use crate::report::{FigureFiles, create_dir, potential_field, stiffness_maps, write, write_figure};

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

/// Grid cells per axis of the paper's fields.
const PAPER_GRID: usize = 90;

/// Fig. 9 from the model's reproduction, and the trajectory itself.
pub(crate) fn trajectory_figure() -> Result<(Figure, SchemeTrajectory)> {
    let traj = reproduce_mrr_r1()?;
    let robot = Robot::preset("mrr-r1")?;
    let first = |m: &[Vec<f64>]| m.first().and_then(|r| r.first()).copied().unwrap_or(f64::NAN);
    let mut chains = Vec::with_capacity(traj.steps.len());
    for s in &traj.steps {
        let state = robot.kinematics(&DVector::from_column_slice(&s.q))?;
        let mut c: Vec<(f64, f64)> = state.joint_points_m.iter().map(|p| (p.x, p.y)).collect();
        let t = state.base_from_tcp.translation.vector;
        c.push((t.x, t.y));
        chains.push(c);
    }
    let every = (traj.steps.len() / 10).max(1);
    let mut arms: Vec<(usize, Vec<(f64, f64)>)> = chains
        .iter()
        .enumerate()
        .step_by(every)
        .map(|(i, c)| (i, c.clone()))
        .collect();
    if let Some(last) = chains.last()
        && arms.last().is_none_or(|a| a.0 + 1 != chains.len())
    {
        arms.push((chains.len() - 1, last.clone()));
    }
    let q: Vec<(f64, f64)> = traj.steps.iter().map(|s| (s.q[0], s.q[1])).collect();
    // A square window around the path, so the isolines fill the panel.
    let (r1, r2) = (
        padded_range(q.iter().map(|p| p.0), 0.0),
        padded_range(q.iter().map(|p| p.1), 0.0),
    );
    let half = 0.5 * (r1.end - r1.start).max(r2.end - r2.start) + 0.6;
    let (c1, c2) = (0.5 * (r1.start + r1.end), 0.5 * (r2.start + r2.end));
    let window = ((c1 - half)..(c1 + half), (c2 - half)..(c2 + half));
    let kxd = mrr_r1_kxd();
    let u = Field::sample(
        String::new(),
        &robot,
        PAPER_GRID,
        window.0.clone(),
        window.1.clone(),
        |j| Some(offdiag_cost(j, &kxd)),
    );
    let range = padded_range(u.values.iter().copied(), 0.0);
    let levels: Vec<f64> = (1..14)
        .map(|i| range.start + (range.end - range.start) * f64::from(i) / 14.0)
        .collect();
    let t = Trajectory {
        x_m: traj
            .steps
            .iter()
            .map(|s| s.x.first().copied().unwrap_or(f64::NAN))
            .collect(),
        kx_pinv: traj.steps.iter().map(|s| first(&s.kx_pseudo_inverse)).collect(),
        kx_series: traj.steps.iter().map(|s| first(&s.kx_series)).collect(),
        tcp_path: chains.iter().filter_map(|c| c.last().copied()).collect(),
        q,
        arms,
        x_start_m: mrr_r1_start_x_m(),
        x_target_m: mrr_r1_target_x_m(),
        kxd: kxd[(0, 0)],
        stiffness_reached_at: traj.stiffness_reached_at,
        position_reached_at: traj.position_reached_at,
        paper_steps: (PAPER_STIFFNESS_STEP, PAPER_POSITION_STEP),
        isolines: u.isolines(&levels),
        window,
    };
    let steps = |s: Option<usize>| s.map_or_else(|| "not reached".to_string(), |s| format!("step {s}"));
    let fig = crate::figure::figure!(
        "fig9-nullspace-trajectory",
        "Null-space optimisation of MRR-R1 (paper's Fig. 9)".into(),
        format!(
            "The paper's scheme (eqs. 14–22, β = 1) from x₀ = {:.3} m to x_d = {:.3} m: (a) the arm every {every} \
             steps, (b) the TCP position, (c) kx by the paper's pseudo-inverse congruence and by series \
             compliance, (d) the path over isolines of u. Stiffness reached at {}, position at {} (paper: {} \
             and {}).",
            mrr_r1_start_x_m(),
            mrr_r1_target_x_m(),
            steps(traj.stiffness_reached_at),
            steps(traj.position_reached_at),
            PAPER_STIFFNESS_STEP,
            PAPER_POSITION_STEP
        ),
        (1200, 1000),
        |root| trajectory::draw(root, &t)
    )?;
    Ok((fig, traj))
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
