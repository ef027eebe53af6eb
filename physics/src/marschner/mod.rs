//! Marschner, Jensen, Cammarano, Worley, Hanrahan 2003, "Light scattering from human hair
//! fibers" (SIGGRAPH; "the paper" below): single scattering in one fibre,
//!
//! ```text
//! S(wi, wo) = sum_p M_p(theta_i, theta_r) N_p(theta_d, phi) / cos^2(theta_d),  p in {R, TT, TRT}
//! ```
//!
//! with M_p carrying a reciprocal energy normalisation d(theta_i) d(theta_r) that is 1 except
//! where the paper's form would reflect more light than the fibre receives (see "Energy
//! normalisation" below; mostly within a few degrees of the fibre axis),
//! in 1/sr, with the radiance convention of the project contract: for a directional light of
//! irradiance E (measured perpendicular to the light), the radiance leaving the fibre toward wo,
//! averaged over the fibre's width, is `L = E S(wi, wo) cos(theta_i)`; the white furnace is the
//! integral of `S cos(theta_i)` over the sphere of wi.
//!
//! # Angles (the paper's notation)
//! theta is the angle of a direction to the fibre's normal plane, sin(theta) = w . u with u the
//! tangent root -> tip; phi is the azimuth about u. theta_h = (theta_i + theta_r)/2,
//! theta_d = (theta_r - theta_i)/2, phi = phi_r - phi_i. Both directions point away from the
//! fibre, so phi = 0 is backscattering and phi = pi forward scattering.
//!
//! # Normalisation of M_p (a decision; see `physics/tests/marschner.rs`)
//! The paper writes M_p = g(beta_p; theta_h - alpha_p), a unit-area Gaussian in theta_h. At fixed
//! theta_r, d(theta_h) = d(theta_i)/2, so that Gaussian has area 2 over theta_i, and the white
//! furnace of the paper's form comes out near 2. The paper's own smooth-fibre limit is
//! delta(theta_i + theta_r) N / cos^2(theta_d) (unit area in theta_i), for which the furnace is
//! exactly the h-average of sum_p A_p <= 1. We therefore use
//!
//! ```text
//! M_p(theta_i, theta_r) = g(beta_p; theta_h - alpha_p) / 2
//! ```
//!
//! a unit-area density in theta_i (a Gaussian of standard deviation 2 beta_p in theta_i about
//! theta_i = 2 alpha_p - theta_r) with beta_p still the width in theta_h, as the paper's table 1
//! gives it. It is symmetric in theta_i <-> theta_r (reciprocity), like the paper's form.
//! ([`Marschner::longitudinal_unscaled`]; [`Marschner::longitudinal`] is it times
//! d(theta_i) d(theta_r), next section.)
//!
//! # Energy normalisation (a decision; numbers in docs/reference.md, "White furnace")
//! The paper's form is not energy conserving: its white furnace (sigma_a = 0) reaches 2.7 at
//! theta_r = -90 deg (beta_R 0.5 deg; 1.88 for the default fibre at -90 deg, 1.24 at +90 deg)
//! and 1.05 - 1.14 at theta_r = 45 - 75 deg for narrow lobes, alpha_R = -10 deg or a low eta.
//! Measured per lobe, the excess near the axis is R's: a lobe shifted to theta_h = alpha_p is
//! off the specular cone theta_i = -theta_r, where cos^2(theta_i)/cos^2(theta_d) != 1; at
//! theta_r = -90 deg R sits at theta_i = 90 deg + 2 alpha_R, where that ratio is
//! sin^2(2 alpha_R)/sin^2(alpha_R) = 4 cos^2(alpha_R), with a Fresnel factor near 1. The floor
//! of cos^2(theta_d) is not the cause (it moves the furnace by < 0.007, at +-90 deg exactly),
//! and no symmetric replacement of 1/cos^2(theta_d) removes the corner at
//! theta_i = -theta_r = +-pi/2. So S is rescaled reciprocally:
//!
//! ```text
//! S'(wi, wo) = d(theta_i) d(theta_r) S(wi, wo),   d in (0, 1]
//! ```
//!
//! with d the capped symmetric Sinkhorn scaling of the model's own sigma_a = 0 albedo kernel
//! K(theta_r, theta_i) = int S cos^2(theta_i) dphi: iterate d <- min(1, d / sqrt(A_d)), where
//! A_d(theta) = d(theta) int K(theta, theta_i) d(theta_i) dtheta_i, until no albedo exceeds 1.
//! At the fixed point A_d <= 1 everywhere, A_d = 1 where d < 1, and d = 1 wherever the paper's
//! form does not exceed 1. The single pass d = 1/sqrt(max(1, A)) is not enough, because the
//! light of a view near the axis comes from the other side of the fibre (theta_r = -90 deg
//! takes its R light from theta_i ~ 80 deg, whose own albedo is < 1): it would leave about
//! sqrt(A).
//! Properties: reciprocal (a symmetric product), independent of phi and of sigma_a (R stays
//! independent of sigma_a; absorption only lowers S, so bounding the sigma_a = 0 furnace bounds
//! every channel), and it keeps the separable form M_p N_p / cos^2(theta_d) that dual
//! scattering integrates, because d sits in M_p. Its price is reciprocity's: where a row is
//! scaled down, the rows its light comes from lose the same light. For the default fibre d = 1
//! over |theta| <= 80 deg (S is unchanged when both directions are there, and no albedo within
//! 60 deg of the normal plane moves by 1e-3); where the paper's form exceeds 1 inside the core,
//! the partner rows lose up to that excess (0.8 % for beta_R = 5 deg, 4.7 % with
//! alpha_R = -10 deg, 12 % for eta = 1.3 and alpha_R = -10 deg).
//!
//! The table: d on 181 nodes uniform in s = sqrt(pi/2 - |theta|), linear in s (the albedo
//! rises like e ln(1/e) at a distance e from the axis, and s resolves that); the kernel from the
//! azimuthal energies int N_p dphi on 129 theta_d nodes ([`Marschner::azimuthal_energies`]) and
//! a theta_i quadrature uniform in the same s (which resolves the corner of
//! 1/cos^2(theta_d) at the axis), refined for narrow lobes. Built in [`Marschner::new`]: about
//! 1 ms for a round fibre, 1.6 ms for an eccentric one (release, on a loaded 2-core machine).
//! Measured over eta in [1.3, 2], alpha_R in [-10, -5] deg, beta_R in [0.5, 15] deg and
//! theta_r in [-90, 90] deg: furnace <= 1.001 (`physics/tests/marschner.rs`).
//!
//! # Cuticle tilt
//! M_p depends on theta_h only, so the shift alpha_p is applied to neither direction alone but to
//! their half angle (the paper's form; Cycles shifts the light's angle, pbrt the view's, which is
//! not reciprocal). With alpha_R < 0 (the paper's sign) and the tangent root -> tip, the R lobe
//! for light along the normal (theta_i = 0) peaks at theta_r = 2 alpha_R < 0: the highlight moves
//! toward the root. TT and TRT shift the other way (alpha_TT = -alpha_R/2, alpha_TRT = -3
//! alpha_R/2).
//!
//! # Azimuthal scattering (paper sec. 4 and its appendix on the Bravais indices)
//! The 3-D cylinder is reduced to its cross-section with the Bravais indices
//! eta'(theta_d) = sqrt(eta^2 - sin^2 theta_d)/cos theta_d (the geometry of the refraction) and
//! eta''(theta_d) = eta^2 cos theta_d / sqrt(eta^2 - sin^2 theta_d) (the amplitude of the
//! parallel polarisation), always of theta_d. The exit azimuth of path p for the offset h is the
//! paper's cubic phi(p, gamma_i) = (6pc/pi - 2) gamma_i - (8pc/pi^3) gamma_i^3 + p pi,
//! c = asin(1/eta'), gamma_i = asin(h), solved for gamma_i after wrapping; and
//! N_p = sum_roots A(p, h) / |2 dphi/dh| with A(0, h) = F, A(p, h) = (1-F)^2 F^(p-1) T^p.
//!
//! Fresnel: the paper takes the perpendicular polarisation with eta' and the parallel with
//! eta''. With the refraction angle gamma_t of eta' (sin gamma_t = sin gamma_i / eta') in both,
//! 1/2 (r_s(eta')^2 + r_p(eta'')^2) equals EXACTLY the unpolarised 3-D dielectric Fresnel
//! factor for eta at the incidence angle cos(theta_inc) = cos(theta_d) cos(gamma_i)
//! (substitute eta' cos gamma_t = eta cos theta_tr / cos theta_d and eta'' = eta^2 / eta').
//! We evaluate that 3-D form: it has no eta' or eta'' to blow up at grazing theta_d, and the test
//! `fresnel_equals_bravais_form` checks the identity against the Bravais form. The internal
//! reflection of TRT meets the boundary at the same angle from inside, where the dielectric
//! reflectance is the same, so F_int = F.
//!
//! Absorption: sigma_a is per unit fibre RADIUS; one crossing of the interior is the chord
//! 2 cos(gamma_t) / cos(theta_t) with sin(gamma_t) = h/eta', sin(theta_t) = sin(theta_d)/eta
//! (the paper's printed 2 sigma_a (1 + cos 2 gamma_t) is not the chord), so T = exp(-sigma_a 2
//! cos(gamma_t)/cos(theta_t)).
//!
//! # TRT caustic (paper sec. 4.3.2)
//! If eta' < 2: h_c = sqrt((4 - eta'^2)/3), phi_c = phi(2, h_c), Delta h = min(Delta h_M,
//! 2 sqrt(2 w_c / |d^2 phi / dh^2 (h_c)|)), t = 1; else phi_c = 0, Delta h = Delta h_M,
//! t = 1 - smoothstep(2, 2 + Delta eta', eta'). Then
//!
//! ```text
//! N_TRT = N_P(2) (1 - t g(w_c; phi - phi_c)/g(w_c; 0)) (1 - t g(w_c; phi + phi_c)/g(w_c; 0))
//!       + t k_G A(2, h_c) Delta h (g(w_c; phi - phi_c) + g(w_c; phi + phi_c))
//! ```
//!
//! Two choices here, both made so that N_TRT is continuous and non-negative:
//! * the fade is the PRODUCT of the two factors (each in [0, 1]), so it can never go negative
//!   where the two caustics overlap near phi = 0 (a difference 1 - t g1/g0 - t g2/g0 would);
//! * above eta' = 2 the merged caustic fades OUT: t = 1 - smoothstep(...). At eta' = 2 the
//!   eta' < 2 branch has t = 1, phi_c = 0 and Delta h = Delta h_M (h_c = 0, d2phi/dh2 = 0), so
//!   t = 1 - smoothstep is the continuous continuation; t = smoothstep(...) (as some public
//!   implementations read it) would switch the glint off at eta' = 2 and back on at large eta'.
//!
//! # Residual lobe: the paths p >= 3 (not in the paper; d'Eon et al. 2011, Chiang et al. 2016)
//! The paper stops at TRT; a smooth fibre sends the rest of the light, the paths with p >= 3
//! internal segments (TRRT, TRRRT, ...), out as well: at sigma_a = 0 their h-average is
//! 1/2 int (1-F) F^2 dh, 0.008 at normal incidence and growing toward grazing theta_d, and in a
//! thick light swatch every event's loss compounds (docs/reference.md, "White furnace": the swatch
//! furnace is 0.40 in path mode). With Marschner's own per-root attenuation
//! A(p, h) = (1-F)^2 F^(p-1) T^p (F_int = F, T the one-crossing transmittance of that root) the
//! orders p >= 3 sum as a geometric series,
//!
//! ```text
//! A_res(h) = sum_{p >= 3} A(p, h) = A(2, h) F T / (1 - F T) = (1-F)^2 F^2 T^3 / (1 - F T)
//! N_res(theta_d) = 1/(2 pi) * 1/2 int_{-1}^{1} A_res(h) dh        (uniform in phi)
//! S_res = M_TRT(theta_i, theta_r) N_res / cos^2(theta_d)
//! ```
//!
//! the residual term of d'Eon 2011 and Chiang 2016 (A_pmax = A_{pmax-1} f T / (1 - f T)), made
//! far-field like our other lobes by averaging over h (our S is the fibre's width average;
//! Chiang evaluates it at the ray's h). Azimuthally uniform, because the exits of many internal
//! reflections spread over the circle. Longitudinally it takes TRT's M_p, shift and width: the
//! width is what d'Eon and Chiang use for p >= 3 (their v_p = v_TRT), and TRT's shift is the
//! nearest order's (Chiang drops the shift for p >= 3; the orders beyond TRT would continue
//! Marschner's progression of shifts, which nobody measured). Sharing TRT's M_p lets the
//! residual ride in the TRT slot of every `[f64; 3]` lobe array (dual scattering's tables, the
//! fitter's surrogate and the energy normalisation integrate it without a change of shape);
//! [`Marschner::residual`] gives it alone. Eccentric fibres: the residual uses the round eta
//! (the paper makes only TRT eccentric). The energy normalisation below is built with it.
//!
//! # Eccentricity (paper sec. 4.4)
//! The TRT lobe of an elliptical fibre of axis ratio a uses eta*(phi_h) =
//! ((eta*_1 + eta*_2) + cos(2 phi_h)(eta*_1 - eta*_2))/2 in place of eta, with
//! eta*_1 = 2(eta - 1) a^2 - eta + 2, eta*_2 = 2(eta - 1)/a^2 - eta + 2 and phi_h the half
//! azimuth measured from the major axis. Our directions carry no cross-section orientation, so
//! [`Marschner::azimuthal`] averages N_TRT over a uniformly random orientation (what a pixel
//! covering many fibres sees), by Gauss-Chebyshev quadrature in cos(2 phi_h);
//! [`Marschner::azimuthal_oriented`] gives one orientation. a = 1 gives eta* = eta exactly.
use crate::error::ParamError;
mod caustic;
mod energy;
mod math;
pub mod params;
mod residual;
mod sampling;
mod section;

pub use sampling::LobeSampler;

pub use crate::angles::{fresnel_dielectric, wrap_angle, FiberAngles, Lobe};
use crate::fiber_model::{FiberModel, ScatterPoint, MAX_LOBES};
use crate::sampling::Rng;
use energy::{EnergyScale, ENERGY_GAMMA_NODES};
use glam::DVec3;
use math::gaussian;
pub use params::{FiberParams, FiberSpec};
use residual::ResidualTable;
use section::{solve_gamma, Section};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Floor of cos^2(theta_d) in the 1/cos^2(theta_d) factor. It guards the single configuration
/// theta_i = -theta_r = -+pi/2 (light and view both along the fibre, opposite ways), where the
/// fibre's projected area vanishes and S itself diverges (S cos(theta_i) cos(theta_r) stays
/// bounded). 1e-6 only acts within 0.06 deg of it.
const COS2_THETA_D_MIN: f64 = 1e-6;

/// Floor of |dphi/dgamma| in the Jacobian 1/|2 dphi/dh|. It guards the fold caustic, where
/// dphi/dh = 0 and N has an integrable 1/sqrt(|phi - phi_c|) singularity; the floor changes N
/// only within |gamma - gamma_c| < ~1e-5 rad, a negligible part of its integral, and keeps
/// the TRT fade's 0 * infinity at phi = phi_c finite.
const DPHI_DGAMMA_MIN: f64 = 1e-5;

/// Smallest variance (rad^2) of a longitudinal Gaussian: guards beta -> 0 (a delta, 0/0) for
/// callers that skip `FiberParams::validate`.
const VARIANCE_MIN: f64 = 1e-12;

/// Nodes of the orientation average of an elliptical fibre (Gauss-Chebyshev in cos 2 phi_h).
const ECCENTRIC_NODES: usize = 6;

/// Marschner single scattering for one fibre parameter set.
#[derive(Clone, Debug)]
pub struct Marschner {
    /// The fibre parameters. Read-only after [`Marschner::new`]: the energy normalisation is
    /// tabulated from them there; build a new model for other parameters.
    pub params: FiberParams,
    energy: EnergyScale,
    /// The residual lobe p >= 3 is included (module doc, "Residual lobe"; default true,
    /// [`Marschner::with_residual`]).
    residual: bool,
    /// The residual lobe's h-average, tabulated (None while the energy table is built, and
    /// for a model without the lobe): [`ResidualTable`].
    residual_table: Option<std::sync::Arc<ResidualTable>>,
}

impl Marschner {
    /// The model for `params`, with its energy normalisation table (module doc; built in about
    /// 1 ms in release, 1.7 ms for an eccentric fibre) and residual-lobe table. On user input use
    /// [`Marschner::try_new`] (or [`FiberParams::validate`] first); the functions stay
    /// finite for any finite parameters but only mean something for valid ones (an eccentricity
    /// outside the validated range, where eta* of TRT would fall below 1, is clamped into it).
    pub fn new(params: FiberParams) -> Marschner {
        Marschner::build(params, true)
    }

    /// The one constructor behind [`Marschner::new`] and [`Marschner::with_residual`]: each
    /// table built once, for the model as chosen.
    fn build(mut params: FiberParams, residual: bool) -> Marschner {
        use params::{ECCENTRICITY_MAX, ECCENTRICITY_MIN};
        params.eccentricity = params
            .eccentricity
            .clamp(ECCENTRICITY_MIN, ECCENTRICITY_MAX);
        // The residual table first: the energy normalisation then integrates the model as
        // evaluated.
        let residual_table =
            residual.then(|| std::sync::Arc::new(ResidualTable::build(params.eta)));
        let mut m = Marschner {
            params,
            residual,
            energy: EnergyScale::identity(),
            residual_table,
        };
        m.energy = EnergyScale::build(&m);
        m
    }

    /// [`Marschner::new`] for parameters from outside the program: Err (naming the parameter
    /// and its valid range, [`FiberParams::validate`]) instead of the clamping of `new`.
    pub fn try_new(params: FiberParams) -> Result<Marschner, ParamError> {
        params.validate()?;
        Ok(Marschner::new(params))
    }

    /// The model with (`true`, what [`Marschner::new`] builds) or without (`false`: the paper's
    /// three lobes R, TT, TRT) the residual lobe of the paths p >= 3; the energy normalisation
    /// is built for the choice.
    pub fn with_residual(params: FiberParams, residual: bool) -> Marschner {
        Marschner::build(params, residual)
    }

    /// True when the residual lobe p >= 3 is part of the model ([`Marschner::with_residual`]).
    pub fn has_residual(&self) -> bool {
        self.residual
    }

    /// d(theta) in (0, 1], the per-direction factor of the reciprocal energy normalisation:
    /// S = d(theta_i) d(theta_r) sum_p M_p N_p / cos^2(theta_d) (module doc, "Energy
    /// normalisation"). 1 wherever the un-normalised model does not exceed the white furnace.
    /// theta outside [-pi/2, pi/2] is read as +-pi/2.
    pub fn energy_scale(&self, theta: f64) -> f64 {
        self.energy.at(theta)
    }

    /// Sinkhorn sweeps the energy table took, and the largest sigma_a = 0 albedo of the
    /// un-normalised model at its nodes (diagnostics for tests and notes).
    pub fn energy_table_stats(&self) -> (usize, f64) {
        (self.energy.sweeps, self.energy.raw_max)
    }

    /// int_{-pi}^{pi} N_p(theta_d, phi) dphi at sigma_a = 0 per lobe [R, TT, TRT]: the energy
    /// each lobe takes out of a smooth fibre at theta_d (for an eccentric fibre, TRT averaged
    /// over the orientation as in [`Marschner::azimuthal`]; the TRT slot includes the residual
    /// lobe p >= 3 unless built without it). By the root formula's change of
    /// variables these are h-averages: 1/2 int A(p, h) dh for R and TT, and for TRT the same
    /// with the caustic fade inside, plus the glint's closed-form integral. Midpoint rule in
    /// gamma (48 points on [0, pi/2]); `physics/tests/marschner.rs` checks it against the
    /// azimuthal integral to 1e-4.
    pub fn azimuthal_energies(&self, theta_d: f64) -> [f64; 3] {
        let theta_d = theta_d.clamp(-FRAC_PI_2, FRAC_PI_2);
        let sec = Section::new(self.params.eta, theta_d);
        let hg = FRAC_PI_2 / ENERGY_GAMMA_NODES as f64;
        let (mut r, mut tt) = (0.0, 0.0);
        for k in 0..ENERGY_GAMMA_NODES {
            let c = ((k as f64 + 0.5) * hg).cos();
            let f = sec.fresnel(c);
            r += f * c;
            tt += (1.0 - f) * (1.0 - f) * c;
        }
        let trt = if self.params.eccentricity == 1.0 {
            self.trt_energy(&sec)
        } else {
            // The orientation average of `azimuthal_all`, on the same nodes.
            let (e1, e2) = self.eta_star_axes();
            (0..ECCENTRIC_NODES)
                .map(|k| {
                    let x = ((2 * k + 1) as f64 * PI / (2 * ECCENTRIC_NODES) as f64).cos();
                    let eta = 0.5 * ((e1 + e2) + x * (e1 - e2));
                    self.trt_energy(&Section::new(eta, theta_d))
                })
                .sum::<f64>()
                / ECCENTRIC_NODES as f64
        };
        let res = if self.residual {
            sec.residual_mean(&[0.0])[0]
        } else {
            0.0
        };
        [r * hg, tt * hg, trt + res]
    }

    /// alpha_p, the longitudinal shift of lobe p in theta_h (radians): alpha_R,
    /// -alpha_R/2, -3 alpha_R/2 (paper table 1).
    pub fn lobe_shift(&self, lobe: Lobe) -> f64 {
        let a = self.params.alpha_r;
        match lobe {
            Lobe::R => a,
            Lobe::TT => -0.5 * a,
            Lobe::TRT => -1.5 * a,
        }
    }

    /// beta_p, the longitudinal standard deviation of lobe p in theta_h (radians): beta_R,
    /// beta_R/2, 2 beta_R (paper table 1).
    pub fn lobe_width(&self, lobe: Lobe) -> f64 {
        let b = self.params.beta_r;
        match lobe {
            Lobe::R => b,
            Lobe::TT => 0.5 * b,
            Lobe::TRT => 2.0 * b,
        }
    }

    /// M_p(theta_i, theta_r) = d(theta_i) d(theta_r) g(sqrt(beta_p^2 + v); theta_h - alpha_p) / 2
    /// (1/rad): the paper's Gaussian (see the module doc on the factor 1/2, which makes it a
    /// unit-area density in theta_i) times the energy normalisation d ([`Marschner::energy_scale`],
    /// 1 away from the fibre axis), with the extra variance `extra_variance` = v (rad^2, in
    /// theta_h; dual scattering's sigma_f^2) added to beta_p^2. Negative or NaN v is taken as 0.
    /// The normalisation sits here, in the longitudinal factor, so that S keeps the separable
    /// form S_p = M_p N_p / cos^2(theta_d) that dual scattering integrates.
    pub fn longitudinal(&self, lobe: Lobe, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64 {
        self.longitudinal_unscaled(lobe, theta_i, theta_r, extra_variance)
            * self.energy.at(theta_i)
            * self.energy.at(theta_r)
    }

    /// [`Marschner::longitudinal`] without the energy normalisation: the paper's
    /// g(sqrt(beta_p^2 + v); theta_h - alpha_p) / 2, a unit-area density in theta_i (1/rad).
    pub fn longitudinal_unscaled(
        &self,
        lobe: Lobe,
        theta_i: f64,
        theta_r: f64,
        extra_variance: f64,
    ) -> f64 {
        let b = self.lobe_width(lobe);
        let v = b * b + extra_variance.max(0.0);
        let th = 0.5 * (theta_i + theta_r);
        0.5 * gaussian(v.sqrt(), th - self.lobe_shift(lobe))
    }

    /// N_p(theta_d, phi) (1/rad) for one channel's sigma_a (per unit radius, >= 0; negative is
    /// taken as 0), the caustic treatment included for TRT and, for an eccentric fibre, TRT
    /// averaged over the cross-section's orientation. `phi` is wrapped to [-pi, pi) first.
    pub fn azimuthal(&self, lobe: Lobe, theta_d: f64, phi: f64, sigma_a: f64) -> f64 {
        self.azimuthal_all(
            theta_d,
            phi,
            [sigma_a],
            [lobe == Lobe::R, lobe == Lobe::TT, lobe == Lobe::TRT],
        )[lobe.index()][0]
    }

    /// N_p for all lobes and channels at once (`[lobe][channel]`); the root solving and Fresnel
    /// factors are shared by the channels.
    pub fn azimuthal_rgb(&self, theta_d: f64, phi: f64, sigma_a: [f64; 3]) -> [[f64; 3]; 3] {
        self.azimuthal_all(theta_d, phi, sigma_a, [true; 3])
    }

    /// N_TRT for one orientation of an elliptical cross-section: `phi_h` is the half azimuth
    /// (phi_i + phi_r)/2 measured from the major axis (paper sec. 4.4). For R and TT (which the
    /// paper leaves round) this is [`Marschner::azimuthal`].
    pub fn azimuthal_oriented(
        &self,
        lobe: Lobe,
        theta_d: f64,
        phi: f64,
        phi_h: f64,
        sigma_a: f64,
    ) -> f64 {
        if lobe != Lobe::TRT {
            return self.azimuthal(lobe, theta_d, phi, sigma_a);
        }
        let eta = self.eta_star(phi_h);
        let theta_d = theta_d.clamp(-FRAC_PI_2, FRAC_PI_2);
        let n = self.n_trt(
            &Section::new(eta, theta_d),
            wrap_angle(phi),
            &[sigma_a.max(0.0)],
        )[0];
        n + self.azimuthal_residual(theta_d, sigma_a)
    }

    /// N_res(theta_d) (1/rad), the residual lobe of the paths p >= 3 (module doc, "Residual
    /// lobe"): uniform in phi, 1/(2 pi) times the h-average of (1-F)^2 F^2 T^3 / (1 - F T) for
    /// one channel's sigma_a (per unit radius; negative is taken as 0). 0 for a model without
    /// it ([`Marschner::with_residual`]). It is part of the TRT slot of [`Marschner::azimuthal`],
    /// [`Marschner::azimuthal_rgb`] and [`Marschner::lobes`]; this gives it alone.
    pub fn azimuthal_residual(&self, theta_d: f64, sigma_a: f64) -> f64 {
        if !self.residual {
            return 0.0;
        }
        let sec = Section::new(self.params.eta, theta_d.clamp(-FRAC_PI_2, FRAC_PI_2));
        self.residual_mean(
            &sec,
            theta_d.clamp(-FRAC_PI_2, FRAC_PI_2),
            &[sigma_a.max(0.0)],
        )[0] / TAU
    }

    /// The residual h-average R(theta_d, sigma_a) per channel (sigma_a >= 0): the table
    /// ([`ResidualTable`], error <= 1e-4 of R(theta_d, 0)) inside its domain, the direct
    /// 16-point quadrature outside it (and while the energy table is built).
    #[inline]
    fn residual_mean<const C: usize>(
        &self,
        sec: &Section,
        theta_d: f64,
        sigma: &[f64; C],
    ) -> [f64; C] {
        let Some(table) = self.residual_table.as_ref() else {
            return sec.residual_mean(sigma);
        };
        // Every channel inside the table's domain (the usual case): one lookup, whose
        // theta_d weights serve all channels; each channel's value is the same as alone.
        if let Some(v) = table.lookup(theta_d, sigma) {
            return v;
        }
        // Else per channel, so that a channel's value never depends on the others'.
        let mut out = [0.0; C];
        for (o, &s) in out.iter_mut().zip(sigma) {
            *o = match table.lookup(theta_d, &[s]) {
                Some(v) => v[0],
                None => sec.residual_mean(&[s])[0],
            };
        }
        out
    }

    /// S_res = M_TRT N_res / cos^2(theta_d) (1/sr): the residual lobe's share of the TRT slot
    /// of [`Marschner::lobes`] (energy normalisation included), for one channel's sigma_a.
    pub fn residual(&self, a: &FiberAngles, sigma_a: f64) -> f64 {
        let ti = a.theta_i.clamp(-FRAC_PI_2, FRAC_PI_2);
        let tr = a.theta_r.clamp(-FRAC_PI_2, FRAC_PI_2);
        let td = 0.5 * (tr - ti);
        let cos_td = td.cos();
        let inv_cos2 = 1.0 / (cos_td * cos_td).max(COS2_THETA_D_MIN);
        self.longitudinal(Lobe::TRT, ti, tr, 0.0) * inv_cos2 * self.azimuthal_residual(td, sigma_a)
    }

    /// eta*(phi_h) of the paper's sec. 4.4 for the fibre's eccentricity (= eta when round).
    pub fn eta_star(&self, phi_h: f64) -> f64 {
        let (e1, e2) = self.eta_star_axes();
        0.5 * ((e1 + e2) + (2.0 * phi_h).cos() * (e1 - e2))
    }

    /// (eta*_1, eta*_2) of the paper's sec. 4.4.
    fn eta_star_axes(&self) -> (f64, f64) {
        let eta = self.params.eta;
        let a2 = self.params.eccentricity * self.params.eccentricity;
        (
            2.0 * (eta - 1.0) * a2 - eta + 2.0,
            2.0 * (eta - 1.0) / a2 - eta + 2.0,
        )
    }

    fn azimuthal_all<const C: usize>(
        &self,
        theta_d: f64,
        phi: f64,
        sigma: [f64; C],
        which: [bool; 3],
    ) -> [[f64; C]; 3] {
        let sigma = sigma.map(|s| s.max(0.0));
        let phi = wrap_angle(phi);
        let theta_d = theta_d.clamp(-FRAC_PI_2, FRAC_PI_2);
        let sec = Section::new(self.params.eta, theta_d);
        let mut out = [[0.0; C]; 3];
        if which[0] {
            out[0] = [self.n_r(&sec, phi); C];
        }
        if which[1] {
            out[1] = self.n_p(&sec, 1, phi, &sigma);
        }
        if which[2] {
            out[2] = if self.params.eccentricity == 1.0 {
                self.n_trt(&sec, phi, &sigma)
            } else {
                // Uniform orientation: x = cos(2 phi_h) has the arcsine density on [-1, 1],
                // whose Gauss-Chebyshev rule is equal weights at x_k = cos((2k-1) pi / 2n).
                let (e1, e2) = self.eta_star_axes();
                let mut acc = [0.0; C];
                for k in 0..ECCENTRIC_NODES {
                    let x = ((2 * k + 1) as f64 * PI / (2 * ECCENTRIC_NODES) as f64).cos();
                    let eta = 0.5 * ((e1 + e2) + x * (e1 - e2));
                    let n = self.n_trt(&Section::new(eta, theta_d), phi, &sigma);
                    for (a, v) in acc.iter_mut().zip(n) {
                        *a += v / ECCENTRIC_NODES as f64;
                    }
                }
                acc
            };
            if self.residual {
                let res = self.residual_mean(&sec, theta_d, &sigma);
                for (o, r) in out[2].iter_mut().zip(res) {
                    *o += r / TAU;
                }
            }
        }
        out
    }

    /// N_R = F(gamma_i) cos(phi/2) / 4 with gamma_i = -phi/2 (the one root h = -sin(phi/2)).
    #[inline]
    fn n_r(&self, sec: &Section, phi: f64) -> f64 {
        let c = (0.5 * phi).cos();
        sec.fresnel(c) * c * 0.25
    }

    /// N_P(p) = sum over roots of A(p, h) / |2 dphi/dh|, without caustic treatment.
    #[inline]
    fn n_p<const C: usize>(&self, sec: &Section, p: u32, phi: f64, sigma: &[f64; C]) -> [f64; C] {
        let mut roots = [0.0; 9];
        let n = solve_gamma(sec, p, phi, &mut roots);
        let (a, b) = sec.cubic(p);
        let mut out = [0.0; C];
        for &g in roots.iter().take(n) {
            let dphi_dgamma = (b + 3.0 * a * g * g).abs().max(DPHI_DGAMMA_MIN);
            let sc = g.sin_cos();
            // 1/|2 dphi/dh| = cos(gamma) / (2 |dphi/dgamma|), since dh = cos(gamma) dgamma.
            let jac = sc.1 / (2.0 * dphi_dgamma);
            let att = sec.attenuation(p, sc, sigma);
            for (o, v) in out.iter_mut().zip(att) {
                *o += v * jac;
            }
        }
        out
    }

    /// S_p = M_p N_p / cos^2(theta_d) per lobe [R, TT, TRT], 1/sr, for one channel's sigma_a
    /// (the TRT slot includes the residual lobe p >= 3 when the model has the residual lobe ([`Marschner::has_residual`])).
    /// theta_i and theta_r are clamped to [-pi/2, pi/2] (values outside are not directions) and
    /// phi is wrapped.
    pub fn lobes(&self, a: &FiberAngles, sigma_a: f64) -> [f64; 3] {
        let s = self.lobes_n(a, [sigma_a]);
        [s[0][0], s[1][0], s[2][0]]
    }

    /// Sum of [`Marschner::lobes`], 1/sr.
    pub fn eval(&self, a: &FiberAngles, sigma_a: f64) -> f64 {
        self.lobes(a, sigma_a).iter().sum()
    }

    /// S_p for three channels in one call; the root solving and Fresnel factors are shared
    /// (only T^p depends on sigma_a). Returns `[lobe][channel]`, 1/sr.
    pub fn lobes_rgb(&self, a: &FiberAngles, sigma_a: [f64; 3]) -> [[f64; 3]; 3] {
        self.lobes_n(a, sigma_a)
    }

    /// S(wi, wo) per channel for a light direction `wi` and view direction `wo` (both away
    /// from the fibre, any length) and the tangent (root -> tip), 1/sr.
    pub fn eval_rgb(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: [f64; 3]) -> [f64; 3] {
        let s = self.lobes_n(&FiberAngles::from_directions(wi, wo, tangent), sigma_a);
        [0, 1, 2].map(|c| s[0][c] + s[1][c] + s[2][c])
    }

    /// [`Marschner::lobes_rgb`] with a lobe mask `[R, TT, TRT]`: a lobe whose flag is false is
    /// 0 and is not computed (no root solving, Fresnel, attenuation or M_p for it; TRT's slot
    /// includes the residual lobe, which goes with it). With every flag true the result equals
    /// `lobes_rgb` bit for bit. The render planner's direct-lobe skips use it through
    /// `DualScattering::direct_lobes`.
    pub fn lobes_rgb_masked(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        lobes: [bool; 3],
    ) -> [[f64; 3]; 3] {
        self.lobes_n_masked(a, sigma_a, lobes)
    }

    /// [`Marschner::eval`] with a lobe mask (see [`Marschner::lobes_rgb_masked`]): the sum of
    /// the lobes whose flag is true, 1/sr.
    pub fn eval_masked(&self, a: &FiberAngles, sigma_a: f64, lobes: [bool; 3]) -> f64 {
        let s = self.lobes_n_masked(a, [sigma_a], lobes);
        s[0][0] + s[1][0] + s[2][0]
    }

    /// S_p per lobe for the lobes of `which` (the others 0, not computed); `lobes_n` is it
    /// with every lobe (one implementation: an optimisation here serves both).
    fn lobes_n_masked<const C: usize>(
        &self,
        a: &FiberAngles,
        sigma: [f64; C],
        which: [bool; 3],
    ) -> [[f64; C]; 3] {
        let ti = a.theta_i.clamp(-FRAC_PI_2, FRAC_PI_2);
        let tr = a.theta_r.clamp(-FRAC_PI_2, FRAC_PI_2);
        let td = 0.5 * (tr - ti);
        let cos_td = td.cos();
        let inv_cos2 = 1.0 / (cos_td * cos_td).max(COS2_THETA_D_MIN);
        let geo = inv_cos2 * self.energy.at(ti) * self.energy.at(tr);
        let mut n = self.azimuthal_all(td, a.phi, sigma, which);
        for lobe in Lobe::ALL.into_iter().filter(|l| which[l.index()]) {
            let m = self.longitudinal_unscaled(lobe, ti, tr, 0.0) * geo;
            for v in n[lobe.index()].iter_mut() {
                *v *= m;
            }
        }
        n
    }

    fn lobes_n<const C: usize>(&self, a: &FiberAngles, sigma: [f64; C]) -> [[f64; C]; 3] {
        self.lobes_n_masked(a, sigma, [true; 3])
    }
}

/// The Marschner model behind the common interface. Its far-field S is the only S it has (the
/// model is defined on the fibre's width average), so the offset h of a path vertex is ignored;
/// its three lobes are the three slots (the residual p >= 3 rides in TRT's, sharing its M_p).
impl FiberModel for Marschner {
    fn name(&self) -> &'static str {
        "marschner"
    }
    fn eta(&self) -> f64 {
        self.params.eta
    }
    fn lobes_rgb(&self, a: &FiberAngles, sigma_a: [f64; 3]) -> [[f64; 3]; 3] {
        Marschner::lobes_rgb(self, a, sigma_a)
    }
    fn lobes_rgb_masked(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        lobes: [bool; 3],
    ) -> [[f64; 3]; 3] {
        Marschner::lobes_rgb_masked(self, a, sigma_a, lobes)
    }
    fn eval_masked(&self, a: &FiberAngles, sigma_a: f64, lobes: [bool; 3]) -> f64 {
        Marschner::eval_masked(self, a, sigma_a, lobes)
    }
    fn eval_rgb(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: [f64; 3]) -> [f64; 3] {
        Marschner::eval_rgb(self, wi, wo, tangent, sigma_a)
    }
    fn eval_at(&self, wi: DVec3, p: &ScatterPoint) -> [f64; 3] {
        Marschner::eval_rgb(self, wi, p.wo, p.tangent, p.sigma_a)
    }
    fn sample(&self, p: &ScatterPoint, rng: &mut Rng) -> Option<DVec3> {
        LobeSampler::new(self, p.tangent, p.wo, p.sigma_a, p.weight).sample(rng)
    }
    fn pdf(&self, p: &ScatterPoint, wi: DVec3) -> f64 {
        LobeSampler::new(self, p.tangent, p.wo, p.sigma_a, p.weight).pdf(wi)
    }
    fn attenuations(&self, zeta: f64, h: f64, sigma_a: [f64; 3]) -> [[f64; 3]; 4] {
        let sec = Section::new(self.params.eta, zeta.clamp(-FRAC_PI_2, FRAC_PI_2));
        let h = h.clamp(-1.0, 1.0);
        let sc = (h, (1.0 - h * h).sqrt());
        let sigma = sigma_a.map(|s| s.max(0.0));
        let [r, tt, trt] = [0, 1, 2].map(|p| sec.attenuation(p, sc, &sigma));
        // The residual p >= 3 is TRT's attenuation times F T / (1 - F T), per channel.
        let f = sec.fresnel(sc.1);
        let chord = sec.chord(h);
        let mut res = [0.0; 3];
        if self.residual {
            for (c, r) in res.iter_mut().enumerate() {
                let ft = f * (-sigma[c] * chord).exp();
                *r = trt[c] * ft / (1.0 - ft);
            }
        }
        [r, tt, trt, res]
    }
    fn lobe_count(&self) -> usize {
        3
    }
    fn lobe_slot(&self, k: usize) -> usize {
        k
    }
    fn lobe_shift(&self, k: usize) -> f64 {
        Marschner::lobe_shift(self, Lobe::ALL[k])
    }
    fn lobe_width(&self, k: usize) -> f64 {
        Marschner::lobe_width(self, Lobe::ALL[k])
    }
    fn longitudinal(&self, k: usize, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64 {
        Marschner::longitudinal(self, Lobe::ALL[k], theta_i, theta_r, extra_variance)
    }
    /// 1/cos^2(theta_d), floored at [`COS2_THETA_D_MIN`] as in S itself.
    fn geometry_factor(&self, theta_i: f64, theta_r: f64) -> f64 {
        let c = (0.5 * (theta_r - theta_i)).cos();
        1.0 / (c * c).max(COS2_THETA_D_MIN)
    }
    /// |theta_d|.
    fn azimuthal_argument(&self, theta_i: f64, theta_r: f64) -> f64 {
        (0.5 * (theta_r - theta_i)).abs()
    }
    fn azimuthal_rgb(&self, zeta: f64, phi: f64, sigma_a: [f64; 3]) -> [[f64; 3]; MAX_LOBES] {
        let n = Marschner::azimuthal_rgb(self, zeta, phi, sigma_a);
        [n[0], n[1], n[2], [0.0; 3]]
    }
}

#[cfg(test)]
mod tests;
