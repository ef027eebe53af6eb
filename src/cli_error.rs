//! The error every subcommand returns, and the exit code it maps to.
//!
//! Exit codes: 0 success, 1 a failure while doing the work (I/O, a failed render), 2 a usage or
//! input error (the same code clap uses for its own parse errors). The message is printed as
//! `error: <message>` on stderr by `main`.

use std::fmt;
use std::io::{self, Write};
use std::process::ExitCode;

/// A subcommand's failure: what went wrong, and whether the user's input was to blame.
#[derive(Debug)]
pub enum CliError {
    /// Bad input (a value out of range, a malformed file, a missing option): exit code 2.
    Usage(String),
    /// The input was fine but the work failed (I/O, an internal limit): exit code 1.
    Failure(String),
}

impl CliError {
    /// A usage / input error (exit code 2).
    pub fn usage(message: impl Into<String>) -> CliError {
        CliError::Usage(message.into())
    }

    /// A failure while doing the work (exit code 1).
    pub fn failure(message: impl Into<String>) -> CliError {
        CliError::Failure(message.into())
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            CliError::Usage(_) => ExitCode::from(2),
            CliError::Failure(_) => ExitCode::from(1),
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Usage(m) | CliError::Failure(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for CliError {}

/// A bad physical value is the user's input: exit code 2.
impl From<melanin_physics::absorption::AbsorptionError> for CliError {
    fn from(e: melanin_physics::absorption::AbsorptionError) -> CliError {
        CliError::Usage(e.to_string())
    }
}

/// An image name or file at fault is the user's input (exit code 2); a failed write is a
/// failure (exit code 1).
impl From<melanin_render::error::ImageError> for CliError {
    fn from(e: melanin_render::error::ImageError) -> CliError {
        if e.is_input() {
            CliError::Usage(e.to_string())
        } else {
            CliError::Failure(e.to_string())
        }
    }
}

/// Writes `text` to stdout. `println!` panics when stdout is closed (`melanin ... | head`); this
/// returns an error instead, and treats a closed pipe as success since the reader is done.
pub fn write_stdout(text: &str) -> Result<(), CliError> {
    let mut out = io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(CliError::failure(format!("cannot write to stdout: {e}"))),
    }
}
