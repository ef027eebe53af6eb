//! The fit quality of a large region, measured on blocks of pixels, against the per-pixel
//! measure of the same fit (the bundled example photo, its region forced onto 2x2, 3x3 and
//! 4x4 blocks).
use melanin_fitting::compare::{quality_block, quality_within};
use melanin_fitting::fit::run_fit;
use melanin_fitting::pipeline::open_inputs;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use std::path::Path;

#[test]
fn block_quality_agrees_with_per_pixel_quality() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec = FitSpec::from_file(&root.join("data/fit_example.json"), None).expect("spec");
    let inputs = open_inputs(&spec, &mut |_| {}).expect("inputs");
    let state = run_fit(
        &spec,
        &inputs.photo,
        &inputs.physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .expect("fit");
    let n = state.geometry[0].pixels.len();
    let exact = quality_within(&state, &inputs.photo, usize::MAX);
    assert_eq!(quality_block(n, usize::MAX), 1);
    for s in [2, 3, 4] {
        let max = n.div_ceil(s * s);
        assert_eq!(quality_block(n, max), s, "{n} pixels, at most {max}");
        let q = quality_within(&state, &inputs.photo, max);
        println!(
            "blocks {s}x{s}: mean {:.3} p95 {:.3}; per pixel: mean {:.3} p95 {:.3}",
            q.delta_e00_per_pixel_mean,
            q.delta_e00_per_pixel_p95,
            exact.delta_e00_per_pixel_mean,
            exact.delta_e00_per_pixel_p95
        );
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(
            rel(q.delta_e00_per_pixel_mean, exact.delta_e00_per_pixel_mean) < 0.08,
            "mean"
        );
        assert!(
            rel(q.delta_e00_per_pixel_p95, exact.delta_e00_per_pixel_p95) < 0.08,
            "p95"
        );
        assert!(
            rel(
                q.regions[0].delta_e00_per_pixel_mean,
                exact.regions[0].delta_e00_per_pixel_mean
            ) < 0.08
        );
    }
}
