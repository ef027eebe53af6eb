//! The render crate's error of bad input, [`SceneError`]: scene files, render settings, camera,
//! lights, scalp maps, planner options.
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
