//! One self-contained HTML page: headings, paragraphs, tables, preformatted text and SVG
//! figures inlined (no file beside it is needed to view it). On load, the page counts its
//! figures, checks each has a size, and records scripting errors, in `data-` attributes of
//! `<body>` that a headless browser can read back (`tests/report_html.rs`).

use std::fmt::Write as _;
use std::path::Path;

/// A piece of the page.
#[derive(Clone, Debug)]
pub enum Block {
    /// `<h2>` (level 2) or `<h3>` (level 3), with an anchor id.
    Heading(u8, String),
    /// A paragraph.
    Para(String),
    /// Monospaced lines (ladder tables, map summaries).
    Pre(Vec<String>),
    /// A table: header and rows; a row whose state is not `succeeded` is shaded.
    Table {
        /// Column names.
        header: Vec<String>,
        /// Cells.
        rows: Vec<Vec<String>>,
    },
    /// An SVG figure read from `path` and inlined, with a caption.
    Figure {
        /// The SVG file.
        svg: std::path::PathBuf,
        /// Caption.
        caption: String,
    },
}

/// A page.
#[derive(Clone, Debug, Default)]
pub struct Page {
    /// `<title>` and `<h1>`.
    pub title: String,
    /// The content in order.
    pub blocks: Vec<Block>,
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

fn anchor(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

const STYLE: &str = "
body { font-family: 'DejaVu Sans', Helvetica, Arial, sans-serif; margin: 1.5em auto; max-width: 1300px; color: #222; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; } h3 { margin-top: 1.5em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #f0f0f0; position: sticky; top: 0; }
td:first-child, th:first-child { text-align: left; font-family: monospace; }
tr.failed td, tr.diverged td, tr.dep_failed td { background: #fde8e8; }
tr.queued td, tr.blocked td, tr.running td, tr.cancelled td { background: #f4f4f4; color: #666; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
figure { margin: 1em 0; } figure svg { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #555; }
nav li { font-size: 0.9em; }
";

/// On load: how many figures, how many have a nonzero size, and how many scripting
/// errors happened, as attributes of `<body>`.
const CHECK: &str = "
var jbErrors = 0;
window.addEventListener('error', function () { jbErrors += 1; });
window.addEventListener('load', function () {
  var figs = document.querySelectorAll('figure svg');
  var sized = 0;
  figs.forEach(function (s) { var r = s.getBoundingClientRect(); if (r.width > 50 && r.height > 50) { sized += 1; } });
  document.body.setAttribute('data-figures', String(figs.length));
  document.body.setAttribute('data-sized', String(sized));
  document.body.setAttribute('data-errors', String(jbErrors));
});
";

/// The SVG text of a figure without its XML prolog, ids made unique by `prefix` (two
/// inlined SVGs from plotters would otherwise share clip-path ids).
fn inline_svg(path: &Path, prefix: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let start = text
        .find("<svg")
        .ok_or_else(|| format!("{}: not an SVG", path.display()))?;
    let body = &text[start..];
    Ok(body
        .replace("id=\"", &format!("id=\"{prefix}-"))
        .replace("url(#", &format!("url(#{prefix}-"))
        .replace("href=\"#", &format!("href=\"#{prefix}-")))
}

impl Page {
    /// The HTML text.
    pub fn render(&self) -> Result<String, String> {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n<script>{CHECK}</script>\n</head><body>\n<h1>{}</h1>\n",
            esc(&self.title),
            esc(&self.title)
        );
        let toc: Vec<&String> = self
            .blocks
            .iter()
            .filter_map(|b| match b {
                Block::Heading(2, t) => Some(t),
                _ => None,
            })
            .collect();
        if toc.len() > 1 {
            h.push_str("<nav><ul>\n");
            for t in toc {
                let _ = writeln!(h, "<li><a href=\"#{}\">{}</a></li>", anchor(t), esc(t));
            }
            h.push_str("</ul></nav>\n");
        }
        for (n, b) in self.blocks.iter().enumerate() {
            match b {
                Block::Heading(level, t) => {
                    let l = (*level).clamp(2, 4);
                    let _ = writeln!(h, "<h{l} id=\"{}\">{}</h{l}>", anchor(t), esc(t));
                }
                Block::Para(t) => {
                    let _ = writeln!(h, "<p>{}</p>", esc(t));
                }
                Block::Pre(lines) => {
                    let _ = writeln!(h, "<pre>{}</pre>", esc(&lines.join("\n")));
                }
                Block::Table { header, rows } => {
                    h.push_str("<table><thead><tr>");
                    for c in header {
                        let _ = write!(h, "<th>{}</th>", esc(c));
                    }
                    h.push_str("</tr></thead><tbody>\n");
                    let state_col = header.iter().position(|c| c == "state");
                    for r in rows {
                        let class = state_col
                            .and_then(|i| r.get(i))
                            .map(|s| anchor(s))
                            .unwrap_or_default();
                        let _ = write!(h, "<tr class=\"{class}\">");
                        for c in r {
                            let _ = write!(h, "<td>{}</td>", esc(c));
                        }
                        h.push_str("</tr>\n");
                    }
                    h.push_str("</tbody></table>\n");
                }
                Block::Figure { svg, caption } => {
                    let _ = writeln!(
                        h,
                        "<figure>{}<figcaption>{}</figcaption></figure>",
                        inline_svg(svg, &format!("f{n}"))?,
                        esc(caption)
                    );
                }
            }
        }
        h.push_str("</body></html>\n");
        Ok(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_prefixes_ids() {
        assert_eq!(esc("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
        let dir = std::env::temp_dir().join(format!("jb-html-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.svg");
        std::fs::write(
            &p,
            "<?xml version=\"1.0\"?>\n<svg><clipPath id=\"c1\"/><g clip-path=\"url(#c1)\"/></svg>",
        )
        .unwrap();
        let s = inline_svg(&p, "f3").unwrap();
        assert!(s.starts_with("<svg"));
        assert!(s.contains("id=\"f3-c1\"") && s.contains("url(#f3-c1)"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
