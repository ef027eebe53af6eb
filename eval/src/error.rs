//! The evaluation tools' error, [`EvalError`]: what stopped a suite, a bench or a Cycles
//! comparison, as a message that names the case, file or setting, sorted by what failed.
use melanin_fitting::error::OutputError;
use melanin_fitting::fit::FitError;
use melanin_fitting::photo::PhotoError;
use melanin_fitting::spec::SpecError;
use melanin_render::error::{ImageError, SceneError, WriteError};
use plotters::drawing::DrawingAreaErrorKind;
use thiserror::Error;

/// A failed evaluation step. The variant says what failed; the message is the whole text.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EvalError {
    /// Bad input: a suite name, a case filter, the data folder, a report or an image read.
    #[error("{0}")]
    Input(String),
    /// A case's scene could not be built or rendered, or its render cannot make a photo.
    #[error("{0}")]
    Render(String),
    /// A fit failed, did not finish in time, or panicked.
    #[error("{0}")]
    Fit(String),
    /// A file or folder could not be written or created.
    #[error("{0}")]
    Write(String),
}

impl EvalError {
    /// The message.
    pub fn message(&self) -> &str {
        match self {
            EvalError::Input(m)
            | EvalError::Render(m)
            | EvalError::Fit(m)
            | EvalError::Write(m) => m,
        }
    }

    /// The same error with `what: ` before its message.
    pub fn context(self, what: impl std::fmt::Display) -> EvalError {
        let wrap = |m: String| format!("{what}: {m}");
        match self {
            EvalError::Input(m) => EvalError::Input(wrap(m)),
            EvalError::Render(m) => EvalError::Render(wrap(m)),
            EvalError::Fit(m) => EvalError::Fit(wrap(m)),
            EvalError::Write(m) => EvalError::Write(wrap(m)),
        }
    }
}

/// A scene file or render error is a failed render.
impl From<SceneError> for EvalError {
    fn from(e: SceneError) -> EvalError {
        EvalError::Render(e.0)
    }
}

/// An image read or compared is input; an image written is a write.
impl From<ImageError> for EvalError {
    fn from(e: ImageError) -> EvalError {
        if e.is_input() {
            EvalError::Input(e.to_string())
        } else {
            EvalError::Write(e.to_string())
        }
    }
}

impl From<SpecError> for EvalError {
    fn from(e: SpecError) -> EvalError {
        EvalError::Input(e.0)
    }
}

impl From<PhotoError> for EvalError {
    fn from(e: PhotoError) -> EvalError {
        EvalError::Input(e.to_string())
    }
}

impl From<FitError> for EvalError {
    fn from(e: FitError) -> EvalError {
        EvalError::Fit(e.to_string())
    }
}

impl From<OutputError> for EvalError {
    fn from(e: OutputError) -> EvalError {
        EvalError::Write(e.to_string())
    }
}

impl From<WriteError> for EvalError {
    fn from(e: WriteError) -> EvalError {
        EvalError::Write(e.to_string())
    }
}

/// Drawing a figure failed: its file is not written.
impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for EvalError {
    fn from(e: DrawingAreaErrorKind<E>) -> EvalError {
        EvalError::Write(e.to_string())
    }
}

/// Callers whose own errors are messages keep `?`.
impl From<EvalError> for String {
    fn from(e: EvalError) -> String {
        match e {
            EvalError::Input(m)
            | EvalError::Render(m)
            | EvalError::Fit(m)
            | EvalError::Write(m) => m,
        }
    }
}
