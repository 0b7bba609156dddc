//! Camera files of other tools, in and out (`docs/camera-files.md`).
//!
//! Read: legcal's `camera.json`, OpenCV FileStorage YAML and XML (the keys of OpenCV's
//! calibration samples), ROS `camera_info` YAML, Kalibr `camchain.yaml` (`cam0`) and mrcal
//! `.cameramodel`. Written beside `camera.json`: `camera.yml` (OpenCV), `camera-ros.yaml` (ROS)
//! and `camera.cameramodel` (mrcal). Every format is converted to and from [`CameraFile`], the
//! record of `camera.json`, so the rest of legcal sees one camera type.
//!
//! The model is OpenCV's pinhole with `k1 k2 p1 p2 [k3 [k4 k5 k6]]` (`legcal_lens::Camera`);
//! a file in another model (fisheye/equidistant, omni, splined, thin-prism terms…) is refused
//! with [`DatasetError::UnsupportedCamera`], naming the model and the file. The foreign
//! formats carry no uncertainty: a camera read from one has no `std` and is taken as exact
//! (`CalibratedCamera { covariance: None }`).
//!
//! The format is told by the extension (`.json`, `.xml`, `.cameramodel`) and otherwise by the
//! content ([`CameraFormat::detect`]).
//!
//! YAML is read with `serde-saphyr` after [`opencv::yaml_text`] has made OpenCV's dialect plain
//! YAML (its `%YAML:1.0` directive and `!!opencv-matrix` tags).

pub mod kalibr;
pub mod mrcal;
pub mod opencv;
pub mod python_literal;
pub mod ros;

use std::path::{Path, PathBuf};

use legcal_lens::Camera;

use crate::{read_text, CameraFile, DatasetError};

/// The camera file formats legcal reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraFormat {
    /// legcal's `camera.json`.
    Legcal,
    /// OpenCV FileStorage YAML (`camera_matrix`, `distortion_coefficients`).
    OpenCvYaml,
    /// OpenCV FileStorage XML.
    OpenCvXml,
    /// ROS `camera_info` YAML (`camera_calibration_parsers`).
    Ros,
    /// Kalibr `camchain.yaml`.
    Kalibr,
    /// mrcal `.cameramodel`.
    Mrcal,
}

impl CameraFormat {
    /// The format's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            CameraFormat::Legcal => "legcal camera.json",
            CameraFormat::OpenCvYaml => "OpenCV FileStorage YAML",
            CameraFormat::OpenCvXml => "OpenCV FileStorage XML",
            CameraFormat::Ros => "ROS camera_info YAML",
            CameraFormat::Kalibr => "Kalibr camchain YAML",
            CameraFormat::Mrcal => "mrcal cameramodel",
        }
    }

    /// The format of `path` with content `text`: `.json`, `.xml` and `.cameramodel` by the
    /// extension; otherwise by the content: a Python dict with a `lensmodel` is mrcal's, other
    /// `{…}` JSON, `<…>` XML, and YAML by its top-level keys (`cam0`: Kalibr;
    /// `distortion_model`, `rectification_matrix` or `projection_matrix`: ROS;
    /// `camera_matrix`: OpenCV).
    pub fn detect(path: &Path, text: &str) -> Option<CameraFormat> {
        let extension = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match extension.as_deref() {
            Some("json") => return Some(CameraFormat::Legcal),
            Some("xml") => return Some(CameraFormat::OpenCvXml),
            Some("cameramodel") => return Some(CameraFormat::Mrcal),
            _ => {}
        }
        let body = text
            .trim_start_matches('\u{feff}')
            .lines()
            .map(str::trim_start)
            .find(|l| !l.is_empty() && !l.starts_with('#'))
            .unwrap_or("");
        if body.starts_with('{') {
            return Some(
                if text.contains("lensmodel") || text.contains("lens_model") {
                    CameraFormat::Mrcal
                } else {
                    CameraFormat::Legcal
                },
            );
        }
        if body.starts_with('<') {
            return Some(CameraFormat::OpenCvXml);
        }
        let keys: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with([' ', '\t', '#', '%', '-']))
            .filter_map(|l| {
                l.split_once(':')
                    .map(|(k, _)| k.trim().trim_matches(['"', '\'']))
            })
            .collect();
        let has = |key: &str| keys.contains(&key);
        if has("cam0") {
            Some(CameraFormat::Kalibr)
        } else if has("distortion_model") || has("rectification_matrix") || has("projection_matrix")
        {
            Some(CameraFormat::Ros)
        } else if has("camera_matrix") {
            Some(CameraFormat::OpenCvYaml)
        } else {
            None
        }
    }
}

/// Reads a camera file in any of the [`CameraFormat`]s and returns its record (for a foreign
/// format: the intrinsics, no `std`, and the reprojection error where the file has one) and
/// the format it was read as.
pub fn load(path: &Path) -> Result<(CameraFile, CameraFormat), DatasetError> {
    let text = read_text(path)?;
    let Some(format) = CameraFormat::detect(path, &text) else {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            message: "not a camera file legcal knows: expected legcal's camera.json, an OpenCV FileStorage YAML or XML (camera_matrix, distortion_coefficients, image_width, image_height), a ROS camera_info YAML, a Kalibr camchain.yaml (cam0) or an mrcal .cameramodel".to_string(),
        });
    };
    let file = match format {
        CameraFormat::Legcal => CameraFile::load(path)?,
        CameraFormat::OpenCvYaml => opencv::read_yaml(path, &text)?,
        CameraFormat::OpenCvXml => opencv::read_xml(path, &text)?,
        CameraFormat::Ros => ros::read(path, &text)?,
        CameraFormat::Kalibr => kalibr::read(path, &text)?,
        CameraFormat::Mrcal => mrcal::read(path, &text)?,
    };
    Ok((file, format))
}

/// The files written beside `camera_json` (`DIR/STEM.json`): `DIR/STEM.yml` (OpenCV),
/// `DIR/STEM-ros.yaml` (ROS) and `DIR/STEM.cameramodel` (mrcal), with their text for `file`.
/// Only a `.json` ending is taken off the name: `cam-blur1.3` gives `cam-blur1.3.yml`, not
/// `cam-blur1.yml` (a dot inside a name is not an extension to replace).
pub fn companions(camera_json: &Path) -> [(PathBuf, CameraFormat); 3] {
    let stem = crate::output::name_without_extension(camera_json, ".json")
        .filter(|stem| !stem.is_empty())
        .unwrap_or_else(|| "camera".to_string());
    let beside = |name: String| camera_json.with_file_name(name);
    [
        (beside(format!("{stem}.yml")), CameraFormat::OpenCvYaml),
        (beside(format!("{stem}-ros.yaml")), CameraFormat::Ros),
        (beside(format!("{stem}.cameramodel")), CameraFormat::Mrcal),
    ]
}

/// The text of `file` in `format` (OpenCV YAML, ROS or mrcal; the others are not written and
/// give `None`). `camera_name` names the camera in the ROS file.
pub fn to_text(format: CameraFormat, file: &CameraFile) -> Option<String> {
    match format {
        CameraFormat::OpenCvYaml => Some(opencv::to_yaml(file)),
        CameraFormat::Ros => Some(ros::to_yaml(file, "legcal")),
        CameraFormat::Mrcal => Some(mrcal::to_cameramodel(file)),
        CameraFormat::Legcal => Some(file.to_json()),
        CameraFormat::OpenCvXml | CameraFormat::Kalibr => None,
    }
}

/// `x` as the shortest text that reads back as the same f64, always with a `.` or an
/// exponent written `1.0e-20`: YAML 1.1 readers (PyYAML) take `1e-20` for a string.
pub(crate) fn float(x: f64) -> String {
    let text = format!("{x:?}");
    match text.split_once('e') {
        Some((mantissa, exponent)) if !mantissa.contains('.') => {
            format!("{mantissa}.0e{exponent}")
        }
        _ => text,
    }
}

/// The values as `a, b, c` (see [`float`]).
pub(crate) fn floats(values: &[f64]) -> String {
    values
        .iter()
        .map(|&v| float(v))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The `3×3` camera matrix of `file`, row by row.
pub(crate) fn camera_matrix(file: &CameraFile) -> [f64; 9] {
    [file.fx, 0.0, file.cx, 0.0, file.fy, file.cy, 0.0, 0.0, 1.0]
}

/// A foreign file's intrinsics as legcal's record, checked as `camera.json` is: the size, a
/// camera matrix without skew, and distortion coefficients legcal models. `what` names the
/// format in messages.
pub(crate) struct Intrinsics {
    pub width: f64,
    pub height: f64,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub dist: Vec<f64>,
    pub rms_px: Option<f64>,
}

impl Intrinsics {
    /// From a row-major `3×3` camera matrix; its skew must be 0 and its last row `0 0 1`.
    pub fn from_matrix(
        path: &Path,
        key: &str,
        k: &[f64],
        width: f64,
        height: f64,
        dist: Vec<f64>,
    ) -> Result<Intrinsics, DatasetError> {
        if k.len() != 9 {
            return Err(invalid(
                path,
                format!("{key} has {} values; a camera matrix has 9 (3×3)", k.len()),
            ));
        }
        if k[1] != 0.0 {
            return Err(invalid(
                path,
                format!("{key} has a skew of {} (its row 1, column 2); legcal's camera model has none: recalibrate without skew", k[1]),
            ));
        }
        if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
            return Err(invalid(
                path,
                format!(
                    "{key} is not a camera matrix [fx 0 cx; 0 fy cy; 0 0 1]: its values are {k:?}"
                ),
            ));
        }
        Ok(Intrinsics {
            width,
            height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            dist,
            rms_px: None,
        })
    }

    /// The record, checked: a size of 1 to 100000 px each way and a usable camera.
    pub fn into_file(self, path: &Path) -> Result<CameraFile, DatasetError> {
        let size =
            |v: f64| (v.fract() == 0.0 && (1.0..=100_000.0).contains(&v)).then_some(v as u32);
        let (Some(width), Some(height)) = (size(self.width), size(self.height)) else {
            return Err(invalid(
                path,
                format!(
                    "image size {} × {} px: an image has a whole number of 1 to 100000 pixels each way",
                    self.width, self.height
                ),
            ));
        };
        let dist = opencv_distortion(path, self.dist)?;
        let file = CameraFile {
            width,
            height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            dist,
            rms_px: self.rms_px.filter(|r| r.is_finite()),
            std: None,
            covariance: None,
            projection_uncertainty: None,
            cross_validation: None,
            board: None,
            views: Vec::new(),
            skipped: Vec::new(),
            tool: None,
        };
        Camera::new(
            width, height, file.fx, file.fy, file.cx, file.cy, &file.dist,
        )
        .map_err(|e| invalid(path, e.to_string()))?;
        Ok(file)
    }
}

/// Distortion coefficients in OpenCV's order as legcal models them: none (a pinhole: five
/// zeros), 4, 5 or 8; 12 or 14 (thin prism, tilt) when the terms past the eighth are zero.
fn opencv_distortion(path: &Path, mut dist: Vec<f64>) -> Result<Vec<f64>, DatasetError> {
    match dist.len() {
        0 => Ok(vec![0.0; 5]),
        4 | 5 | 8 => Ok(dist),
        12 | 14 if dist[8..].iter().all(|&d| d == 0.0) => {
            dist.truncate(8);
            Ok(dist)
        }
        12 | 14 => Err(DatasetError::UnsupportedCamera {
            path: path.to_path_buf(),
            model: format!("{} distortion coefficients with thin-prism or tilt terms (s1–s4, τx, τy) not zero", dist.len()),
        }),
        n => Err(invalid(
            path,
            format!("{n} distortion coefficients; legcal reads OpenCV's 4, 5 or 8 (k1 k2 p1 p2 [k3 [k4 k5 k6]])"),
        )),
    }
}

pub(crate) fn invalid(path: &Path, message: String) -> DatasetError {
    DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

pub(crate) fn syntax(path: &Path, message: String) -> DatasetError {
    DatasetError::Syntax {
        path: path.to_path_buf(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn companions_keep_a_dot_inside_the_name() {
        let names =
            |path: &str| companions(Path::new(path)).map(|(p, _)| p.to_string_lossy().into_owned());
        assert_eq!(
            names("out/cam-blur1.3-jpeg90"),
            [
                "out/cam-blur1.3-jpeg90.yml",
                "out/cam-blur1.3-jpeg90-ros.yaml",
                "out/cam-blur1.3-jpeg90.cameramodel"
            ]
        );
        assert_eq!(names("out/camera.JSON")[0], "out/camera.yml");
        assert_eq!(names("out/v1.2.json")[1], "out/v1.2-ros.yaml");
        assert_eq!(names("out/.json")[2], "out/camera.cameramodel");
    }

    #[test]
    fn floats_read_back_exactly_and_keep_a_dot_for_pyyaml() {
        for x in [780.0, 0.1, -1e-20, 1e300, 5e-324, 515.3000000000001, 0.0] {
            let text = float(x);
            assert_eq!(text.parse::<f64>().unwrap(), x, "{text}");
            assert!(text.contains('.'), "{text}");
        }
    }

    #[test]
    fn formats_are_told_by_extension_and_content() {
        let yaml = |text: &str| CameraFormat::detect(Path::new("c.yaml"), text);
        assert_eq!(
            yaml("%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n"),
            Some(CameraFormat::OpenCvYaml)
        );
        assert_eq!(
            yaml("image_width: 1\ncamera_matrix:\n  rows: 3\ndistortion_model: plumb_bob\n"),
            Some(CameraFormat::Ros)
        );
        assert_eq!(
            yaml("cam0:\n  camera_model: pinhole\n"),
            Some(CameraFormat::Kalibr)
        );
        assert_eq!(
            yaml("# c\n{\n    'lensmodel':  'LENSMODEL_OPENCV8',\n"),
            Some(CameraFormat::Mrcal)
        );
        assert_eq!(yaml("{\"width\": 1}"), Some(CameraFormat::Legcal));
        assert_eq!(
            yaml("<?xml version=\"1.0\"?>"),
            Some(CameraFormat::OpenCvXml)
        );
        assert_eq!(yaml("a: 1\n"), None);
    }
}
