//! The seed paper's figures, drawn from the model: Fig. 8a (potential field), Fig. 8b (stiffness maps)
//! and Fig. 9 (the null-space trajectory). The paper folder and the MRR-R1 report both draw them.

use nalgebra::{DMatrix, DVector};
use nullstiff_model::paper::{
    PAPER_POSITION_STEP, PAPER_STIFFNESS_STEP, mrr_r1_kxd, mrr_r1_start_x_m, mrr_r1_target_x_m,
    reproduce_mrr_r1,
};
use nullstiff_model::{
    JointStiffnessChoice, Robot, SchemeTrajectory, StiffnessMap, achieved_stiffness, offdiag_cost,
};

use crate::error::Result;
use crate::figure::{Figure, padded_range};
use crate::plots::landscape::{self, Field, FieldFigure, all_undefined, stream_lines};
use crate::plots::trajectory::{self, Trajectory};

/// Grid cells per axis of the paper's fields.
pub(crate) const PAPER_GRID: usize = 90;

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

/// Fig. 8a: u(q₁, q₂) with stream lines of −∇u.
pub(crate) fn potential_field(
    robot: &Robot,
    kxd: &DMatrix<f64>,
    grid: usize,
    points: Vec<(String, f64, f64)>,
    name: &str,
) -> Result<Figure> {
    let field = Field::sample(
        "u(q₁, q₂) = ‖offdiag(Jᵀ Kxd J)‖".into(),
        robot,
        grid,
        landscape::FULL,
        landscape::FULL,
        |j| Some(offdiag_cost(j, kxd)),
    );
    let fig = FieldFigure {
        fields: vec![field],
        colour_desc: "u (N·m/rad)".into(),
        stream_lines: stream_lines(robot, kxd, landscape::FULL, 14),
        points,
        legend_note: format!("Kxd = {} N/m", crate::escape::num(kxd.norm())),
    };
    crate::figure::figure!(
        name,
        "Potential field of the off-diagonal cost (paper's Fig. 8a)".into(),
        "The cost u(q) = ‖off-diagonal elements of Jᵀ Kxd J‖ over joint space, with stream lines of −∇u: \
         the null-space gradient step moves the posture along them."
            .into(),
        (820, 700),
        |root| landscape::draw_fields(root, &fig)
    )
}

/// Fig. 8b: the TCP stiffness from K_j = diag(Jᵀ Kxd J), by the paper's pseudo-inverse congruence and by
/// series compliance, on one colour scale.
pub(crate) fn stiffness_maps(
    robot: &Robot,
    kxd: &DMatrix<f64>,
    grid: usize,
    points: Vec<(String, f64, f64)>,
    name: &str,
) -> Result<Figure> {
    let m = kxd.nrows();
    let scalar = move |k: DMatrix<f64>| if m == 1 { k[(0, 0)] } else { k.norm() };
    let map = |title: &str, map: StiffnessMap| {
        Field::sample(title.into(), robot, grid, landscape::FULL, landscape::FULL, |j| {
            achieved_stiffness(j, kxd, &JointStiffnessChoice::RequiredDiagonal, map)
                .ok()
                .map(scalar)
        })
    };
    let pinv = map(
        "pseudo-inverse congruence J⁺ᵀ K J⁺ (paper)",
        StiffnessMap::PseudoInverseCongruence,
    );
    let series = map("series compliance (J K⁻¹ Jᵀ)⁻¹", StiffnessMap::SeriesCompliance);
    let fields: Vec<Field> = [pinv, series].into_iter().filter(|f| !all_undefined(f)).collect();
    let fig = FieldFigure {
        fields,
        colour_desc: if m == 1 {
            "kx (N/m)".into()
        } else {
            "‖Kx‖_F (N/m)".into()
        },
        stream_lines: Vec::new(),
        points,
        legend_note: format!(
            "grey: singular (K_j not positive); Kxd = {} N/m",
            crate::escape::num(kxd.norm())
        ),
    };
    crate::figure::figure!(
        name,
        "TCP stiffness map over joint space (paper's Fig. 8b, and series compliance)".into(),
        format!(
            "The TCP stiffness that monoarticular joints K_j = diag(Jᵀ Kxd J) give, by the paper's \
             pseudo-inverse congruence (left) and by series compliance (right), on one colour scale. {}",
            crate::summary::CONVENTIONS
        ),
        (1400, 700),
        |root| landscape::draw_fields(root, &fig)
    )
}
