//! The strand re-render of a fit (melanin_fitting::rerender) on the bundled example photo
//! (data/photos/swatch_example.png, rendered by the strand renderer from known melanin): its
//! region-mean colour matches the photo's, it follows the melanin it is given, it covers the
//! region with hair and it is deterministic.
use melanin_fitting::fit::{run_fit, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::rerender::{rerender_region, HAIR_COVERAGE};
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use std::path::Path;

/// Largest region-mean Delta E00 of the re-render on the example (measured 0.52).
const MATCH_BOUND: f64 = 1.0;

fn example_fit() -> (FitState, Photo, RenderPhysics) {
    let spec = FitSpec::from_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("data/fit_example.json"),
        None,
    )
    .expect("the example spec");
    let photo = Photo::open(&spec.photo).expect("the example photo");
    let physics = RenderPhysics::new(
        RenderPhysics::params_from_spec(spec.fiber.as_ref()).expect("the spec's fibre"),
    );
    let state = run_fit(
        &spec,
        &photo,
        &physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .expect("the example fits");
    (state, photo, physics)
}

#[test]
fn strand_rerender_of_the_example_matches_the_photo_and_follows_the_melanin() {
    let (mut state, photo, physics) = example_fit();
    let a = rerender_region(&state, &photo, 0, &physics.dual).expect("re-render");
    eprintln!(
        "example: {} x {} px, {} strands, {:.3} s; photo {:?}, re-render {:?}, Delta E00 {:.3}",
        a.width,
        a.height,
        a.strands,
        a.seconds,
        a.photo_mean,
        a.rerender_mean,
        a.delta_e00_mean_colour
    );
    assert!(
        a.delta_e00_mean_colour < MATCH_BOUND,
        "region-mean Delta E00 {} (bound {MATCH_BOUND})",
        a.delta_e00_mean_colour
    );
    // The swatch covers the region: nearly every re-render pixel on it is hair.
    let hair = a.hair.iter().filter(|&&h| h).count();
    assert!(
        hair as f64 >= 0.95 * (a.width * a.height) as f64,
        "{hair} hair pixels (coverage >= {HAIR_COVERAGE}) of {} x {}",
        a.width,
        a.height
    );
    // The same fit gives the same image.
    let b = rerender_region(&state, &photo, 0, &physics.dual).expect("re-render");
    assert_eq!(a.pixels, b.pixels);
    // The melanin reaches the render: darker hair (rho_e + 0.1 at every knot) no longer matches.
    for v in state.regions[0].rho_e.iter_mut() {
        *v += 0.1;
    }
    let dark = rerender_region(&state, &photo, 0, &physics.dual).expect("re-render");
    eprintln!(
        "rho_e + 0.1: re-render {:?}, Delta E00 {:.3}",
        dark.rerender_mean, dark.delta_e00_mean_colour
    );
    assert!(
        dark.delta_e00_mean_colour > 3.0 * MATCH_BOUND,
        "rho_e + 0.1 still matches: Delta E00 {}",
        dark.delta_e00_mean_colour
    );
    assert!(dark.rerender_mean.iter().sum::<f64>() < a.rerender_mean.iter().sum::<f64>());
}
