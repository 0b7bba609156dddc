//! `legcal camera` on real photos and on bad input: clear messages, the right exit codes.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

mod common;

use std::process::Output;

use common::{legcal, stderr};

use std::path::Path;

use legcal_dataset::CameraFile;

const DATA: &str = "/usr/share/doc/opencv-doc/examples/data";

/// A folder with the first `n` real photos.
fn photos(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for i in [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
        .into_iter()
        .take(n)
    {
        let name = format!("left{i:02}.jpg");
        std::fs::copy(Path::new(DATA).join(&name), dir.join(&name)).unwrap();
    }
}

fn camera(folder: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "camera",
        folder.to_str().unwrap(),
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    legcal(&args)
}

#[test]
fn bad_files_are_skipped_with_a_warning_and_the_rest_calibrates() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("camera");
    photos(&folder, 13);
    // A text file with an image name, a truncated JPEG, and a non-image file.
    std::fs::write(folder.join("fake.png"), "not a picture").unwrap();
    let jpeg = std::fs::read(folder.join("left01.jpg")).unwrap();
    std::fs::write(folder.join("truncated.jpg"), &jpeg[..jpeg.len() / 2]).unwrap();
    std::fs::write(folder.join("notes.txt"), "board photos, 2026").unwrap();
    let out_path = dir.path().join("camera.json");
    let out = camera(&folder, &out_path, &[]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let warnings = stderr(&out);
    for expected in [
        "fake.png: not an image OpenCV can decode",
        "truncated.jpg: truncated JPEG",
        "notes.txt: not an image file",
    ] {
        assert!(
            warnings.contains(expected),
            "{expected:?} missing in {warnings}"
        );
    }
    let file = CameraFile::load(&out_path).unwrap();
    assert_eq!(file.skipped.len(), 3);
    assert!(
        file.rms_px.is_some_and(|r| r < 0.4)
            && file.covariance.is_some()
            && file.projection_uncertainty.is_some()
    );
    for beside in ["camera.yml", "camera-ros.yaml", "camera.cameramodel"] {
        assert!(dir.path().join(beside).exists(), "{beside}");
    }
    // The printout says what the cross-validation of camera.json says.
    let cross = file.cross_validation.as_ref().unwrap();
    let printed = String::from_utf8_lossy(&out.stdout);
    let line = format!(
        "cross-validation ({} + {} views): The two halves differ by {:.3} px RMS",
        cross.views[0], cross.views[1], cross.rms_px
    );
    assert!(printed.contains(&line), "{line:?} missing in {printed}");
    // Worst view first.
    let rms: Vec<f64> = file.views.iter().filter_map(|v| v.rms_px).collect();
    assert!(rms.windows(2).all(|w| w[0] >= w[1]), "{rms:?}");
    // Nothing overwritten without --force.
    let again = camera(&folder, &out_path, &[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
}

#[test]
fn an_empty_or_missing_folder_says_what_was_expected() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = camera(&empty, &dir.path().join("c.json"), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("holds 0 images"), "{}", stderr(&out));
    let out = camera(&dir.path().join("nowhere"), &dir.path().join("c.json"), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no such folder"), "{}", stderr(&out));
}

#[test]
fn too_few_boards_and_a_wrong_board_size_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("camera");
    photos(&folder, 2);
    let out = camera(&folder, &dir.path().join("c.json"), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("found in 2 photo(s)") && stderr(&out).contains("at least 3"),
        "{}",
        stderr(&out)
    );

    let folder = dir.path().join("more");
    photos(&folder, 4);
    let out = legcal(&[
        "camera",
        folder.to_str().unwrap(),
        "--board",
        "10x7",
        "--square",
        "0.025",
        "--out",
        dir.path().join("d.json").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let message = stderr(&out);
    assert!(
        message.contains("found in 0 photo(s)") && message.contains("9x6"),
        "{message}"
    );
}

#[test]
fn no_board_given_is_an_error_saying_how_to_give_one() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("camera");
    photos(&folder, 3);
    let out = legcal(&[
        "camera",
        folder.to_str().unwrap(),
        "--out",
        dir.path().join("c.json").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--board COLSxROWS"),
        "{}",
        stderr(&out)
    );
}
