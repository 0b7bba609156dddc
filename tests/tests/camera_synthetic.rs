//! Camera calibration on synthetic checkerboard photos with known intrinsics and distortion.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_camera::{run, BoardSpec, CalibrationOptions};
use legcal_lens::{compare_models, Camera};
use legcal_synth::board::{board_poses, render, Board, RayMap, Sensor};

/// mrcal-style difference between the calibrated and the true model over the covered area
/// (RMS, px): OpenCV on 30 such boards with 0.1 px corner noise reaches about 0.2 px.
const MODEL_DIFFERENCE_TOLERANCE_PX: f64 = 0.25;
/// The difference may be at most this multiple of the expected difference the tool reports.
const UNCERTAINTY_MULTIPLE: f64 = 2.0;
const VIEWS: usize = 30;

/// The I4 camera: 1024×768, a ~3.6 mm lens with visible barrel distortion.
fn truth() -> Camera {
    legcal_tests::lens_camera()
}

#[test]
fn calibrated_model_matches_the_true_one_within_its_reported_uncertainty() {
    let camera = truth();
    let board = Board::chessboard(9, 6, 0.03);
    let poses = board_poses(&camera, &board, VIEWS, (0.45, 0.9), 35.0, 7).unwrap();
    let rays = RayMap::new(&camera, 3);
    let sensor = Sensor {
        blur_sigma_px: 0.7,
        noise_sigma: 2.0,
    };
    let dir = tempfile::tempdir().unwrap();
    for (k, pose) in poses.iter().enumerate() {
        let pixels = render(&rays, &board, pose, &sensor, 100 + k as u64);
        let image = image::GrayImage::from_raw(camera.width, camera.height, pixels).unwrap();
        image
            .save(dir.path().join(format!("board{k:02}.png")))
            .unwrap();
    }
    let spec = BoardSpec::chessboard(9, 6, 0.03);
    let result = run(dir.path(), &spec, &CalibrationOptions::default(), &|| {}).unwrap();
    let calibrated = &result.calibration.intrinsics.camera;
    let used = result.calibration.views.iter().filter(|v| v.used).count();
    assert!(
        used >= VIEWS - 2,
        "only {used} of {VIEWS} views used: {:?}",
        result.skipped
    );
    let comparison = compare_models(calibrated, &camera, &result.uncertainty.grid).unwrap();
    eprintln!(
        "rms {:.3} px; difference {:.3} px RMS (worst {:.3}); expected {:.3} px; centre {:.3}, edges {:.3}, corners {:.3} px; fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        result.calibration.rms_px,
        comparison.rms_px,
        comparison.worst_px,
        result.uncertainty.expected_rms_px,
        result.uncertainty.centre_px,
        result.uncertainty.edges_px,
        result.uncertainty.corners_px,
        calibrated.fx,
        calibrated.fy,
        calibrated.cx,
        calibrated.cy
    );
    assert!(
        comparison.rms_px <= MODEL_DIFFERENCE_TOLERANCE_PX,
        "model difference {:.3} px RMS over the covered area, tolerance {MODEL_DIFFERENCE_TOLERANCE_PX}",
        comparison.rms_px
    );
    assert!(
        comparison.rms_px <= UNCERTAINTY_MULTIPLE * result.uncertainty.expected_rms_px,
        "model difference {:.3} px is over {UNCERTAINTY_MULTIPLE}× the reported {:.3} px",
        comparison.rms_px,
        result.uncertainty.expected_rms_px
    );
}
