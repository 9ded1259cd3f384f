//! The self-contained HTML report: inline CSS and SVG, no network assets.

use std::fmt::Write as _;

use crate::escape::html as esc;
use crate::figure::Figure;
use crate::input::ReportInput;
use crate::summary::{Section, Table, sections};

const CSS: &str = "body{font-family:sans-serif;max-width:1280px;margin:2em auto;padding:0 1em;color:#222;line-height:1.4}\
table{border-collapse:collapse;margin:0.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;\
vertical-align:top;font-size:0.9em}th{background:#f2f2f2}caption{text-align:left;font-weight:bold;padding:4px 0}\
figure{margin:1.5em 0}figure svg{max-width:100%;height:auto;border:1px solid #eee}\
figcaption{font-size:0.9em;color:#444}.warn{background:#fff4e0;border-left:4px solid #e69f00;padding:0.3em 1em}\
nav a{margin-right:1em}code{font-size:0.9em}";

/// Counts the inline SVGs that have a size after layout and the script errors, for headless checks:
/// `data-figures` and `data-errors` on `<body>` in the dumped DOM.
const CHECK_SCRIPT: &str = "(function(){function count(){var n=0;document.querySelectorAll('svg').forEach(\
function(s){var r=s.getBoundingClientRect();if(r.width>0&&r.height>0){n++;}});\
document.body.dataset.figures=String(n);document.body.dataset.errors=String(window.__reportErrors||0);}\
count();window.addEventListener('load',count);})();";

/// Registered first so errors anywhere in the page are counted.
const ERROR_SCRIPT: &str = "window.__reportErrors=0;window.onerror=function(){window.__reportErrors+=1;\
if(document.body){document.body.dataset.errors=String(window.__reportErrors);}};";

fn table(out: &mut String, t: &Table) {
    out.push_str("<table>");
    if !t.caption.is_empty() {
        let _ = write!(out, "<caption>{}</caption>", esc(&t.caption));
    }
    out.push_str("<thead><tr>");
    for h in &t.headers {
        let _ = write!(out, "<th>{}</th>", esc(h));
    }
    out.push_str("</tr></thead><tbody>");
    for row in &t.rows {
        out.push_str("<tr>");
        for c in row {
            let _ = write!(out, "<td>{}</td>", esc(c));
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table>\n");
}

fn section(out: &mut String, s: &Section) {
    let _ = writeln!(out, "<section id=\"{}\"><h2>{}</h2>", s.id, esc(&s.title));
    // A warning section without items (recorder gaps) flags its summary paragraph instead.
    let class = if s.warn && s.items.is_empty() {
        " class=\"warn\""
    } else {
        ""
    };
    for p in &s.paragraphs {
        let _ = writeln!(out, "<p{class}>{}</p>", esc(p));
    }
    if !s.items.is_empty() {
        let class = if s.warn { " class=\"warn\"" } else { "" };
        let _ = write!(out, "<ul{class}>");
        for i in &s.items {
            let _ = write!(out, "<li>{}</li>", esc(i));
        }
        out.push_str("</ul>\n");
    }
    for t in &s.tables {
        table(out, t);
    }
    out.push_str("</section>\n");
}

/// The SVG as plotters writes it, minus anything before `<svg` (an XML declaration would be invalid
/// inside HTML).
fn inline_svg(svg: &str) -> &str {
    svg.find("<svg").map_or(svg, |i| &svg[i..])
}

/// The whole page.
pub(crate) fn page(input: &ReportInput, figures: &[Figure], notes: &[String]) -> String {
    let mut out = String::with_capacity(figures.iter().map(|f| f.svg.len()).sum::<usize>() + 64 * 1024);
    let title = if input.title.is_empty() {
        "Stiffness validation report"
    } else {
        &input.title
    };
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
<title>{}</title><style>{CSS}</style><script>{ERROR_SCRIPT}</script></head>\n<body>\n<h1>{}</h1>\n",
        esc(title),
        esc(title)
    );
    let secs = sections(input);
    out.push_str("<nav>");
    for s in &secs {
        let _ = write!(out, "<a href=\"#{}\">{}</a>", s.id, esc(&s.title));
    }
    out.push_str("<a href=\"#figures\">Figures</a></nav>\n");
    for s in &secs {
        section(&mut out, s);
    }
    out.push_str("<section id=\"figures\"><h2>Figures</h2>\n");
    for n in notes {
        let _ = writeln!(out, "<p>{}</p>", esc(n));
    }
    for f in figures {
        let _ = write!(
            out,
            "<figure id=\"fig-{}\"><h3>{}</h3>\n{}\n<figcaption>{} Files: <code>figures/{}.svg</code>, \
<code>figures/{}.png</code>.</figcaption></figure>\n",
            esc(&f.name),
            esc(&f.title),
            inline_svg(&f.svg),
            esc(&f.caption),
            esc(&f.name),
            esc(&f.name)
        );
    }
    out.push_str("</section>\n");
    let _ = write!(out, "<script>{CHECK_SCRIPT}</script>\n</body></html>\n");
    out
}
