//! ChArUco boards: a calibration from photos that each show part of the board, and the plate
//! board found where a bar hides part of it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_camera::{
    board_pose, detect_one, run, BoardSpec, CalibrationOptions, Charuco, DetectionOutcome,
};
use legcal_lens::compare_models;
use legcal_synth::board::{partial_board_poses, RayMap, Sensor};
use legcal_synth::scene::{render, Imaging, Lighting, Object, RayGrid, Scene, Shape, Surface};
use legcal_tests::boards::{render_set, synth_board};
use nalgebra::{Isometry3, Point3, Vector3};

const VIEWS: usize = 16;
/// A parameter's error may be this many of its reported standard deviations: a Gaussian
/// estimate passes 4σ with probability 0.99994.
const SIGMAS: f64 = 4.0;
/// The model difference over the covered area may be this multiple of the expected difference
/// the tool reports (as the chessboard test).
const UNCERTAINTY_MULTIPLE: f64 = 2.0;

/// The 12×9-square ChArUco board of the benchmark (`tests/examples/charuco_partial.rs`).
fn charuco_board() -> BoardSpec {
    BoardSpec {
        cols: 11,
        rows: 8,
        square: 0.03,
        charuco: Some(Charuco {
            marker: 0.021,
            dictionary: 1,
        }),
    }
}

#[test]
fn boards_half_out_of_view_calibrate_within_the_reported_uncertainty() {
    let camera = legcal_tests::lens_camera();
    let spec = charuco_board();
    let board = synth_board(&spec);
    let poses =
        partial_board_poses(&camera, &board, VIEWS, (0.4, 0.8), 35.0, (0.35, 0.65), 11).unwrap();
    let rays = RayMap::new(&camera, 3);
    let sensor = Sensor {
        blur_sigma_px: 0.7,
        noise_sigma: 2.0,
    };
    let dir = tempfile::tempdir().unwrap();
    render_set(dir.path(), &rays, &board, &poses, &sensor, 300);
    let result = run(dir.path(), &spec, &CalibrationOptions::default(), &|| {}).unwrap();
    let calibration = &result.calibration;
    let used: Vec<_> = calibration.views.iter().filter(|v| v.used).collect();
    assert!(
        used.len() >= VIEWS - 2,
        "only {} of {VIEWS} views used: {:?} {:?}",
        used.len(),
        result.skipped,
        calibration.views
    );
    // Every view shows part of the board only.
    let per_view = calibration.used_corners.len() as f64 / used.len() as f64;
    assert!(
        per_view < 0.7 * spec.corner_count() as f64,
        "{per_view:.1} corners a view of {}",
        spec.corner_count()
    );
    let found = &calibration.intrinsics.camera;
    let covariance = calibration.intrinsics.covariance.as_ref().unwrap();
    let truth = [camera.fx, camera.fy, camera.cx, camera.cy];
    let estimate = [found.fx, found.fy, found.cx, found.cy];
    for (k, name) in ["fx", "fy", "cx", "cy"].iter().enumerate() {
        let sigma = covariance[(k, k)].sqrt();
        let error = estimate[k] - truth[k];
        eprintln!("{name}: error {error:+.3} px, std {sigma:.3} px");
        assert!(
            error.abs() <= SIGMAS * sigma,
            "{name} = {:.3} px, truth {:.3} px: error {error:+.3} px is over {SIGMAS} × its std {sigma:.3} px",
            estimate[k],
            truth[k]
        );
    }
    let comparison = compare_models(found, &camera, &result.uncertainty.grid).unwrap();
    eprintln!(
        "rms {:.3} px, {per_view:.1} corners a view; difference {:.3} px RMS over the covered area, expected {:.3} px",
        calibration.rms_px, comparison.rms_px, result.uncertainty.expected_rms_px
    );
    assert!(
        comparison.rms_px <= UNCERTAINTY_MULTIPLE * result.uncertainty.expected_rms_px,
        "model difference {:.3} px is over {UNCERTAINTY_MULTIPLE}× the reported {:.3} px",
        comparison.rms_px,
        result.uncertainty.expected_rms_px
    );
}

/// Found corners within this of their true place, px (RMS): the render's blur and noise leave
/// about 0.05 px.
const CORNER_RMS_TOLERANCE_PX: f64 = 0.15;
/// The board's origin from its pose within this of the truth, m.
const ORIGIN_TOLERANCE_M: f64 = 0.002;

#[test]
fn a_plate_board_half_hidden_by_a_bar_is_found_in_the_part_that_shows() {
    let camera = legcal_tests::lens_camera();
    let spec = BoardSpec {
        cols: 7,
        rows: 5,
        square: 0.02,
        charuco: Some(Charuco {
            marker: 0.014,
            dictionary: 0,
        }),
    };
    let board = synth_board(&spec);
    let cam_from_board = Isometry3::new(
        Vector3::new(0.03, -0.02, 0.55),
        Vector3::new(0.35, -0.25, 0.1),
    );
    // A 16 mm bar 4 cm in front of the board, across it from one side to the other.
    let bar_a = cam_from_board * Point3::new(-0.01, -0.12, -0.04);
    let bar_b = cam_from_board * Point3::new(0.03, 0.12, -0.04);
    let scene = Scene {
        objects: vec![
            Object {
                shape: Shape::Plane {
                    cam_from_plane: cam_from_board,
                    half: Some((5.0 * spec.square, 4.0 * spec.square)),
                },
                surface: Surface::Checker {
                    board: board.clone(),
                    dark: 0.08,
                    light: 0.9,
                },
                tag: 1,
            },
            Object {
                shape: Shape::Cylinder {
                    a: bar_a,
                    b: bar_b,
                    radius: 0.008,
                },
                surface: Surface::Matte(0.5),
                tag: 2,
            },
            Object {
                shape: Shape::Plane {
                    cam_from_plane: Isometry3::translation(0.0, 0.0, 1.5),
                    half: None,
                },
                surface: Surface::Matte(0.3),
                tag: 3,
            },
        ],
        lighting: Lighting {
            to_light: Vector3::new(0.2, -0.3, -1.0).normalize(),
            ambient: 0.35,
            exposure: 240.0,
            sky: 15.0,
        },
    };
    let imaging = Imaging {
        edge_samples: 6,
        blur_sigma_px: 0.7,
        electrons_per_level: 100.0,
        read_noise: 1.0,
    };
    let pixels = render(&scene, &RayGrid::new(&camera), &imaging, 5);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("leg.png");
    image::GrayImage::from_raw(camera.width, camera.height, pixels)
        .unwrap()
        .save(&path)
        .unwrap();
    // The corners the bar hides: their ray meets the bar first.
    let truth: Vec<_> = spec
        .object_points()
        .iter()
        .map(|x| cam_from_board * x)
        .collect();
    let hidden: Vec<usize> = truth
        .iter()
        .enumerate()
        .filter(|(_, p)| scene.first_hit(&p.coords).is_some_and(|(_, tag)| tag == 2))
        .map(|(i, _)| i)
        .collect();
    assert!(
        hidden.len() >= 3,
        "the bar should hide some corners: {hidden:?}"
    );
    let DetectionOutcome::Found(detection) = detect_one(&path, &spec) else {
        panic!("the half-hidden ChArUco board is not found");
    };
    assert!(
        detection.ids.iter().all(|id| !hidden.contains(id)),
        "hidden corners {hidden:?} reported: {:?}",
        detection.ids
    );
    let squares: f64 = detection
        .ids
        .iter()
        .zip(&detection.corners)
        .map(|(&id, c)| (camera.project(&truth[id]).unwrap() - c).norm_squared())
        .sum();
    let rms = (squares / detection.ids.len() as f64).sqrt();
    eprintln!(
        "{} of {} corners found ({} hidden), {rms:.3} px RMS from the truth",
        detection.ids.len(),
        spec.corner_count(),
        hidden.len()
    );
    assert!(
        detection.ids.len() >= spec.corner_count() / 2,
        "{} corners found",
        detection.ids.len()
    );
    assert!(
        rms <= CORNER_RMS_TOLERANCE_PX,
        "corners {rms:.3} px RMS from the truth"
    );
    let pose = board_pose(&detection, &spec, &camera).unwrap();
    let origin_error =
        (pose.cam_from_board.translation.vector - cam_from_board.translation.vector).norm();
    assert!(
        origin_error <= ORIGIN_TOLERANCE_M,
        "board origin {origin_error:.4} m from the truth"
    );
}

#[test]
fn chessboard_photos_for_a_charuco_board_say_which_board_was_looked_for() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["0001.png", "0002.png"] {
        let from = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../calib-data/sample/camera")
            .join(name);
        std::fs::copy(from, dir.path().join(name)).unwrap();
    }
    let Err(error) = run(
        dir.path(),
        &charuco_board(),
        &CalibrationOptions::default(),
        &|| {},
    ) else {
        panic!("a ChArUco board found in chessboard photos");
    };
    let text = error.to_string();
    assert!(
        text.contains("the 12×9-square ChArUco board was found in 0 photo(s)")
            && !text.contains("inner corners"),
        "{text}"
    );
}
