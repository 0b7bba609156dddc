//! The 13 real checkerboard photos of Debian's opencv-doc (9×6 inner corners, 25 mm squares,
//! 640×480), against OpenCV's own calibration of them (`left_intrinsics.yml`: RMS 0.3926 px,
//! fx = fy = 535.92, cx 342.28, cy 235.57). `scripts/setup.sh` installs the package.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use std::path::Path;

use legcal_camera::{run, BoardSpec, CalibrationOptions};

const DATA: &str = "/usr/share/doc/opencv-doc/examples/data";
/// Upper bound on the RMS reprojection error (px); OpenCV's sample reaches 0.39.
const RMS_TOLERANCE_PX: f64 = 0.40;
const FOCAL_TOLERANCE_PX: f64 = 4.0;
const CENTRE_TOLERANCE_PX: f64 = 2.0;
const OPENCV_FX: f64 = 535.915_733_961_632;
const OPENCV_CX: f64 = 342.283_154_733_083_7;
const OPENCV_CY: f64 = 235.570_829_097_881_7;

#[test]
fn opencv_doc_left_photos_calibrate_like_opencv() {
    let data = Path::new(DATA);
    assert!(
        data.join("left01.jpg").exists(),
        "{DATA} is missing: run scripts/setup.sh (it installs opencv-doc)"
    );
    // Only the left*.jpg photos: copy them into a folder of their own.
    let dir = tempfile::tempdir().unwrap();
    let mut copied = 0;
    for entry in std::fs::read_dir(data).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with("left") && name.ends_with(".jpg") && name.len() == "left01.jpg".len() {
            std::fs::copy(entry.path(), dir.path().join(&name)).unwrap();
            copied += 1;
        }
    }
    assert_eq!(copied, 13);
    let board = BoardSpec::chessboard(9, 6, 0.025);
    let result = run(dir.path(), &board, &CalibrationOptions::default(), &|| {}).unwrap();
    let calibration = &result.calibration;
    // Every photo used, or its rejection explained.
    for view in &calibration.views {
        assert!(view.used || view.rejection.is_some(), "{view:?}");
    }
    assert!(result.skipped.is_empty(), "{:?}", result.skipped);
    assert_eq!(calibration.views.len(), 13);
    let camera = &calibration.intrinsics.camera;
    let std = calibration.intrinsics.std();
    eprintln!(
        "rms {:.4} px, fx {:.2} fy {:.2} cx {:.2} cy {:.2}, used {} views; std fx {:.2} cx {:.2}",
        calibration.rms_px,
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        calibration.views.iter().filter(|v| v.used).count(),
        std[0],
        std[2]
    );
    assert!(
        calibration.rms_px <= RMS_TOLERANCE_PX,
        "RMS {:.4} px",
        calibration.rms_px
    );
    for (name, value, reference, tolerance) in [
        ("fx", camera.fx, OPENCV_FX, FOCAL_TOLERANCE_PX),
        ("fy", camera.fy, OPENCV_FX, FOCAL_TOLERANCE_PX),
        ("cx", camera.cx, OPENCV_CX, CENTRE_TOLERANCE_PX),
        ("cy", camera.cy, OPENCV_CY, CENTRE_TOLERANCE_PX),
    ] {
        assert!(
            (value - reference).abs() <= tolerance,
            "{name} = {value:.3}, OpenCV's {reference:.3}, tolerance {tolerance} px"
        );
    }
}
