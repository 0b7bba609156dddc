//! Blurred, noisy board photos: found by the half-size `findChessboardCornersSB` search (the
//! fast path of `legcal_camera::detect`), their corners refined at full size close to the true
//! projections.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_camera::detect::SB_AT_HALF_SIZE_DETECTOR;
use legcal_camera::{detect_one, BoardSpec, DetectionOutcome};
use legcal_synth::board::{board_poses, render, Board, RayMap, Sensor};
use nalgebra::Vector2;

const VIEWS: usize = 8;
/// The optics of the Mitsuba set `blur2-noise3-clutter` (`docs/mitsuba.md`): a 2 px PSF, and
/// three times the noise of `camera_synthetic`'s boards.
const SENSOR: Sensor = Sensor {
    blur_sigma_px: 2.0,
    noise_sigma: 6.0,
};
/// RMS distance of a view's corners to their true projections, px. Measured: 0.095–0.280 px
/// (worst corner 0.17–0.49 px); before the half-size `findChessboardCornersSB` search, board 2
/// fell through to the full-size `findChessboardCornersSB`: 0.470 px RMS, worst 2.22 px.
const CORNER_RMS_TOLERANCE_PX: f64 = 0.3;
/// Largest distance of one corner to its true projection, px.
const CORNER_WORST_TOLERANCE_PX: f64 = 0.6;

/// RMS and largest distance between `found` and `truth` (row by row, `cols` a row), in the
/// corner order nearest to the truth: a detector may list the corners from any corner of the
/// grid, the board then seen turned in its plane or from behind (an equally planar target).
fn distances(found: &[Vector2<f64>], truth: &[Vector2<f64>], cols: usize) -> (f64, f64) {
    let rows = truth.len() / cols;
    let in_order = |flip_i: bool, flip_j: bool| {
        let d: Vec<f64> = found
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let (i, j) = (k % cols, k / cols);
                let i = if flip_i { cols - 1 - i } else { i };
                let j = if flip_j { rows - 1 - j } else { j };
                (c - truth[j * cols + i]).norm()
            })
            .collect();
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        (rms, d.iter().copied().fold(0.0, f64::max))
    };
    [(false, false), (true, true), (true, false), (false, true)]
        .into_iter()
        .map(|(flip_i, flip_j)| in_order(flip_i, flip_j))
        .fold((f64::INFINITY, f64::INFINITY), |best, d| {
            if d.0 < best.0 {
                d
            } else {
                best
            }
        })
}

#[test]
fn blurred_noisy_boards_are_found_at_half_size_with_corners_near_the_truth() {
    let camera = legcal_tests::lens_camera();
    let board = Board::chessboard(9, 6, 0.03);
    let spec = BoardSpec::chessboard(9, 6, 0.03);
    let poses = board_poses(&camera, &board, VIEWS, (0.45, 0.9), 35.0, 17).unwrap();
    let rays = RayMap::new(&camera, 3);
    let dir = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for (k, pose) in poses.iter().enumerate() {
        let pixels = render(&rays, &board, pose, &SENSOR, 300 + k as u64);
        let path = dir.path().join(format!("board{k:02}.png"));
        image::GrayImage::from_raw(camera.width, camera.height, pixels)
            .unwrap()
            .save(&path)
            .unwrap();
        let DetectionOutcome::Found(detection) = detect_one(&path, &spec) else {
            panic!("board {k} not found");
        };
        let truth: Vec<Vector2<f64>> = spec
            .object_points()
            .iter()
            .map(|p| camera.project(&(pose * p)).unwrap())
            .collect();
        let (rms, worst) = distances(&detection.corners, &truth, spec.cols as usize);
        eprintln!(
            "board {k}: {}, corners {rms:.3} px RMS from the truth, worst {worst:.3} px",
            detection.detector
        );
        results.push((k, detection.detector, rms, worst));
    }
    for (k, detector, rms, worst) in results {
        assert_eq!(detector, SB_AT_HALF_SIZE_DETECTOR, "board {k}");
        assert!(
            rms <= CORNER_RMS_TOLERANCE_PX && worst <= CORNER_WORST_TOLERANCE_PX,
            "board {k}: corners {rms:.3} px RMS (tolerance {CORNER_RMS_TOLERANCE_PX}), worst {worst:.3} px (tolerance {CORNER_WORST_TOLERANCE_PX})"
        );
    }
}
