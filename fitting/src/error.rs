//! The fitter's errors shared by several modules: [`OutputError`], a file the fitter writes (the
//! result JSON, the comparison image, the curve plot, any saved image) that could not be made or
//! written, and [`RerenderError`], a fit that could not be drawn as strands. The errors of one
//! module live beside it: [`crate::spec::SpecError`], [`crate::photo::PhotoError`],
//! [`crate::photo::DecodeError`], [`crate::fit::FitError`],
//! [`crate::response::ResponseError`], [`crate::export::ExportError`] and
//! [`crate::pipeline::PipelineError`].
use crate::spec::SpecError;
use melanin_physics::error::ParamError;
use melanin_render::error::{SceneError, WriteError};
use plotters::drawing::DrawingAreaErrorKind;
use std::path::PathBuf;
use thiserror::Error;

/// An output that could not be made or written; the file on disk is untouched.
#[derive(Debug, Error)]
pub enum OutputError {
    /// The value could not be encoded as JSON.
    #[error("cannot encode {}: {error}", path.display())]
    Encode {
        path: PathBuf,
        error: serde_json::Error,
    },
    /// The JSON text could not be written or moved into place.
    #[error("cannot write {}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// An image could not be encoded, written or moved into place.
    #[error(transparent)]
    Image(#[from] WriteError),
    /// The embedded font could not be registered for the figures' text.
    #[error("the embedded font data/fonts/DejaVuSans.ttf is not a valid font")]
    Font,
    /// Drawing a figure failed: the drawing library's message.
    #[error("{0}")]
    Draw(String),
    /// A figure's pixel buffer does not hold its width x height pixels; the figure is named.
    #[error("{0} buffer size")]
    Buffer(&'static str),
    /// The comparison image was given a number of re-renders other than one per region, in
    /// the fit's order.
    #[error("compare image: {rerenders} re-renders for {regions} regions")]
    Rerenders { rerenders: usize, regions: usize },
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for OutputError {
    fn from(e: DrawingAreaErrorKind<E>) -> OutputError {
        OutputError::Draw(e.to_string())
    }
}

/// A fit that could not be re-rendered as strands.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RerenderError {
    /// One region cannot be drawn (no pixels, a root and tip less than a pixel apart, no
    /// strand direction, a non-finite fitted curve, or its fibre); the message names it.
    #[error("re-render of region \"{region}\": {message}")]
    Region { region: String, message: String },
    /// The spec's `fiber` object is malformed or out of range.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// The fibre model cannot be built from its parameters.
    #[error(transparent)]
    Fibre(#[from] ParamError),
    /// The re-render's scene could not be built or rendered.
    #[error(transparent)]
    Scene(#[from] SceneError),
}
