//! `jellybatch verify [CASES]`: the solver's verification cases with known answers.

use std::process::ExitCode;

/// Runs the named cases (all if none), or with `list` lists them; exits 1 if one fails, 2
/// for an unknown case.
pub fn verify(cases: Vec<String>, json: bool, list: bool) -> ExitCode {
    use solver::verify::{run, CASES};
    if list {
        for (name, what) in CASES {
            println!("{name:22} {what}");
        }
        return ExitCode::SUCCESS;
    }
    let names: Vec<String> = if cases.is_empty() {
        CASES.iter().map(|c| c.0.to_string()).collect()
    } else {
        cases
    };
    let mut reports = Vec::new();
    for name in &names {
        match run(name) {
            Ok(r) => {
                if !json {
                    print_report(&r);
                }
                reports.push(r);
            }
            Err(e) => {
                eprintln!("jellybatch verify: {e}");
                return ExitCode::from(2);
            }
        }
    }
    let all_pass = reports.iter().all(|r| r.pass);
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "pass": all_pass,
                "cases": reports,
            }))
            .expect("reports serialise")
        );
    } else {
        let failed = reports.iter().filter(|r| !r.pass).count();
        println!("{} passed, {} failed", reports.len() - failed, failed);
    }
    if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn print_report(r: &solver::verify::CaseReport) {
    println!(
        "== {} ({:.1} s) {}\n   {}",
        r.case,
        r.seconds,
        if r.pass { "PASS" } else { "FAIL" },
        r.description
    );
    for c in &r.checks {
        let reference = c
            .reference
            .map(|v| format!("  (reference {v:.6})"))
            .unwrap_or_default();
        println!(
            "   {:4} {:<58} measured {:<12.6e} expected {}{}",
            if c.pass { "PASS" } else { "FAIL" },
            c.name,
            c.measured,
            c.band(),
            reference
        );
    }
}
