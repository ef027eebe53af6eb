//! Shared by the tests that fit the bundled Cycles renders (tests/cycles_fit.rs,
//! tests/fit_light_auto.rs): `melanin fit` of a case's bundled spec, edited.
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Fits the Cycles render of `case` (data/cycles/renders/CASE.exr) with its bundled spec
/// (fit_CASE.json) after `edit`: the spec and the result go to `dir`; returns the result.
pub fn fit_render(case: &str, dir: &Path, edit: impl FnOnce(&mut Value)) -> Value {
    let renders = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cycles/renders");
    let mut spec: Value = serde_json::from_str(
        &std::fs::read_to_string(renders.join(format!("fit_{case}.json"))).unwrap(),
    )
    .unwrap();
    edit(&mut spec);
    spec["photo"] = Value::String(
        renders
            .join(format!("{case}.exr"))
            .to_string_lossy()
            .into_owned(),
    );
    let spec_path = dir.join(format!("fit_{case}.json"));
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.join(format!("{case}_fit.json"));
    let o = Command::new(env!("CARGO_BIN_EXE_melanin"))
        .args([
            "fit",
            spec_path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .expect("the melanin binary runs");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{case}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}
