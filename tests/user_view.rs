//! What the user sees (issue 26): an edited study's dropped jobs are cancelled (or kept,
//! and then not run), a job outside every study never runs, an edit undone brings its jobs
//! back; the export's columns are unique, split by axis and described in `columns.json`,
//! with distinct markers for undefined and not-applicable cells and the code version of
//! every result; `--where` selects jobs by parameter, metric and state.

mod common;

use common::Scratch;

/// Three short free vibrations swept over k_b, one long enough to measure a natural
/// frequency, and one driven cycle; `{KB}` is the k_b list.
const STUDY: &str = r#"
[study]
name = "edit"
scene = "ch3"
checkpoint_seconds = 5

[base]
cells_per_length = 24
domain = [2, 2.5]

[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 0.3
[sub.sweep]
kb_scale = {KB}

[[sub]]
name = "long"
mode = "free-vibration"
cycles = 2

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
set = { f = 1.0 }
"#;

fn study(s: &Scratch, kb: &str) -> String {
    s.file(
        &format!("edit-{}.toml", kb.len()),
        &STUDY.replace("{KB}", kb),
    )
    .display()
    .to_string()
}

fn jobs_in(s: &Scratch, state: &str) -> i64 {
    s.query(&format!(
        "SELECT COUNT(*) FROM jobs WHERE state = '{state}'"
    ))
}

#[test]
fn an_edited_study_cancels_what_it_dropped_and_run_never_runs_a_job_outside_every_study() {
    let s = Scratch::new("view", "edit");
    let v1 = study(&s, "[0.5, 1.0, 2.0]");
    let out = s.ok(&["submit", &v1]);
    assert!(out.contains("edit: 5 jobs (5 new"), "{out}");

    // The edit drops k_b = 0.5 and 2 and adds 4.
    let v2 = study(&s, "[1.0, 4.0]");
    let out = s.ok(&["submit", &v2]);
    assert!(out.contains("edit: 4 jobs (1 new, 3 already"), "{out}");
    assert!(
        out.contains("the edit removed 2 jobs from edit: 2 queued cancelled"),
        "{out}"
    );
    assert_eq!(jobs_in(&s, "cancelled"), 2);
    let removed_by: Vec<String> =
        s.rows("SELECT removed_by FROM jobs WHERE state = 'cancelled' ORDER BY id");
    assert_eq!(removed_by, ["edit", "edit"]);

    // Dropping k_b = 4 with --keep-removed leaves it queued, outside every study.
    let v3 = study(&s, "[1.0]");
    let out = s.ok(&["submit", "--keep-removed", &v3]);
    assert!(out.contains("1 queued kept"), "{out}");
    let status = s.ok(&["status"]);
    assert!(
        status.contains("1 queued jobs belong to no study"),
        "{status}"
    );

    // `run` runs the study's 3 jobs and nothing else, and counts jobs, not attempts.
    let run = s.jb(&["run", "--jobs", "2", "--heartbeat", "0.2"]);
    assert!(run.status.success());
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(
        said.contains("jellybatch run: 3 jobs: 3 succeeded; 3 attempts: 3 succeeded"),
        "{said}"
    );
    // Lines name the job's sub-study and swept values.
    assert!(said.contains("fv kb_scale=1"), "{said}");
    let attempts: i64 = s.query("SELECT COUNT(*) FROM attempts");
    assert_eq!(attempts, 3, "only the study's jobs ran");
    assert_eq!(jobs_in(&s, "succeeded"), 3);
    let orphan: String = s.query(
        "SELECT state FROM jobs j WHERE NOT EXISTS (SELECT 1 FROM study_jobs sj WHERE sj.job_id = j.id)
         AND j.removed_by IS NULL",
    );
    assert_eq!(orphan, "queued");

    // Submitting the first file again brings the two cancelled jobs back.
    let out = s.ok(&["submit", &v1]);
    assert!(
        out.contains("2 jobs an earlier edit had cancelled are queued again"),
        "{out}"
    );
    assert_eq!(jobs_in(&s, "cancelled"), 0);
    assert_eq!(
        jobs_in(&s, "queued"),
        3,
        "the two restored and the kept one"
    );
}

#[test]
fn export_columns_are_unique_described_and_carry_provenance_and_where_selects() {
    let s = Scratch::new("view", "export");
    let v1 = study(&s, "[0.5, 1.0]");
    s.ok(&["submit", &v1]);
    s.ok(&["run", "--jobs", "2", "--heartbeat", "0.2"]);
    let csv_path = s.0.join("out").join("edit.csv");
    std::fs::create_dir_all(csv_path.parent().unwrap()).unwrap();
    s.ok(&["export", "--csv", "-o", csv_path.to_str().unwrap()]);
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 4);
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };

    // Unique names; boxes split by axis; the step asked and the step used apart.
    let mut seen = std::collections::HashSet::new();
    for h in &header {
        assert!(seen.insert(h), "column {h} twice");
    }
    assert!(!header.iter().any(|h| h == "domain" || h == "center"));
    let (dx, dy) = (col("domain_x"), col("domain_y"));
    let num = |r: &csv::StringRecord, i: usize| r[i].parse::<f64>().unwrap();
    assert!(rows.iter().all(|r| num(r, dx) == 2.0 && num(r, dy) == 2.5));
    col("dt");
    col("dt_used");
    col("asked.dt_fraction");

    // The companion file describes every column, in order, with units where they exist.
    let companion = s.0.join("out").join("edit.columns.json");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&companion).unwrap()).unwrap();
    let names: Vec<&str> = meta["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, header);
    let unexplained: Vec<&str> = meta["columns"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["meaning"].is_null())
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(
        unexplained.is_empty(),
        "columns without a meaning: {unexplained:?}"
    );
    let unit = |name: &str| {
        meta["columns"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
            .and_then(|c| c["unit"].as_str())
            .map(String::from)
    };
    assert_eq!(unit("domain_x").as_deref(), Some("L"));
    assert_eq!(unit("window.mean_speed").as_deref(), Some("L/s"));
    assert_eq!(unit("f").as_deref(), Some("1/s"));
    assert!(meta["unit_system"]
        .as_str()
        .unwrap()
        .contains("lengths in L"));
    // The driven job's one cycle is its window.
    assert_eq!(meta["windows"][0]["cycles"], serde_json::json!([1, 1]));
    let drive = rows.iter().find(|r| &r[col("sub")] == "drive").unwrap();
    assert_eq!(num(drive, col("window.first_cycle")), 1.0);
    assert_eq!(num(drive, col("window.last_cycle")), 1.0);

    // Markers: a free vibration has no window (not applicable); the 0.3-cycle ones
    // measured no natural frequency (undefined), the 2-cycle one did.
    let nf = col("vibration.natural_frequency");
    let window = col("window.mean_speed");
    for r in rows.iter().filter(|r| &r[col("sub")] == "fv") {
        assert_eq!(&r[window], "NA");
        assert_eq!(&r[nf], "NaN");
    }
    let long = rows.iter().find(|r| &r[col("sub")] == "long").unwrap();
    assert!(long[nf].parse::<f64>().unwrap() > 0.1, "{:?}", long);
    assert_eq!(&drive[nf], "NA");

    // Provenance: the code version each attempt recorded, the build profile, the host.
    let recorded: Vec<String> = s.rows("SELECT DISTINCT code_version FROM attempts");
    assert_eq!(recorded.len(), 1);
    let v = &recorded[0];
    let hex = v.trim_end_matches("-dirty");
    assert!(
        (hex.len() == 12 && hex.chars().all(|c| c.is_ascii_hexdigit())) || v.starts_with('v'),
        "code version {v}"
    );
    for r in &rows {
        assert_eq!(&r[col("code_version")], v);
        assert!(["release", "debug"].contains(&&r[col("build_profile")]));
        assert!(!r[col("host")].is_empty());
    }

    // plan against the database: the finished jobs cost nothing; a second file (one new
    // k_b, the rest shared) costs only its new job; --calibrate compares estimates with
    // the CPU the jobs took.
    let planned = s.ok(&["plan", &v1]);
    assert!(
        planned.contains("estimated 0 s of work left (4 jobs finished in the database)"),
        "{planned}"
    );
    let v2 = s
        .file(
            "other.toml",
            &STUDY
                .replace("{KB}", "[0.5, 1.0, 2.0]")
                .replace("name = \"edit\"", "name = \"other\""),
        )
        .display()
        .to_string();
    let both = s.ok(&["plan", &v1, &v2, "--json"]);
    let both: serde_json::Value = serde_json::from_str(&both).unwrap();
    assert_eq!(both["studies"].as_array().unwrap().len(), 2);
    assert_eq!(both["studies"][1]["finished_jobs"], 4, "{both}");
    let new_cost: f64 = both["studies"][1]["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["state"].is_null())
        .map(|j| j["estimated_seconds"].as_f64().unwrap())
        .sum();
    let total = both["estimated_core_seconds"].as_f64().unwrap();
    assert!(
        (total - new_cost).abs() < 1e-9 && total > 0.0,
        "{total} vs {new_cost}"
    );
    let cal = s.ok(&["plan", "--calibrate"]);
    let row = cal
        .lines()
        .find(|l| l.starts_with("edit "))
        .unwrap_or_else(|| panic!("{cal}"));
    assert!(row.split_whitespace().nth(1) == Some("4"), "{row}");

    // Results made by another code version are pointed out when the study comes again.
    let c = rusqlite::Connection::open(s.db()).unwrap();
    c.execute(
        "UPDATE attempts SET code_version = '0123456789ab' WHERE id = (SELECT MIN(id) FROM attempts)",
        [],
    )
    .unwrap();
    drop(c);
    let again = s.ok(&["submit", &v1]);
    assert!(
        again.contains("warning: 1 finished jobs hold results made by another code version (0123456789ab; this is"),
        "{again}"
    );

    // --where: by parameter, by state and sub, by metric; a typo and bad syntax refused.
    let listed = s.ok(&["status", "--where", "kb_scale>=1 and sub=fv"]);
    assert!(
        listed.contains("edit (ch3): 1 jobs: 1 succeeded"),
        "{listed}"
    );
    assert!(listed.contains("kb_scale=1"), "{listed}");
    let one = s.ok(&[
        "export",
        "--csv",
        "--where",
        "sub=drive or (sub=long and vibration.natural_frequency>0.1)",
    ]);
    assert_eq!(one.lines().count(), 3, "{one}");
    let none = s.ok(&["export", "--csv", "--where", "state=failed"]);
    assert_eq!(none.lines().count(), 1);
    let typo = s.jb(&["status", "--where", "kb_scal>1"]);
    assert_eq!(typo.status.code(), Some(2), "a typo is bad input");
    let err = String::from_utf8_lossy(&typo.stderr);
    assert!(
        err.contains("no job has a parameter or metric `kb_scal`"),
        "{err}"
    );
    let bad = s.jb(&["export", "--csv", "--where", "kb_scale >"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--where"));
}

#[test]
fn log_shows_a_jobs_history_in_utc_and_run_refuses_a_missing_database() {
    let s = Scratch::new("view", "log");
    let missing = s.jb(&["run"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no job database"));
    assert!(!s.db().exists(), "run made no database");

    let v1 = study(&s, "[1.0]");
    s.ok(&["submit", &v1]);
    s.ok(&["run", "--jobs", "2", "--heartbeat", "0.2"]);
    let key: String = s.query("SELECT key FROM jobs ORDER BY id LIMIT 1");
    let log = s.ok(&["log", &key[..8]]);
    assert!(log.starts_with(&format!("job {key}: succeeded")), "{log}");
    assert!(log.contains("in edit/fv kb_scale=1.0"), "{log}");
    let version: String = s.query("SELECT code_version FROM attempts LIMIT 1");
    assert!(log.contains(&format!("code {version}")), "{log}");
    // Time stamps are dates, not epoch seconds.
    let year = log
        .lines()
        .find(|l| l.contains(" submitted: edit"))
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        year.trim_start().starts_with("20") && year.contains('Z'),
        "{year}"
    );
    assert!(log.contains(" claimed: attempt 1"), "{log}");
    assert!(log.contains("log.txt (last "), "{log}");
}
