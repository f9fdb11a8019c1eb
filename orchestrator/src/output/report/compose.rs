//! The report of one study or all: per study its provenance, then per sub-study its table
//! and figures, its stability maps and ladders, printed and written as charts, and with
//! `--html` one page of them all.

use super::ladder::{ladder_figure, ladder_lines, ladders, recommendation};
use super::series::series_figure;
use super::sweep::{per_pulse_figure, sub_figure};
use super::table::{print_table, table};
use crate::chart::render;
use crate::db::{Db, JobRow};
use crate::model::number::fmt;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The provenance of a study's results: which code versions, builds and hosts made its
/// accepted results, with counts.
fn provenance_line(jobs: &[JobRow]) -> String {
    let mut by: BTreeMap<String, usize> = BTreeMap::new();
    let mut seen = std::collections::HashSet::new();
    for j in jobs.iter().filter(|j| seen.insert(j.id)) {
        if let Some(p) = &j.provenance {
            let v = if p.code_version.is_empty() {
                "a version not recorded".to_string()
            } else {
                p.code_version.clone()
            };
            *by.entry(format!("code {v} ({}) on {}", p.build_profile, p.host))
                .or_default() += 1;
        }
    }
    if by.is_empty() {
        return "no results yet".into();
    }
    let parts: Vec<String> = by
        .iter()
        .map(|(k, n)| format!("{n} results by {k}"))
        .collect();
    let mixed = if by.len() > 1 {
        " (mixed: compare with care)"
    } else {
        ""
    };
    format!("{}{mixed}", parts.join("; "))
}

/// Writes the report of one study (or all) and prints its tables; returns the chart files.
/// With `html`, also one self-contained page, `<study>.html` (`report.html` for all),
/// in `out`, which is the last file returned.
pub fn run(db: &Db, study: Option<&str>, out: &Path, html: bool) -> Result<Vec<PathBuf>, String> {
    use crate::output::html::{Block, Page};
    let studies = match study {
        Some(s) => vec![db.study(s).map_err(|e| e.to_string())?],
        None => db.studies().map_err(|e| e.to_string())?,
    };
    let mut page = Page {
        title: match study {
            Some(s) => format!("jellybatch report: {s}"),
            None => "jellybatch report".into(),
        },
        blocks: vec![Block::Para(format!(
            "Units: {}. Made by jellybatch {} ({}, {} build) from {}.",
            crate::model::quantity::UNIT_SYSTEM,
            env!("CARGO_PKG_VERSION"),
            crate::platform::provenance::CODE_VERSION,
            crate::platform::provenance::BUILD_PROFILE,
            db_name(db)
        ))],
    };
    let mut files = Vec::new();
    for s in &studies {
        let jobs = db.jobs_of(&s.name).map_err(|e| e.to_string())?;
        println!("{} ({}): {}", s.name, s.scene, s.description);
        let prov = provenance_line(&jobs);
        println!("  provenance: {prov}");
        page.blocks.push(Block::Heading(2, s.name.clone()));
        page.blocks.push(Block::Para(format!(
            "{} (scene {}, from {}).",
            s.description, s.scene, s.path
        )));
        page.blocks
            .push(Block::Para(format!("Provenance: {prov}.")));
        let mut subs: Vec<String> = Vec::new();
        for j in &jobs {
            if !subs.contains(&j.sub) {
                subs.push(j.sub.clone());
            }
        }
        for sub in &subs {
            let these: Vec<&JobRow> = jobs.iter().filter(|j| &j.sub == sub).collect();
            print_table(sub, &these);
            page.blocks.push(Block::Heading(
                3,
                format!(
                    "{} / {sub} ({}, {} jobs)",
                    s.name,
                    these[0].spec.mode,
                    these.len()
                ),
            ));
            if let Some((mut header, rows)) = table(&these) {
                header.push("reason".into());
                page.blocks.push(Block::Table {
                    header,
                    rows: rows
                        .into_iter()
                        .map(|(mut r, why)| {
                            r.push(why.unwrap_or_default());
                            r
                        })
                        .collect(),
                });
            }
            let figs = [
                sub_figure(&s.name, sub, &these).map(|f| (f, format!("{}-{sub}", s.name))),
                per_pulse_figure(&s.name, sub, &these)
                    .map(|f| (f, format!("{}-{sub}-per-pulse", s.name))),
                series_figure(&s.name, sub, &these)
                    .map(|f| (f, format!("{}-{sub}-series", s.name))),
            ];
            for (fig, stem) in figs.into_iter().flatten() {
                add_figure(&fig, &out.join(&stem), &mut page, &mut files)?;
            }
        }
        for (i, spec) in crate::study::analyses::maps_of(&s.text)?.iter().enumerate() {
            let map = crate::analysis::stability::evaluate(spec, &jobs);
            let mut lines = vec![format!(
                "  stability map of `{}`: {} against {} ({} finished jobs)",
                spec.sub,
                spec.y,
                spec.x,
                map.points.len()
            )];
            for b in &map.boundaries {
                let f = |v: Option<f64>| v.map(fmt).unwrap_or_else(|| "-".into());
                lines.push(format!(
                    "    {}={:<8} largest stable {:>6}  smallest diverged {:>6}  (x the estimate)",
                    spec.x,
                    fmt(b.x),
                    f(b.stable),
                    f(b.diverged)
                ));
            }
            for (x, y, kind, t) in map.points.iter().filter(|p| p.2 != "stable") {
                let at = t.map(|t| format!(" at t = {}", fmt(t))).unwrap_or_default();
                lines.push(format!(
                    "      {}={} {}={}: {kind}{at}",
                    spec.x,
                    fmt(*x),
                    spec.y,
                    fmt(*y)
                ));
            }
            for l in &lines {
                println!("{l}");
            }
            let title = format!("{}: stability of `{}`", s.name, spec.sub);
            let chart = map.chart(&title);
            let stem = out.join(format!("{}-stability{}-{}", s.name, i + 1, spec.x));
            let (png, svg) = crate::chart::render_map(&chart, &stem).map_err(|e| e.to_string())?;
            println!("    chart: {} (and .svg)", png.display());
            page.blocks.push(Block::Heading(3, title.clone()));
            page.blocks.push(Block::Pre(lines));
            page.blocks.push(Block::Figure {
                svg: svg.clone(),
                caption: title,
            });
            files.push(png);
            files.push(svg);
        }
        for (i, e) in ladders(db, &s.name)?.iter().enumerate() {
            let mut lines = ladder_lines(e);
            lines.push(recommendation(e));
            for l in &lines[..lines.len() - 1] {
                println!("{l}");
            }
            page.blocks.push(Block::Heading(
                3,
                format!("{}: ladder over {} (`{}`)", s.name, e.spec.by, e.spec.sub),
            ));
            page.blocks.push(Block::Pre(lines));
            if let Some(fig) = ladder_figure(&s.name, e) {
                let stem = out.join(format!("{}-ladder{}-{}", s.name, i + 1, e.spec.by));
                add_figure(&fig, &stem, &mut page, &mut files)?;
            }
        }
    }
    if html {
        let name = study.map_or("report".to_string(), str::to_string);
        let path = out.join(format!("{name}.html"));
        let text = page.render()?;
        solver::checkpoint::write_atomically(&path, text.as_bytes())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        println!("page: {}", path.display());
        files.push(path);
    }
    Ok(files)
}

/// The database's path, for the page's header (absolute where it can be).
/// Renders a figure to `stem.png` and `stem.svg`, says so, and puts it on the page.
fn add_figure(
    fig: &crate::chart::Figure,
    stem: &Path,
    page: &mut crate::output::html::Page,
    files: &mut Vec<PathBuf>,
) -> Result<(), String> {
    let (png, svg) = render(fig, stem).map_err(|e| e.to_string())?;
    println!("    chart: {} (and .svg)", png.display());
    page.blocks.push(crate::output::html::Block::Figure {
        svg: svg.clone(),
        caption: fig.title.clone(),
    });
    files.push(png);
    files.push(svg);
    Ok(())
}

fn db_name(db: &Db) -> String {
    std::fs::canonicalize(db.path())
        .unwrap_or_else(|_| db.path().to_path_buf())
        .display()
        .to_string()
}
