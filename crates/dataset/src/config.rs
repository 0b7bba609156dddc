//! `i4.toml`: the a priori parameters, the legs' bar geometry, the boards and the rough camera
//! placement.

use std::path::Path;

use legcal_model::{cam_from_base_look_at, LegGeometry, Params};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::{read_text, DatasetError};

/// The whole `i4.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct I4Config {
    /// `[prior]`: the a priori kinematic parameters (m), e.g. the design values.
    pub prior: Params,
    /// `[legs]`: the observed bars.
    pub legs: LegsConfig,
    /// `[calibration_board]`: the board photographed in `camera/`, when the file has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_board: Option<BoardConfig>,
    /// `[plate_board]`: a board fixed to plate part a and seen in the leg photos, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plate_board: Option<BoardConfig>,
    /// `[camera_prior]`: the rough camera placement, when the file has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_prior: Option<CameraPrior>,
}

/// `[legs]`: the observed bars.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegsConfig {
    /// Radius of each observed bar, m.
    pub bar_radius: f64,
    /// `w_j`, half the distance between the two bars of each parallelogram, m.
    pub bar_half_spacing: [f64; 4],
    /// `e_j`, direction of each parallelogram's short sides in the base frame (need not be unit).
    pub bar_spacing_dir: [[f64; 3]; 4],
}

/// A value as a message shows it: plain, or in exponent form when very large or small.
fn number(value: f64) -> String {
    if value != 0.0 && !(1e-4..1e6).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// The bar radii i4.toml accepts (m): a value outside is a unit mistake, not a robot.
pub const BAR_RADIUS_RANGE_M: (f64, f64) = (5e-4, 0.5);
/// The board square sizes i4.toml accepts (m).
pub const BOARD_SQUARE_RANGE_M: (f64, f64) = (1e-3, 1.0);

/// A checkerboard: inner corners `[columns, rows]` and the square size in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardConfig {
    /// Inner corners `[columns, rows]` (not squares); at least `[2, 2]`.
    pub inner_corners: [u32; 2],
    /// Side of one square, m.
    pub square: f64,
}

/// `[camera_prior]`: where the camera roughly is, in the base frame (tape-measure accuracy).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraPrior {
    /// The optical centre, base frame, m.
    pub position: [f64; 3],
    /// A point on the optical axis, base frame, m; differs from `position`.
    pub look_at: [f64; 3],
    /// The base-frame direction that points to the top of the image (need be neither unit nor
    /// perpendicular to the line of sight, but not along it).
    pub image_up: [f64; 3],
}

impl CameraPrior {
    /// The rough `cam_from_base` this placement describes (`docs/dataset.md`, `[camera_prior]`);
    /// `None` when `position == look_at` or `image_up` lies along the line of sight.
    pub fn cam_from_base(&self) -> Option<Isometry3<f64>> {
        cam_from_base_look_at(
            Point3::from(self.position),
            Point3::from(self.look_at),
            Vector3::from(self.image_up),
        )
        .ok()
    }
}

impl LegsConfig {
    /// The model's leg geometry, with unit spacing directions.
    pub fn geometry(&self) -> LegGeometry {
        LegGeometry {
            bar_radius: self.bar_radius,
            bar_half_spacing: self.bar_half_spacing,
            bar_spacing_dir_in_base: std::array::from_fn(|j| {
                Vector3::from(self.bar_spacing_dir[j]).normalize()
            }),
        }
    }

    /// The `[legs]` section of the model's leg geometry (its unit spacing directions as they
    /// are).
    pub fn from_geometry(geometry: &LegGeometry) -> LegsConfig {
        LegsConfig {
            bar_radius: geometry.bar_radius,
            bar_half_spacing: geometry.bar_half_spacing,
            bar_spacing_dir: std::array::from_fn(|j| geometry.bar_spacing_dir_in_base[j].into()),
        }
    }
}

impl I4Config {
    /// Reads and checks `i4.toml`: a TOML error is [`DatasetError::Syntax`], a value out of
    /// range (`docs/dataset.md`) [`DatasetError::Invalid`] naming the key.
    pub fn load(path: &Path) -> Result<I4Config, DatasetError> {
        let text = read_text(path)?;
        let config: I4Config = toml::from_str(&text).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        config.validate().map_err(|message| DatasetError::Invalid {
            path: path.to_path_buf(),
            message,
        })?;
        Ok(config)
    }

    /// The TOML text of this configuration (empty if it cannot be serialised).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every value against its physical sense; the message names the key and the range.
    fn validate(&self) -> Result<(), String> {
        self.prior.validate().map_err(|e| format!("[prior]: {e}"))?;
        let legs = &self.legs;
        let (low, high) = BAR_RADIUS_RANGE_M;
        if !(legs.bar_radius >= low && legs.bar_radius <= high) {
            return Err(format!(
                "[legs] bar_radius = {} m is outside {low} – {high} m (a bar's radius in metres: 0.008 for a 16 mm bar)",
                number(legs.bar_radius)
            ));
        }
        for j in 0..4 {
            let w = legs.bar_half_spacing[j];
            if !(w > 0.0 && w.is_finite()) {
                return Err(format!(
                    "[legs] bar_half_spacing[{j}] = {w} (leg {}) must be a positive length in metres",
                    j + 1
                ));
            }
            let e = Vector3::from(legs.bar_spacing_dir[j]);
            // Bounded components first: a norm of components beyond 1e154 overflows.
            let bounded = e.iter().all(|v| v.abs() <= 1e6);
            if !(bounded && e.norm() > 1e-9) {
                return Err(format!(
                    "[legs] bar_spacing_dir[{j}] = {:?} (leg {}) must be a non-zero direction",
                    legs.bar_spacing_dir[j],
                    j + 1
                ));
            }
        }
        for (name, board) in [
            ("calibration_board", &self.calibration_board),
            ("plate_board", &self.plate_board),
        ] {
            if let Some(board) = board {
                if board
                    .inner_corners
                    .iter()
                    .any(|&n| !(2..=1000).contains(&n))
                {
                    return Err(format!(
                        "[{name}] inner_corners = {:?}: a board has 2 to 1000 inner corners each way",
                        board.inner_corners
                    ));
                }
                let (low, high) = BOARD_SQUARE_RANGE_M;
                if !(board.square >= low && board.square <= high) {
                    return Err(format!(
                        "[{name}] square = {} m is outside {low} – {high} m (the side of one square in metres: 0.025 for 25 mm)",
                        number(board.square)
                    ));
                }
            }
        }
        if let Some(camera) = &self.camera_prior {
            if camera.cam_from_base().is_none() {
                return Err(
                    "[camera_prior]: position and look_at must differ, and image_up must not point along the view"
                        .to_string(),
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const EXAMPLE: &str = r#"
[prior]
H = 0.5000
q02 = 1.5705
q03 = 1.2190
q04 = 2.8700
S = 0.1536
D = 0.1536
L = 1.0010

[legs]
bar_radius = 0.008
bar_half_spacing = [0.04, 0.04, 0.04, 0.04]
bar_spacing_dir = [[0,1,0], [0,1,0], [0,1,0], [0,1,0]]

[calibration_board]
inner_corners = [9, 6]
square = 0.025

[camera_prior]
position = [0.0, 0.5, 0.9]
look_at = [0.0, 0.5, -0.8]
image_up = [1, 0, 0]
"#;

    fn load_str(text: &str) -> Result<I4Config, DatasetError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("i4.toml");
        std::fs::write(&path, text).unwrap();
        I4Config::load(&path)
    }

    #[test]
    fn reads_the_dataset_example() {
        let config = load_str(EXAMPLE).unwrap();
        assert_eq!(config.prior, Params::PAPER_A_PRIORI);
        assert_eq!(config.calibration_board.unwrap().inner_corners, [9, 6]);
        assert!(config.plate_board.is_none());
        assert!(config.camera_prior.unwrap().cam_from_base().is_some());
    }

    #[test]
    fn errors_name_the_file_and_key() {
        let text = EXAMPLE.replace("bar_radius = 0.008", "bar_radius = -0.008");
        let message = load_str(&text).unwrap_err().to_string();
        assert!(
            message.contains("i4.toml") && message.contains("bar_radius"),
            "{message}"
        );
        for (radius, shown) in [
            ("1e300", "1e300"),
            ("8.0", "8"),
            ("0.0001", "0.0001"),
            ("nan", "NaN"),
        ] {
            let text = EXAMPLE.replace("bar_radius = 0.008", &format!("bar_radius = {radius}"));
            let message = load_str(&text).unwrap_err().to_string();
            assert!(
                message.contains(&format!("bar_radius = {shown} m is outside 0.0005 – 0.5 m")),
                "{message}"
            );
        }
        let text = EXAMPLE.replace("inner_corners = [9, 6]", "inner_corners = [9, 4294967295]");
        let message = load_str(&text).unwrap_err().to_string();
        assert!(message.contains("2 to 1000 inner corners"), "{message}");
        let text = EXAMPLE.replace("square = 0.025", "square = 25");
        let message = load_str(&text).unwrap_err().to_string();
        assert!(message.contains("square = 25 m is outside"), "{message}");
        let text = EXAMPLE.replace("L = 1.0010\n", "");
        let message = load_str(&text).unwrap_err().to_string();
        assert!(message.contains("missing field `L`"), "{message}");
    }

    #[test]
    fn round_trips_through_toml() {
        let config = load_str(EXAMPLE).unwrap();
        let again: I4Config = toml::from_str(&config.to_toml()).unwrap();
        assert_eq!(again, config);
    }
}
