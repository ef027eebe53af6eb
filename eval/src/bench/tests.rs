use super::*;

fn row(scene: &str, s: f64, e: f64) -> Row {
    Row {
        side: "render",
        scene: scene.into(),
        family: "spp",
        setting: format!("{s}"),
        seconds: s,
        runs: vec![s],
        error: e,
        unit: "dE00",
        error_truth: None,
        reference: false,
        pareto: false,
        detail: String::new(),
    }
}

#[test]
fn pareto_marks_only_unbeaten_rows() {
    let mut rows = vec![
        row("a", 1.0, 3.0),
        row("a", 2.0, 1.0),
        row("a", 3.0, 2.0),
        row("a", 4.0, 0.0),
        row("b", 3.0, 2.0),
    ];
    mark_pareto(&mut rows);
    let p: Vec<bool> = rows.iter().map(|r| r.pareto).collect();
    assert_eq!(p, vec![true, true, false, true, true]);
}

#[test]
fn median_of_odd_and_even() {
    assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    assert!(median(&[]).is_nan());
}

#[test]
fn upsample_repeats_pixels() {
    let px = vec![[1.0; 3], [2.0; 3]];
    let u = upsample(&px, 2, 1, 2);
    assert_eq!(u.len(), 8);
    assert_eq!(u[1], [1.0; 3]);
    assert_eq!(u[2], [2.0; 3]);
    assert_eq!(u[6], [2.0; 3]);
}

#[test]
fn report_round_trips_through_json_with_nan_and_prints_its_skips() {
    let mut r = row("front", 0.5, f64::NAN);
    r.family = "terms";
    let rep = BenchReport {
        schema: SCHEMA,
        quick: true,
        repeats: 3,
        bound: 0.01,
        rows: vec![row("front", 1.0, 0.0), r],
        skips: vec![SkipRow {
            side: "render",
            skip: "ambient".into(),
            scene: "front".into(),
            planner: "skip".into(),
            estimate: Some(0.008),
            estimated_saving: Some(0.49),
            radiance_change: Some(0.002),
            bound: Some(0.01),
            saved_seconds: Some(0.3),
            saved_percent: Some(45.0),
            error_added: 0.05,
            unit: "dE00",
            ..Default::default()
        }],
        plans: vec![],
        notes: vec!["load".into()],
        total_seconds: 1.0,
    };
    let dir = std::env::temp_dir().join(format!("melanin_bench_rt_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bench.json");
    write_report(&rep, &p).unwrap();
    let back = read_report(&p).unwrap();
    assert_eq!(back.rows.len(), 2);
    assert!(
        back.rows[1].error.is_nan(),
        "NaN (written as null) reads back as NaN"
    );
    assert_eq!(back.rows[1].family, "terms");
    assert_eq!(back.skips[0].radiance_change, Some(0.002));
    let t = table(&back);
    assert!(
        t.contains("ambient") && t.contains("0.20%") && t.contains("1.0%") && t.contains("49%"),
        "{t}"
    );
    let md = table_markdown(&back);
    assert!(md.contains("| render | ambient | front | skip |"), "{md}");
    std::fs::write(&p, "{\"schema\": \"other\"}").unwrap();
    assert!(read_report(&p).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn log_ticks_cover_short_ranges() {
    assert_eq!(log_ticks(0.15, 0.9), vec![0.2, 0.5]);
    assert_eq!(log_ticks(0.9, 12.0), vec![1.0, 2.0, 5.0, 10.0]);
    assert!(log_ticks(0.0, 1.0).is_empty());
}
