//! The suite's report: per-region and per-case results, the JSON file, and the printed summary
//! and tables.
use super::*;

/// Schema of the JSON report.
pub const SCHEMA: &str = "melanin-regress/1";

/// One region's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct RegionReport {
    pub name: String,
    pub knots_t: Vec<f64>,
    /// The truth at the knots (without jitter).
    pub true_e: Vec<f64>,
    pub true_p: Vec<f64>,
    pub fit_e: Vec<f64>,
    pub fit_p: Vec<f64>,
    pub std_e: Vec<f64>,
    pub std_p: Vec<f64>,
    /// Observed t-range of the region's pixels.
    pub t_range: [f64; 2],
    /// "abs" (one knot: |fit - truth|) or "rms" (the curve over the observed body-colour t).
    pub metric: &'static str,
    /// Error of rho_e and rho_p in that metric (NaN where no part shows body colour).
    pub err_e: f64,
    pub err_p: f64,
    /// Largest |fit - truth| / std over the knots where the truth is dark (NaN: none dark).
    pub dark_z: f64,
    /// Share of the observed t-range that shows body colour.
    pub body_fraction: f64,
    /// Quantities outside the tolerance whose reported std exceeds it and covers the error
    /// within [`DARK_SIGMAS`] std: the photo (through the fitter's pixel model, whose error floor
    /// is 1%) does not determine them to the tolerance, and the fit reports that honestly. They
    /// do not fail the case; a fit that misses the tolerance while claiming a std below it does.
    pub undetermined: Vec<String>,
}

/// One case's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    pub name: String,
    pub what: String,
    pub pass: bool,
    /// Why it failed (empty when it passed).
    pub failures: Vec<String>,
    pub expected_failure: Option<String>,
    pub regions: Vec<RegionReport>,
    /// The fitter's own quality: Delta E00 of its re-render against the photo (mean).
    pub delta_e00_fit: f64,
    /// Full-strand re-render with the fitted melanin against the clean truth render (mean over
    /// hair pixels, photo exposure); None in the quick suite.
    pub delta_e00_rerender: Option<f64>,
    pub render_seconds: f64,
    pub fit_seconds: f64,
    pub rerender_seconds: Option<f64>,
    /// The photo's gain times the light's irradiance, and the fitted per-channel exposure.
    pub exposure_true: f64,
    pub exposure_fit: [f64; 3],
    pub exposure_source: String,
    pub light_true: [f64; 3],
    pub light_fit: [f64; 3],
    pub photo: String,
    pub warnings: Vec<String>,
}

/// The suite's outcome (the JSON report).
#[derive(Clone, Debug, Serialize)]
pub struct SuiteReport {
    pub schema: &'static str,
    pub suite: Suite,
    pub passed: usize,
    pub failed: usize,
    pub expected_failures: usize,
    pub tolerances: Value,
    /// Seconds to build the fitter's physics (dual-scattering table), once for the suite.
    pub physics_seconds: f64,
    pub total_seconds: f64,
    pub cases: Vec<CaseReport>,
    /// Checks across cases (the std shrinks as the hair lightens); empty when met.
    pub suite_failures: Vec<String>,
}

impl SuiteReport {
    /// True when no case failed (documented expected failures excepted).
    pub fn ok(&self) -> bool {
        self.failed == 0 && self.suite_failures.is_empty()
    }
}

pub use melanin_fitting::result::write_json_atomic;

/// Writes a suite report (JSON) atomically.
pub fn write_report(report: &SuiteReport, path: &Path) -> Result<(), EvalError> {
    Ok(write_json_atomic(path, report)?)
}

/// The rows of the suite table: one per knot of each region (true and fitted values with std),
/// the errors, Delta E00 and times on the first row of a case.
pub(super) fn table_cells(report: &SuiteReport) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let head = vec![
        "case",
        "region",
        "t",
        "true rho_e",
        "fit rho_e",
        "true rho_p",
        "fit rho_p",
        "err e",
        "err p",
        "dE fit",
        "dE rerender",
        "render s",
        "fit s",
        "verdict",
    ];
    let mut rows = Vec::new();
    for c in &report.cases {
        let verdict = if c.pass {
            "pass".to_string()
        } else if c.expected_failure.is_some() {
            "expected failure".to_string()
        } else {
            "FAIL".to_string()
        };
        if c.regions.is_empty() {
            let mut r = vec![String::new(); head.len()];
            r[0] = c.name.clone();
            r[13] = verdict;
            rows.push(r);
            continue;
        }
        for (i, reg) in c.regions.iter().enumerate() {
            for k in 0..reg.knots_t.len() {
                let first = i == 0 && k == 0;
                let err = |v: f64| {
                    if v.is_nan() {
                        "dark".to_string()
                    } else {
                        format!("{v:.3} {}", reg.metric)
                    }
                };
                rows.push(vec![
                    if first { c.name.clone() } else { String::new() },
                    if k == 0 {
                        reg.name.clone()
                    } else {
                        String::new()
                    },
                    if reg.knots_t.len() > 1 {
                        format!("{:.2}", reg.knots_t[k])
                    } else {
                        "all".into()
                    },
                    format!("{:.3}", reg.true_e[k]),
                    format!("{:.3} +- {:.3}", reg.fit_e[k], reg.std_e[k]),
                    format!("{:.3}", reg.true_p[k]),
                    format!("{:.3} +- {:.3}", reg.fit_p[k], reg.std_p[k]),
                    if k == 0 {
                        err(reg.err_e)
                    } else {
                        String::new()
                    },
                    if k == 0 {
                        err(reg.err_p)
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.2}", c.delta_e00_fit)
                    } else {
                        String::new()
                    },
                    if first {
                        c.delta_e00_rerender
                            .map_or("-".into(), |v| format!("{v:.2}"))
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.1}", c.render_seconds)
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.2}", c.fit_seconds)
                    } else {
                        String::new()
                    },
                    if first {
                        verdict.clone()
                    } else {
                        String::new()
                    },
                ]);
            }
        }
    }
    (head, rows)
}

/// Failures, notes and the summary line (what `--quiet` prints).
pub fn summary(report: &SuiteReport) -> String {
    let mut s = String::new();
    for c in report.cases.iter().filter(|c| !c.pass) {
        s += &format!(
            "{} {}: {}{}\n",
            if c.expected_failure.is_some() {
                "expected failure"
            } else {
                "FAIL"
            },
            c.name,
            c.failures.join("; "),
            c.expected_failure
                .as_ref()
                .map_or(String::new(), |w| format!(" ({w})"))
        );
    }
    for c in &report.cases {
        for r in &c.regions {
            for u in &r.undetermined {
                s += &format!("undetermined {}: {u}\n", c.name);
            }
            if r.std_e.iter().chain(&r.std_p).any(|&v| 2.0 * v >= 1.0) {
                s += &format!("note: {} region {}: a std of 0.5 or more says nothing (2 std spans all of [0, 1]): the dark-hair check passes trivially there\n", c.name, r.name);
            }
        }
    }
    for f in &report.suite_failures {
        s += &format!("SUITE FAIL: {f}\n");
    }
    s += &format!(
        "{} passed, {} failed{} of {} ({} suite, {:.1} s; fitter physics table {:.2} s once)\n",
        report.passed,
        report.failed,
        if report.expected_failures > 0 {
            format!(", {} expected failures", report.expected_failures)
        } else {
            String::new()
        },
        report.cases.len(),
        if report.suite == Suite::Quick {
            "quick"
        } else {
            "full"
        },
        report.total_seconds,
        report.physics_seconds
    );
    s
}

/// The table of a suite (plain text, aligned columns), failures and notes below it.
pub fn table(report: &SuiteReport) -> String {
    let (head, rows) = table_cells(report);
    let mut w: Vec<usize> = head.iter().map(|h| h.len()).collect();
    for r in &rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: Vec<String>| -> String {
        let mut l = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = w[i] - c.chars().count();
            // Numbers right-aligned, names left-aligned.
            if i <= 1 || i == cells.len() - 1 {
                l += &format!("{c}{}  ", " ".repeat(pad));
            } else {
                l += &format!("{}{c}  ", " ".repeat(pad));
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut s = line(head.iter().map(|h| h.to_string()).collect());
    for r in rows {
        s += &line(r);
    }
    s + &summary(report)
}

/// The same table in Markdown (for the README).
pub fn table_markdown(report: &SuiteReport) -> String {
    let (head, rows) = table_cells(report);
    let mut s = format!(
        "| {} |\n|{}|\n",
        head.join(" | "),
        head.iter().map(|_| "---").collect::<Vec<_>>().join("|")
    );
    for r in rows {
        s += &format!("| {} |\n", r.join(" | "));
    }
    s + "\n"
        + &summary(report)
            .lines()
            .map(|l| format!("{l}  \n"))
            .collect::<String>()
}
