//! Zinke, Yuksel, Weber, Keyser 2008, "Dual scattering approximation for fast multiple
//! scattering in hair" (SIGGRAPH; "the paper" below), on top of the Marschner single-scattering
//! function S of [`crate::marschner`].
//!
//! Multiple scattering in a volume of fibres is split into a *global* part (light that reaches
//! the shading point x through the fibres between x and the light, mostly forward scattered)
//! and a *local* part (light scattered back to x by the fibres around it). Both are built from
//! six per-fibre averages tabulated once per fibre parameter set over (theta, sigma_a).
//!
//! # Conventions
//! All as in the project contract: theta is the angle to the fibre's normal plane,
//! phi = phi_r - phi_i with phi = 0 backscattering and |phi| = pi forward scattering; the
//! "forward half" is |phi| > pi/2, the "backward half" |phi| < pi/2. sigma_a is one colour
//! channel's absorption per unit fibre RADIUS. A BCSDF F gives the radiance `L = E F cos(theta_i)`
//! for a light of irradiance E; its energy (the fraction of the power the fibre intercepts that
//! it scatters) is `int F cos(theta_r) dw_r = int int F cos^2(theta_r) dtheta_r dphi`.
//!
//! # The averages (paper sec. 4.1 and 5)
//! For incident inclination theta and one lobe p of S:
//!
//! ```text
//! a_f,p(theta) = int_{-pi/2}^{pi/2} dtheta_r cos^2(theta_r) int_{|phi| > pi/2} S_p(theta, theta_r, phi) dphi
//! a_b,p(theta) = the same over |phi| < pi/2
//! a_f = sum_p a_f,p          alpha_f = sum_p alpha_p a_f,p / a_f     beta_f^2 = sum_p beta_p^2 a_f,p / a_f
//! ```
//!
//! (and the same for b): the energy S sends into each half, and the energy-weighted mean of
//! the lobes' shifts alpha_p and variances beta_p^2 (in theta_h, the model's units). The paper
//! also averages over the incident azimuth (its 1/pi in front of an integral over a half-circle
//! of phi_i). For a round fibre S depends on phi_r - phi_i only, so that average is the identity
//! and is left out (an eccentric fibre's TRT is already orientation-averaged by the model).
//! Hence `a_f + a_b` is exactly the white-furnace albedo of S at theta (by reciprocity the
//! contract's integral over wi at fixed wo), which `physics/tests/dual_scattering.rs` checks.
//! R never depends on sigma_a, so as sigma_a -> infinity a_f and a_b tend to R's forward and
//! backward shares (not to 0).
//!
//! Safety net: the Marschner model's reciprocal energy scaling (marschner.rs) keeps its albedo
//! <= 1 up to the fibre axis (without it, 1.87 at theta = -90 deg), but the table's own
//! quadrature can still land a hair above 1 there (~1e-3). A table row
//! whose albedo at sigma_a = 0 exceeds 1 is scaled to 1 (all its columns alike): a fibre cannot
//! scatter more than it intercepts, and the geometric series of A_b and T_f need
//! a_f + a_b <= 1. Elsewhere `a_f + a_b` is the furnace albedo itself.
//!
//! # Backscatter (paper sec. 4.2)
//! See [`Averages::backscatter`]: A_b and Delta_b are the paper's; sigma_b differs from the
//! printed formula (a typo, see there); a_f is capped at 1 - a_b (energy), which keeps A_b below
//! 5/8 even at sigma_a = 0.
//!
//! [`f_back`] is the paper's
//!
//! ```text
//! f_back = 2 A_b g(theta_h - Delta_b; sigma_b^2) / (pi cos^2 theta_d)     on all phi,
//! ```
//!
//! with g the model's own longitudinal density (unit area in theta_i, like M_p). Choices:
//! * **sigma_b is a standard deviation, and g takes the variance sigma_b^2 (+ sigma_f^2).**
//!   sigma_b is built from square roots of sums of variances (a spread, in radians), and
//!   independent longitudinal deviations add in variance, which is how sigma_f^2 = n beta_f^2
//!   arises; adding sigma_f^2 to an unsquared sigma_b would add radians to radians^2.
//! * **1/cos^2(theta_d), not 1/cos.** It is the factor S itself carries: with it a
//!   backscatter lobe on the specular cone has the energy `4 A_b` at every inclination (2 A_b
//!   in the backward half: the paper's `(2/cos theta) A_b S_b` with S_b a unit density over the
//!   backward hemisphere), while with 1/cos it would fall as cos(theta) toward grazing. Tested
//!   (`f_back_energy_is_four_a_b_on_the_specular_cone`). The paper's own lobes sit off the cone
//!   (Delta_b up to ~33 deg, sigma_b 10 - 20 deg) and, like Marschner's shifted lobes, lose or
//!   gain there: 0.52 to 1.12 times 4 A_b at sigma_a = 0 for theta in [-60, 60] deg.
//! * f_back does not depend on phi (the paper's form): no seam at |phi| = pi/2.
//!
//! Known limitation (the paper's, measured in the tests): the backscatter lobe is a single
//! Gaussian whose mean Delta_b ~ 2 alpha_f/(1 - a_f^2) is 20 - 33 deg for a nearly lossless
//! fibre and falls fast as absorption starts. On the far side of the lobe f_back then rises
//! faster than A_b falls, so for near-white fibres (rho_e < 0.1) the radiance toward some views
//! rises with melanin (up to ~45% at grazing views, 0.016 1/sr absolute), although every
//! physical path only loses light. The energy falls monotonically, and so does the radiance for
//! rho_e >= 0.1 (to 1e-5). A backscatter written as the mixture of its path families (weights
//! a_b a_f^(2i), fixed shifts and widths per family) would be monotone by construction.
//!
//! # Global multiple scattering (paper sec. 4.1)
//! For n fibres crossed toward the light, T_f = a_f^n and sigma_f^2 = n beta_f^2
//! ([`forward`]). The light reaching x through them has the incident irradiance times T_f,
//! spread longitudinally by the variance sigma_f^2 (added to every lobe's beta_p^2 and to
//! sigma_b^2) and in azimuth uniformly over the half-circle of directions within pi/2 of the
//! light's azimuth (the paper's s_f = 1/pi on the forward half). Integrating S against that
//! spread gives the paper's N^G, and here lies the third choice:
//! * **N^G is the average of N_p over the window phi +- pi/2, with 1/pi**
//!   ([`DualScatteringTable::azimuthal_average`]): the exact consequence of the uniform
//!   azimuthal spread. The paper prints the constant (2/pi) int_{pi/2}^{pi} N dphi, which is our
//!   window at phi = pi (tested), and a factor pi on f_back^scatter. With the window and no extra
//!   pi, the scattered terms at sigma_f^2 = 0 and T_f = 1 carry exactly the energy of the direct
//!   ones (tested: `scattered_terms_conserve_the_direct_energy`); the constant N^G gives the
//!   forward energy twice and no backward energy, and the pi multiplies the backscatter by 3.14.
//!
//! The density factor d_f = 0.7 is the paper's; d_b = 1.5 is calibrated ([`DENSITY_BACK`]). docs/reference.md notes that the paper writes d_f both inside T_f and
//! in front of the scattered terms; it is applied once here (as in the paper's pseudo-code,
//! where T_f is the bare product of a_f's and d_f multiplies the scattered term).
//!
//! # Shading
//! [`DualScattering::terms`] returns, for a real n >= 0 read as a mixture of floor(n) and
//! ceil(n) crossings with mean n (so a mean count from a density grid is continuous in n):
//!
//! ```text
//! D   = max(0, 1 - n)                        the share of the light that crosses no fibre
//! T_f = a_f^k (1 - t + t a_f), k = floor(n), t = n - k   (= a_f^n at integer n; T_f(0) = 1)
//! L/E = [ D (f_s + d_b f_back)  +  (T_f - D) d_f (f_s^scatter + d_b f_back^scatter) ] cos(theta_i)
//! ```
//!
//! the paper's pseudo-code with its directFraction = D, plus the surface pair
//! `d_b s_p f_pair` beside each `d_b f_back` ([`ShadingTerms::surface_pair`],
//! [`SURFACE_PAIR_SHARE`] = s_p): f_back's lobe and formula at sigma_a -> infinity, where only
//! the surface reflection R is left, with the energy a_b a_f of that limit, the two-interaction
//! path that A_b's series (three interactions and more) lacks. It does not depend on sigma_a,
//! so it keeps the radiance monotone in melanin. The cos(theta_i) belongs to both parts:
//! the scattered light arrives around the light's direction, and a fibre intercepts light from
//! inclination theta in proportion to cos(theta). All averages are looked up at the light's
//! inclination theta_i.
//!
//! # The table and its speed
//! Every average is a function of (theta, sigma_a) only, and one table serves all channels and
//! every melanin value. The build uses the factorisation S_p = M_p(theta_i, theta_r)
//! N_p(theta_d, phi) / cos^2(theta_d): the azimuthal integrals of N_p over each half (and the
//! window averages N^G) depend on (|theta_d|, sigma_a) only and are computed once on a theta_d
//! grid, three sigma_a columns per call of [`Marschner::azimuthal_rgb`] (the root solving is
//! shared, only T^p depends on sigma_a); each row theta is then a 1-D quadrature over theta_r of
//! M_p/cos^2 theta_d times those integrals (linear in theta_d), swept over all columns at once.
//! Columns are uniform in s = ln(1 + sigma_a) over [0, ln(1 + sigma_max)]: exp(-sigma_a l)
//! varies on the scale of sigma_a itself. Beyond sigma_max (default 1e3) the last column is
//! used: one crossing has length l >= 2 sqrt(1 - 1/eta^2) radii (1.53 for eta = 1.55), so
//! T <= exp(-1530) there, zero in f64: the last column is the sigma_a -> infinity limit (only
//! R left). Interpolation: monotone cubic Hermite (Fritsch-Carlson) in s, linear in theta (and
//! in |theta_d|, |phi| for N^G); the monotone cubic keeps a_f and a_b monotone in sigma_a
//! between the nodes, which linearity in theta preserves.
//!
//! Default resolution ([`TableResolution::default`]): 181 rows (1 deg) x 64 columns, azimuthal
//! integrals on 64 |theta_d| nodes x 120 trapezoid intervals of phi in [0, pi], N^G on 31 phi
//! nodes, 360 intervals of theta_r. Build: 43 - 99 ms on two cores (release, depending on the
//! load other jobs put on them), 81 ms on one (`cargo run --release -p melanin-physics --example
//! dual_scattering_table`, best of 7). Accuracy against direct quadrature at off-grid points
//! (same example), largest error for |theta| <= 80 deg: a_f 2.4e-4, a_b 5.3e-4, shifts and
//! widths 0.005 deg, A_b 2.2e-4, Delta_b 0.02 deg, sigma_b 0.007 deg; within 10 deg of the axis,
//! where the model's albedo rises steeply and the rows are capped, up to 3e-3 (a_f) and 4e-3
//! (a_b); N^G 1.2e-4 /rad. A table for beta_R = 2.5 deg is as converged
//! (`narrow_lobes_are_resolved`).
mod averages;
mod density;
mod quadrature;
mod shading;
mod table;

pub use averages::{f_back, forward, longitudinal_density, Averages, Backscatter, Forward};
pub use density::{DENSITY_BACK, DENSITY_FORWARD, ENVIRONMENT_BACK_SHARE, SURFACE_PAIR_SHARE};
pub use quadrature::{averages_by_quadrature, Quadrature, TableResolution};
pub use shading::{DualScattering, ShadingTerms};
pub use table::DualScatteringTable;

#[cfg(test)]
mod tests;
