//! melanin-render: the strand renderer of melanin hair.
//!
//! Geometry (strands, hair files, TressFX, the generator, scalp regions and melanin along the
//! strands), the capsule BVH, cameras and lights, the integrators (`dual`, `single`, `path`),
//! the density grid, the planner and image I/O. The fibre physics lives in `melanin-physics`;
//! its modules are re-exported here under their own names.
//!
//! Conventions (docs/reference.md): sigma_a is per unit fibre RADIUS; angles are radians; theta is
//! the angle of a direction to the fibre's normal plane (sin theta = w . u, with the tangent u
//! pointing root -> tip); directions point away from the shading point.
pub use melanin_physics::{
    absorption, angles, dual_scattering, fiber, fiber_model, marschner, monotone, sampling,
};

pub mod accel;
pub mod atomic_file;
/// [`accel`] under the name the workspace uses (`bvh::Bvh`, `bvh::FiberGeometry`, ...).
pub use accel as bvh;
pub mod camera;
pub mod density;
pub mod error;
pub mod image_io;
pub mod integrator;
pub mod light;
/// The `path` integrator ([`integrator::path`]), under its former name.
pub use integrator::path as path_tracer;
pub mod generate;
pub mod hair_file;
pub mod planner;
pub mod process_time;
pub mod scalp;
pub mod scene;
pub mod strand_melanin;
pub mod strands;
pub mod tfx;
