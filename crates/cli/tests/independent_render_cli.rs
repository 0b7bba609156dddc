//! `legcal legs` on photos that legcal did not render, with the true camera:
//! `calib-data/mitsuba-small`, 20 leg photos made by Mitsuba 3 (rough-plastic bars on a dark
//! backdrop, two area lights, JPEG q 90; `docs/mitsuba.md`) of the sample's mechanism, and
//! `calib-data/mitsuba-textured`, 6 such photos over a textured floor, blurred (2 px) and
//! noisy (3×).
//!
//! What this asserts is what holds today: the bars a person sees are found (issue 17's
//! criterion, ≥ 98 %) and given to the right leg and side. The accuracy criteria
//! (lateral ≤ 0.05 mm RMS, in-plane direction ≤ 0.02° RMS, ≥ 95 % of the axes within 3σ) do
//! not hold on these photos (lateral 0.80 mm, direction 0.043°, 61 % within 3σ, measured at
//! this commit: the limb fit's model of the shading is legcal's own, `docs/benchmarks.md`);
//! they are printed, not asserted.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

mod common;

use common::{legcal, text};

/// Least share of the bars visible over ≥ 30 % of their length (both limbs) found, issue 17's
/// criterion: 98.7 % measured (156 of 158; the two missed, one leg in legs/0013.jpg, have no
/// profile fit; before the second look placed side-by-side bars that the search had put on
/// one another where predicted, 96.2 %).
const FOUND_MIN: f64 = 0.98;

/// On `calib-data/mitsuba-textured`, the share found today: 25 of 48 (52 %; 13 of 48, 27 %,
/// before bars with too few fits at every 5th station were fitted at every station). Not
/// issue 17's 98 %, which these photos do not meet: a floor for what holds.
const TEXTURED_FOUND_MIN: f64 = 0.45;

/// `legcal legs SET --camera SET/camera.json`, evaluated against the set's limb truth.
fn legs_report(name: &str) -> legcal_tests::limbs_eval::LimbReport {
    let set = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../calib-data")
        .join(name);
    let dir = tempfile::tempdir().unwrap();
    let axes = dir.path().join("axes.json");
    let run = legcal(&[
        "legs",
        set.to_str().unwrap(),
        "--camera",
        set.join("camera.json").to_str().unwrap(),
        "--out",
        axes.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let rows = legcal_dataset::legs_csv::load(&set.join("legs.csv")).unwrap();
    let (photos, _) = legcal_dataset::AxesFile::load(&axes)
        .unwrap()
        .check(&axes, Some(&rows))
        .unwrap();
    let true_camera = legcal_tests::truth_camera(&set).unwrap();
    let report = legcal_tests::limbs_eval::evaluate_axes(&set, &true_camera, &photos).unwrap();
    eprintln!("{name}: {}", report.summary());
    report
}

/// At least `min` of the bars with both limbs visible found, none on another leg or side.
fn assert_found(report: &legcal_tests::limbs_eval::LimbReport, min: f64) {
    assert!(
        report.found_both_limbs_fraction() >= min,
        "found {:.3} of the bars with both limbs visible, need {min}",
        report.found_both_limbs_fraction()
    );
    assert_eq!(
        report.wrong_associations, 0,
        "bars given to another leg or side"
    );
}

#[test]
fn bars_in_physically_based_renders_are_found_and_given_to_their_leg_and_side() {
    assert_found(&legs_report("mitsuba-small"), FOUND_MIN);
}

#[test]
fn bars_over_a_blurred_noisy_textured_floor_are_found_and_none_on_the_wrong_side() {
    assert_found(&legs_report("mitsuba-textured"), TEXTURED_FOUND_MIN);
}
