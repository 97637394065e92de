//! Markdown (GitHub) tables, as the commands print them.

/// How a column's cells are aligned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// `---` (left, the default of most renderers).
    Default,
    /// `---:` (right: columns of numbers).
    Right,
}

/// A table: a header row, an alignment per column, and rows of cells. `|` in a cell is
/// escaped; a missing cell is `-`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MarkdownTable {
    /// Column titles.
    pub header: Vec<String>,
    /// One per column (missing ones: [`Align::Default`]).
    pub align: Vec<Align>,
    /// The rows, each up to one cell per column.
    pub rows: Vec<Vec<String>>,
}

impl MarkdownTable {
    /// A table with these column titles, every column [`Align::Default`], no rows.
    pub fn new(header: Vec<String>) -> Self {
        MarkdownTable {
            align: vec![Align::Default; header.len()],
            header,
            rows: Vec::new(),
        }
    }

    /// The table as Markdown text, one line per row, each ending in `\n`.
    pub fn render(&self) -> String {
        let esc = |s: &str| s.replace('|', "\\|");
        let mut out = String::from("|");
        for h in &self.header {
            out.push_str(&format!(" {} |", esc(h)));
        }
        out.push_str("\n|");
        for i in 0..self.header.len() {
            out.push_str(match self.align.get(i) {
                Some(Align::Right) => "---:|",
                _ => "---|",
            });
        }
        out.push('\n');
        for row in &self.rows {
            out.push('|');
            for i in 0..self.header.len() {
                out.push_str(&format!(
                    " {} |",
                    esc(row.get(i).map_or("-", String::as_str))
                ));
            }
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_aligned_escaped_and_filled() {
        let mut t = MarkdownTable::new(vec!["map".into(), "a|b".into()]);
        t.align[1] = Align::Right;
        t.rows.push(vec!["bayes".into()]);
        assert_eq!(t.render(), "| map | a\\|b |\n|---|---:|\n| bayes | - |\n");
    }
}
