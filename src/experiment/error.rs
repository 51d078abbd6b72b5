//! [`ExperimentError`]: why an experiment stopped, and the exit code it gives the command.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::config::ConfigError;

/// Errors of an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A scenario, a sweep file or a command-line value is invalid.
    ///
    /// `origin` says which file or option; the error names the key path.
    #[error("{origin}: {error}")]
    Config {
        /// The file or option the error is about.
        origin: String,
        /// The key path and what is wrong.
        error: ConfigError,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The output folder holds results of a different experiment.
    #[error("{0}")]
    Stale(String),
    /// A figure failed.
    #[error("figure {name}: {source}")]
    Figure {
        /// The figure's file name.
        name: String,
        /// The cause.
        source: crate::figures::FigureError,
    },
    /// Some runs failed; the others' results were written.
    #[error("{failed} of {total} runs failed (see above); the others' results were written")]
    RunsFailed {
        /// Runs that failed.
        failed: usize,
        /// Runs attempted in this invocation.
        total: usize,
    },
}

impl ExperimentError {
    /// The process exit code for this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            ExperimentError::Config { .. } | ExperimentError::Stale(_) => ExitCode::from(2),
            _ => ExitCode::FAILURE,
        }
    }

    /// An I/O error about `path`, as a `map_err` argument.
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> ExperimentError {
        let path = path.into();
        move |source| ExperimentError::Io { path, source }
    }

    /// A configuration error about `origin` at key `path`.
    pub(crate) fn config(origin: impl Into<String>, path: impl Into<String>, message: impl Into<String>) -> Self {
        ExperimentError::Config {
            origin: origin.into(),
            error: ConfigError {
                path: path.into(),
                message: message.into(),
            },
        }
    }
}
