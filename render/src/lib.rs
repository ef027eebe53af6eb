//! melanin-render: the forward model of light in melanin-pigmented hair.
//!
//! * [`absorption`]: the seed paper's sigma_a = 33 (rho_e^2 sigma_e + rho_p^2 sigma_p) and its
//!   inverses and conversions (pbrt, Blender Cycles, Chiang 2016).
//! * [`fiber`]: the fibre parameters of Marschner et al. 2003, table 1.
//! * [`marschner`]: single scattering in one fibre (R, TT, TRT).
//! * [`dual_scattering`]: Zinke et al. 2008 multiple scattering in a volume of fibres.
//!
//! Conventions (DESIGN.md section 3): sigma_a is per unit fibre RADIUS; angles are radians;
//! theta is the angle of a direction to the fibre's normal plane (sin theta = w . u, with the
//! tangent u pointing root -> tip); directions point away from the shading point.

pub mod absorption;
pub mod atomic_file;
pub mod dual_scattering;
pub mod fiber;
pub mod marschner;
pub mod monotone;
pub mod bvh;
pub mod sampling;
pub mod camera;
pub mod image_io;
pub mod light;
pub mod density;
pub mod integrator;
pub mod path_tracer;
pub mod generate;
pub mod hair_file;
pub mod scalp;
pub mod strand_melanin;
pub mod strands;
pub mod tfx;
pub mod scene;
pub mod planner;
pub mod process_time;
