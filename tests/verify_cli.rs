//! End-to-end tests of the `jellybatch` binary: the commands a user types.

use std::process::Command;

fn jellybatch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_jellybatch"))
        .args(args)
        .output()
        .expect("jellybatch runs")
}

#[test]
fn verify_prints_json_and_exits_zero_when_all_pass() {
    let out = jellybatch(&["verify", "adjoint", "taylor-green-stokes", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pass"], true);
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2);
    for c in cases {
        for check in c["checks"].as_array().unwrap() {
            assert!(check["measured"].is_number() && check["pass"] == true);
        }
    }
}

#[test]
fn verify_text_output_has_pass_lines_and_a_summary() {
    let out = jellybatch(&["verify", "momentum"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("PASS max |total fluid momentum|"), "{text}");
    assert!(text.trim_end().ends_with("1 passed, 0 failed"), "{text}");
}

#[test]
fn unknown_case_is_a_usage_error() {
    let out = jellybatch(&["verify", "no-such-case"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown verification case 'no-such-case'"),
        "{err}"
    );
    assert!(
        err.contains("ellipse"),
        "the message lists the known cases: {err}"
    );
}

#[test]
fn example_runs_and_reports_json() {
    let out = jellybatch(&["example", "--n", "32", "--t-end", "0.2", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["outcome"], "completed");
    assert!(v["relative_area_change"].as_f64().unwrap().abs() < 0.01);
    assert!(v["series"]["rows"].as_array().unwrap().len() >= 10);
}

#[test]
fn example_rejects_a_bad_grid() {
    let out = jellybatch(&["example", "--n", "7"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--n"));
}
