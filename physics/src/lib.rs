//! melanin-physics: the physics of light in melanin-pigmented hair fibres.
//!
//! * [`absorption`]: the seed paper's sigma_a = 33 (rho_e^2 sigma_e + rho_p^2 sigma_p) and its
//!   inverses and conversions (pbrt, Blender Cycles, Chiang 2016).
//! * [`angles`]: the angles of a light/view pair about a fibre, the lobe slots, Fresnel.
//! * [`fiber_model`]: the interface every fibre scattering model implements.
//! * [`error`]: [`error::ParamError`], the error of the constructors and parsers, and
//!   [`error::FitFileError`], that of fit results.
//! * [`fiber`]: the closed set of fibre models ([`fiber::Fiber`]) behind the interface.
//! * [`fiber_config`]: the `"fiber"` JSON object of scenes and specs: which model, its parameters.
//! * [`fit_file`]: the melanin curves of a fit result (`melanin-fit/1`), written by the fitter and
//!   read by the renderer and the exports.
//! * [`chiang`]: Chiang et al. 2016's energy-conserving fibre (R, TT, TRT, residual).
//! * [`marschner`]: single scattering in one fibre (R, TT, TRT and the residual p >= 3).
//! * [`dual_scattering`]: Zinke et al. 2008 multiple scattering in a volume of fibres.
//! * [`monotone`]: monotone cubic interpolation (melanin curves, table axes).
//! * [`sampling`]: the random-number generator and sampling functions shared by every crate.
//!
//! Conventions (docs/reference.md): sigma_a is per unit fibre RADIUS; angles are radians; theta is
//! the angle of a direction to the fibre's normal plane (sin theta = w . u, with the tangent u
//! pointing root -> tip); directions point away from the shading point.

pub mod absorption;
pub mod angles;
pub mod chiang;
pub mod dual_scattering;
pub mod error;
pub mod fiber;
pub mod fiber_config;
pub mod fiber_model;
pub mod fit_file;
pub mod marschner;
pub mod monotone;
pub mod sampling;
