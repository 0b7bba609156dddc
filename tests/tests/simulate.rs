//! The rendered dataset: layout, determinism across thread counts, truth consistency, and the
//! refusals (unreachable poses, a camera that sees no bar, an occupied output folder).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use std::path::Path;

use legcal_dataset::{legs_csv, I4Config, TruthFile};
use legcal_synth::i4_scene::LimbsFile;
use legcal_synth::simulate::{simulate, Preset, SimulateError};
use nalgebra::{Point3, Vector3};

/// A small paper-like set: 2 photos per locked actuator, 1 free, 5 boards.
fn small() -> Preset {
    let mut preset = Preset::paper_like();
    preset.scenario.lock_photos = 2;
    preset.scenario.free_photos = 1;
    preset.board_photos = 5;
    preset
}

fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    for sub in ["", "legs", "camera"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .flatten()
            .filter(|e| e.file_type().unwrap().is_file())
            .map(|e| e.path())
            .collect();
        names.sort();
        for path in names {
            let name = path.strip_prefix(dir).unwrap().display().to_string();
            // The README and i4.toml name the command line, which differs between runs.
            if name == "README.md" || name == "i4.toml" {
                continue;
            }
            files.push((name, std::fs::read(&path).unwrap()));
        }
    }
    files
}

#[test]
fn a_rendered_dataset_has_the_layout_and_the_same_bytes_on_any_thread_count() {
    let preset = small();
    let root = tempfile::tempdir().unwrap();
    let one = root.path().join("one");
    let three = root.path().join("three");
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let summary = pool(1)
        .install(|| simulate(&preset, 11, &one, false, &|_, _| {}))
        .unwrap();
    pool(3)
        .install(|| simulate(&preset, 11, &three, false, &|_, _| {}))
        .unwrap();
    assert_eq!(summary.leg_photos, 9);
    assert_eq!(summary.board_photos, 5);
    let (a, b) = (files_of(&one), files_of(&three));
    assert_eq!(
        a.len(),
        9 + 5 + 4,
        "{:?}",
        a.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name_a, bytes_a), (name_b, bytes_b)) in a.iter().zip(&b) {
        assert_eq!(name_a, name_b);
        assert!(
            bytes_a == bytes_b,
            "{name_a} differs between 1 and 3 threads"
        );
    }

    // The files read back with the dataset crate, and legs.csv names every photo.
    let config = I4Config::load(&one.join("i4.toml")).unwrap();
    assert_eq!(
        config.calibration_board.unwrap().inner_corner_grid(),
        [9, 6]
    );
    assert!(config.plate_board.is_some() && config.camera_prior.is_some());
    let rows = legs_csv::load(&one.join("legs.csv")).unwrap();
    assert_eq!(rows.len(), 9);
    for row in &rows {
        assert!(one.join(&row.image).is_file(), "{} missing", row.image);
    }
    let truth = TruthFile::load(&one.join("truth.json")).unwrap();
    assert_eq!(truth.params, preset.scenario.truth);
    let text = std::fs::read_to_string(one.join("straightness.csv")).unwrap();
    assert_eq!(text.lines().count(), 12);
}

#[test]
fn another_seed_gives_other_photos() {
    let preset = small();
    let root = tempfile::tempdir().unwrap();
    simulate(&preset, 1, &root.path().join("a"), false, &|_, _| {}).unwrap();
    simulate(&preset, 2, &root.path().join("b"), false, &|_, _| {}).unwrap();
    let a = std::fs::read(root.path().join("a/legs/0001.png")).unwrap();
    let b = std::fs::read(root.path().join("b/legs/0001.png")).unwrap();
    assert_ne!(a, b);
}

#[test]
fn the_limb_truth_is_consistent_with_the_axes() {
    let preset = small();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("set");
    simulate(&preset, 5, &out, false, &|_, _| {}).unwrap();
    let limbs: LimbsFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth-limbs.json")).unwrap())
            .unwrap();
    assert_eq!(limbs.photos.len(), 9);
    let mut visible = 0;
    for photo in &limbs.photos {
        assert_eq!(photo.bars.len(), 8, "{}", photo.image);
        for bar in &photo.bars {
            let u = Vector3::from(bar.u);
            let point = Vector3::from(bar.point);
            assert!(
                point.dot(&u).abs() < 1e-12,
                "point is the axis point nearest the centre"
            );
            for limb in &bar.limbs {
                let n = Vector3::from(limb.normal);
                // The interpretation plane contains the limb, is parallel to the axis, and lies
                // one radius from it, on the camera's side of the normal.
                assert!((n.norm() - 1.0).abs() < 1e-12);
                assert!(n.dot(&u).abs() < 1e-12);
                assert!((n.dot(&point) - bar.radius).abs() < 1e-12);
                assert!(n.dot(&Vector3::from(limb.start)).abs() < 1e-12);
                assert!(n.dot(&Vector3::from(limb.end)).abs() < 1e-12);
                for part in &limb.visible_px {
                    for p in part {
                        assert!(p[0] >= -0.5 && p[0] <= 1023.5 && p[1] >= -0.5 && p[1] <= 767.5);
                    }
                }
            }
            if bar.visible_fraction > 0.2 {
                visible += 1;
            }
        }
    }
    // The camera above the rails sees most bars over a good part of their length.
    assert!(
        visible >= 9 * 5,
        "only {visible} of 72 bars more than 20 % visible"
    );
}

#[test]
fn a_camera_that_sees_no_bar_is_refused_and_nothing_is_written() {
    let mut preset = small();
    // Looking up, away from the robot.
    preset.scenario.camera_look_at_in_base = Point3::new(0.0, 0.5, 3.0);
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("set");
    let error = simulate(&preset, 1, &out, false, &|_, _| {}).unwrap_err();
    let message = error.to_string();
    assert!(
        matches!(
            error,
            SimulateError::NoBarVisible { .. } | SimulateError::Poses(_)
        ),
        "{message}"
    );
    assert!(
        message.contains("legs/0001.png") && message.contains("camera"),
        "{message}"
    );
    assert!(!out.exists(), "a refused dataset left files behind");

    // In front of the robot, but the image is far off to the side (principal point at
    // x = 6000 px): every bar projects outside it.
    let mut preset = small();
    preset.camera =
        legcal_lens::Camera::new(1024, 768, 780.0, 780.0, 6000.0, 380.2, &[0.0; 5]).unwrap();
    let error = simulate(&preset, 1, &out, false, &|_, _| {}).unwrap_err();
    let message = error.to_string();
    assert!(
        matches!(error, SimulateError::NoBarVisible { .. }),
        "{message}"
    );
    assert!(
        message.contains("legs/0001.png") && message.contains("sees no bar"),
        "{message}"
    );
    assert!(!out.exists(), "a refused dataset left files behind");
}

#[test]
fn an_unreachable_workspace_names_the_pose_set() {
    let mut preset = small();
    // The plate 2 m below the rails: longer than the legs.
    preset.scenario.workspace.z = (-2.5, -2.0);
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("set");
    let message = simulate(&preset, 1, &out, false, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("lock1") && message.contains("workspace"),
        "{message}"
    );
    assert!(!out.exists());
}

#[test]
fn an_unreachable_straightness_line_names_the_point() {
    let mut preset = small();
    // Straight down from the nominal plate pose: beyond 0.3 m the legs cannot reach.
    preset.straightness = Some((Point3::new(-0.25, 0.34, -0.8), -Vector3::z(), 0.5, 11));
    let root = tempfile::tempdir().unwrap();
    let message = simulate(&preset, 1, &root.path().join("set"), false, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(message.contains("straightness point"), "{message}");
}

#[test]
fn an_occupied_output_folder_is_refused_without_replace() {
    let preset = small();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("set");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let message = simulate(&preset, 1, &out, false, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(message.contains("--force"), "{message}");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}
