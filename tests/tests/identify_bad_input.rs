//! Bad observations give errors naming the photo and what is wrong (or warnings where the data
//! can still be used), and never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and benchmark code: a failure should stop it loudly

use std::path::Path;

use legcal_dataset::{legs_csv, AxesFile, PoseSet};
use legcal_identify::{four_step, four_step_planned, plan_with_legs, IdentifyError};
use legcal_model::Side;
use legcal_synth::{generate, Scenario, SyntheticSet};
use proptest::prelude::*;

fn sample() -> SyntheticSet {
    generate(&Scenario::paper_like(), 42).unwrap()
}

#[test]
fn a_leg_missing_in_some_photos_is_a_warning_naming_photo_and_leg() {
    let mut set = sample();
    // Leg 3 unseen in two free photos, one bar of leg 1 unseen in a lock-1 photo.
    for photo in set
        .photos
        .iter_mut()
        .filter(|p| p.set == PoseSet::Free)
        .take(2)
    {
        photo.bars.retain(|b| b.bar.leg != 2);
    }
    let lock1 = set
        .photos
        .iter_mut()
        .find(|p| p.set == PoseSet::Lock(0))
        .unwrap();
    lock1
        .bars
        .retain(|b| !(b.bar.leg == 0 && b.bar.side == Side::Minus));
    let lock1_image = lock1.image.clone();
    let (estimate, warnings) = four_step(&set.photos).unwrap();
    assert_eq!(warnings.len(), 3, "{warnings:#?}");
    assert!(warnings
        .iter()
        .any(|w| w.image.as_deref() == Some(lock1_image.as_str())
            && w.message.contains("leg 1 side -1")));
    assert!(
        warnings
            .iter()
            .filter(|w| w.message.contains("leg 3 side +1, leg 3 side -1"))
            .count()
            == 2
    );
    assert!(estimate.report.step3.differences[1] < estimate.report.step3.differences[0]);
}

#[test]
fn a_locked_set_with_one_photo_is_an_error_naming_it() {
    let mut set = sample();
    let lock2: Vec<String> = set
        .photos
        .iter()
        .filter(|p| p.set == PoseSet::Lock(1))
        .map(|p| p.image.clone())
        .collect();
    set.photos
        .retain(|p| p.set != PoseSet::Lock(1) || p.image == lock2[0]);
    let error = four_step(&set.photos).unwrap_err();
    assert_eq!(
        error,
        IdentifyError::LockSetTooSmall {
            actuator: 2,
            image: lock2[0].clone()
        }
    );
    assert!(
        error.to_string().contains(&lock2[0]) && error.to_string().contains("at least 2"),
        "{error}"
    );
}

#[test]
fn no_locked_set_for_an_actuator_is_an_error() {
    let mut set = sample();
    set.photos.retain(|p| p.set != PoseSet::Lock(3));
    let error = four_step(&set.photos).unwrap_err();
    assert!(error.to_string().contains("lock4"), "{error}");
}

#[test]
fn a_lock_set_whose_actuator_moves_names_the_photo() {
    // legs.csv says lock2, but q2 drifts 0.5 mm per photo: no two photos share a position.
    let mut set = sample();
    for (k, photo) in set
        .photos
        .iter_mut()
        .filter(|p| p.set == PoseSet::Lock(1))
        .enumerate()
    {
        photo.q[1] += 0.5e-3 * k as f64;
    }
    let error = four_step(&set.photos).unwrap_err();
    let message = error.to_string();
    assert!(
        matches!(
            error,
            IdentifyError::LockNotHeld {
                actuator: 2,
                positions: 5,
                ..
            }
        ),
        "{message}"
    );
    assert!(
        message.contains("legs/0006.png") && message.contains("not locked"),
        "{message}"
    );
}

#[test]
fn two_lock_positions_of_one_actuator_are_used_with_a_warning() {
    // Lock-3 photos split into two groups at different q3 (2 + 3 photos): still usable.
    let scenario = Scenario::paper_like();
    let mut set = generate(&scenario, 42).unwrap();
    let other = generate(&scenario, 43).unwrap();
    set.photos
        .retain(|p| p.set != PoseSet::Lock(2) || p.image.as_str() < "legs/0014.png");
    set.photos.extend(
        other
            .photos
            .into_iter()
            .filter(|p| p.set == PoseSet::Lock(2))
            .take(3)
            .map(|mut p| {
                p.image = format!("extra/{}", p.image);
                p
            }),
    );
    let (_, warnings) = four_step(&set.photos).unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.message.contains("lock3 holds actuator 3 at 2 positions")),
        "{warnings:#?}"
    );
}

#[test]
fn a_side_seen_once_in_a_group_is_an_error_naming_the_photos() {
    let mut set = sample();
    let mut count = 0;
    for photo in set.photos.iter_mut().filter(|p| p.set == PoseSet::Lock(3)) {
        count += 1;
        if count > 1 {
            photo
                .bars
                .retain(|b| !(b.bar.leg == 3 && b.bar.side == Side::Plus));
        }
    }
    let message = four_step(&set.photos).unwrap_err().to_string();
    assert!(
        message.contains("side +1 bar is seen in 1") && message.contains("legs/0016.png"),
        "{message}"
    );
    // With the legs' geometry the other bar would do; seen once too, the error counts both.
    for photo in set
        .photos
        .iter_mut()
        .filter(|p| p.set == PoseSet::Lock(3))
        .skip(1)
    {
        photo.bars.retain(|b| b.bar.leg != 3);
    }
    let legs = Scenario::paper_like().legs;
    let message = plan_with_legs(&set.photos, Some(&legs))
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("side +1 bar is seen in 1 of its photos and its other bar in 1"),
        "{message}"
    );
}

#[test]
fn file_level_errors_name_the_photo() {
    let set = sample();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("axes.json");
    let json = AxesFile::from_photos(&set.photos, None).to_json();

    // Duplicate image name.
    let duplicate = json.replacen("legs/0002.png", "legs/0001.png", 1);
    std::fs::write(&path, duplicate).unwrap();
    let message = AxesFile::load(&path)
        .unwrap()
        .check(&path, None)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("legs/0001.png") && message.contains("listed twice"),
        "{message}"
    );

    // NaN written by another tool.
    let first_u = json.find("\"u\": [").unwrap() + "\"u\": [".len();
    let mut with_nan = json.clone();
    let end = first_u + with_nan[first_u..].find(',').unwrap();
    with_nan.replace_range(first_u..end, "NaN");
    std::fs::write(&path, with_nan).unwrap();
    let message = AxesFile::load(&path)
        .unwrap()
        .check(&path, None)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("legs/0001.png") && message.contains("non-finite"),
        "{message}"
    );

    // Unknown image name with respect to legs.csv.
    let rows = legs_csv::parse(&legs_csv::to_csv(&set.rows), Path::new("legs.csv")).unwrap();
    let unknown = json.replace("legs/0007.png", "legs/0007.jpg");
    std::fs::write(&path, unknown).unwrap();
    let message = AxesFile::load(&path)
        .unwrap()
        .check(&path, Some(&rows))
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("legs/0007.jpg") && message.contains("unknown image"),
        "{message}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Whatever is dropped, relabelled or corrupted, the identification answers Ok or Err.
    #[test]
    fn mutilated_observations_never_panic(
        drops in proptest::collection::vec((0usize..40, 0usize..8), 0..60),
        relabels in proptest::collection::vec((0usize..40, 0usize..5), 0..6),
        corrupt in proptest::option::of((0usize..40, 0usize..8, 0usize..6, prop_oneof![Just(0.0), Just(1e9), Just(-1e-12)])),
    ) {
        let mut set = sample();
        for (photo, bar) in drops {
            let bars = &mut set.photos[photo].bars;
            if bar < bars.len() {
                bars.remove(bar);
            }
        }
        for (photo, label) in relabels {
            set.photos[photo].set = if label == 4 { PoseSet::Free } else { PoseSet::Lock(label) };
        }
        if let Some((photo, bar, component, value)) = corrupt {
            if let Some(bar) = set.photos[photo].bars.get_mut(bar) {
                if component < 3 {
                    bar.axis_in_cam.dir[component] = value;
                    if bar.axis_in_cam.dir.norm() > 0.0 {
                        bar.axis_in_cam.dir = bar.axis_in_cam.dir.normalize();
                    }
                } else {
                    bar.axis_in_cam.point[component - 3] = value;
                }
            }
        }
        if let Ok((estimate, _)) = four_step(&set.photos) {
            // A result may be poor, but never NaN without saying so.
            let finite = estimate.params.to_array().iter().all(|v| v.is_finite());
            prop_assert!(finite || !estimate.report.step2.solver.usable, "{:?}", estimate.params);
        }
    }
}

/// How far the four steps may move when a locked leg shows one bar only, m (0.34 mm measured,
/// q03): the sphere centre moved by the spacing of i4.toml stands for the joint, from one bar's
/// noisy axes instead of two; the refinement then starts from it.
const ONE_BAR_TOLERANCE_M: f64 = 1e-3;

#[test]
fn a_locked_leg_seen_by_one_bar_still_gives_its_joint() {
    // The regression: "leg 1's side -1 bar is seen in 0 of its photos" stopped the run though
    // the side +1 bar was seen in all of them.
    let mut set = sample();
    let (reference, _) = four_step(&set.photos).unwrap();
    for photo in set.photos.iter_mut().filter(|p| p.set == PoseSet::Lock(0)) {
        photo
            .bars
            .retain(|b| !(b.bar.leg == 0 && b.bar.side == Side::Minus));
    }
    // Without the legs' geometry the group cannot be used, and the error says which bar.
    let error = four_step(&set.photos).unwrap_err();
    assert!(
        matches!(
            error,
            IdentifyError::TooFewBarsInGroup {
                actuator: 1,
                side: Side::Minus,
                seen: 0,
                ..
            }
        ),
        "{error}"
    );
    let legs = Scenario::paper_like().legs;
    let (plan, warnings) = plan_with_legs(&set.photos, Some(&legs)).unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.message.contains("leg 1's side -1 bar is seen in 0")),
        "{warnings:#?}"
    );
    let estimate = four_step_planned(&set.photos, &plan).unwrap();
    let (a, b) = (estimate.params.to_array(), reference.params.to_array());
    for (name, (x, y)) in legcal_model::PARAM_NAMES.iter().zip(a.iter().zip(b)) {
        assert!(
            (x - y).abs() < ONE_BAR_TOLERANCE_M,
            "{name}: {x} with one bar, {y} with both"
        );
    }
}
