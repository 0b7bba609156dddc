//! ChArUco boards half out of view against chessboards in full view: intrinsics errors.
//!
//! `cargo run --release -p legcal-tests --example charuco_partial -- [TRIALS] [PHOTOS] [KEEP] [FIRST]`
//! (KEEP: a folder the photos are left in, `KEEP/<trial>-<set>/`, or `-`; FIRST: the first
//! trial's number, 0 by default)
//!
//! Each trial renders two sets of PHOTOS (default 20) board photos seen by the I4 camera
//! (1024×768, a 3.6 mm lens, k1 = −0.30) with the same renderer, blur and noise: a 9×6
//! inner-corner chessboard of 30 mm squares in full view (`board_poses`, as the camera tests),
//! and a 12×9-square ChArUco board (30 mm squares, 21 mm markers, DICT_4X4_100) whose photos
//! each show 35–65 % of its corners (`partial_board_poses`, aimed at the image border). Both
//! are calibrated by `legcal_camera::run`; the errors against the true camera are printed per
//! trial, and their RMS over the trials and the ratio ChArUco / chessboard at the end.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use legcal_camera::{run, BoardSpec, CalibrationOptions, Charuco};
use legcal_synth::board::{board_poses, partial_board_poses, RayMap, Sensor};
use legcal_tests::boards::{intrinsics_errors, render_set, synth_board, IntrinsicsErrors};

fn main() {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(4);
    let photos: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    let keep: Option<std::path::PathBuf> = args.next().filter(|k| k != "-").map(Into::into);
    let first: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0);
    let camera = legcal_tests::lens_camera();
    let rays = RayMap::new(&camera, 3);
    let sensor = Sensor {
        blur_sigma_px: 0.7,
        noise_sigma: 2.0,
    };
    let chessboard = BoardSpec::chessboard(9, 6, 0.03);
    let charuco = BoardSpec {
        cols: 11,
        rows: 8,
        square: 0.03,
        charuco: Some(Charuco {
            marker: 0.021,
            dictionary: 1,
        }),
    };
    let mut results: Vec<(IntrinsicsErrors, IntrinsicsErrors)> = Vec::new();
    println!(
        "trial  set       views  corners/view  rms px   focal px  pp px   proj px  aligned px"
    );
    for trial in first..first + trials {
        let mut row = Vec::new();
        for (name, spec) in [("chess", &chessboard), ("charuco", &charuco)] {
            let board = synth_board(spec);
            let poses = if spec.charuco.is_some() {
                partial_board_poses(
                    &camera,
                    &board,
                    photos,
                    (0.4, 0.8),
                    35.0,
                    (0.35, 0.65),
                    500 + trial,
                )
            } else {
                board_poses(&camera, &board, photos, (0.45, 0.9), 35.0, 500 + trial)
            }
            .unwrap();
            let dir = tempfile::tempdir().unwrap();
            let folder = match &keep {
                Some(keep) => keep.join(format!("{trial}-{name}")),
                None => dir.path().to_path_buf(),
            };
            std::fs::create_dir_all(&folder).unwrap();
            render_set(&folder, &rays, &board, &poses, &sensor, trial * 1000);
            let result = run(&folder, spec, &CalibrationOptions::default(), &|| {}).unwrap();
            let calibration = &result.calibration;
            let used = calibration.views.iter().filter(|v| v.used).count();
            let errors = intrinsics_errors(&calibration.intrinsics.camera, &camera);
            println!(
                "{trial:>5}  {name:<8} {used:>3}/{photos:<3} {:>12.1}  {:>6.3}  {:>8.3}  {:>6.3}  {:>7.3}  {:>9.3}",
                calibration.used_corners.len() as f64 / used as f64,
                calibration.rms_px,
                errors.focal_px,
                errors.principal_px,
                errors.projection_px,
                errors.aligned_px
            );
            row.push(errors);
        }
        results.push((row[0], row[1]));
    }
    let rms = |f: &dyn Fn(&(IntrinsicsErrors, IntrinsicsErrors)) -> f64| {
        (results.iter().map(|r| f(r).powi(2)).sum::<f64>() / results.len() as f64).sqrt()
    };
    println!("RMS over {trials} trials      chess   charuco  ratio");
    for (name, chess, charuco) in [
        ("focal px", rms(&|r| r.0.focal_px), rms(&|r| r.1.focal_px)),
        (
            "principal point px",
            rms(&|r| r.0.principal_px),
            rms(&|r| r.1.principal_px),
        ),
        (
            "projection px",
            rms(&|r| r.0.projection_px),
            rms(&|r| r.1.projection_px),
        ),
        (
            "aligned px",
            rms(&|r| r.0.aligned_px),
            rms(&|r| r.1.aligned_px),
        ),
    ] {
        println!(
            "{name:<24} {chess:>7.3} {charuco:>8.3} {:>6.2}",
            charuco / chess
        );
    }
}
