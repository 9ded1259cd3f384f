//! The rendered report: files, HTML structure, figures, escaping of text from the recordings.

mod common;

use std::collections::HashSet;

use common::{HOSTILE, PRESETS, QUOTES, expected_figures, fixture, out_dir};
use nullstiff_reports::{ReportError, render};
use scraper::{Html, Selector};

fn sel(s: &str) -> Selector {
    Selector::parse(s).unwrap()
}

/// Decodes a PNG and checks it is a real picture: a sensible size and more than a few colours.
fn check_png(bytes: &[u8], what: &str) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(
        info.width >= 600 && info.height >= 300,
        "{what}: {}×{} px",
        info.width,
        info.height
    );
    let colours: HashSet<&[u8]> = buf[..info.buffer_size()].chunks(3).collect();
    assert!(colours.len() > 20, "{what}: only {} colours", colours.len());
}

#[test]
fn every_figure_is_in_the_html_and_in_files() {
    for preset in PRESETS {
        let (input, robot) = fixture(preset);
        let dir = out_dir(&format!("report-{preset}"));
        let files = render(&input, &robot, &dir).unwrap();
        let names: Vec<&str> = files.figures.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, expected_figures(preset), "{preset}");

        let html = std::fs::read_to_string(&files.html).unwrap();
        let doc = Html::parse_document(&html);
        assert!(
            doc.errors.is_empty(),
            "{preset}: HTML parse errors {:?}",
            doc.errors
        );
        assert_eq!(
            doc.select(&sel("svg")).count(),
            files.figures.len(),
            "{preset}: inline SVGs"
        );
        for f in &files.figures {
            let figure = doc.select(&sel(&format!("figure#fig-{} svg", f.name))).next();
            let svg = figure.unwrap_or_else(|| panic!("{preset}: figure {} missing in the HTML", f.name));
            let size = |a: &str| {
                svg.value()
                    .attr(a)
                    .and_then(|v| v.parse::<u32>().ok())
                    .unwrap_or(0)
            };
            assert!(
                size("width") > 0 && size("height") > 0,
                "{preset}/{}: SVG without size",
                f.name
            );
            let shapes = svg.descendants().filter(|n| n.value().is_element()).count();
            assert!(shapes > 50, "{preset}/{}: only {shapes} SVG elements", f.name);

            let file_svg = std::fs::read_to_string(&f.svg).unwrap();
            assert!(
                file_svg.starts_with("<svg") && file_svg.len() > 5_000,
                "{preset}/{}: SVG file",
                f.name
            );
            check_png(&std::fs::read(&f.png).unwrap(), &format!("{preset}/{}", f.name));
        }
        // Offline: no external resources of any kind.
        for (tag, attr) in [
            ("script", "src"),
            ("link", "href"),
            ("img", "src"),
            ("image", "href"),
        ] {
            assert_eq!(
                doc.select(&sel(&format!("{tag}[{attr}]"))).count(),
                0,
                "{preset}: external {tag}"
            );
        }
        assert!(
            !html.contains("http://")
                || html.matches("http://").count()
                    == html.matches("xmlns=\"http://www.w3.org/2000/svg\"").count()
        );
        assert!(!html.contains("https://"), "{preset}: network URL in the page");

        let md = std::fs::read_to_string(&files.markdown).unwrap();
        for f in &files.figures {
            assert!(
                md.contains(&format!("figures/{}.png", f.name)),
                "{preset}: summary.md links {}",
                f.name
            );
        }
    }
}

#[test]
fn text_from_recordings_is_escaped() {
    let (input, robot) = fixture("sia10f-planar");
    let files = render(&input, &robot, &out_dir("report-escaping")).unwrap();
    let html = std::fs::read_to_string(&files.html).unwrap();
    assert!(
        !html.contains(HOSTILE),
        "raw <script> from metadata reached the HTML"
    );
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    let doc = Html::parse_document(&html);
    // Only the page's own two scripts, neither containing the injected code.
    let scripts: Vec<String> = doc.select(&sel("script")).map(|s| s.inner_html()).collect();
    assert_eq!(scripts.len(), 2);
    assert!(scripts.iter().all(|s| !s.contains("alert")));
    // The hostile text survives as text: metadata value, warning, recorder topic.
    let cells: Vec<String> = doc.select(&sel("td, li")).map(|c| c.text().collect()).collect();
    assert!(cells.iter().any(|c| c == &format!("synthetic trial {HOSTILE}")));
    assert!(
        cells.iter().any(|c| c == QUOTES),
        "ampersand and quotes round-trip"
    );
    assert!(cells.iter().any(|c| c.contains(HOSTILE) && c.contains("& more")));
    let title: String = doc.select(&sel("title")).next().unwrap().text().collect();
    assert!(title.ends_with(QUOTES));

    let md = std::fs::read_to_string(&files.markdown).unwrap();
    assert!(
        !md.contains(HOSTILE) && !md.contains("<script"),
        "raw HTML in summary.md"
    );
}

#[test]
fn a_matrix_of_the_wrong_shape_is_an_error_not_a_panic() {
    let (mut input, robot) = fixture("sia10f-planar");
    input.comparison.postures[1].fit.kx_stderr = nalgebra::dmatrix![1.0, 2.0, 3.0];
    let err = render(&input, &robot, &out_dir("report-bad-shape")).unwrap_err();
    assert!(
        matches!(
            err,
            ReportError::Shape {
                posture: 1,
                what: "kx_stderr",
                rows: 1,
                cols: 3,
                expected: 2
            }
        ),
        "{err}"
    );
    input.comparison.postures[1].fit.kx_stderr = nalgebra::DMatrix::zeros(0, 0);
    let q = &mut input.comparison.postures[0].fit.q;
    *q = q.rows(0, q.len() - 1).into_owned();
    assert!(matches!(
        render(&input, &robot, &out_dir("report-bad-q")),
        Err(ReportError::Model(_))
    ));
}

#[test]
fn a_report_without_optimum_or_loads_still_renders() {
    let (mut input, robot) = fixture("mrr-r1");
    input.comparison.optimum = None;
    for p in &mut input.comparison.postures {
        p.fit.loads.clear();
        p.kx_true = None;
    }
    let files = render(&input, &robot, &out_dir("report-minimal")).unwrap();
    let names: Vec<&str> = files.figures.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "robot",
            "force-displacement",
            "kx-comparison",
            "joint-stiffness",
            "fig9-nullspace-trajectory"
        ]
    );
    let html = std::fs::read_to_string(&files.html).unwrap();
    assert!(html.contains("No cost landscape"));
}

#[test]
#[ignore = "regenerates the committed fixtures from the model"]
fn regenerate_fixtures() {
    for preset in PRESETS {
        let input = common::build_sample(preset);
        std::fs::write(
            common::fixture_path(preset),
            serde_json::to_string_pretty(&input).unwrap(),
        )
        .unwrap();
    }
}

#[test]
fn a_3d_task_projects_the_robot_on_xy_and_xz() {
    use nalgebra::DVector;
    use nullstiff_model::{Robot, StiffnessMap, tcp_stiffness};
    use nullstiff_reports::ReportInput;
    use nullstiff_schemas::results::{ComparedPosture, Comparison, LoadPoint, PostureFit};

    let robot = Robot::preset("sia10f").unwrap();
    let k = robot.nominal_joint_stiffness.clone().unwrap();
    let postures = [
        [0.2, 0.6, 0.1, -1.2, 0.3, 0.8, 0.0],
        [-0.4, 0.4, -0.3, -1.5, 0.2, 0.5, 0.0],
    ]
    .iter()
    .enumerate()
    .map(|(index, q)| {
        let j = robot
            .kinematics(&DVector::from_column_slice(q))
            .unwrap()
            .jacobian();
        let kx = tcp_stiffness(&j, &k, StiffnessMap::SeriesCompliance).unwrap();
        let cx = kx.clone().try_inverse().unwrap();
        ComparedPosture {
            fit: PostureFit {
                index,
                q: DVector::from_column_slice(q),
                kx: &kx * 1.03,
                kx_stderr: kx.abs().scale(0.02),
                loads: (0..3)
                    .map(|a| {
                        let f = DVector::from_fn(3, |i, _| if i == a { 40.0 } else { 0.0 });
                        LoadPoint {
                            label: format!("{a}+"),
                            displacement_m: &cx * &f,
                            force_n: f,
                            ..LoadPoint::default()
                        }
                    })
                    .collect(),
                ..PostureFit::default()
            },
            kx_predicted: kx,
            ..ComparedPosture::default()
        }
    })
    .collect();
    let input = ReportInput {
        comparison: Comparison {
            robot: "sia10f".into(),
            task: "xyz".into(),
            postures,
            ..Comparison::default()
        },
        ..ReportInput::default()
    };
    let files = render(&input, &robot, &out_dir("report-sia10f-3d")).unwrap();
    let svg = std::fs::read_to_string(&files.figures[0].svg).unwrap();
    assert!(svg.contains("xy plane") && svg.contains("xz plane"));
    // Six elements of a 3×3 stiffness.
    let kx = std::fs::read_to_string(&files.figures[2].svg).unwrap();
    for e in ["k_xx", "k_xy", "k_xz", "k_yy", "k_yz", "k_zz"] {
        assert!(kx.contains(e), "{e} missing");
    }
}
