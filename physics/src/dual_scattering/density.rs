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
