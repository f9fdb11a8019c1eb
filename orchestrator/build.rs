//! Stamps the build with the code it was made from (`JB_CODE_VERSION`: the git commit,
//! `-dirty` when the work tree had changes, or `v<crate version>` outside a git checkout)
//! and its profile (`JB_BUILD_PROFILE`), so that every attempt can record which solver
//! made its numbers.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let version = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(commit) if !commit.is_empty() => {
            // Only the sources that make the binary count: run output and notes do not.
            // --no-optional-locks: status must not rewrite the index, which would make
            // this script (and the crate) rebuild on every build.
            let dirty = git(&[
                "--no-optional-locks",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "../solver",
                "../orchestrator",
                "../Cargo.toml",
                "../Cargo.lock",
            ])
            .map(|s| !s.is_empty())
            .unwrap_or(false);
            format!("{commit}{}", if dirty { "-dirty" } else { "" })
        }
        _ => format!(
            "v{}",
            std::env::var("CARGO_PKG_VERSION").unwrap_or_default()
        ),
    };
    println!("cargo:rustc-env=JB_CODE_VERSION={version}");
    println!(
        "cargo:rustc-env=JB_BUILD_PROFILE={}",
        std::env::var("PROFILE").unwrap_or_else(|_| "unknown".into())
    );
    for path in [
        "../.git/HEAD",
        "../.git/index",
        "../solver/src",
        "src",
        "../Cargo.lock",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }
}
