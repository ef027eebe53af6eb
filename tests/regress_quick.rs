//! The quick regression suite inside `cargo test`: synthetic swatch photos with known melanin,
//! rendered by the full strand renderer, fitted by `melanin fit`'s pipeline, checked against
//! the truth (rho within 0.02 where the photo shows body colour; dark hair: truth within 2 std).
//! Runs the built binary, so the CLI, the report file and the exit code are tested too.

use serde_json::Value;
use std::process::Command;

fn melanin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_melanin"))
        .args(args)
        .output()
        .expect("the melanin binary runs")
}

/// Runs the quick suite and checks what does not depend on the fitter's accuracy: the report
/// is written atomically with its schema and one entry per case, and the exit code is non-zero
/// exactly when some case is outside its tolerance.
/// The quick suite, run once per test binary and shared by the tests below (it takes ~15 s
/// of the CI budget; running it once per test would double that).
fn quick_run() -> &'static (std::process::Output, Value, String) {
    static RUN: std::sync::OnceLock<(std::process::Output, Value, String)> =
        std::sync::OnceLock::new();
    RUN.get_or_init(|| run_quick("shared"))
}

/// Runs the quick suite and checks what does not depend on the fitter's accuracy: the report
/// is written atomically with its schema and one entry per case, and the exit code is non-zero
/// exactly when some case is outside its tolerance.
#[test]
fn quick_suite_reports_and_exit_code_matches_its_cases() {
    let (o, v, _stdout) = quick_run();
    let cases = v["cases"].as_array().expect("cases");
    assert!(cases.len() >= 3, "{} cases", cases.len());
    let any_failed = cases.iter().any(|c| c["pass"] != true)
        || v["suite_failures"]
            .as_array()
            .is_some_and(|a| !a.is_empty());
    for c in cases {
        assert!(
            !c["regions"].as_array().unwrap().is_empty(),
            "{}: no regions fitted",
            c["name"]
        );
        if c["pass"] != true {
            assert!(
                !c["failures"].as_array().is_none_or(|f| f.is_empty()),
                "{}: failed without a reason",
                c["name"]
            );
        }
    }
    assert_eq!(
        o.status.success(),
        !any_failed,
        "exit status {:?} vs failed cases {any_failed}",
        o.status
    );
}

fn run_quick(tag: &str) -> (std::process::Output, Value, String) {
    let dir = std::env::temp_dir().join(format!(
        "melanin-regress-quick-{tag}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("report.json");
    let o = melanin(&[
        "regress",
        "--suite",
        "quick",
        "--quiet",
        "--out",
        report.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    let text = std::fs::read_to_string(&report)
        .unwrap_or_else(|e| panic!("no report ({e}); stdout:\n{stdout}\nstderr:\n{stderr}"));
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")),
        "the report is written atomically (no temporary file left)"
    );
    let v: Value = serde_json::from_str(&text).expect("the report is JSON");
    assert_eq!(v["schema"], "melanin-regress/1");
    let _ = std::fs::remove_dir_all(&dir);
    (o, v, stdout)
}

/// Every quick case within its tolerance (eval/src/regress/mod.rs module doc): rho within 0.02
/// where the photo shows body colour, unless the fit's own std exceeds 0.02 and covers the error
/// within 2 std ("undetermined": printed, counted, not a failure); dark hair and the case whose
/// ambient is unknown to the fitter: truth within 2 std. Never loosen these bounds to pass.
///
/// The suite's spec writer paints q_two_regions' masks inside the same inset crop of the hair
/// as the one-region rectangles (regress/photo.rs `spec_regions`): a mask that runs to the swatch's
/// sparse outer edge, less shadowed than the fitter's occlusion law assumes, fits the blonde
/// region too light (0.059 +- 0.006 for 0.08); inside the crop it fits 0.071, as the one-region
/// blonde does.
#[test]
fn quick_suite_passes() {
    let (o, v, stdout) = quick_run();
    let mut failed = Vec::new();
    for c in v["cases"].as_array().expect("cases") {
        if c["pass"] != true {
            failed.push(format!("{}: {}", c["name"], c["failures"]));
        }
    }
    assert!(
        failed.is_empty(),
        "cases outside tolerance:\n{}\n{stdout}",
        failed.join("\n")
    );
    assert!(o.status.success());
}

#[test]
fn bad_arguments_are_usage_errors() {
    let o = melanin(&["regress", "--suite", "medium"]);
    assert_eq!(o.status.code(), Some(2));
    let o = melanin(&["regress", "--suite", "quick", "--only", "no_such_case"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("no case"));
    let o = melanin(&["bench", "--bound", "2"]);
    assert_eq!(o.status.code(), Some(2));
    let o = melanin(&["plan", "Cargo.toml"]);
    assert_eq!(o.status.code(), Some(2));
}
