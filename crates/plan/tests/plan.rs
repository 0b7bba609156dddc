//! The plan on the sample's mechanism, camera placement and ranges (a nominal camera and a
//! small candidate pool, to stay within a few seconds): its predicted worst std beats the
//! sample's own 40 photos; a plan that cannot be made is refused with the reason.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::plan_config::PlanConfig;
use legcal_dataset::{legs_csv, I4Config};
use legcal_plan::{check, nominal_camera, plan, tolerance_range, PlanError, PlanOptions, Setup};

/// The 30-photo plan's predicted worst std at most this fraction of the sample layout's (the
/// full pool of `legcal plan` gives 0.55 for 40 photos; this pool is 6× smaller).
const IMPROVEMENT_AT_MOST: f64 = 0.8;

fn sample() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../calib-data/sample")
}

fn setup() -> Setup {
    let path = sample().join("i4.toml");
    let config = I4Config::load(&path).unwrap();
    let ranges = PlanConfig::load(&path).unwrap();
    Setup {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base: config.camera_prior.unwrap().cam_from_base().unwrap(),
        camera: nominal_camera(&ranges).unwrap(),
        ranges,
        edge_noise_px: 0.1,
    }
}

fn worst(std: &[f64; 7]) -> f64 {
    std.iter().cloned().fold(0.0, f64::max)
}

#[test]
fn a_plan_beats_the_samples_own_layout_with_fewer_photos() {
    let setup = setup();
    let rows = legs_csv::load(&sample().join("legs.csv")).unwrap();
    let own = check(&setup, &rows, &[1.0; 7]).unwrap();
    let mut options = PlanOptions::new(30);
    options.candidates = (150, 25);
    let planned = plan(&setup, &options).unwrap();
    assert_eq!(planned.rows.len(), 30);
    let (mine, theirs) = (
        worst(&planned.prediction.diagnostics.std),
        worst(&own.prediction.diagnostics.std),
    );
    assert!(
        mine <= IMPROVEMENT_AT_MOST * theirs,
        "plan's worst std {mine:e} m, the sample layout's {theirs:e} m"
    );
    // Every locked set holds its actuator and has its minimum; the images are numbered.
    for j in 0..4 {
        let set: Vec<_> = planned
            .rows
            .iter()
            .filter(|r| r.set == legcal_dataset::PoseSet::Lock(j))
            .collect();
        assert!(
            set.len() >= options.lock_min,
            "lock{}: {}",
            j + 1,
            set.len()
        );
        assert!(set.iter().all(|r| (r.q[j] - set[0].q[j]).abs() < 1e-9));
    }
    assert_eq!(planned.rows[0].image, "legs/0001.png");
    // The curve falls.
    let curve = &planned.prediction.curve;
    assert!(worst(&curve[curve.len() - 1].1) < worst(&curve[0].1));
}

#[test]
fn a_plan_that_cannot_be_made_is_refused_with_the_reason() {
    let mut setup = setup();
    setup.ranges.actuator_range[0] = [5.0, 5.1];
    let mut options = PlanOptions::new(20);
    options.candidates = (20, 5);
    let error = plan(&setup, &options).unwrap_err();
    assert!(
        matches!(error, PlanError::NoCandidates { .. })
            && error.to_string().contains("actuator 1 out of range"),
        "{error}"
    );
    // A camera looking away from the robot sees no bar.
    let mut setup = self::setup();
    setup.cam_from_base = nalgebra::Isometry3::translation(0.0, 0.0, -5.0) * setup.cam_from_base;
    let error = plan(&setup, &options).unwrap_err().to_string();
    assert!(
        error.contains("out of view") && error.contains("move the camera"),
        "{error}"
    );
    // Too few photos for the locked sets.
    let error = plan(&self::setup(), &PlanOptions::new(5)).unwrap_err();
    assert!(matches!(error, PlanError::TooFewPhotos { .. }), "{error}");
}

/// Largest relative difference between `check`'s prediction and the refinement's own bound on
/// the same predicted photos (both at the prior; exact lines keep the estimate there).
const BOUND_TOLERANCE: f64 = 1e-3;

/// Edge noise of the renders of `legcal simulate` (0.03 px: the edge points' scatter about
/// their limb lines and the information-equivalent noise of the refinement on them).
const RENDER_NOISE_PX: f64 = 0.03;

#[test]
fn the_prediction_at_an_edge_noise_is_the_refinements_bound_at_that_noise() {
    let rows = legs_csv::load(&sample().join("legs.csv")).unwrap();
    let at = |noise: f64| {
        let mut setup = setup();
        setup.edge_noise_px = noise;
        setup
    };
    let setup = at(RENDER_NOISE_PX);
    let predicted = check(&setup, &rows, &[1.0; 7])
        .unwrap()
        .prediction
        .diagnostics
        .std;
    // The refinement on the photos the prediction is made of, its bound at the same noise.
    let photos: Vec<_> = rows
        .iter()
        .filter_map(|row| {
            legcal_plan::candidates::check_encoders(&setup, &row.q, row.set, &row.image, false)
                .ok()
                .map(|(photo, _)| photo)
        })
        .collect();
    let mut options = legcal_refine::Options::new(
        setup.legs.clone(),
        setup.camera.camera.focal_px(),
        legcal_refine::Intrinsics::prior(&setup.camera).unwrap(),
    );
    options.crb_sigma_px = RENDER_NOISE_PX;
    options.huber_k = None;
    let start = legcal_refine::Start {
        params: setup.params,
        cam_from_base: setup.cam_from_base,
    };
    let bound = legcal_refine::refine(&photos, &start, &options)
        .unwrap()
        .crb
        .to_array();
    // The prediction at 0.1 px scaled to the noise is never above it: the limbs' part of the
    // bound scales with the noise, the intrinsics' prior does not, so the scaled figure leaves
    // out part of what the camera's uncertainty costs at a lower noise (0.1 % here, with the
    // nominal camera's prior on the focal length and principal point; up to 9 % for `L` with
    // a board calibration's, distortion included: docs/benchmarks.md, "Planned photos").
    let at_tenth = check(&at(0.1), &rows, &[1.0; 7])
        .unwrap()
        .prediction
        .diagnostics
        .std;
    for i in 0..7 {
        assert!(
            (predicted[i] / bound[i] - 1.0).abs() < BOUND_TOLERANCE,
            "{}: predicted {:e} m, the refinement's bound {:e} m at {RENDER_NOISE_PX} px",
            legcal_model::PARAM_NAMES[i],
            predicted[i],
            bound[i]
        );
        assert!(at_tenth[i] * RENDER_NOISE_PX / 0.1 <= predicted[i] * (1.0 + 1e-9));
    }
}

#[test]
fn the_range_over_the_priors_tolerance_holds_the_bound_at_its_corners() {
    let mut setup = setup();
    let rows: Vec<_> = legs_csv::load(&sample().join("legs.csv"))
        .unwrap()
        .into_iter()
        .take(24)
        .collect();
    let at_prior = check(&setup, &rows, &[1.0; 7])
        .unwrap()
        .prediction
        .diagnostics
        .std;
    // Without a tolerance: the prior alone.
    setup.ranges.prior_tolerance = None;
    let range = tolerance_range(&setup, &rows).unwrap();
    assert_eq!((range.evaluated, range.failed), (1, 0));
    for (i, s) in at_prior.iter().enumerate() {
        assert!((range.min[i] / s - 1.0).abs() < 1e-9);
        assert!((range.max[i] / s - 1.0).abs() < 1e-9);
    }
    // L ± 2 cm, q04 ± 8 cm (how far the sample's prior is from its truth): four corners and
    // the prior, each corner's bound inside the range, and L's moving by more than 10 %.
    setup.ranges.prior_tolerance = Some([0.0, 0.0, 0.0, 0.08, 0.0, 0.0, 0.02]);
    let range = tolerance_range(&setup, &rows).unwrap();
    assert_eq!((range.evaluated, range.failed), (5, 0));
    let mut corner = setup.clone();
    let mut p = setup.params.to_array();
    p[3] -= 0.08;
    p[6] += 0.02;
    corner.params = legcal_model::Params::from_array(p);
    let at_corner = check(&corner, &rows, &[1.0; 7])
        .unwrap()
        .prediction
        .diagnostics
        .std;
    for i in 0..7 {
        for s in [at_prior[i], at_corner[i]] {
            assert!(
                range.min[i] <= s * (1.0 + 1e-9) && s <= range.max[i] * (1.0 + 1e-9),
                "{i}: {s:e} outside {:e}–{:e}",
                range.min[i],
                range.max[i]
            );
        }
    }
    assert!(
        range.max[6] > 1.1 * range.min[6],
        "L {:e}–{:e}",
        range.min[6],
        range.max[6]
    );
}
