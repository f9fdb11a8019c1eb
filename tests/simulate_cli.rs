//! End-to-end tests of `jellybatch simulate`: one job of a scene, from the command line.

use std::process::Command;

/// The JSON report of a `jellybatch` run that must succeed (its stderr if it did not).
fn report(args: &[&str]) -> serde_json::Value {
    let out = jellybatch(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn jellybatch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_jellybatch"))
        .args(args)
        .output()
        .expect("jellybatch runs")
}

const TINY: [&str; 4] = ["--set", "cells_per_length=16", "--set", "domain=[2,2.5]"];

#[test]
fn driven_ch3_prints_per_cycle_metrics_and_writes_the_series() {
    let dir = std::env::temp_dir().join(format!("jb-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let series = dir.join("series.csv");
    let mut args = vec!["simulate", "ch3", "--mode", "driven", "--set", "f=1.5"];
    args.extend(TINY);
    args.extend(["--cycles", "2", "--series", series.to_str().unwrap()]);
    let v = report(&args);
    assert_eq!(v["mode"], "driven");
    assert_eq!(v["outcome"]["status"], "completed");
    assert_eq!(v["params"]["f"], 1.5);
    let cycles = v["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 2);
    for c in cycles {
        assert!(c["amplitude"].as_f64().unwrap() > 0.0);
        assert!(c["power"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(v["window"]["cycles"], serde_json::json!([1, 2]));
    let text = std::fs::read_to_string(&series).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("t,diameter,centroid_y,apex_y"));
    assert!(lines.count() >= 2 * 100);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn implicit_coupling_takes_the_advective_step_and_swims_like_the_explicit_rule() {
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["simulate", "ch3", "--mode", "driven", "--set", "f=1.5"];
        args.extend(TINY);
        args.extend(["--cycles", "2"]);
        args.extend(extra);
        report(&args)
    };
    let explicit = run(&[]);
    let implicit = run(&["--set", "coupling=implicit", "--set", "dt_fraction=0.5"]);
    // Explicit jobs keep their parameter JSON, hence their job keys.
    assert!(explicit["params"].get("coupling").is_none());
    assert_eq!(implicit["params"]["coupling"], "implicit");
    assert_eq!(implicit["derived"]["coupling"], "implicit");
    assert_eq!(implicit["outcome"]["status"], "completed");
    let steps = |v: &serde_json::Value| v["derived"]["steps_per_cycle"].as_f64().unwrap();
    let advective = implicit["derived"]["dt_estimate"]["advective"]
        .as_f64()
        .unwrap();
    let dt = implicit["derived"]["dt"].as_f64().unwrap();
    assert!(dt <= 0.5 * advective && dt > 0.45 * advective, "dt {dt}");
    assert!(
        steps(&explicit) > 3.0 * steps(&implicit),
        "{} against {} steps per cycle",
        steps(&explicit),
        steps(&implicit)
    );
    assert!(implicit["implicit"]["krylov"].as_u64().unwrap() > 0);
    for (c, (e, i)) in explicit["cycles"]
        .as_array()
        .unwrap()
        .iter()
        .zip(implicit["cycles"].as_array().unwrap())
        .enumerate()
    {
        let (ae, ai) = (
            e["amplitude"].as_f64().unwrap(),
            i["amplitude"].as_f64().unwrap(),
        );
        assert!(
            (ai - ae).abs() < 0.03 * ae,
            "cycle {c}: amplitude {ai} against {ae}"
        );
    }
}

#[test]
fn free_vibration_reports_turning_points() {
    let mut args = vec![
        "simulate",
        "ch3",
        "--mode",
        "free-vibration",
        "--cycles",
        "1",
    ];
    args.extend(TINY);
    let v = report(&args);
    let e = v["vibration"]["extrema"].as_array().unwrap();
    assert!(!e.is_empty() && e[0]["max"] == true, "{e:?}");
    assert!(v["cycles"].as_array().unwrap().is_empty());
}

#[test]
fn unknown_keys_bad_values_and_modes_are_clear_errors() {
    for (args, needle) in [
        (vec!["--set", "kb=2"], "unknown parameter `kb`"),
        (vec!["--set", "mu_scale=-1"], "parameter `mu_scale`"),
        (vec!["--set", "f=fast"], "parameter `f`"),
        (vec!["--set", "novalue"], "expected key=value"),
        (vec!["--mode", "swim"], "unknown mode `swim`"),
        (
            vec!["--set", "coupling=semi"],
            "unknown variant `semi`, expected one of `explicit`, `implicit`, `implicit_cn`, `implicit_euler`",
        ),
    ] {
        let mut a = vec!["simulate", "ch3"];
        a.extend(args);
        let out = jellybatch(&a);
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{a:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = jellybatch(&["simulate", "ch9"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scene `ch9`"));
}

#[test]
fn list_params_prints_every_key_with_its_default() {
    let out = jellybatch(&["simulate", "ch3", "--list-params"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["f_ref"], 0.86);
    assert_eq!(v["table_reading"], "per_marker");
    assert!(v.as_object().unwrap().contains_key("cells_per_length"));
}

#[test]
fn ch4_to_ch6_run_one_3d_bell_job_each_and_reject_unknown_keys() {
    let tiny = [
        "--set",
        "cells_per_length=8",
        "--set",
        "domain=[2,2,2.5]",
        "--set",
        "center=[1,1,1]",
        "--cycles",
        "1",
    ];
    for scene in ["ch4", "ch6"] {
        let mut args = vec!["simulate", scene];
        args.extend(tiny);
        let v = report(&args);
        assert!(v["diverged"].is_null());
        let c = &v["cycles"][0];
        assert!(c["contraction"].as_f64().unwrap() > 0.1, "{scene}: {c}");
        assert!(v["max_volume_drift"].as_f64().unwrap() < 0.02);
        if scene == "ch4" {
            // Two threads: the same numbers, to the last bit.
            args.extend(["--threads", "2"]);
            let out = jellybatch(&args);
            assert!(out.status.success());
            let w: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["cycles"], w["cycles"]);
            assert_eq!(v["series"], w["series"]);
            assert_eq!(v["max_volume_drift"], w["max_volume_drift"]);
        }
    }
    let out = jellybatch(&["simulate", "ch6", "--list-params"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["wave_travel"], 1.0);
    // `adaptive_dt` is left out of the JSON while false, but is listed all the same.
    assert!(v.get("adaptive_dt").is_none());
    assert!(String::from_utf8_lossy(&out.stderr).contains("adaptive_dt"));
    let out = jellybatch(&["simulate", "ch5", "--set", "reynolds=5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("reynolds"));
}

#[test]
fn convection_scheme_is_a_listed_key_of_both_bells_and_checked() {
    for scene in ["ch3", "ch4"] {
        let out = jellybatch(&["simulate", scene, "--list-params"]);
        assert!(out.status.success());
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        // Left out of the JSON while centred (job keys unchanged), listed all the same.
        assert!(v.get("convection").is_none());
        assert!(String::from_utf8_lossy(&out.stderr).contains("convection"));
        let out = jellybatch(&["simulate", scene, "--set", "convection=upwind"]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("convection") && err.contains("cui") && err.contains("centred"),
            "{err}"
        );
    }
}

#[test]
fn a_mirror_box_that_would_break_the_scene_symmetry_is_refused() {
    // The turning wave breaks x -> -x: ch. 6 keeps only the half box.
    let out = jellybatch(&["simulate", "ch6", "--set", "symmetry=quarter"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("symmetry") && err.contains("half"), "{err}");
    // The bell's axis must lie on a grid face of the mirror axes.
    let out = jellybatch(&[
        "simulate",
        "ch4",
        "--set",
        "symmetry=quarter",
        "--set",
        "center=[1.51,1.5,1.5]",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("center") && err.contains("grid face"), "{err}");
    let out = jellybatch(&["simulate", "ch4", "--set", "symmetry=octant"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("quarter"));
    let out = jellybatch(&["simulate", "ch4", "--list-params"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("symmetry"));
}
