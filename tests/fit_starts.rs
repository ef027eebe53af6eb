//! 20 random starts of the fit never beat its own answer, and those that reach the answer's
//! valley agree with it. Small suite-like swatch photos (strand renderer, per-strand jitter, a
//! 5% ambient the fitter does not know, the regress suite's light), each fitted with 20 seeded
//! random starts besides the deterministic ones.
//!
//! * The deterministic starts alone find the best cost that any of the 20 random starts finds
//!   (to 1e-6): the answer a user gets is the multi-start optimum.
//! * Agreement: a start that ends within 4 (delta chi^2, residuals are in units of their
//!   expected error: not rejected at 2 sigma) of the best ends at rho_e, rho_p within 0.01 of
//!   the answer or, where the photo leaves the melanin loose (dark hair, a flat valley), within
//!   2 reported std.
//! * A start may end in another local minimum only where the data reject it by more than 4
//!   (2 sigma), and at most [`MAX_ELSEWHERE`] of the 20 do. Such minima exist: on light hair
//!   the trade of eumelanin for pheomelanin and ambient has a second valley (about 7.5 above
//!   the best on the blonde photo with Chiang's fibre). One kind is a dead end no local method
//!   can leave: the black plateau (rho_e > 0.5 at its end: the body colour there is absorbed to
//!   ~1e-10, so the cost is flat to machine precision).
//!
//! The spread is printed (`--nocapture`).
use melanin_fitting::fit::{run_fit_with, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::solver::FitOptions;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::fiber_config::FiberConfig;
use std::path::Path;

mod common;

const N: usize = 96;

/// Random starts of 20 allowed to end in a local minimum other than the answer's.
const MAX_ELSEWHERE: usize = 5;
const LIGHT: [f64; 3] = [0.3, 0.5, 0.81];

fn photo(e: f64, p: f64, seed: u64) -> Photo {
    // The regress swatch framing (30 mm ortho view), smaller and at 8 spp (the quick suite's). At 4
    // spp the blonde photo had a second minimum on the rho_e = 0 bound, 2.25 above the best (the
    // pheomelanin-only reading of a noisy blonde photo), and one start in 20 ended there; the
    // multi-start answer was the best one. At 8 spp that minimum is gone.
    let scene = format!(
        r#"{{
  "hair": {{ "swatch": {{ "seed": {seed}, "strands": 1200, "points_per_strand": 33 }} }},
  "regions": [{{"name": "all", "eumelanin": {e}, "pheomelanin": {p}, "jitter": 0.1}}],
  "jitter_seed": {seed},
  "camera": {{ "projection": "orthographic", "position": [-4, 0, 100], "look_at": [-4, 0, 0], "ortho_scale": 30 }},
  "lights": [ {{ "direction": [{}, {}, {}], "irradiance": [3, 3, 3] }} ],
  "ambient": [0.15, 0.15, 0.15],
  "background": [0.0, 0.0, 0.0],
  "render": {{ "width": {N}, "height": {N}, "spp": 8, "mode": "dual", "seed": {seed} }}
}}"#,
        LIGHT[0], LIGHT[1], LIGHT[2]
    );
    common::render_photo(&scene, "starts_scene.json")
}

fn fit(photo: &Photo, physics: &RenderPhysics, starts: usize) -> FitState {
    // The swatch spans world x in [-19, 11] mm (pixels 0..N) and y in [-13, 13] mm.
    let spec = format!(
        r#"{{"photo": "x.exr", "light": {{"direction": [{}, {}, {}]}}, "exposure": {{"value": 3.0}},
            "regions": [{}]}}"#,
        LIGHT[0],
        LIGHT[1],
        LIGHT[2],
        common::swatch_region("all", -9.0, 1.0, N, N)
    );
    let spec = FitSpec::from_json(&spec, Path::new(""), None).expect("spec");
    run_fit_with(
        &spec,
        photo,
        physics,
        SurrogateConfig::default(),
        FitOptions {
            random_starts: starts,
            seed: 42,
        },
        &mut |_| {},
    )
    .expect("fit")
}

#[test]
fn twenty_random_starts_agree() {
    let physics = RenderPhysics::new(FiberConfig::default());
    for (e, p, seed) in [
        (0.08, 0.05, 21),
        (0.07, 0.30, 22),
        (0.20, 0.10, 23),
        (0.49, 0.02, 24),
    ] {
        let ph = photo(e, p, seed);
        let st = fit(&ph, &physics, 20);
        let r = &st.regions[0];
        assert_eq!(st.random_starts.len(), 20);
        let (mut de, mut dp, mut dc) = (0.0f64, 0.0f64, 0.0f64);
        let mut elsewhere = 0;
        for s in &st.random_starts {
            if s.cost - st.best_cost > 4.0 {
                elsewhere += 1;
                continue;
            }
            let (ee, pp) = (
                (s.rho_e[0][0] - r.rho_e[0]).abs(),
                (s.rho_p[0][0] - r.rho_p[0]).abs(),
            );
            de = de.max(ee);
            dp = dp.max(pp);
            dc = dc.max(s.cost - st.best_cost);
            assert!(
                ee <= 0.01_f64.max(2.0 * r.std_e[0]),
                "truth ({e}, {p}): rho_e {} vs {} +- {}",
                s.rho_e[0][0],
                r.rho_e[0],
                r.std_e[0]
            );
            assert!(
                pp <= 0.01_f64.max(2.0 * r.std_p[0]),
                "truth ({e}, {p}): rho_p {} vs {} +- {}",
                s.rho_p[0][0],
                r.rho_p[0],
                r.std_p[0]
            );
        }
        assert!(
            elsewhere <= MAX_ELSEWHERE,
            "truth ({e}, {p}): {elsewhere} of 20 starts ended in another minimum"
        );
        let deterministic = fit(&ph, &physics, 0);
        assert!(
            deterministic.best_cost <= st.best_cost + 1e-6,
            "truth ({e}, {p}): the deterministic starts end at {} but a random start reaches {}",
            deterministic.best_cost,
            st.best_cost
        );
        eprintln!(
            "truth ({e}, {p}): answer rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}; {} of 20 starts agree: max |d rho_e| {de:.4}, max |d rho_p| {dp:.4}, max cost above best {dc:.4}; {elsewhere} in other minima (> 4 above)",
            r.rho_e[0],
            r.std_e[0],
            r.rho_p[0],
            r.std_p[0],
            20 - elsewhere
        );
        // The same seed gives the same fit; the default has no random starts.
        let again = fit(&ph, &physics, 20);
        assert_eq!(again.regions[0].rho_e, r.rho_e);
        assert_eq!(
            again.random_starts.last().map(|s| s.cost),
            st.random_starts.last().map(|s| s.cost)
        );
        assert!(deterministic.random_starts.is_empty());
    }
}
