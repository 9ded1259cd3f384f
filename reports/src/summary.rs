//! The report's text content, built once from the input and written as HTML or Markdown. Cells hold raw
//! text; each writer escapes it for its format.

use nalgebra::{DMatrix, DVector};
use nullstiff_schemas::results::{ComparedPosture, LoadPoint, PostureFit};

use crate::escape::{num, opt};
use crate::input::ReportInput;
use crate::plots::robot::Z95;

/// A table of raw-text cells.
#[derive(Debug, Clone, Default)]
pub(crate) struct Table {
    /// Caption above the table (raw text).
    pub(crate) caption: String,
    /// Column headers.
    pub(crate) headers: Vec<String>,
    /// Rows.
    pub(crate) rows: Vec<Vec<String>>,
}

/// A section: heading, paragraphs, bullet items, tables.
#[derive(Debug, Clone, Default)]
pub(crate) struct Section {
    /// `id` of the HTML section.
    pub(crate) id: &'static str,
    /// Heading.
    pub(crate) title: String,
    /// Paragraphs.
    pub(crate) paragraphs: Vec<String>,
    /// Bullet items.
    pub(crate) items: Vec<String>,
    /// Whether the items are warnings (highlighted in HTML).
    pub(crate) warn: bool,
    /// Tables.
    pub(crate) tables: Vec<Table>,
}

/// What the reports say about the left-out column: the only test of the model on data it was not fitted
/// to (THEORY.md, Validation).
pub(crate) const LEAVE_ONE_OUT: &str = "\"Left out\": each posture predicted (series compliance) from the \
joint stiffness identified on all the other postures, a posture the identification did not see. With an \
identified stiffness the plain prediction error is in-sample agreement, not validation.";

/// What the reports say about the two stiffness-map conventions (THEORY.md).
pub(crate) const CONVENTIONS: &str = "Predicted Kx uses series compliance, Cx = J K⁻¹ Jᵀ and Kx = Cx⁻¹ \
(rigid links, elastic joints, no load); the loaded (CCT) column adds the conservative congruence correction \
Cx = J (K − K_g)⁻¹ Jᵀ. The paper's stiffness map (its eq. 17 and Fig. 8b) uses the pseudo-inverse \
congruence Kx = J⁺ᵀ K J⁺ instead; the two agree only when n = m. For MRR-R1 with K = diag(Jᵀ kxd J), series \
compliance gives kxd/2 almost everywhere, the pseudo-inverse form kxd·(J₁₁⁴ + J₁₂⁴)/(J₁₁² + J₁₂²)².";

fn axis_names(task: &str) -> Vec<String> {
    // The task string is `x`, `xy`, `xyz` or a comma list (`x,y,rz`).
    if task.contains(',') {
        task.split(',').map(|s| s.trim().to_string()).collect()
    } else {
        task.chars().map(|c| c.to_string()).collect()
    }
}

/// Element names of the upper triangle of an m×m task stiffness, e.g. `k_xy`.
pub(crate) fn element_names(task: &str, m: usize) -> Vec<(usize, usize, String)> {
    let mut names = axis_names(task);
    if names.len() != m {
        names = (1..=m).map(|i| i.to_string()).collect();
    }
    let mut out = Vec::new();
    for i in 0..m {
        for j in i..m {
            out.push((i, j, format!("k_{}{}", names[i], names[j])));
        }
    }
    out
}

fn get(m: &DMatrix<f64>, i: usize, j: usize) -> Option<f64> {
    m.get((i, j)).copied()
}

fn list<'a>(v: impl Iterator<Item = &'a f64>) -> String {
    let parts: Vec<String> = v.map(|x| num(*x)).collect();
    format!("[{}]", parts.join(", "))
}

fn vector(v: &DVector<f64>) -> String {
    list(v.iter())
}

fn matrix(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = m.row_iter().map(|r| list(r.iter())).collect();
    format!("[{}]", rows.join(", "))
}

fn task_dim(input: &ReportInput) -> usize {
    input
        .comparison
        .postures
        .iter()
        .map(|p| p.fit.kx.nrows())
        .max()
        .unwrap_or(0)
}

/// All sections of the report, in order.
pub(crate) fn sections(input: &ReportInput) -> Vec<Section> {
    let mut out = vec![overview(input), warnings(input)];
    out.push(metadata(input));
    out.push(recorder(input));
    out.push(postures(input));
    out.push(stiffness(input));
    if let Some(h) = hysteresis(input) {
        out.push(h);
    }
    out.push(joints(input));
    if let Some(o) = optimum(input) {
        out.push(o);
    }
    if let Some(v) = verified(input) {
        out.push(v);
    }
    out
}

fn overview(input: &ReportInput) -> Section {
    let c = &input.comparison;
    let mut rows = vec![
        vec!["robot".into(), c.robot.clone()],
        vec!["task".into(), c.task.clone()],
        vec!["postures".into(), c.postures.len().to_string()],
        vec![
            "joint stiffness of the predictions".into(),
            c.joint_stiffness.source.to_string(),
        ],
    ];
    for f in &input.files {
        rows.push(vec!["file".into(), f.clone()]);
    }
    let synthetic = c.postures.iter().any(|p| p.kx_true.is_some()) || input.true_joint_stiffness.is_some();
    if synthetic {
        rows.push(vec![
            "ground truth".into(),
            "known (synthetic trial); shown beside the estimates".into(),
        ]);
    }
    Section {
        id: "overview",
        title: "Overview".into(),
        paragraphs: vec![CONVENTIONS.into()],
        tables: vec![Table {
            caption: String::new(),
            headers: vec!["item".into(), "value".into()],
            rows,
        }],
        ..Section::default()
    }
}

fn warnings(input: &ReportInput) -> Section {
    let warnings = &input.comparison.warnings;
    let mut s = Section {
        id: "warnings",
        title: "Data-quality warnings".into(),
        warn: !warnings.is_empty(),
        items: warnings.clone(),
        ..Section::default()
    };
    if warnings.is_empty() {
        s.paragraphs.push("None.".into());
    }
    s
}

fn metadata(input: &ReportInput) -> Section {
    let mut s = Section {
        id: "metadata",
        title: "Trial metadata".into(),
        ..Section::default()
    };
    for (i, records) in input.trial_metadata.iter().enumerate() {
        let file = input.files.get(i).cloned().unwrap_or_else(|| format!("file {i}"));
        s.tables.push(Table {
            caption: file,
            headers: vec!["key".into(), "value".into()],
            rows: records.iter().map(|(k, v)| vec![k.clone(), v.clone()]).collect(),
        });
    }
    if s.tables.is_empty() {
        s.paragraphs.push("No trial metadata in the files.".into());
    }
    s
}

fn recorder(input: &ReportInput) -> Section {
    let mut s = Section {
        id: "recorder",
        title: "Recorder statistics".into(),
        ..Section::default()
    };
    if input.recorder.is_empty() {
        s.paragraphs
            .push("No recorder summary (the files were not written by acquire).".into());
        return s;
    }
    let gaps: u64 = input.recorder.iter().map(|r| r.stats.sequence_gaps).sum();
    let dropped: u64 = input.recorder.iter().map(|r| r.stats.dropped).sum();
    let out_of_order: u64 = input.recorder.iter().map(|r| r.stats.out_of_order).sum();
    s.paragraphs.push(format!(
        "{gaps} sequence gaps and {dropped} dropped messages in total."
    ));
    if out_of_order > 0 {
        // A jump in the numbering hides how much was lost across it: the gap count is a lower bound.
        s.paragraphs.push(format!(
            "{out_of_order} samples out of order (sequence numbers that went backwards or jumped \
             implausibly far); losses across such a jump are not counted as gaps."
        ));
    }
    s.warn = gaps > 0 || dropped > 0 || out_of_order > 0;
    s.tables.push(Table {
        caption: String::new(),
        headers: [
            "file",
            "topic",
            "written",
            "gaps",
            "dropped",
            "flagged",
            "out of order",
        ]
        .map(String::from)
        .to_vec(),
        rows: input
            .recorder
            .iter()
            .map(|r| {
                vec![
                    r.file.clone(),
                    r.stats.topic.clone(),
                    r.stats.received.to_string(),
                    r.stats.sequence_gaps.to_string(),
                    r.stats.dropped.to_string(),
                    r.stats.flagged.to_string(),
                    r.stats.out_of_order.to_string(),
                ]
            })
            .collect(),
    });
    s
}

/// The longest a posture's holds and zero plateaus were dropped for, after their force plateau
/// began, until the TCP had settled.
fn settled_after(fit: &PostureFit) -> String {
    let longest = |f: fn(&LoadPoint) -> f64| fit.loads.iter().map(f).fold(0.0, f64::max);
    match fit.loads.is_empty() {
        true => "–".to_string(),
        false => format!(
            "{:.2} / {:.2}",
            longest(|l| l.settled_after_s),
            longest(|l| l.zero_settled_after_s)
        ),
    }
}

fn postures(input: &ReportInput) -> Section {
    let rows = input
        .comparison
        .postures
        .iter()
        .map(|p| {
            vec![
                p.fit.index.to_string(),
                p.file.clone(),
                vector(&p.fit.q),
                opt(p.self_motion_coordinate),
                num(p.fit.r2),
                num(p.fit.residual_rms_m * 1e3),
                num(p.fit.load_condition),
                if p.fit.protocol.loads.is_empty() {
                    "–".to_string()
                } else {
                    format!("{} ({})", p.fit.protocol.loads.join(", "), p.fit.protocol.sides)
                },
                num(p.fit.effective_samples),
                settled_after(&p.fit),
                num(p.error_rel),
                opt(p.error_rel_loo),
                opt(p.error_rel_true),
            ]
        })
        .collect();
    // What Kx is depends on the load set: say it once per distinct meaning.
    let mut paragraphs: Vec<String> = vec![LEAVE_ONE_OUT.into()];
    for p in &input.comparison.postures {
        let text = format!("Kx is {}.", p.fit.protocol.kx_is);
        if !p.fit.protocol.kx_is.is_empty() && !paragraphs.contains(&text) {
            paragraphs.push(text);
        }
    }
    if let Some(method) = input
        .comparison
        .postures
        .iter()
        .map(|p| p.fit.interval_method.as_str())
        .find(|m| !m.is_empty())
    {
        paragraphs.push(format!(
            "Intervals: {method}. Effective samples are the independent samples the holds are worth \
             once the noise's correlation in time is accounted for. Settled after: the longest time a \
             hold (from its force plateau) or a zero plateau (from the end of unloading) was not used \
             because the TCP was still settling."
        ));
    }
    Section {
        id: "postures",
        title: "Postures and fits".into(),
        paragraphs,
        tables: vec![Table {
            caption: String::new(),
            headers: [
                "posture",
                "file",
                "q (rad)",
                "self-motion coordinate (rad)",
                "R²",
                "residual RMS (mm)",
                "load condition",
                "loads",
                "effective samples",
                "settled after (s), holds / zeros",
                "rel. error vs prediction",
                "rel. error vs prediction, left out",
                "rel. error vs truth",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        }],
        ..Section::default()
    }
}

fn element_row(p: &ComparedPosture, i: usize, j: usize, name: &str) -> Vec<String> {
    let value = get(&p.fit.kx, i, j);
    let err = get(&p.fit.kx_stderr, i, j);
    let measured = match (value, err) {
        (Some(v), Some(e)) => format!("{} ± {}", num(v), num(Z95 * e)),
        (Some(v), None) => num(v),
        _ => "–".into(),
    };
    vec![
        p.fit.index.to_string(),
        name.to_string(),
        measured,
        opt(get(&p.kx_predicted, i, j)),
        opt(get(&p.kx_predicted_cct, i, j)),
        opt(p.kx_predicted_loo.as_ref().and_then(|k| get(k, i, j))),
        opt(p.kx_true.as_ref().and_then(|t| get(t, i, j))),
    ]
}

fn stiffness(input: &ReportInput) -> Section {
    let m = task_dim(input);
    let names = element_names(&input.comparison.task, m);
    let rows = input
        .comparison
        .postures
        .iter()
        .flat_map(|p| names.iter().map(move |(i, j, n)| element_row(p, *i, *j, n)))
        .collect();
    Section {
        id: "stiffness",
        title: "TCP stiffness: measured, predicted, truth".into(),
        paragraphs: vec!["Measured values with 95 % intervals (± 1.96 standard errors), in N/m.".into()],
        tables: vec![Table {
            caption: String::new(),
            headers: [
                "posture",
                "element",
                "measured ± 1.96 σ",
                "predicted (series)",
                "predicted (CCT)",
                "predicted (left out)",
                "truth",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        }],
        ..Section::default()
    }
}

/// Friction and backlash: what each load leaves behind, and the elastic Kx from the loops' mid-lines.
fn hysteresis(input: &ReportInput) -> Option<Section> {
    let postures = &input.comparison.postures;
    if postures.iter().all(|p| p.fit.hysteresis.is_empty()) {
        return None;
    }
    let rows = postures
        .iter()
        .flat_map(|p| {
            p.fit.hysteresis.iter().map(move |h| {
                vec![
                    p.fit.index.to_string(),
                    h.label.clone(),
                    if h.set_measured {
                        format!("{} ± {}", num(h.set_m * 1e6), num(Z95 * h.set_stderr_m * 1e6))
                    } else {
                        "not measured".to_string()
                    },
                    num(h.loop_width_m * 1e6),
                    num(h.loop_fraction * 100.0),
                    h.cause.to_string(),
                ]
            })
        })
        .collect();
    let m = task_dim(input);
    let names = element_names(&input.comparison.task, m);
    let elastic_rows = postures
        .iter()
        .filter_map(|p| p.fit.kx_elastic.as_ref().map(|e| (p, e)))
        .flat_map(|(p, e)| {
            names.iter().map(move |(i, j, n)| {
                let se = p.fit.kx_elastic_stderr.as_ref().and_then(|s| get(s, *i, *j));
                vec![
                    p.fit.index.to_string(),
                    n.clone(),
                    opt(get(&p.fit.kx, *i, *j)),
                    match (get(e, *i, *j), se) {
                        (Some(v), Some(s)) => format!("{} ± {}", num(v), num(Z95 * s)),
                        (v, _) => opt(v),
                    },
                ]
            })
        })
        .collect();
    Some(Section {
        id: "hysteresis",
        title: "Hysteresis: friction, backlash and lag".into(),
        paragraphs: vec![
            "Joint friction and backlash make the loading ramp lag and the unloading ramp lead the elastic \
             line: the ramps run a loop width apart at equal force, and the zero plateau after a load keeps \
             a set of about half the loop. The holds then give a secant Kx stiffer than the elastic one, \
             which the mid-line of the loop gives; it is shown only where it differs from the secant \
             beyond both intervals. A loop that closes, with no set above the noise, is rate-dependent \
             (viscous damping, a servo catching up with the ramp): the settled holds give the static Kx. \
             Where the set admits both, the cause is left undecided. Loops wider than 5 % of the \
             displacement are warned about."
                .into(),
        ],
        tables: vec![
            Table {
                caption: "Per load".into(),
                headers: [
                    "posture",
                    "load",
                    "set ± 1.96 σ (µm)",
                    "loop width (µm)",
                    "loop (% of displacement)",
                    "cause",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            },
            Table {
                caption: "Secant (holds) and elastic (loop mid-line) Kx, N/m".into(),
                headers: ["posture", "element", "secant", "elastic ± 1.96 σ"]
                    .map(String::from)
                    .to_vec(),
                rows: elastic_rows,
            },
        ],
        ..Section::default()
    })
}

/// How a joint at the bound c = 0 is shown: the one rule every prediction follows.
pub(crate) const AT_BOUND: &str = "at the bound c = 0: rigid in every prediction";

fn joints(input: &ReportInput) -> Section {
    let js = &input.comparison.joint_stiffness;
    let n = input.joint_names.len().max(js.values.len());
    let rows = (0..n)
        .map(|i| {
            let name = input
                .joint_names
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("joint {i}"));
            let value = js.values.get(i).copied().flatten().filter(|_| !js.is_at_bound(i));
            let err = js.stderr.get(i).copied().flatten();
            let shown = match (value, err) {
                (Some(v), Some(e)) => format!("{} ± {}", num(v), num(Z95 * e)),
                (Some(v), None) => num(v),
                (None, _) => AT_BOUND.into(),
            };
            vec![
                name,
                shown,
                opt(input
                    .nominal_joint_stiffness
                    .as_ref()
                    .and_then(|v| v.get(i).copied())),
                opt(input
                    .true_joint_stiffness
                    .as_ref()
                    .and_then(|v| v.get(i).copied())),
            ]
        })
        .collect();
    let mut paragraphs = vec![format!(
        "Source: {}. Values in N·m/rad, 95 % intervals.",
        js.source
    )];
    if let Some(id) = &js.identifiability {
        paragraphs.push(format!("Identifiability: {id}"));
        paragraphs.push(format!("Identified with {}.", id.model));
    }
    Section {
        id: "joints",
        title: "Joint stiffness".into(),
        paragraphs,
        tables: vec![Table {
            caption: String::new(),
            headers: ["joint", "value ± 1.96 σ", "nominal", "truth"]
                .map(String::from)
                .to_vec(),
            rows,
        }],
        ..Section::default()
    }
}

fn optimum(input: &ReportInput) -> Option<Section> {
    let o = input.comparison.optimum.as_ref()?;
    let rows = o
        .optima
        .iter()
        .map(|c| {
            vec![
                c.criterion.clone(),
                num(c.start_value),
                num(c.value),
                vector(&c.q),
                opt(c.self_motion_coordinate),
                matrix(&c.kx_predicted),
            ]
        })
        .collect();
    Some(Section {
        id: "optimum",
        title: "Null-space optimum".into(),
        paragraphs: vec![format!(
            "Desired TCP stiffness Kxd = {} N/m, on the self-motion of posture {}'s TCP point.",
            matrix(&o.kxd),
            input.comparison.postures.first().map_or(0, |p| p.fit.index)
        )],
        tables: vec![Table {
            caption: String::new(),
            headers: [
                "criterion",
                "at the first posture",
                "at the optimum",
                "optimal q (rad)",
                "self-motion coordinate (rad)",
                "predicted Kx (N/m)",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        }],
        ..Section::default()
    })
}

/// The optimum measured: Kxd, the prediction at the measured posture and the measurement, each with
/// its interval, and whether they agree.
fn verified(input: &ReportInput) -> Option<Section> {
    let o = input.comparison.optimum.as_ref()?;
    let v = o.verified.as_ref()?;
    let interval = |kx: &nalgebra::DMatrix<f64>, se: &nalgebra::DMatrix<f64>| {
        let rows: Vec<String> = (0..kx.nrows())
            .map(|r| {
                (0..kx.ncols())
                    .map(|c| format!("{} ± {}", num(kx[(r, c)]), num(1.96 * se[(r, c)])))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        format!("[{}]", rows.join("; "))
    };
    let yes = |b: bool| if b { "yes" } else { "no" }.to_string();
    Some(Section {
        id: "verified-optimum",
        title: "Verified optimum".into(),
        paragraphs: vec![format!(
            "{} was recorded at the optimum, {} rad from the planned posture. The prediction uses the \
             identified joint stiffness; its interval propagates the covariance of the identified \
             compliances. Intervals are 95 %.",
            v.file,
            num(v.distance_rad)
        )],
        tables: vec![Table {
            caption: String::new(),
            headers: ["", "Kx (N/m)"].map(String::from).to_vec(),
            rows: vec![
                vec!["Kxd".into(), matrix(&o.kxd)],
                vec![
                    "predicted at the measured posture".into(),
                    interval(&v.kx_predicted, &v.kx_predicted_stderr),
                ],
                vec!["measured".into(), interval(&v.kx_measured, &v.kx_measured_stderr)],
                vec![
                    "measured vs predicted".into(),
                    format!("{} %", num(100.0 * v.error_rel)),
                ],
                vec![
                    "prediction within the intervals".into(),
                    yes(v.prediction_within_interval),
                ],
                vec![
                    "measured vs Kxd".into(),
                    format!("{} %", num(100.0 * v.kxd_error_rel)),
                ],
                vec![
                    "Kxd within the measured interval".into(),
                    yes(v.kxd_within_interval),
                ],
            ],
        }],
        ..Section::default()
    })
}

#[cfg(test)]
mod verified_tests {
    use super::*;
    use nalgebra::dmatrix;
    use nullstiff_schemas::results::{Optimum, VerifiedOptimum};

    #[test]
    fn the_verified_optimum_shows_kxd_the_prediction_and_the_measurement_with_their_intervals() {
        let mut input = ReportInput::default();
        assert!(verified(&input).is_none());
        input.comparison.optimum = Some(Optimum {
            kxd: dmatrix![2.0e5, 0.0; 0.0, 1.0e5],
            verified: Some(VerifiedOptimum {
                file: "verify.mcap".into(),
                kx_predicted: dmatrix![290738.0, 27089.0; 27089.0, 70586.0],
                kx_predicted_stderr: dmatrix![400.0, 80.0; 80.0, 34.0],
                kx_measured: dmatrix![290271.0, 26786.0; 26786.0, 70490.0],
                kx_measured_stderr: dmatrix![492.0, 110.0; 110.0, 37.0],
                error_rel: 0.0021,
                prediction_within_interval: false,
                ..VerifiedOptimum::default()
            }),
            ..Optimum::default()
        });
        let section = verified(&input).unwrap_or_default();
        assert_eq!(section.title, "Verified optimum");
        let rows = &section.tables[0].rows;
        assert!(
            rows[1][1].contains("290738") && rows[1][1].contains('±'),
            "{rows:?}"
        );
        assert!(rows[2][1].contains("290271"), "{rows:?}");
        assert_eq!(rows[3][1], format!("{} %", num(0.21)));
        assert_eq!(rows[4][1], "no");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::RecorderRow;
    use nalgebra::dmatrix;
    use nullstiff_schemas::results::JointStiffness;
    use nullstiff_schemas::ros::TopicStats;

    fn input_with_loo() -> ReportInput {
        let mut input = ReportInput::default();
        input.comparison.task = "xy".into();
        input.comparison.postures = vec![
            ComparedPosture {
                fit: PostureFit {
                    index: 0,
                    kx: dmatrix![2.0, 0.5; 0.5, 3.0],
                    ..PostureFit::default()
                },
                kx_predicted_loo: Some(dmatrix![2.5, 0.25; 0.25, 3.5]),
                error_rel_loo: Some(0.125),
                ..ComparedPosture::default()
            },
            ComparedPosture {
                fit: PostureFit {
                    index: 1,
                    kx: dmatrix![2.0, 0.5; 0.5, 3.0],
                    ..PostureFit::default()
                },
                ..ComparedPosture::default()
            },
        ];
        input.comparison.joint_stiffness = JointStiffness {
            values: vec![Some(1.0e4), None],
            stderr: vec![None, None],
            at_bound: vec![1],
            compliance_covariance: None,
            ..JointStiffness::default()
        };
        input
    }

    fn column(table: &Table, header: &str) -> usize {
        table.headers.iter().position(|h| h == header).unwrap()
    }

    #[test]
    fn the_tables_show_the_left_out_prediction_and_its_error() {
        let input = input_with_loo();
        let p = postures(&input);
        let t = &p.tables[0];
        let c = column(t, "rel. error vs prediction, left out");
        assert_eq!(t.rows[0][c], num(0.125));
        assert_eq!(t.rows[1][c], opt(None));
        assert!(p.paragraphs[0].contains("did not see"));
        let s = stiffness(&input);
        let t = &s.tables[0];
        let c = column(t, "predicted (left out)");
        // Rows: posture 0's k_xx, k_xy, k_yy, then posture 1's.
        assert_eq!(t.rows[0][c], num(2.5));
        assert_eq!(t.rows[1][c], num(0.25));
        assert_eq!(t.rows[2][c], num(3.5));
        assert_eq!(t.rows[3][c], opt(None));
    }

    #[test]
    fn a_joint_at_the_bound_is_shown_as_rigid() {
        let mut input = input_with_loo();
        input.joint_names = vec!["s".into(), "u".into()];
        let t = &joints(&input).tables[0];
        assert_eq!(t.rows[0][1], num(1.0e4));
        assert_eq!(t.rows[1][1], AT_BOUND);
    }

    #[test]
    fn the_recorder_section_shows_and_warns_about_out_of_order_samples() {
        let mut input = ReportInput::default();
        input.recorder.push(RecorderRow {
            file: "a.mcap".into(),
            stats: TopicStats {
                topic: "/wrench".into(),
                received: 10,
                out_of_order: 2,
                ..TopicStats::default()
            },
        });
        let s = recorder(&input);
        assert!(s.warn, "a jump in the numbering hides losses");
        assert!(
            s.paragraphs
                .iter()
                .any(|p| p.starts_with("2 samples out of order")),
            "{:?}",
            s.paragraphs
        );
        let table = &s.tables[0];
        assert_eq!(table.headers.last().map(String::as_str), Some("out of order"));
        assert_eq!(table.rows[0].last().map(String::as_str), Some("2"));
        // Reports written before the counter existed still read, with 0.
        let old: RecorderRow = serde_json::from_str(
            r#"{"file":"a","topic":"/wrench","received":1,"gaps":0,"dropped":0,"flagged":0}"#,
        )
        .unwrap();
        assert_eq!(old.stats.out_of_order, 0);
    }
}
