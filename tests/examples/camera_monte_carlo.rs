//! Honesty of the camera's reported projection uncertainty over several synthetic data sets.
//!
//! `cargo run --release -p legcal-tests --example camera_monte_carlo -- [TRIALS]`
//!
//! Each trial renders 30 boards (new poses, new noise) seen by the I4 camera (1024×768, a 3.6 mm
//! lens, k1 = −0.30), calibrates, and compares the model with the truth (mrcal-style, over the
//! covered area). Prints each trial's difference beside the expected difference the tool
//! reports, and the RMS ratio over the trials (1 is honest).

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use legcal_camera::{run, BoardSpec, CalibrationOptions};
use legcal_lens::compare_models;
use legcal_synth::board::{board_poses, render, Board, RayMap, Sensor};

fn main() {
    let trials: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(8);
    let camera = legcal_tests::lens_camera();
    let board = Board::chessboard(9, 6, 0.03);
    let spec = BoardSpec::chessboard(9, 6, 0.03);
    let rays = RayMap::new(&camera, 3);
    let sensor = Sensor {
        blur_sigma_px: 0.7,
        noise_sigma: 2.0,
    };
    let mut sum_actual = 0.0;
    let mut sum_expected = 0.0;
    let mut fx_errors = Vec::new();
    for trial in 0..trials {
        let poses = board_poses(&camera, &board, 30, (0.45, 0.9), 35.0, 1000 + trial).unwrap();
        let dir = tempfile::tempdir().unwrap();
        for (k, pose) in poses.iter().enumerate() {
            let pixels = render(&rays, &board, pose, &sensor, trial * 1000 + k as u64);
            image::GrayImage::from_raw(1024, 768, pixels)
                .unwrap()
                .save(dir.path().join(format!("b{k:02}.png")))
                .unwrap();
        }
        let result = run(dir.path(), &spec, &CalibrationOptions::default(), &|| {}).unwrap();
        let c = compare_models(
            &result.calibration.intrinsics.camera,
            &camera,
            &result.uncertainty.grid,
        )
        .unwrap();
        let expected = result.uncertainty.expected_rms_px;
        let fx_error = result.calibration.intrinsics.camera.fx - camera.fx;
        println!(
            "trial {trial}: corner RMS {:.3} px, model difference {:.3} px, expected {:.3} px, fx error {:+.3} px (σ {:.3}), views used {}",
            result.calibration.rms_px, c.rms_px, expected, fx_error, result.calibration.intrinsics.std()[0],
            result.calibration.views.iter().filter(|v| v.used).count()
        );
        sum_actual += c.rms_px * c.rms_px;
        sum_expected += expected * expected;
        fx_errors.push(fx_error / result.calibration.intrinsics.std()[0]);
    }
    let z_rms = (fx_errors.iter().map(|z| z * z).sum::<f64>() / fx_errors.len() as f64).sqrt();
    println!(
        "RMS over trials: difference {:.3} px, expected {:.3} px, ratio {:.2}; fx error / reported σ: RMS {z_rms:.2}",
        (sum_actual / trials as f64).sqrt(),
        (sum_expected / trials as f64).sqrt(),
        (sum_actual / sum_expected).sqrt()
    );
}
