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

/// A board: a chessboard (inner corners `[columns, rows]`) or a ChArUco board (squares
/// `[columns, rows]`, marker side, dictionary, layout), and the square size in metres.
///
/// The keys as written: which of them a kind needs is checked by [`I4Config::load`]; the
/// checked board is [`BoardConfig::inner_corner_grid`] and [`BoardConfig::charuco`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardConfig {
    /// `"chessboard"` (the default) or `"charuco"`.
    #[serde(default, skip_serializing_if = "BoardKind::is_chessboard")]
    pub kind: BoardKind,
    /// Chessboard: inner corners `[columns, rows]` (not squares); at least `[2, 2]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_corners: Option<[u32; 2]>,
    /// ChArUco: squares `[columns, rows]` (OpenCV's `squaresX`, `squaresY`); at least `[3, 3]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squares: Option<[u32; 2]>,
    /// Side of one square, m.
    pub square: f64,
    /// ChArUco: side of one marker, m (less than `square`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker: Option<f64>,
    /// ChArUco: the ArUco dictionary, OpenCV's name (`"DICT_5X5_100"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dictionary: Option<ArucoDictionary>,
    /// ChArUco: the layout the board was made with (`docs/boards.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<CharucoLayout>,
}

/// What kind of board `[calibration_board]` or `[plate_board]` is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoardKind {
    /// Black and white squares only.
    #[default]
    Chessboard,
    /// A chessboard with an ArUco marker in every white square (OpenCV's `CharucoBoard`).
    Charuco,
}

impl BoardKind {
    /// Whether this is the default kind (not written to i4.toml).
    pub fn is_chessboard(&self) -> bool {
        *self == BoardKind::Chessboard
    }
}

/// Where a ChArUco board's black squares and markers are: OpenCV changed it for boards with an
/// even number of rows in 4.6.0 (`docs/boards.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CharucoLayout {
    /// OpenCV 4.6.0 and later (Debian 12's OpenCV, legcal's detector): the top-left square
    /// black whatever the number of rows.
    #[serde(rename = "opencv-4.6")]
    OpenCv46,
    /// Before OpenCV 4.6.0 (and `setLegacyPattern(true)` from 4.8): with an even number of rows
    /// the top-left square white. The same as `opencv-4.6` for an odd number of rows.
    #[serde(rename = "legacy")]
    Legacy,
}

/// OpenCV's predefined ArUco dictionaries, in OpenCV's order (`PREDEFINED_DICTIONARY_NAME`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(non_camel_case_types, missing_docs)]
pub enum ArucoDictionary {
    DICT_4X4_50,
    DICT_4X4_100,
    DICT_4X4_250,
    DICT_4X4_1000,
    DICT_5X5_50,
    DICT_5X5_100,
    DICT_5X5_250,
    DICT_5X5_1000,
    DICT_6X6_50,
    DICT_6X6_100,
    DICT_6X6_250,
    DICT_6X6_1000,
    DICT_7X7_50,
    DICT_7X7_100,
    DICT_7X7_250,
    DICT_7X7_1000,
    DICT_ARUCO_ORIGINAL,
    DICT_APRILTAG_16h5,
    DICT_APRILTAG_25h9,
    DICT_APRILTAG_36h10,
    DICT_APRILTAG_36h11,
}

impl ArucoDictionary {
    /// Every dictionary, in OpenCV's order.
    pub const ALL: [ArucoDictionary; 21] = [
        ArucoDictionary::DICT_4X4_50,
        ArucoDictionary::DICT_4X4_100,
        ArucoDictionary::DICT_4X4_250,
        ArucoDictionary::DICT_4X4_1000,
        ArucoDictionary::DICT_5X5_50,
        ArucoDictionary::DICT_5X5_100,
        ArucoDictionary::DICT_5X5_250,
        ArucoDictionary::DICT_5X5_1000,
        ArucoDictionary::DICT_6X6_50,
        ArucoDictionary::DICT_6X6_100,
        ArucoDictionary::DICT_6X6_250,
        ArucoDictionary::DICT_6X6_1000,
        ArucoDictionary::DICT_7X7_50,
        ArucoDictionary::DICT_7X7_100,
        ArucoDictionary::DICT_7X7_250,
        ArucoDictionary::DICT_7X7_1000,
        ArucoDictionary::DICT_ARUCO_ORIGINAL,
        ArucoDictionary::DICT_APRILTAG_16h5,
        ArucoDictionary::DICT_APRILTAG_25h9,
        ArucoDictionary::DICT_APRILTAG_36h10,
        ArucoDictionary::DICT_APRILTAG_36h11,
    ];

    /// OpenCV's number for it (`cv::aruco::PREDEFINED_DICTIONARY_NAME`).
    pub fn opencv_id(self) -> i32 {
        self as i32
    }

    /// How many markers it holds.
    pub fn markers(self) -> u32 {
        use ArucoDictionary::*;
        match self {
            DICT_4X4_50 | DICT_5X5_50 | DICT_6X6_50 | DICT_7X7_50 => 50,
            DICT_4X4_100 | DICT_5X5_100 | DICT_6X6_100 | DICT_7X7_100 => 100,
            DICT_4X4_250 | DICT_5X5_250 | DICT_6X6_250 | DICT_7X7_250 => 250,
            DICT_4X4_1000 | DICT_5X5_1000 | DICT_6X6_1000 | DICT_7X7_1000 => 1000,
            DICT_ARUCO_ORIGINAL => 1024,
            DICT_APRILTAG_16h5 => 30,
            DICT_APRILTAG_25h9 => 35,
            DICT_APRILTAG_36h10 => 2320,
            DICT_APRILTAG_36h11 => 587,
        }
    }
}

/// The ChArUco part of a checked board (as `camera.json`'s `board.charuco` records it too).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharucoConfig {
    /// Squares `[columns, rows]`.
    pub squares: [u32; 2],
    /// Side of one marker, m.
    pub marker: f64,
    /// The dictionary.
    pub dictionary: ArucoDictionary,
}

impl BoardConfig {
    /// A chessboard of `inner_corners` `[columns, rows]` and `square` (m).
    pub fn chessboard(inner_corners: [u32; 2], square: f64) -> BoardConfig {
        BoardConfig {
            kind: BoardKind::Chessboard,
            inner_corners: Some(inner_corners),
            squares: None,
            square,
            marker: None,
            dictionary: None,
            layout: None,
        }
    }

    /// A ChArUco board in OpenCV 4.6's layout.
    pub fn of_charuco(charuco: CharucoConfig, square: f64) -> BoardConfig {
        BoardConfig {
            kind: BoardKind::Charuco,
            inner_corners: None,
            squares: Some(charuco.squares),
            square,
            marker: Some(charuco.marker),
            dictionary: Some(charuco.dictionary),
            layout: Some(CharucoLayout::OpenCv46),
        }
    }

    /// The grid of chessboard corners `[columns, rows]`: `inner_corners` of a chessboard, one
    /// less than `squares` each way for a ChArUco board (`[0, 0]` where the key is missing,
    /// which [`I4Config::load`] refuses).
    pub fn inner_corner_grid(&self) -> [u32; 2] {
        match self.kind {
            BoardKind::Chessboard => self.inner_corners.unwrap_or([0, 0]),
            BoardKind::Charuco => self
                .squares
                .map_or([0, 0], |[c, r]| [c.saturating_sub(1), r.saturating_sub(1)]),
        }
    }

    /// The ChArUco description, `None` for a chessboard (or keys missing).
    pub fn charuco(&self) -> Option<CharucoConfig> {
        match self.kind {
            BoardKind::Chessboard => None,
            BoardKind::Charuco => Some(CharucoConfig {
                squares: self.squares?,
                marker: self.marker?,
                dictionary: self.dictionary?,
            }),
        }
    }

    /// Checks the keys of its kind; the message names the section `name` and the key.
    fn validate(&self, name: &str) -> Result<(), String> {
        let (low, high) = BOARD_SQUARE_RANGE_M;
        if !(self.square >= low && self.square <= high) {
            return Err(format!(
                "[{name}] square = {} m is outside {low} – {high} m (the side of one square in metres: 0.025 for 25 mm)",
                number(self.square)
            ));
        }
        let charuco_keys = [
            ("squares", self.squares.is_some()),
            ("marker", self.marker.is_some()),
            ("dictionary", self.dictionary.is_some()),
            ("layout", self.layout.is_some()),
        ];
        match self.kind {
            BoardKind::Chessboard => {
                if let Some((key, _)) = charuco_keys.iter().find(|(_, given)| *given) {
                    return Err(format!(
                        "[{name}] {key} is a ChArUco key: add kind = \"charuco\" (and squares, marker, dictionary, layout), or remove it for a chessboard"
                    ));
                }
                let Some(corners) = self.inner_corners else {
                    return Err(format!(
                        "[{name}] needs inner_corners = [columns, rows] (inner corners, not squares) for a chessboard, or kind = \"charuco\""
                    ));
                };
                if corners.iter().any(|&n| !(2..=1000).contains(&n)) {
                    return Err(format!(
                        "[{name}] inner_corners = {corners:?}: a board has 2 to 1000 inner corners each way"
                    ));
                }
            }
            BoardKind::Charuco => self.validate_charuco(name)?,
        }
        Ok(())
    }

    fn validate_charuco(&self, name: &str) -> Result<(), String> {
        if self.inner_corners.is_some() {
            return Err(format!(
                "[{name}] a ChArUco board is given by squares = [columns, rows], not inner_corners"
            ));
        }
        let missing: Vec<&str> = [
            ("squares", self.squares.is_none()),
            ("marker", self.marker.is_none()),
            ("dictionary", self.dictionary.is_none()),
            ("layout", self.layout.is_none()),
        ]
        .iter()
        .filter(|(_, absent)| *absent)
        .map(|(key, _)| *key)
        .collect();
        if !missing.is_empty() {
            return Err(format!(
                "[{name}] a ChArUco board needs {} (docs/boards.md)",
                missing.join(", ")
            ));
        }
        let (Some(squares), Some(marker), Some(dictionary), Some(layout)) =
            (self.squares, self.marker, self.dictionary, self.layout)
        else {
            return Ok(());
        };
        if squares.iter().any(|&n| !(3..=1000).contains(&n)) {
            return Err(format!(
                "[{name}] squares = {squares:?}: a ChArUco board has 3 to 1000 squares each way"
            ));
        }
        if !(marker > 0.0 && marker < self.square) {
            return Err(format!(
                "[{name}] marker = {} m must be positive and smaller than square = {} m",
                number(marker),
                number(self.square)
            ));
        }
        // Markers sit in the white squares: half of them, rounded down.
        let needed = squares[0] * squares[1] / 2;
        if needed > dictionary.markers() {
            return Err(format!(
                "[{name}] squares = {squares:?} needs {needed} markers, {dictionary:?} holds {}: choose a larger dictionary",
                dictionary.markers()
            ));
        }
        if layout == CharucoLayout::Legacy && squares[1] % 2 == 0 {
            return Err(format!(
                "[{name}] layout = \"legacy\" with an even number of rows ({}) is a layout OpenCV 4.6 cannot detect; print a board in OpenCV 4.6's layout (layout = \"opencv-4.6\"), or one with an odd number of rows (the same in both layouts)",
                squares[1]
            ));
        }
        Ok(())
    }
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
                board.validate(name)?;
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
        assert_eq!(
            config.calibration_board.unwrap().inner_corner_grid(),
            [9, 6]
        );
        assert!(config.calibration_board.unwrap().charuco().is_none());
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

    const CHARUCO: &str = r#"[calibration_board]
kind = "charuco"
squares = [12, 9]
square = 0.03
marker = 0.022
dictionary = "DICT_5X5_100"
layout = "opencv-4.6"
"#;

    #[test]
    fn reads_a_charuco_board() {
        let text = EXAMPLE.replace(
            "[calibration_board]\ninner_corners = [9, 6]\nsquare = 0.025\n",
            CHARUCO,
        );
        let config = load_str(&text).unwrap();
        let board = config.calibration_board.unwrap();
        assert_eq!(board.inner_corner_grid(), [11, 8]);
        assert_eq!(
            board.charuco(),
            Some(CharucoConfig {
                squares: [12, 9],
                marker: 0.022,
                dictionary: ArucoDictionary::DICT_5X5_100,
            })
        );
        let again: I4Config = toml::from_str(&config.to_toml()).unwrap();
        assert_eq!(again, config);
    }

    #[test]
    fn a_charuco_board_missing_a_key_or_out_of_range_is_refused_by_name() {
        let with = |from: &str, to: &str| {
            let board = CHARUCO.replace(from, to);
            let text = EXAMPLE.replace(
                "[calibration_board]\ninner_corners = [9, 6]\nsquare = 0.025\n",
                &board,
            );
            load_str(&text).unwrap_err().to_string()
        };
        for (from, to, expected) in [
            ("layout = \"opencv-4.6\"\n", "", "needs layout"),
            ("marker = 0.022\n", "", "needs marker"),
            ("marker = 0.022", "marker = 0.03", "smaller than square"),
            (
                "squares = [12, 9]",
                "squares = [12, 2]",
                "3 to 1000 squares",
            ),
            (
                "squares = [12, 9]",
                "squares = [30, 9]",
                "needs 135 markers",
            ),
            (
                "squares = [12, 9]",
                "inner_corners = [11, 8]",
                "not inner_corners",
            ),
            ("kind = \"charuco\"\n", "", "is a ChArUco key"),
            ("DICT_5X5_100", "DICT_5X5_99", "DICT_5X5_99"),
        ] {
            let message = with(from, to);
            assert!(
                message.contains(expected) && message.contains("i4.toml"),
                "{from} → {to}: {message}"
            );
        }
        // A legacy board is refused with an even number of rows only (with an odd number it is
        // the same as OpenCV 4.6's).
        let legacy = CHARUCO.replace("\"opencv-4.6\"", "\"legacy\"");
        for (squares, refused) in [("[12, 9]", false), ("[12, 8]", true)] {
            let board = legacy.replace("[12, 9]", squares);
            let text = EXAMPLE.replace(
                "[calibration_board]\ninner_corners = [9, 6]\nsquare = 0.025\n",
                &board,
            );
            match load_str(&text) {
                Ok(_) => assert!(!refused, "{squares}"),
                Err(e) => assert!(
                    refused && e.to_string().contains("even number of rows"),
                    "{e}"
                ),
            }
        }
    }

    #[test]
    fn round_trips_through_toml() {
        let config = load_str(EXAMPLE).unwrap();
        let again: I4Config = toml::from_str(&config.to_toml()).unwrap();
        assert_eq!(again, config);
    }
}
