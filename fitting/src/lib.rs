//! melanin-fitting: eumelanin and pheomelanin of hair from photographs.
//!
//! The pipeline (docs/reference.md, "The fitter"): [`photo`] ingest -> [`spec`] regions, light,
//! exposure -> [`orientation`] of the strands in the image -> [`surrogate`] tables of the forward
//! model (Marschner 2003 + Zinke 2008 of melanin-render) per pixel geometry -> [`objective`] over
//! crop means -> [`solver`] (argmin) -> [`uncertainty`] -> [`result`] (`melanin-fit/1` JSON),
//! [`rerender`] (the fit drawn as strands by melanin-render), [`compare`] (through the
//! [`display`] response) and [`plot`] images; [`export`] turns a result into Blender, pbrt-v4
//! and Mitsuba 3 materials. [`pipeline`] runs the whole chain from a spec to the output files
//! (`melanin fit`).

pub mod binning;
pub mod chart;
pub mod compare;
pub mod display;
pub mod error;
pub mod export;
pub mod fit;
pub mod least_squares;
pub mod light_search;
pub mod objective;
pub mod orientation;
pub mod photo;
pub mod physics;
pub mod pipeline;
pub mod plan;
pub mod plot;
pub mod rerender;
pub mod response;
pub mod result;
pub mod solver;
pub mod spec;
pub mod surrogate;
pub mod uncertainty;
