//! The renderer's tests: layout, ticks, clipping, text metrics and whole figures.

use std::path::{Path, PathBuf};

use super::axis::*;
use super::field::*;
use super::geometry::*;
use super::model::*;
use super::panel::*;
use super::render::*;
use super::text::*;
use super::theme::*;
use super::{render, render_field, render_map};
use plotters::prelude::*;

#[test]
fn a_title_too_wide_for_the_figure_is_set_smaller_to_fit() {
    let short = "Resonance sweep";
    assert_eq!(fitted_size(short, 23.0, PANEL_W), 23.0);
    let long = "ch4-ladder: error vs cost over cells_per_length (sub-study adaptive)";
    assert!(
        text_width(long, 23.0) > PANEL_W,
        "the case must overflow at 23 px"
    );
    let fitted = fitted_size(long, 23.0, PANEL_W);
    assert!(fitted < 23.0);
    assert!(text_width(long, fitted) <= PANEL_W, "{fitted}");
}

/// A fresh directory under the system temp dir, removed again when the test passes.
struct TestDir(PathBuf);

impl TestDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir()
            .join("jellybatch-chart-tests")
            .join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        // Keep the output of a failed test for inspection.
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn assert_outputs(png: &Path, svg: &Path, texts: &[&str]) {
    let bytes = std::fs::read(png).unwrap();
    assert!(bytes.starts_with(&[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]));
    assert!(bytes.len() > 5_000, "PNG only {} bytes", bytes.len());
    let text = std::fs::read_to_string(svg).unwrap();
    assert!(text.contains("<svg"));
    for t in texts {
        assert!(text.contains(t), "SVG lacks {t:?}");
    }
}

fn curve(f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    (0..40)
        .map(|k| {
            let x = 10f64.powf(-1.0 + 3.0 * k as f64 / 39.0);
            (x, f(x))
        })
        .collect()
}

fn two_panel() -> Figure {
    Figure {
        title: "Resonance sweep".into(),
        cols: 2,
        footer: vec!["averaged over cycles 20-25 · grid L/64".into()],
        charts: vec![
            Chart {
                title: "Thrust vs frequency".into(),
                x_label: "frequency [Hz]".into(),
                y_label: "mean thrust".into(),
                log_x: true,
                log_y: true,
                series: vec![
                    Series::new("fitted", curve(|x| 0.3 * x.sqrt()), Style::Line),
                    Series::new("measured", curve(|x| 0.28 * x.powf(0.49)), Style::Points),
                ],
                vlines: vec![(1.7, "natural frequency".into())],
                note: Some("fitted exponent 0.49".into()),
                marks: Vec::new(),
            },
            Chart {
                title: "Efficiency".into(),
                x_label: "frequency [Hz]".into(),
                y_label: "efficiency".into(),
                log_x: true,
                log_y: false,
                series: vec![Series::new(
                    "eta",
                    curve(|x| (-(x.ln() - 0.5).powi(2)).exp()),
                    Style::LinePoints,
                )],
                vlines: vec![(1.7, String::new())],
                note: None,
                marks: Vec::new(),
            },
        ],
    }
}

#[test]
fn renders_two_panel_loglog_figure_with_vline() {
    let dir = TestDir::new("figure");
    let (png, svg) = render(&two_panel(), &dir.join("sub/fig")).unwrap();
    assert_eq!(png, dir.join("sub/fig.png"));
    assert_eq!(svg, dir.join("sub/fig.svg"));
    assert_outputs(
        &png,
        &svg,
        &[
            "fitted",
            "measured",
            "natural frequency",
            "fitted exponent 0.49",
            "averaged over cycles 20-25",
        ],
    );
}

#[test]
fn rendered_figure_is_not_blank() {
    // Registered by `guarded`, which render_rgb skips: without this the test would pass
    // only after another test rendered a figure.
    ensure_font().unwrap();
    let (rgb, (w, h)) = render_rgb(&FigureJob(&two_panel())).unwrap();
    // Wider than two plain panels by the legends outside the plots; taller by the footer.
    assert!(w > 2 * PANEL_W, "{w}");
    assert_eq!(h, PANEL_H + TITLE_H + 30);
    let px: Vec<&[u8]> = rgb.chunks(3).collect();
    let non_white = px.iter().filter(|p| p.iter().any(|&c| c < 200)).count();
    let coloured = px
        .iter()
        .filter(|p| {
            let (mx, mn) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
            mx - mn > 80
        })
        .count();
    assert!(non_white > 2_000, "only {non_white} dark pixels");
    assert!(coloured > 500, "only {coloured} coloured pixels");
    // The vline red must be present somewhere.
    assert!(px.iter().any(|p| p[0] > 180 && p[1] < 80 && p[2] < 80));
}

#[test]
fn all_nan_and_bad_data_render() {
    let dir = TestDir::new("bad");
    let nan = Chart {
        title: "all NaN".into(),
        log_x: true,
        log_y: true,
        series: vec![Series::new(
            "nan",
            vec![(f64::NAN, 1.0), (1.0, f64::INFINITY), (-1.0, 0.0)],
            Style::LinePoints,
        )],
        vlines: vec![(-3.0, "negative".into()), (f64::NAN, "nan".into())],
        note: Some("".into()),
        marks: vec![(1.0, "diverged".into())],
        ..Chart::default()
    };
    let single = Chart {
        title: "single point".into(),
        series: vec![Series::new("one", vec![(2.0, 5.0)], Style::Line)],
        ..Chart::default()
    };
    let flat = Chart {
        title: "constant".into(),
        log_y: true,
        series: vec![Series::new(
            "flat",
            vec![
                (0.0, 3.0),
                (1.0, 3.0),
                (2.0, 3.0),
                (3.0, f64::NAN),
                (4.0, 3.0),
            ],
            Style::Line,
        )],
        ..Chart::default()
    };
    let huge = Chart {
        title: "huge".into(),
        series: vec![Series::new(
            "",
            vec![(-f64::MAX, f64::MAX), (f64::MAX, -f64::MAX), (0.0, 1e-300)],
            Style::LinePoints,
        )],
        ..Chart::default()
    };
    let fig = Figure {
        title: String::new(),
        charts: vec![nan, single, flat, huge, Chart::default()],
        cols: 3,
        footer: Vec::new(),
    };
    let (png, svg) = render(&fig, &dir.join("bad")).unwrap();
    assert_outputs(&png, &svg, &["no data", "single point"]);
    let empty = Figure::default();
    render(&empty, &dir.join("empty")).unwrap();
}

#[test]
fn renders_stability_map() {
    let dir = TestDir::new("map");
    let mut stable = Vec::new();
    let mut unstable = Vec::new();
    for i in 0..8 {
        for j in 0..8 {
            let n = 32.0 * 2f64.powi(i) / 4.0;
            let dt = 1e-4 * 2f64.powi(j);
            if dt < 0.05 / n {
                stable.push((n, dt));
            } else {
                unstable.push((n, dt));
            }
        }
    }
    let map = MapChart {
        title: "Stability map".into(),
        x_label: "cells per unit length".into(),
        y_label: "dt".into(),
        log_x: true,
        log_y: true,
        categories: vec![
            ("stable".into(), stable),
            ("blew up".into(), unstable),
            ("empty".into(), vec![]),
        ],
        lines: vec![Series::new(
            "stable-dt estimate",
            vec![(1.0, 0.05), (1e4, 5e-6)],
            Style::Line,
        )],
    };
    let (png, svg) = render_map(&map, &dir.join("map")).unwrap();
    assert_outputs(&png, &svg, &["stable", "blew up", "stable-dt estimate"]);
}

fn vortex_field(n: usize) -> FieldPlot {
    let mut values = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let x = 2.0 * i as f64 / n as f64 - 1.0;
            let y = 2.0 * j as f64 / n as f64 - 0.5;
            let a = (-((x - 0.3).powi(2) + y.powi(2)) * 20.0).exp();
            let b = (-((x + 0.3).powi(2) + y.powi(2)) * 20.0).exp();
            values.push(a - b);
        }
    }
    values[7] = f64::NAN;
    FieldPlot {
        x_label: "x [L]".into(),
        y_label: "y [L]".into(),
        bar_label: "ω_z [1/s]".into(),
        title: "Vorticity".into(),
        nx: n,
        ny: n,
        extent: [-1.0, 1.0, -0.5, 1.5],
        values,
        clip: None,
        overlays: vec![(0..=20)
            .map(|k| {
                let t = std::f64::consts::PI * k as f64 / 20.0;
                (0.5 * t.cos(), 0.3 * t.sin() + 0.2)
            })
            .chain([(3.0, 3.0), (f64::NAN, 0.0), (0.0, 0.0)])
            .collect()],
    }
}

#[test]
fn renders_field_plot() {
    let dir = TestDir::new("field");
    let (png, svg) = render_field(&vortex_field(64), &dir.join("field")).unwrap();
    assert_outputs(&png, &svg, &["Vorticity", "data:image/png;base64,"]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(!text.contains(EMBED_MARKER));
    let (rgb, _) = render_rgb(&FieldJob(&vortex_field(64))).unwrap();
    let px: Vec<&[u8]> = rgb.chunks(3).collect();
    assert!(px.iter().filter(|p| p[0] > 150 && p[2] < 90).count() > 500);
    assert!(px.iter().filter(|p| p[2] > 150 && p[0] < 90).count() > 500);
}

/// CPU seconds this thread has used: unlike wall time, not stretched by other work on a
/// loaded machine.
fn thread_cpu_seconds() -> f64 {
    // SAFETY: clock_gettime writes into the zeroed struct we own.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    assert_eq!(
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) },
        0
    );
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

#[test]
fn large_field_renders_quickly() {
    ensure_font().unwrap();
    let field = vortex_field(512);
    // The rendering runs on this thread: its CPU time is the rendering's, whatever else
    // the machine runs.
    let t0 = thread_cpu_seconds();
    render_rgb(&FieldJob(&field)).unwrap();
    render_svg(&FieldJob(&field)).unwrap();
    let cpu = thread_cpu_seconds() - t0;
    // Generous bound: this only guards against pathologies.
    assert!(cpu < 10.0, "took {cpu:.2} CPU s");
}

#[test]
fn bad_fields_error_or_render() {
    let dir = TestDir::new("badfield");
    let wrong = FieldPlot {
        nx: 3,
        ny: 3,
        values: vec![0.0; 8],
        ..FieldPlot::default()
    };
    assert!(matches!(
        render_field(&wrong, &dir.join("wrong")),
        Err(ChartError::InvalidInput(_))
    ));
    let empty = FieldPlot::default();
    render_field(&empty, &dir.join("empty")).unwrap();
    let zeros = FieldPlot {
        nx: 2,
        ny: 1,
        extent: [0.0, 0.0, f64::NAN, 1.0],
        values: vec![0.0, 0.0],
        ..FieldPlot::default()
    };
    render_field(&zeros, &dir.join("zeros")).unwrap();
}

#[test]
fn degenerate_ranges_are_padded() {
    let a = Axis::fit(false, [5.0]);
    assert!(a.lo < 5.0 && a.hi > 5.0);
    let a = Axis::fit(false, [0.0, 0.0]);
    assert!(a.lo < 0.0 && a.hi > 0.0);
    let a = Axis::fit(true, [2f64.log10()]);
    assert!(a.hi - a.lo > 0.5);
    let a = Axis::fit(false, [0.0, 10.0]);
    assert!((a.lo + 0.5).abs() < 1e-12 && (a.hi - 10.5).abs() < 1e-12);
    let a = Axis::fit(false, [f64::NAN]);
    assert_eq!((a.lo, a.hi), (0.0, 1.0));
    assert_eq!(Axis::to_axis(true, 0.0), None);
    assert_eq!(Axis::to_axis(true, -1.0), None);
    assert_eq!(Axis::to_axis(true, 100.0), Some(2.0));
}

#[test]
fn log_ticks_within_one_decade() {
    let t = log_ticks(2f64.log10(), 8f64.log10());
    assert!(t.bold.len() >= 3);
    let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
    assert!(labels.contains(&"5".to_string()), "{labels:?}");
    let t = log_ticks(-5.2, 1.3);
    let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
    assert!(labels.contains(&"10⁻⁵".to_string()), "{labels:?}");
    assert!(labels.contains(&"10⁻²".to_string()), "{labels:?}");
    let t = log_ticks(-3.0, 2.0);
    let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
    assert_eq!(labels, ["0.001", "0.01", "0.1", "1", "10", "100"]);
    let t = log_ticks(1.0001f64.log10(), 1.0003f64.log10());
    assert!(t.bold.len() >= 2);
    let t = log_ticks(-300.0, 300.0);
    assert!(t.bold.len() <= 9);
}

#[test]
fn linear_tick_labels() {
    let (bold, _, step) = linear_ticks(-0.05, 1.05, 6);
    assert!((step - 0.2).abs() < 1e-12);
    let f = LinFmt::new(step, -0.05, 1.05);
    let labels: Vec<String> = bold.iter().map(|&v| f.format(v)).collect();
    assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
    let f = LinFmt::new(2e5, 0.0, 1e6);
    assert_eq!(f.format(6e5), "6.0e5");
    assert_eq!(f.format(0.0), "0");
}

#[test]
fn clipping_splits_lines() {
    let bx = (0.0, 1.0, 0.0, 1.0);
    let pts = [
        Some((0.5, 0.5)),
        Some((2.0, 0.5)),
        Some((0.5, 0.2)),
        None,
        Some((0.1, 0.1)),
        None,
    ];
    let (pieces, isolated) = clip_polyline(&pts, bx);
    assert_eq!(pieces.len(), 2);
    assert_eq!(pieces[0], vec![(0.5, 0.5), (1.0, 0.5)]);
    assert_eq!(isolated, vec![(0.1, 0.1)]);
}

#[test]
fn font_metrics_agree_with_plotters() {
    ensure_font().unwrap();
    let m = FontMetrics::get().expect("embedded font tables unreadable");
    for c in ['0', 'a', '.', '⁻', '⁵', 'η', '×', '₀'] {
        assert!(
            ab_glyph::Font::glyph_id(&m.font, c).0 != 0,
            "no glyph for {c:?}"
        );
    }
    let mut svg = String::new();
    let area = SVGBackend::with_string(&mut svg, (10, 10)).into_drawing_area();
    for text in [
        "0123456789",
        "frequency [Hz]",
        "fitted exponent 0.49",
        "10⁻⁵",
    ] {
        let style = TextStyle::from((FONT, 13.0).into_font());
        let (theirs, _) = area.estimate_text_size(text, &style).unwrap();
        let ours = text_width(text, 13.0);
        assert!(
            (i64::from(theirs) - i64::from(ours)).abs() <= 2,
            "{text:?}: plotters {theirs} px, ours {ours} px"
        );
    }
}

#[test]
fn the_field_raster_round_trips_through_png() {
    let rgb = [255, 0, 0, 0, 0, 255, 1, 2, 3, 4, 5, 6];
    let png = encode_png(2, 2, &rgb).unwrap();
    let mut reader = png::Decoder::new(std::io::Cursor::new(png))
        .read_info()
        .unwrap();
    let mut back = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut back).unwrap();
    assert_eq!((info.width, info.height), (2, 2));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(&back[..info.buffer_size()], &rgb);
}
