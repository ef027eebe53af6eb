//! Fits of a swatch rendered by the strand renderer under a sun and a blue sky (a uniform
//! ambient of its own colour, as a sky beside the sun is): the ambient's colour given
//! (`model.ambient_tint`) against the fitter's default grey ambient. The renderer's sky is the
//! whole sphere; behind the swatch it reaches the camera only through the hair, which brown hair
//! absorbs.
use melanin_fitting::fit::{run_fit, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::fiber_config::FiberConfig;
use std::path::Path;

mod common;

const W: usize = 200;
const H: usize = 200;
/// Toward the sun (camera space) and its irradiance.
const LIGHT: [f64; 3] = [-0.3, 0.45, 0.84];
const IRRADIANCE: f64 = 3.0;
/// The sky's radiance per channel: a quarter of the sun's light on a card facing the camera
/// (pi W / (E cos) = 0.25 in green), twice as blue as the sun.
const SKY: [f64; 3] = [0.16, 0.2, 0.4];
const TRUTH: (f64, f64) = (0.15, 0.08);

fn photo() -> Photo {
    let scene = format!(
        r#"{{
  "hair": {{ "swatch": {{ "seed": 23, "strands": 1200, "points_per_strand": 33, "root_x": [-10, 2] }} }},
  "fiber": {{ "model": "chiang", "eta": 1.55, "beta_m": 0.3, "beta_n": 0.3, "alpha_deg": 2 }},
  "regions": [{{"name": "all", "eumelanin": {}, "pheomelanin": {}, "jitter": 0.1}}],
  "jitter_seed": 23,
  "camera": {{ "projection": "orthographic", "position": [-4, 0, 100], "look_at": [-4, 0, 0], "ortho_scale": 30 }},
  "lights": [ {{ "direction": [{}, {}, {}], "irradiance": [{IRRADIANCE}, {IRRADIANCE}, {IRRADIANCE}] }} ],
  "ambient": [{}, {}, {}],
  "background": [0.0, 0.0, 0.0],
  "render": {{ "width": {W}, "height": {H}, "spp": 8, "mode": "dual", "seed": 23 }}
}}"#,
        TRUTH.0, TRUTH.1, LIGHT[0], LIGHT[1], LIGHT[2], SKY[0], SKY[1], SKY[2]
    );
    common::render_photo(&scene, "sky_scene.json")
}

fn fit(photo: &Photo, model: &str) -> FitState {
    let spec = format!(
        r#"{{"photo": "render.exr", "light": {{"direction": [{}, {}, {}]}}, "exposure": {{"value": {IRRADIANCE}}},
            "regions": [{}], "knots": 1, "model": {model}}}"#,
        LIGHT[0],
        LIGHT[1],
        LIGHT[2],
        common::swatch_region("all", -9.4, 1.4, W, H),
    );
    let spec = FitSpec::from_json(&spec, Path::new(""), None).expect("spec");
    let physics = RenderPhysics::new(FiberConfig::default());
    run_fit(
        &spec,
        photo,
        &physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .expect("fit")
}

#[test]
fn a_given_sky_colour_recovers_the_melanin_under_a_blue_sky() {
    let photo = photo();
    let level = SKY[1] / IRRADIANCE;
    let tint = SKY.map(|v| v / SKY[1]);
    let cases = [
        (
            "grey ambient of the sky's level",
            format!(r#"{{"ambient": {level}}}"#),
        ),
        (
            "the sky's colour and level",
            format!(
                r#"{{"ambient": {level}, "ambient_tint": [{}, {}, {}]}}"#,
                tint[0], tint[1], tint[2]
            ),
        ),
        (
            "the colour fitted",
            r#"{"ambient_tint": "fit"}"#.to_string(),
        ),
    ];
    let mut res = Vec::new();
    for (name, model) in &cases {
        let st = fit(&photo, model);
        let r = &st.regions[0];
        eprintln!(
            "{name}: rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}; tint {:.3?}; loss {:.3}; warnings {:?}",
            r.rho_e[0], r.std_e[0], r.rho_p[0], r.std_p[0], st.physical.env.tint, st.loss, st.warnings
        );
        res.push((
            (r.rho_e[0] - TRUTH.0).abs(),
            (r.rho_p[0] - TRUTH.1).abs(),
            r.std_e[0],
            r.std_p[0],
            st.warnings.clone(),
        ));
    }
    // Measured: grey rho_p 0.154 (0.074 off: the blue sky's share read as a redder body),
    // given colour 0.148 / 0.089, fitted colour 0.172 +- 0.079 / 0.086 +- 0.125.
    let (grey, given, fitted) = (&res[0], &res[1], &res[2]);
    assert!(grey.1 > 0.04, "grey ambient: rho_p off by {}", grey.1);
    assert!(
        given.0 <= 0.02 && given.1 <= 0.02,
        "given sky colour: off by {} / {}",
        given.0,
        given.1
    );
    // Fitted, the colour stays near its prior (the photo hardly shows it): the truth within
    // 2 std, and the warning says so.
    assert!(
        fitted.0 <= 2.0 * fitted.2 && fitted.1 <= 2.0 * fitted.3,
        "fitted colour: off by {} +- {} / {} +- {}",
        fitted.0,
        fitted.2,
        fitted.1,
        fitted.3
    );
    assert!(
        fitted
            .4
            .iter()
            .any(|w| w.starts_with("environment unidentified") && w.contains("model.ambient_tint")),
        "{:?}",
        fitted.4
    );
}
