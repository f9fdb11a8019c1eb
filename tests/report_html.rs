//! `jellybatch report --html` opened in headless Chromium (Debian's `chromium`, which
//! `.ci/run` installs): the page loads without scripting errors, every figure the report
//! wrote is inlined and laid out with a size, its tables hold every job with its state,
//! and a screenshot is taken.

mod common;

use common::Scratch;
use std::process::Command;

const STUDY: &str = r#"
[study]
name = "page"
scene = "ch3"
description = "a report page in miniature"
checkpoint_seconds = 5

[base]
cells_per_length = 24
domain = [2, 2.5]

[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 0.4
[sub.sweep]
kb_scale = [0.5, 1.0, 2.0]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
[sub.sweep]
f = [0.5, 1.0, 1.5]
"#;

/// Chromium headless with the flags this machine's closed network needs, a fresh profile.
fn chromium(profile: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output()
        .expect("chromium runs (Debian package `chromium`; .ci/run installs it)")
}

#[test]
fn the_html_report_loads_in_chromium_with_every_figure_sized() {
    let s = Scratch::new("html", "page");
    let f = s.file("page.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    s.ok(&["run", "--jobs", "2", "--heartbeat", "0.2"]);
    let out = s.ok(&["report", "page", "--html"]);
    // Beside the database by default.
    let dir = s.db().parent().unwrap().join("reports");
    let page = dir.join("page.html");
    assert!(out.contains(&format!("page: {}", page.display())), "{out}");
    let svgs = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert!(svgs >= 2, "{svgs} figures written");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(!html.contains("<img"), "figures are inline, not linked");

    let profile = s.0.join("chromium-profile");
    let dom = chromium(
        &profile,
        &["--dump-dom", &format!("file://{}", page.display())],
    );
    assert!(
        dom.status.success(),
        "{}",
        String::from_utf8_lossy(&dom.stderr)
    );
    let dom = String::from_utf8_lossy(&dom.stdout);
    let attr = |name: &str| -> usize {
        let at = dom
            .find(&format!("{name}=\""))
            .unwrap_or_else(|| panic!("no {name} on <body>: the page's load check did not run"));
        let rest = &dom[at + name.len() + 2..];
        rest[..rest.find('"').unwrap()].parse().unwrap()
    };
    assert_eq!(
        attr("data-figures"),
        svgs,
        "every written figure is in the page"
    );
    assert_eq!(
        attr("data-sized"),
        svgs,
        "every figure is laid out with a size"
    );
    assert_eq!(attr("data-errors"), 0, "no scripting errors");
    // Both tables, every job with its state, and the provenance.
    assert_eq!(dom.matches("<tr class=\"succeeded\">").count(), 6, "{dom}");
    assert!(dom.contains("Provenance: 6 results by code "));
    assert!(dom.contains("lengths in L"));

    let shot = s.0.join("page.png");
    let out = chromium(
        &profile,
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1300,2400",
            &format!("file://{}", page.display()),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(
        png.len() > 50_000,
        "a screenshot with content: {} bytes",
        png.len()
    );
    if let Ok(keep) = std::env::var("JB_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
        std::fs::copy(
            &page,
            std::path::Path::new(&std::env::var("JB_KEEP_SCREENSHOT").unwrap())
                .with_extension("html"),
        )
        .unwrap();
    }
}
