//! The paper's MRR-R1 figures.

mod common;

use std::path::PathBuf;

use nullstiff_reports::paper_figures;

#[test]
fn paper_figures_writes_fig8a_8b_and_9() {
    let dir = common::out_dir("paper-mrr-r1");
    let p = paper_figures(&dir).unwrap();
    let names: Vec<&str> = [&p.fig8a, &p.fig8b, &p.fig9]
        .iter()
        .map(|f| f.name.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "fig8a-potential-field",
            "fig8b-stiffness-map",
            "fig9-nullspace-trajectory"
        ]
    );
    for f in [&p.fig8a, &p.fig8b, &p.fig9] {
        let svg = std::fs::read_to_string(&f.svg).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.len() > 10_000,
            "{}: {} bytes of SVG",
            f.name,
            svg.len()
        );
        let png = std::fs::read(&f.png).unwrap();
        let info = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap()
            .info()
            .clone();
        assert!(
            info.width >= 800 && info.height >= 600,
            "{}: {}×{}",
            f.name,
            info.width,
            info.height
        );
    }
    // Fig. 8b shows both conventions.
    let fig8b = std::fs::read_to_string(&p.fig8b.svg).unwrap();
    assert!(fig8b.contains("pseudo-inverse congruence") && fig8b.contains("series compliance"));

    let readme = std::fs::read_to_string(&p.readme).unwrap();
    assert!(readme.contains("Pseudo-inverse congruence") && readme.contains("Series compliance"));
    assert!(readme.contains("kxd/2") && readme.contains("(J₁₁⁴ + J₁₂⁴)/(J₁₁² + J₁₂²)²"));
    // The paper's qualitative result: the secondary task converges before the primary one.
    let (stiffness, position) = (p.stiffness_reached_at.unwrap(), p.position_reached_at.unwrap());
    assert!(
        stiffness < position,
        "stiffness at {stiffness}, position at {position}"
    );
    assert!(readme.contains(&format!("step {stiffness}")) && readme.contains(&format!("step {position}")));
}

#[test]
#[ignore = "writes the (git-ignored) reports/paper-mrr-r1/ folder for a look"]
fn regenerate_paper_folder() {
    paper_figures(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("paper-mrr-r1")).unwrap();
}
