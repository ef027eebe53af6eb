//! The interface every fibre scattering model implements: Marschner et al. 2003
//! ([`crate::marschner`], the seed paper's model) and Chiang et al. 2016 ([`crate::chiang`], the
//! energy-conserving model of pbrt and Blender Cycles).
//!
//! # Units and conventions
//! * S(wi, wo) is the fibre's bidirectional curve scattering function (BCSDF, 1/sr): a
//!   directional light of irradiance E (measured perpendicular to the light) makes the fibre
//!   send the radiance `L = E S(wi, wo) cos(theta_i)` toward `wo`. The white furnace is
//!   `integral of S cos(theta_i) over all wi` (1 for an energy-conserving fibre at sigma_a = 0).
//! * sigma_a is one colour channel's absorption per unit fibre RADIUS; one crossing of the fibre
//!   is `2 cos(gamma_t) / cos(theta_t)` radii long.
//! * theta is the angle of a direction to the fibre's normal plane (sin theta = w . u, u the
//!   tangent root -> tip), phi = phi_r - phi_i (see [`FiberAngles`]); `theta_i` is the light's
//!   (pbrt's and Cycles' omega_i), `theta_r` the view's (their omega_o).
//! * h in [-1, 1] is the offset across the fibre at which the view ray meets it
//!   (h = sin(gamma_o)). "Far field" means S averaged over h uniform in [-1, 1]: the fibre seen
//!   from far enough that its width is not resolved, which is how `dual` and `single` shade and
//!   how the fitter sees a pixel.
//!
//! # Lobe slots
//! Every per-lobe array the renderer, the planner and the fitter pass around has the three slots
//! [R, TT, TRT] ([`Lobe`]); the light of the paths p >= 3 (the residual lobe) rides in the TRT
//! slot. A model may have more lobes internally ([`FiberModel::lobe_count`]) for the tables of
//! dual scattering, which need each lobe's own longitudinal function; [`FiberModel::lobe_slot`]
//! says which slot each of them is reported in.
//!
//! # The factorised form (for dual scattering)
//! Zinke's averages are integrals of S over the sphere; a table over (theta, sigma_a) is only
//! cheap to build because every model here factorises per lobe k as
//!
//! ```text
//! S_k(theta_i, theta_r, phi; sigma_a) = G(theta_i, theta_r) M_k(theta_i, theta_r) N_k(zeta, phi; sigma_a)
//! ```
//!
//! with a geometry factor G ([`FiberModel::geometry_factor`]), a longitudinal density M_k
//! ([`FiberModel::longitudinal`]) that does not depend on the absorption, and an azimuthal
//! factor N_k ([`FiberModel::azimuthal_rgb`], attenuation included, far field) that depends on
//! the angles only through one argument zeta in [0, pi/2] ([`FiberModel::azimuthal_argument`]):
//! |theta_d| for Marschner, |theta_r| for Chiang. The sum over k of G M_k N_k is the far-field
//! S of [`FiberModel::lobes_rgb`] (tested for both models).
use crate::angles::FiberAngles;
use crate::sampling::Rng;
use glam::DVec3;

pub use crate::angles::Lobe;

/// The most lobes a model may have internally ([`FiberModel::lobe_count`]).
pub const MAX_LOBES: usize = 4;

/// One scattering event of a path: what a model needs to sample and evaluate the next direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScatterPoint {
    /// The fibre tangent, root -> tip (unit).
    pub tangent: DVec3,
    /// The direction toward the previous vertex of the path (the view), away from the fibre
    /// (unit).
    pub wo: DVec3,
    /// Where the view ray met the fibre: h = sin(gamma_o) in [-1, 1], from the surface normal
    /// there by [`crate::chiang::offset_from_normal`] (its sign convention puts the R lobe on
    /// the mirror direction of the surface at the hit). None: not known, shade the far field.
    pub h: Option<f64>,
    /// Absorption per unit radius, per channel.
    pub sigma_a: [f64; 3],
    /// The path throughput per channel, to choose lobes in proportion to what they carry.
    pub weight: [f64; 3],
}

/// A fibre scattering model (module doc for units and conventions).
pub trait FiberModel: Send + Sync {
    /// Short name as in scene and spec files (`"marschner"`, `"chiang"`).
    fn name(&self) -> &'static str;

    /// Relative refractive index of the fibre.
    fn eta(&self) -> f64;

    /// Far-field S per lobe slot [R, TT, TRT + p >= 3] and channel (1/sr; cos(theta_i) not
    /// included) for the absorption `sigma_a` per channel.
    fn lobes_rgb(&self, a: &FiberAngles, sigma_a: [f64; 3]) -> [[f64; 3]; 3];

    /// [`FiberModel::lobes_rgb`] with the slots whose `lobes` flag is false left at 0 (and not
    /// computed where the model can avoid it); the others bit for bit as `lobes_rgb`.
    fn lobes_rgb_masked(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        lobes: [bool; 3],
    ) -> [[f64; 3]; 3] {
        let mut l = self.lobes_rgb(a, sigma_a);
        for (slot, on) in l.iter_mut().zip(lobes) {
            if !on {
                *slot = [0.0; 3];
            }
        }
        l
    }

    /// The far-field S of one channel (absorption `sigma_a`) summed over the slots whose
    /// `lobes` flag is true, 1/sr: [`FiberModel::lobes_rgb_masked`] for a single channel, which
    /// a model may compute more cheaply than three.
    fn eval_masked(&self, a: &FiberAngles, sigma_a: f64, lobes: [bool; 3]) -> f64 {
        let l = self.lobes_rgb_masked(a, [sigma_a; 3], lobes);
        l[0][0] + l[1][0] + l[2][0]
    }

    /// Far-field S per channel for light direction `wi`, view direction `wo` (both away from
    /// the fibre) and `tangent` (root -> tip); any lengths. 1/sr.
    fn eval_rgb(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: [f64; 3]) -> [f64; 3];

    /// S per channel toward `p.wo` from `wi` at the offset `p.h` (far field when None, or for
    /// a model that has no offset dependence). 1/sr. This is what a path tracer evaluates.
    fn eval_at(&self, wi: DVec3, p: &ScatterPoint) -> [f64; 3];

    /// [`FiberModel::eval_at`] summed over the lobe slots [R, TT, TRT + p >= 3] whose `lobes`
    /// flag is true, per channel, 1/sr; the far field when `p.h` is None or the model has no
    /// offset dependence (then it equals the sum of [`FiberModel::lobes_rgb_masked`]).
    fn eval_at_masked(&self, wi: DVec3, p: &ScatterPoint, lobes: [bool; 3]) -> [f64; 3] {
        let a = FiberAngles::from_directions(wi, p.wo, p.tangent);
        let l = self.lobes_rgb_masked(&a, p.sigma_a, lobes);
        [0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c])
    }

    /// Whether [`FiberModel::eval_at`] depends on the offset h of the view ray across the
    /// fibre (Chiang's model does; Marschner's, as implemented here, is far-field only).
    fn shades_per_offset(&self) -> bool {
        false
    }

    /// Draws a light direction `wi` for the scattering event `p` (unit), or None when the draw
    /// leaves the sphere of directions (the density of [`FiberModel::pdf`] is that of the
    /// unnormalised draw, so dropping these keeps an estimate exact).
    fn sample(&self, p: &ScatterPoint, rng: &mut Rng) -> Option<DVec3>;

    /// The density per steradian with which [`FiberModel::sample`] draws the unit direction
    /// `wi` for `p` (exact, all lobes of the mixture).
    fn pdf(&self, p: &ScatterPoint, wi: DVec3) -> f64;

    /// The attenuations A_p for p = 0, 1, 2 and the sum over p >= 3, per channel, at the
    /// azimuthal argument `zeta` ([`FiberModel::azimuthal_argument`]: |theta_d| for Marschner,
    /// the view's |theta_r| for Chiang) and offset `h`: the fraction of the light entering that
    /// path family (Fresnel and absorption; no direction densities).
    fn attenuations(&self, zeta: f64, h: f64, sigma_a: [f64; 3]) -> [[f64; 3]; 4];

    /// Number of lobes k of the factorised form (3 or 4; at most [`MAX_LOBES`]).
    fn lobe_count(&self) -> usize;

    /// The lobe slot (0 R, 1 TT, 2 TRT) lobe k is reported in.
    fn lobe_slot(&self, k: usize) -> usize;

    /// Mean longitudinal shift of lobe k in theta_h = (theta_i + theta_r)/2, radians: where its
    /// peak in theta_h lies (dual scattering's alpha_p).
    fn lobe_shift(&self, k: usize) -> f64;

    /// Longitudinal width of lobe k as a standard deviation in theta_h, radians (dual
    /// scattering's beta_p).
    fn lobe_width(&self, k: usize) -> f64;

    /// The longitudinal density M_k of the factorised form (module doc), widened by
    /// `extra_variance` (rad^2, in theta_h; the spread sigma_f^2 of light that crossed other
    /// fibres, 0 for direct light).
    fn longitudinal(&self, k: usize, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64;

    /// The geometry factor G(theta_i, theta_r) of the factorised form.
    fn geometry_factor(&self, theta_i: f64, theta_r: f64) -> f64;

    /// The argument zeta in [0, pi/2] on which the azimuthal factors depend.
    fn azimuthal_argument(&self, theta_i: f64, theta_r: f64) -> f64;

    /// The far-field azimuthal factors N_k(zeta, phi) of every lobe k < [`FiberModel::lobe_count`]
    /// (entries beyond it are 0), attenuation included, per channel; 1/rad.
    fn azimuthal_rgb(&self, zeta: f64, phi: f64, sigma_a: [f64; 3]) -> [[f64; 3]; MAX_LOBES];
}
