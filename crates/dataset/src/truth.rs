//! `truth.json`: the ground truth of a synthetic dataset. Calibration never reads it; tests and
//! benchmarks compare against it.

use std::path::Path;

use legcal_model::Params;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::config::LegsConfig;
use crate::{read_text, DatasetError};

/// The content of `truth.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TruthFile {
    /// The true parameters (m).
    pub params: Params,
    /// Intrinsics of the camera that took the photos, with `camera.json`'s keys, kept as
    /// written and not checked (absent for an axes-only set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<serde_json::Value>,
    /// The true camera pose, 4×4 row-major: base frame → camera frame of every photo (m).
    pub cam_from_base: [[f64; 4]; 4],
    /// The true `[legs]` (same keys and units as `i4.toml`).
    pub legs: LegsConfig,
    /// 4×4 row-major, plate board frame → part-a frame (m), when the set has a plate board.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plate_board_in_part_a: Option<[[f64; 4]; 4]>,
}

impl TruthFile {
    /// Reads `truth.json`; only its shape is checked (a matrix becomes a transform through
    /// [`isometry_of`]).
    pub fn load(path: &Path) -> Result<TruthFile, DatasetError> {
        let text = read_text(path)?;
        serde_json::from_str(&text).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// The file's JSON text, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// The rigid transform of a dataset 4×4 row-major matrix (its rotation block orthonormalised);
/// `None` when the block is not a rotation (determinant not near 1) or a value is not finite.
pub fn isometry_of(m: &[[f64; 4]; 4]) -> Option<Isometry3<f64>> {
    let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    if !m.iter().flatten().all(|v| v.is_finite()) || (r.determinant() - 1.0).abs() > 1e-6 {
        return None;
    }
    let rotation = nalgebra::UnitQuaternion::from_matrix(&r);
    let t = nalgebra::Vector3::new(m[0][3], m[1][3], m[2][3]);
    Some(Isometry3::from_parts(t.into(), rotation))
}

/// A rigid transform as the dataset's 4×4 row-major matrix.
pub fn matrix_of(transform: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = transform.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}
