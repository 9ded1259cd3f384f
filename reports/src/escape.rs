//! Escaping of text that comes from recordings (names, notes, metadata, warnings) and number formatting.

/// Escapes text for HTML element content and quoted attribute values.
pub(crate) fn html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Escapes text for a Markdown table cell or paragraph: HTML is neutralised (Markdown renderers pass raw
/// HTML through), Markdown syntax is backslash-escaped, and line breaks become spaces so a cell stays in
/// its row.
pub(crate) fn markdown(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    // `# `, `- ` or `+ ` at the start would make a heading or a list item (`-0.5` would not).
    let mut chars = text.chars();
    if matches!(chars.next(), Some('#' | '-' | '+')) && chars.next().is_none_or(char::is_whitespace) {
        out.push('\\');
    }
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '\n' | '\r' => out.push(' '),
            '\\' | '`' | '*' | '_' | '[' | ']' | '|' | '~' => {
                out.push('\\');
                out.push(c);
            }
            c => out.push(c),
        }
    }
    out
}

/// A number with about four significant digits, in scientific notation when large or small.
pub(crate) fn num(v: f64) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "∞".into() } else { "−∞".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let magnitude = v.abs().log10().floor();
    if !(-3.0..6.0).contains(&magnitude) {
        return format!("{v:.3e}");
    }
    let decimals = (3.0 - magnitude).clamp(0.0, 6.0) as usize;
    format!("{v:.decimals$}")
}

/// An optional number, `–` when absent.
pub(crate) fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), num)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn html_escapes_markup_and_quotes() {
        assert_eq!(
            html(r#"<a href="x">&'"#),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }

    #[test]
    fn markdown_neutralises_html_tables_and_links() {
        assert_eq!(markdown("<b>|[x](y)\nz"), r"&lt;b&gt;\|\[x\](y) z");
        assert_eq!(markdown("# a_b"), r"\# a\_b");
        assert_eq!(markdown("-0.5"), "-0.5");
    }

    #[test]
    fn numbers_keep_four_digits() {
        assert_eq!(num(12345.678), "12346");
        assert_eq!(num(0.0123456), "0.01235");
        assert_eq!(num(2.5e6), "2.500e6");
        assert_eq!(num(f64::NAN), "NaN");
    }
}
