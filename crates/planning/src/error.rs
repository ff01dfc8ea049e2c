//! Why a plan could not be made.

use std::path::PathBuf;

use otodrill_imaging::ImagingError;

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Imaging(#[from] ImagingError),
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Input(String),
    #[error("no straight line from {searched} reaches the target: {why}")]
    NoPath { searched: String, why: String },
    #[error("the predicted error: {0}")]
    Prediction(String),
}

pub(crate) fn file_err(path: &std::path::Path, message: impl Into<String>) -> PlanError {
    PlanError::File {
        path: path.to_path_buf(),
        message: message.into(),
    }
}
