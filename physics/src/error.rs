//! The errors of the physics layer's constructors and parsers.
use thiserror::Error;

/// A fibre model's or a table's parameter out of its range, or a malformed `fiber` object: the
/// message names the key, the value and what is accepted.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct ParamError(pub String);

impl ParamError {
    /// The message.
    pub fn message(&self) -> &str {
        &self.0
    }
}

/// Callers whose own errors are messages keep `?`.
impl From<ParamError> for String {
    fn from(e: ParamError) -> String {
        e.0
    }
}

/// A fit result (`melanin-fit/1`, [`crate::fit_file`]) that is not valid JSON, carries another
/// schema tag, or has a malformed or out-of-range melanin curve: the message names the key path
/// (`regions.front.eumelanin.t[2] ...`), without the file, which the caller adds.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct FitFileError(pub String);
