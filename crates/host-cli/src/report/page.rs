//! The report's page: a summary table, then one section per figure; and its text templates.

use std::fmt::{Display, Write as _};

/// The report's page: one section per figure.
#[derive(Default)]
pub(super) struct Page {
    pub(super) sections: Vec<Section>,
}

/// One experiment's part of the page.
pub(super) struct Section {
    pub(super) title: String,
    /// The figure's file name, beside the page.
    pub(super) figure: String,
    /// What the thesis shows.
    pub(super) thesis: String,
    /// What was run and what it measured (its table last).
    pub(super) body: String,
    /// The key number, for the summary.
    pub(super) key: String,
    /// The thesis' counterpart, in short.
    pub(super) thesis_key: String,
}

impl Page {
    /// The page as Markdown; `quick` says so under the introduction.
    pub(super) fn markdown(&self, quick: bool) -> String {
        let mut md = fill(include_str!("text/page.md"), &[]);
        md.push_str("\n\n");
        if quick {
            md.push_str(&fill(include_str!("text/quick.md"), &[]));
            md.push_str("\n\n");
        }
        md.push_str("| experiment | measured here | the thesis |\n|---|---|---|\n");
        for s in &self.sections {
            let _ = writeln!(md, "| {} | {} | {} |", s.title, s.key, s.thesis_key);
        }
        md.push('\n');
        for s in &self.sections {
            let _ = write!(
                md,
                "## {}\n\n![{}]({})\n\n**Thesis:** {}\n\n{}\n\n",
                s.title, s.title, s.figure, s.thesis, s.body
            );
        }
        md
    }
}

/// A template of `text/` filled in: each `{name}` replaced by the value given for it, and
/// the file's final newline dropped (the page adds its own spacing).
///
/// # Panics
/// If the template names a placeholder no value is given for, or a value is given for a
/// placeholder it does not name (a template out of step with its code), or a `{` is not
/// closed.
pub(super) fn fill(template: &str, values: &[(&str, &dyn Display)]) -> String {
    let template = template.strip_suffix('\n').unwrap_or(template);
    let mut out = String::with_capacity(template.len());
    let mut used = vec![false; values.len()];
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..].find('}').unwrap_or_else(|| panic!("an unclosed {{ in {template:?}")) + open;
        let name = &rest[open + 1..close];
        let i = values
            .iter()
            .position(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no value for {{{name}}} in {template:?}"));
        used[i] = true;
        let _ = write!(out, "{}", values[i].1);
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    if let Some(i) = used.iter().position(|u| !u) {
        panic!("{{{}}} is not in {template:?}", values[i].0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::fill;

    #[test]
    fn fill_replaces_each_placeholder_and_drops_the_final_newline() {
        let rank = 7;
        let text = fill("rank {rank} of {n}, {rank} again\n", &[("rank", &rank), ("n", &"ten")]);
        assert_eq!(text, "rank 7 of ten, 7 again");
        assert_eq!(fill("no placeholder\n\n", &[]), "no placeholder\n");
    }

    #[test]
    #[should_panic(expected = "no value for {table}")]
    fn fill_refuses_a_placeholder_without_a_value() {
        fill("text\n\n{table}\n", &[]);
    }

    #[test]
    #[should_panic(expected = "{table} is not in")]
    fn fill_refuses_a_value_the_template_does_not_name() {
        fill("text\n", &[("table", &"| a |")]);
    }

    /// Every template of `text/` is one paragraph a line and names only placeholders
    /// `{snake_case}`: no brace of prose that `fill` would take for one.
    #[test]
    fn the_templates_name_only_snake_case_placeholders() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/report/text");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.ends_with('\n') && !text.ends_with("\n\n"), "{}: one final newline", path.display());
            for part in text.split('{').skip(1) {
                let name = part.split('}').next().unwrap();
                assert!(
                    part.contains('}')
                        && !name.is_empty()
                        && name.chars().all(|c| c.is_ascii_lowercase() || c == '_'),
                    "{}: {{{name}",
                    path.display()
                );
            }
            seen += 1;
        }
        assert!(seen >= 13, "{seen} templates in {}", dir.display());
    }
}
