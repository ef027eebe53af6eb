//! The density factors d_f and d_b that weigh the forward and backward multiple scattering
//! of a volume of fibres.

/// d_f, the forward-scattering density factor of the paper (sec. 4.1; 0.7 matched its path
/// traced references).
pub const DENSITY_FORWARD: f64 = 0.7;
/// d_b, the backward-scattering density factor (the paper's sec. 4.2, where it is 0.7).
///
/// Calibrated against the path tracer on thick light swatches: the paper's A_b counts light
/// that goes back and forth along one line (forward scattering keeps the direction), which is
/// a one-dimensional two-stream reflectance; in a volume of fibres the wide TT and residual
/// lobes spread the forward light sideways and more of it comes back. With 0.7 dual scattering
/// renders light blonde 30 % darker than path tracing (and Cycles); 1.5 brings it within a few
/// per cent, while dark hair, where A_b is negligible, hardly changes (docs/reference.md, "Dual
/// against path").
pub const DENSITY_BACK: f64 = 1.5;

/// The weight, as a share of d_b, of the surface pair: the two-interaction path of light
/// reflected at the surface of one fibre and then at x's ([`super::ShadingTerms::surface_pair`]).
///
/// Zinke's A_b series starts with three interactions (in through a fibre, back from one behind,
/// out through a fibre), so dark hair, whose multiple scattering is almost all that colourless
/// pair of surface reflections, rendered 5-7 % darker than the path tracer in every channel,
/// and so did every colour channel absorbed beyond sigma_a ~ 0.5 (the blue of dark blonde).
/// Calibrated against the path tracer on the Cycles swatch: with d_b = 1.5 and this share
/// (weight 0.8) dark and medium brown come within 2 % of `path` and light blonde stays within
/// 1.5 % (`cargo run --release -p melanin-eval --example dual_by_absorption`).
pub const SURFACE_PAIR_SHARE: f64 = 0.8 / DENSITY_BACK;

/// The share of d_b that weighs the local backscatter of environment light: the local
/// backscatter of a light is d_b f_back for each direction, and an environment is a light from
/// every direction at once.
///
/// A layer of hair returns light in proportion to the flux that crosses its surface, which
/// falls as the cosine between the light and the layer's normal; [`DENSITY_BACK`] was
/// calibrated under key lights 30-35 deg off the normal (cosine 0.81-0.86), and over a
/// hemisphere of environment the mean cosine is 1/2, so the environment's share is about
/// 0.5 / 0.84 = 0.6 of d_b. Zinke's f_back does not depend on the azimuth, so without it an
/// environment's grazing directions return as much as its frontal ones, and hair of no
/// absorption under a uniform environment renders well above the environment's radiance. With
/// it (and the renderer's weight for the hair beyond the point) such hair keeps 0.79 of it, and
/// light blonde under an environment alone is within 3 % of the path tracer in every channel
/// on a thick swatch (docs/reference.md, Renderer, "Ambient").
pub const ENVIRONMENT_BACK_SHARE: f64 = 0.6;
