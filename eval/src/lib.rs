//! melanin-eval: how well the toolkit does, measured.
//!
//! * [`regress`]: fits of synthetic renders with known melanin (the regression suites of
//!   `melanin regress`), each judged against its truth.
//! * [`bench`]: run time against error of the render and fit settings (`melanin bench`).
//! * [`cycles`]: the forward model against the bundled Blender Cycles renders.
//!
//! Applications of the libraries, not part of them: the fitter and the renderer never depend
//! on this crate.

pub mod bench;
pub mod cycles;
pub mod error;
pub mod regress;
