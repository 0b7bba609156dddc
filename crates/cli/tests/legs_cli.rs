//! `legcal legs` on a small rendered set with bad photos in it: the rest goes on, each bad
//! photo is named, and axes.json holds what was found.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

mod common;

use common::{legcal, simulate_small, text};
use legcal_tests::limbs_eval::LimbReport;

#[test]
fn bad_photos_are_named_and_the_rest_measured() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let set_str = set.to_str().unwrap();
    simulate_small(set_str, 4, 2, 0, 5);
    // The true intrinsics as camera.json (this test is about the photos, not the camera).
    let camera = dir.path().join("camera.json");
    std::fs::write(
        &camera,
        r#"{"width": 1024, "height": 768, "fx": 780.0, "fy": 780.0, "cx": 515.3, "cy": 380.2,
            "dist": [-0.30, 0.10, 0.0005, -0.0003, -0.015], "rms_px": 0.03,
            "std": {"fx": 0.1, "fy": 0.1, "cx": 0.1, "cy": 0.1, "dist": [0, 0, 0, 0, 0]}}"#,
    )
    .unwrap();
    // A missing photo, one that is not an image, and one with no robot in it.
    std::fs::remove_file(set.join("legs/0002.png")).unwrap();
    std::fs::write(set.join("legs/0003.png"), b"not a png").unwrap();
    image::GrayImage::from_pixel(1024, 768, image::Luma([128u8]))
        .save(set.join("legs/0004.png"))
        .unwrap();
    let axes = dir.path().join("axes.json");
    let overlays = dir.path().join("overlays");
    let run = legcal(&[
        "legs",
        set_str,
        "--camera",
        camera.to_str().unwrap(),
        "--out",
        axes.to_str().unwrap(),
        "--overlays",
        overlays.to_str().unwrap(),
    ]);
    let (stdout, stderr) = (text(&run.stdout), text(&run.stderr));
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("legs/0002.png: cannot be read"), "{stderr}");
    assert!(stderr.contains("legs/0003.png: cannot be read"), "{stderr}");
    assert!(
        stderr.contains("legs/0004.png: leg 1 side +1 not found"),
        "{stderr}"
    );
    assert!(
        stdout.contains(
            "photos excluded (no bar found): legs/0002.png, legs/0003.png, legs/0004.png"
        ),
        "{stdout}"
    );
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&axes).unwrap()).unwrap();
    let photos = file["photos"].as_array().unwrap();
    assert_eq!(photos.len(), 5);
    // Some bars leave the image or hide behind the rails in some poses: most are found.
    let bars: usize = photos
        .iter()
        .map(|p| p["bars"].as_array().unwrap().len())
        .sum();
    assert!(bars >= 30, "only {bars} bars in the 5 good photos");
    assert!(overlays.join("legs_0001.png").is_file());
    // Nothing is overwritten without --force.
    let again = legcal(&[
        "legs",
        set_str,
        "--camera",
        camera.to_str().unwrap(),
        "--out",
        axes.to_str().unwrap(),
    ]);
    assert_eq!(again.status.code(), Some(2));
    assert!(text(&again.stderr).contains("--force"));
}

/// The limb-stage issue's criteria, with the true intrinsics (this stage alone).
const FOUND_FRACTION_MIN: f64 = 0.98;
const LATERAL_RMS_MAX_M: f64 = 0.05e-3;
const DIRECTION_RMS_MAX_DEG: f64 = 0.02;
/// Share of axes whose error lies within the 3σ region of their reported covariance.
const WITHIN_3_SIGMA_MIN: f64 = 0.95;

#[test]
fn the_sample_axes_are_found_and_their_covariance_is_honest() {
    legs_meet_the_criteria(
        std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../calib-data/sample"
        )),
        LimbReport::found_fraction,
    );
}

/// A harder render: the camera prior 50 mm and 5° off, clutter and occluders on the floor,
/// and four legs seen nearly edge-on, their two bars 1.6–2.3 px apart over their whole length
/// (legs/0004, 0011, 0016: found only when each bar is fitted beside the other; 309 of 318
/// before).
#[test]
fn bars_close_beside_each_other_are_found_with_the_prior_off() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let made = legcal(&[
        "simulate",
        "--out",
        set.to_str().unwrap(),
        "--seed",
        "31",
        "--camera-prior-error-mm",
        "50",
        "--camera-prior-error-deg",
        "5",
        "--clutter",
        "6",
        "--occluders",
        "3",
        "--board-photos",
        "5",
    ]);
    assert!(made.status.success(), "{}", text(&made.stderr));
    legs_meet_the_criteria(&set, LimbReport::found_fraction);
}

/// Two legs of seed 41 seen edge-on, one bar of each in front of the other over its whole
/// length: the second look places both where the refined mechanism predicts them and fits the
/// one in front with the part of the other that shows beside it (before: neither measured,
/// 76 of the 78 bars with both limbs visible found). The bar behind shows one limb over its
/// whole length, which no limb pair measures: reported missing, counted among the visible
/// bars (78 of 80), so the criterion is taken on the bars with both limbs visible.
#[test]
fn a_bar_in_front_of_the_other_of_its_leg_is_found_in_the_second_look() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    simulate_small(set.to_str().unwrap(), 41, 2, 2, 5);
    let report = legs_meet_the_criteria(&set, LimbReport::found_both_limbs_fraction);
    assert!(
        report.missed.len() <= report.visible - report.both_limbs_visible,
        "{} missed, {} visible with one limb hidden",
        report.missed.len(),
        report.visible - report.both_limbs_visible
    );
}

/// `legcal legs` on a rendered set with its true intrinsics, evaluated against the renderer's
/// truth: found (the share `found` counts), associations, lateral and direction errors, and
/// the covariance's honesty.
fn legs_meet_the_criteria(set: &std::path::Path, found: fn(&LimbReport) -> f64) -> LimbReport {
    let dir = tempfile::tempdir().unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(set.join("truth.json")).unwrap()).unwrap();
    let mut camera = truth["camera"].clone();
    camera["rms_px"] = 0.0.into();
    camera["std"] =
        serde_json::json!({"fx": 0.0, "fy": 0.0, "cx": 0.0, "cy": 0.0, "dist": [0, 0, 0, 0, 0]});
    let camera_path = dir.path().join("camera.json");
    std::fs::write(&camera_path, camera.to_string()).unwrap();
    let axes = dir.path().join("axes.json");
    let run = legcal(&[
        "legs",
        set.to_str().unwrap(),
        "--camera",
        camera_path.to_str().unwrap(),
        "--out",
        axes.to_str().unwrap(),
    ]);
    let stderr = text(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("covariances scaled by"), "{stderr}");
    let rows = legcal_dataset::legs_csv::load(&set.join("legs.csv")).unwrap();
    let (photos, _) = legcal_dataset::AxesFile::load(&axes)
        .unwrap()
        .check(&axes, Some(&rows))
        .unwrap();
    let true_camera = legcal_tests::truth_camera(set).unwrap();
    let report = legcal_tests::limbs_eval::evaluate_axes(set, &true_camera, &photos).unwrap();
    eprintln!("{}", report.summary());
    assert!(
        found(&report) >= FOUND_FRACTION_MIN,
        "found {:.3}",
        found(&report)
    );
    assert_eq!(report.wrong_associations, 0);
    assert!(
        report.lateral_rms_m() <= LATERAL_RMS_MAX_M,
        "lateral {} m",
        report.lateral_rms_m()
    );
    assert!(
        report.direction_rms_rad() <= DIRECTION_RMS_MAX_DEG.to_radians(),
        "direction {}°",
        report.direction_rms_rad().to_degrees()
    );
    assert!(
        report.within_3_sigma() >= WITHIN_3_SIGMA_MIN,
        "{:.3} of the axes within 3σ, need {WITHIN_3_SIGMA_MIN}",
        report.within_3_sigma()
    );
    report
}
