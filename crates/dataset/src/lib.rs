//! The files of a legcal dataset (the contract: `docs/dataset.md`).
//!
//! - [`config`]: `i4.toml`, what the user knows before calibrating.
//! - [`legs_csv`]: `legs.csv`, the encoder readings and pose set of each leg photo.
//! - [`axes`]: `axes.json`, the bar axes the limb stage hands the identification.
//! - [`params_file`]: `i4-params.json`, the identified parameters.
//! - [`output`]: writing results without overwriting anything silently.
//!
//! Every error names the file, and the photo or line where there is one. Data that can still be
//! used with care yields a [`Warning`] instead.

pub mod axes;
pub mod camera_file;
pub mod config;
pub mod legs_csv;
pub mod output;
pub mod params_file;
pub mod straightness_csv;
pub mod truth;

use std::fmt;
use std::path::PathBuf;

pub use axes::{AxesFile, BarObservation, LimbObservation, Photo};
pub use camera_file::CameraFile;
pub use config::I4Config;
pub use legs_csv::{LegRow, PoseSet};
pub use params_file::{ParamsFile, ToolStamp};
pub use truth::{isometry_of, matrix_of, TruthFile};

/// Something wrong with a dataset file; the variants name the file and the photo or line.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} exists; pass --force to overwrite it, or choose another output")]
    WouldOverwrite { path: PathBuf },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: photo {image}: {message}")]
    InvalidPhoto {
        path: PathBuf,
        image: String,
        message: String,
    },
}

/// A problem that leaves the data usable: printed, and recorded in the report.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Warning {
    /// The photo concerned, where there is one.
    pub image: Option<String>,
    pub message: String,
}

impl Warning {
    pub fn photo(image: &str, message: impl Into<String>) -> Warning {
        Warning {
            image: Some(image.to_string()),
            message: message.into(),
        }
    }

    pub fn general(message: impl Into<String>) -> Warning {
        Warning {
            image: None,
            message: message.into(),
        }
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.image {
            Some(image) => write!(f, "{image}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

fn read_text(path: &std::path::Path) -> Result<String, DatasetError> {
    std::fs::read_to_string(path).map_err(|source| DatasetError::Read {
        path: path.to_path_buf(),
        source,
    })
}
