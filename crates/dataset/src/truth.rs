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
    /// Reads `truth.json`; its transforms must be rigid ([`isometry_of`]).
    pub fn load(path: &Path) -> Result<TruthFile, DatasetError> {
        let text = read_text(path)?;
        let file: TruthFile = serde_json::from_str(&text).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: crate::json_error(&text, &e),
        })?;
        let transforms = [
            ("cam_from_base", Some(&file.cam_from_base)),
            ("plate_board_in_part_a", file.plate_board_in_part_a.as_ref()),
        ];
        for (key, m) in transforms {
            if m.is_some_and(|m| isometry_of(m).is_none()) {
                return Err(DatasetError::Invalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "{key} is not a rigid transform: its rotation block must be orthonormal with determinant 1, and every value finite"
                    ),
                });
            }
        }
        Ok(file)
    }

    /// The file's JSON text, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// The rigid transform of a dataset 4×4 row-major matrix (its rotation block orthonormalised);
/// `None` when the block is not a rotation (`RᵀR` not within 1e-6 of the identity, or the
/// determinant not within 1e-6 of 1) or a value is not finite.
pub fn isometry_of(m: &[[f64; 4]; 4]) -> Option<Isometry3<f64>> {
    let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    if !m.iter().flatten().all(|v| v.is_finite()) || (r.determinant() - 1.0).abs() > 1e-6 {
        return None;
    }
    // A determinant of 1 alone admits shears and huge entries, on which nalgebra's rotation
    // extraction never returns.
    if (r.transpose() * r - nalgebra::Matrix3::identity()).amax() > 1e-6 {
        return None;
    }
    let rotation = nalgebra::Rotation3::from_matrix_eps(
        &r,
        f64::EPSILON,
        100,
        nalgebra::Rotation3::identity(),
    );
    let rotation = nalgebra::UnitQuaternion::from_rotation_matrix(&rotation);
    let t = nalgebra::Vector3::new(m[0][3], m[1][3], m[2][3]);
    Some(Isometry3::from_parts(t.into(), rotation))
}

/// A rigid transform as the dataset's 4×4 row-major matrix.
pub fn matrix_of(transform: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = transform.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY: [[f64; 4]; 4] = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];

    #[test]
    fn rotations_read_back() {
        let turned = Isometry3::new(
            nalgebra::Vector3::new(0.5, 0.0, 0.9),
            nalgebra::Vector3::new(std::f64::consts::PI, 0.0, 0.0),
        );
        for pose in [Isometry3::identity(), turned] {
            let back = isometry_of(&matrix_of(&pose)).unwrap();
            assert!((back.to_homogeneous() - pose.to_homogeneous()).amax() < 1e-12);
        }
    }

    /// Found by `tests/tests/readers_fuzz.rs`: a truth.json whose cam_from_base had one entry
    /// replaced (here by 1e38) kept a determinant of 1, and `isometry_of` never returned.
    #[test]
    fn a_non_rotation_with_determinant_one_is_refused_instead_of_hanging() {
        let mut huge = IDENTITY;
        huge[0][2] = 1e38;
        let mut shear = IDENTITY;
        shear[0][1] = 1.0;
        for m in [huge, shear] {
            assert!((nalgebra::Matrix3::from_fn(|i, j| m[i][j]).determinant() - 1.0).abs() < 1e-12);
            assert_eq!(isometry_of(&m), None);
        }
    }

    #[test]
    fn truth_json_with_a_non_rigid_transform_names_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("truth.json");
        let mut huge = IDENTITY;
        huge[0][2] = 1e38;
        let truth = TruthFile {
            params: Params::PAPER_A_PRIORI,
            camera: None,
            cam_from_base: IDENTITY,
            legs: LegsConfig::from_geometry(&legcal_model::LegGeometry::paper_like()),
            plate_board_in_part_a: Some(IDENTITY),
        };
        std::fs::write(&path, truth.to_json()).unwrap();
        TruthFile::load(&path).unwrap();
        for (key, bad) in [
            (
                "cam_from_base",
                TruthFile {
                    cam_from_base: huge,
                    ..truth.clone()
                },
            ),
            (
                "plate_board_in_part_a",
                TruthFile {
                    plate_board_in_part_a: Some(huge),
                    ..truth.clone()
                },
            ),
        ] {
            std::fs::write(&path, bad.to_json()).unwrap();
            let message = TruthFile::load(&path).unwrap_err().to_string();
            assert!(
                message.contains(&path.display().to_string()) && message.contains(key),
                "{message}"
            );
        }
    }
}
