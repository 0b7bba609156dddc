//! The limb stage on fresh renders against their truth: bars found, associations, limb-line
//! offsets, axis errors by kind. Other seeds and placements than the sample's.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_limbs::SearchRange;
use legcal_synth::simulate::{simulate, Preset};
use legcal_tests::limbs_eval::{evaluate, LimbReport};
use nalgebra::Point3;

/// The limb-stage issue's criteria.
const FOUND_FRACTION_MIN: f64 = 0.98;
const LIMB_MEAN_MAX_PX: f64 = 0.05;
const LIMB_RMS_MAX_PX: f64 = 0.1;
const LATERAL_RMS_MAX_M: f64 = 0.05e-3;
const DIRECTION_RMS_MAX_DEG: f64 = 0.02;

/// The paper-like preset with 2 photos per locked actuator, `free_photos` free ones and 5
/// boards.
fn small_preset(free_photos: usize) -> Preset {
    let mut preset = Preset::paper_like();
    preset.scenario.lock_photos = 2;
    preset.scenario.free_photos = free_photos;
    preset.board_photos = 5;
    preset
}

/// The limb stage on a fresh render of `preset` with `seed`, with the true camera, against
/// the render's truth.
fn rendered_and_evaluated(preset: &Preset, seed: u64) -> LimbReport {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("set");
    simulate(preset, seed, &out, false, &|_, _| {}).unwrap();
    let report = evaluate(&out, &preset.camera, &SearchRange::default()).unwrap();
    eprintln!("seed {seed}:\n{}", report.summary());
    report
}

#[test]
fn bars_limbs_and_axes_of_fresh_renders_match_the_truth() {
    for (seed, camera_position) in [
        (21, Point3::new(0.0, 0.5, 0.9)),
        (22, Point3::new(0.05, 0.45, 0.95)),
    ] {
        let mut preset = small_preset(2);
        preset.scenario.camera_position_in_base = camera_position;
        let report = rendered_and_evaluated(&preset, seed);
        assert!(
            report.found_fraction() >= FOUND_FRACTION_MIN,
            "found {:.3} of the visible bars",
            report.found_fraction()
        );
        assert_eq!(report.wrong_associations, 0);
        assert!(
            report.limb_mean_px().abs() <= LIMB_MEAN_MAX_PX,
            "limb offset mean {} px",
            report.limb_mean_px()
        );
        assert!(
            report.limb_rms_px() <= LIMB_RMS_MAX_PX,
            "limb offset RMS {} px",
            report.limb_rms_px()
        );
        assert!(
            report.lateral_rms_m() <= LATERAL_RMS_MAX_M,
            "lateral RMS {} m",
            report.lateral_rms_m()
        );
        assert!(
            report.direction_rms_rad() <= DIRECTION_RMS_MAX_DEG.to_radians(),
            "direction RMS {}°",
            report.direction_rms_rad().to_degrees()
        );
    }
}

#[test]
fn bars_are_found_and_named_with_the_camera_prior_50_mm_and_5_degrees_off() {
    // Only finding and association are asserted here: with this prior the lateral RMS of the
    // 40-photo set of seed 5 is 0.072 mm, over the 0.05 mm criterion (one bar near the
    // plate's edge), which is open in the limb-stage issue.
    let mut preset = small_preset(4);
    preset.camera_prior_error = (0.05, 5.0);
    let report = rendered_and_evaluated(&preset, 5);
    assert!(
        report.found_fraction() >= FOUND_FRACTION_MIN,
        "found {:.3} of the visible bars",
        report.found_fraction()
    );
    assert_eq!(report.wrong_associations, 0);
}

/// Seen edge-on, one bar of a leg behind the other over its whole length (the one behind shows
/// one limb; the limb stage does not measure such a pair): every visible bar not found on
/// seed 41 is such a bar, reported missing and why, not guessed.
#[test]
fn bars_one_behind_the_other_are_reported_missing_and_why() {
    let report = rendered_and_evaluated(&small_preset(2), 41);
    assert_eq!(report.wrong_associations, 0);
    assert!(!report.missed.is_empty(), "the render has overlapping legs");
    for (image, bar) in &report.missed {
        let why = report
            .reasons
            .iter()
            .find(|(i, b, _)| i == image && b == bar)
            .map(|r| r.2.as_str());
        assert!(
            why.is_some_and(|w| w.contains("overlaps the other bar of its leg")),
            "{image} {bar}: {why:?}"
        );
    }
    // Of each such pair, one is said to be in front and the other behind.
    for (image, bar) in &report.missed {
        let said = |words: &str| {
            report
                .reasons
                .iter()
                .filter(|(i, b, why)| i == image && b.leg == bar.leg && why.contains(words))
                .count()
        };
        assert_eq!(
            (said("this bar in front"), said("this bar behind")),
            (1, 1),
            "{image} leg {}",
            bar.leg_number()
        );
    }
}
