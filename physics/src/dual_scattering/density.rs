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
