//! The render crate's errors: [`SceneError`], bad input (scene files, render settings, camera,
//! lights, scalp maps, planner options); [`ImageError`], an image file that cannot be read or
//! made; [`WriteError`], a file that could not be replaced ([`crate::atomic_file`]).
use std::path::PathBuf;
use thiserror::Error;

/// A scene error: the message names the file, key or value at fault. All are bad input (the
/// CLI exits with code 2).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct SceneError(pub String);

impl SceneError {
    /// The message.
    pub fn message(&self) -> &str {
        &self.0
    }
}

impl From<melanin_physics::error::ParamError> for SceneError {
    fn from(e: melanin_physics::error::ParamError) -> SceneError {
        SceneError(e.0)
    }
}

impl From<String> for SceneError {
    fn from(m: String) -> SceneError {
        SceneError(m)
    }
}

impl From<&str> for SceneError {
    fn from(m: &str) -> SceneError {
        SceneError(m.to_string())
    }
}

/// Callers whose own errors are messages keep `?`.
impl From<SceneError> for String {
    fn from(e: SceneError) -> String {
        e.0
    }
}

/// A file that could not be written; the target keeps what it held before.
#[derive(Debug, Error)]
pub enum WriteError {
    /// Writing the new content (to the temporary file beside the target) failed: `message` is
    /// the writer's error.
    #[error("{}: cannot write: {message}", path.display())]
    Write { path: PathBuf, message: String },
    /// The complete temporary file could not be renamed over the target.
    #[error("{}: cannot move the new file into place: {error}", path.display())]
    Rename {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// An image file that cannot be read, an image pair that cannot be compared, or an image that
/// could not be written. All but [`ImageError::Write`] are bad input.
#[derive(Debug, Error)]
pub enum ImageError {
    /// An output name that ends in neither .png nor .exr.
    #[error(
        "{}: output must end in .png (8-bit sRGB) or .exr (linear float)",
        path.display()
    )]
    UnknownKind { path: PathBuf },
    /// A file that cannot be opened or decoded as an image.
    #[error("{}: cannot read image: {error}", path.display())]
    Read {
        path: PathBuf,
        error: image::ImageError,
    },
    /// Two images (width x height) and a mask (pixels) that differ in size.
    #[error(
        "images of {} x {} and {} x {} pixels with a mask of {mask}: sizes differ",
        a.0,
        a.1,
        b.0,
        b.1
    )]
    SizeMismatch {
        a: (u32, u32),
        b: (u32, u32),
        mask: usize,
    },
    /// Encoding or writing the file failed; nothing was replaced.
    #[error(transparent)]
    Write(#[from] WriteError),
}

impl ImageError {
    /// Whether the input is at fault (every variant but [`ImageError::Write`]).
    pub fn is_input(&self) -> bool {
        !matches!(self, ImageError::Write(_))
    }
}
