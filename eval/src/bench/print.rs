//! The bench report printed: the Pareto tables per scene and the skip table, plain and Markdown.
use super::*;

/// The rows of each (side, scene) table sorted by time: (title, header, rows).
pub(super) fn pareto_cells(rep: &BenchReport) -> Vec<(String, Vec<String>, Vec<Vec<String>>)> {
    let mut keys: Vec<(&str, String)> = Vec::new();
    for r in &rep.rows {
        if !keys.iter().any(|k| k.0 == r.side && k.1 == r.scene) {
            keys.push((r.side, r.scene.clone()));
        }
    }
    let mut out = Vec::new();
    for (side, scene) in keys {
        let mut v: Vec<&Row> = rep
            .rows
            .iter()
            .filter(|r| r.side == side && r.scene == scene)
            .collect();
        v.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let unit = v[0].unit;
        let title = format!(
            "{side} / {scene}: wall seconds (median of {}) vs error against the reference ({})",
            rep.repeats,
            if unit == "dE00" {
                "mean Delta E00 over the hair"
            } else {
                "largest |rho| difference over the observed t"
            }
        );
        let mut head: Vec<String> = ["", "setting", "seconds", unit]
            .iter()
            .map(|s| s.to_string())
            .collect();
        if unit == "rho" {
            head.push("vs truth".into());
        }
        let rows = v
            .iter()
            .map(|r| {
                let mut c = vec![
                    if r.reference {
                        "ref"
                    } else if r.pareto {
                        "*"
                    } else {
                        ""
                    }
                    .to_string(),
                    r.setting.clone(),
                    if r.runs.is_empty() {
                        "(=default)".to_string()
                    } else {
                        format!("{:.3}", r.seconds)
                    },
                    if r.error.is_nan() {
                        "-".into()
                    } else if unit == "rho" {
                        format!("{:.4}", r.error)
                    } else {
                        format!("{:.3}", r.error)
                    },
                ];
                if unit == "rho" {
                    c.push(r.error_truth.map_or("-".into(), |e| format!("{e:.4}")));
                }
                c
            })
            .collect();
        out.push((title, head, rows));
    }
    out
}

/// The per-skip table: header and rows.
pub(super) fn skip_cells(rep: &BenchReport) -> (Vec<String>, Vec<Vec<String>>) {
    let head = [
        "side",
        "skip",
        "scene",
        "planner",
        "share",
        "est. saving",
        "saved s",
        "saved",
        "saved CPU",
        "error added",
        "mean change",
        "bound",
        "in std",
        "fit vs truth without -> with",
    ];
    let pct = |v: Option<f64>, d: usize| {
        v.map_or("-".to_string(), |e| {
            if e.is_nan() {
                "-".into()
            } else {
                format!("{:.*}%", d, 100.0 * e)
            }
        })
    };
    let rows = rep
        .skips
        .iter()
        .map(|k| {
            vec![
                k.side.to_string(),
                k.skip.clone(),
                k.scene.clone(),
                k.planner.clone(),
                pct(k.estimate, 2),
                pct(k.estimated_saving, 0),
                k.saved_seconds.map_or("n/a".into(), |v| format!("{v:.3}")),
                k.saved_percent.map_or("n/a".into(), |v| format!("{v:.0}%")),
                k.cpu_saved_percent
                    .map_or("-".into(), |v| format!("{v:.0}%")),
                if k.error_added.is_nan() {
                    "-".into()
                } else if k.unit == "rho" {
                    format!("{:.4} rho", k.error_added)
                } else {
                    format!("{:.3} dE", k.error_added)
                },
                pct(k.radiance_change, 2),
                pct(k.bound, 1),
                k.error_in_std.map_or("-".into(), |v| format!("{v:.2}")),
                match (k.truth_without, k.truth_with) {
                    (Some(a), Some(b)) => format!("{a:.4} -> {b:.4}"),
                    (None, Some(b)) => format!("(fails) -> {b:.4}"),
                    _ => "-".into(),
                },
            ]
        })
        .collect();
    (head.iter().map(|s| s.to_string()).collect(), rows)
}

/// Aligned plain-text columns (numbers right-aligned from column `right_from`).
pub(super) fn aligned(head: &[String], rows: &[Vec<String>], left: &[usize]) -> String {
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: &[String]| -> String {
        let mut l = String::from("  ");
        for (i, c) in cells.iter().enumerate() {
            let pad = " ".repeat(w[i] - c.chars().count());
            if left.contains(&i) {
                l += &format!("{c}{pad}  ");
            } else {
                l += &format!("{pad}{c}  ");
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut s = line(head);
    for r in rows {
        s += &line(r);
    }
    s
}

pub(super) const SKIP_LEGEND: &str = "share: the planner's estimate of the term's share of the hair's mean radiance (culling: of the strands); est. saving: its estimate of the time saved; saved: measured wall time (median of the paired differences of the rounds); saved CPU: the same in process CPU time (user + system), less scattered by other work on the machine; error added: against the same run without the skip; mean change: measured change of the hair's mean radiance (largest channel), which the bound limits";

/// The Pareto table (stdout): every setting sorted by time per side and scene, Pareto rows
/// marked, then the skips.
pub fn table(rep: &BenchReport) -> String {
    let mut s = String::new();
    for (title, head, rows) in pareto_cells(rep) {
        s += &format!("\n{title}\n");
        s += &aligned(&head, &rows, &[0, 1]);
    }
    s +=
        "\n  * = Pareto-optimal (no other setting of the scene is both faster and more accurate)\n";
    s += &format!("\nskips (planner bound {:.1}% of the mean radiance): measured saving and added error against the same run without the skip\n", 100.0 * rep.bound);
    let (head, rows) = skip_cells(rep);
    s += &aligned(&head, &rows, &[0, 1, 2, 3, 12]);
    s += &format!("  {SKIP_LEGEND}\n");
    for n in &rep.notes {
        s += &format!("  note: {n}\n");
    }
    s += &format!("total {:.1} s\n", rep.total_seconds);
    s
}

/// The same tables in Markdown (for the README and docs/reference.md).
pub fn table_markdown(rep: &BenchReport) -> String {
    let md = |head: &[String], rows: &[Vec<String>]| -> String {
        let mut s = format!(
            "| {} |\n|{}|\n",
            head.join(" | "),
            head.iter().map(|_| "---").collect::<Vec<_>>().join("|")
        );
        for r in rows {
            s += &format!("| {} |\n", r.join(" | ").replace('*', "\\*"));
        }
        s
    };
    let mut s = String::new();
    for (title, head, rows) in pareto_cells(rep) {
        s += &format!(
            "\n**{title}** (\\* = Pareto-optimal)\n\n{}",
            md(&head, &rows)
        );
    }
    let (head, rows) = skip_cells(rep);
    s += &format!(
        "\n**Skips** (planner bound {:.1}% of the mean radiance)\n\n{}\n{SKIP_LEGEND}.\n",
        100.0 * rep.bound,
        md(&head, &rows)
    );
    for n in &rep.notes {
        s += &format!("\nNote: {n}\n");
    }
    s
}
