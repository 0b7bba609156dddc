//! The paper's four steps on synthetic bar axes with known ground truth.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and benchmark code: a failure should stop it loudly

use legcal_identify::four_step;
use legcal_model::{Params, PARAM_NAMES};
use legcal_synth::{generate, AxisNoise, Scenario};
use legcal_tests::errors;

/// Worst parameter error on noise-free axes (m).
const NOISE_FREE_TOLERANCE_M: f64 = 1e-9;

#[test]
fn noise_free_axes_recover_all_seven_parameters() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    for seed in [1, 2, 3] {
        let set = generate(&scenario, seed).unwrap();
        let (estimate, warnings) = four_step(&set.photos).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        let e = errors(&estimate.params, &scenario.truth);
        for i in 0..7 {
            assert!(
                e[i].abs() <= NOISE_FREE_TOLERANCE_M,
                "seed {seed}: {} = {} vs truth {} (error {:e} m)",
                PARAM_NAMES[i],
                estimate.params.to_array()[i],
                scenario.truth.to_array()[i],
                e[i]
            );
        }
        // cam_from_base too.
        let delta = estimate.cam_from_base.inverse() * set.cam_from_base;
        assert!(delta.translation.vector.norm() < 1e-9 && delta.rotation.angle() < 1e-9);
    }
}

#[test]
fn the_prior_does_not_enter_the_four_steps() {
    // Regression guard: the estimate must come from the data, whatever the i4.toml prior says.
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    scenario.prior = Params::from_array([1.0; 7]);
    let set = generate(&scenario, 5).unwrap();
    let (estimate, _) = four_step(&set.photos).unwrap();
    let worst = errors(&estimate.params, &scenario.truth)
        .iter()
        .fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(worst <= NOISE_FREE_TOLERANCE_M, "worst error {worst:e} m");
}

/// Trials of the uncertainty check; fixed seeds, so the test is deterministic.
const HONESTY_TRIALS: u64 = 60;
/// Accepted range of (empirical std over trials) / (mean reported std), per parameter. With 60
/// trials the ratio's own sampling error is about 9 %, so this is a ±3σ band around 1.
const STD_RATIO_RANGE: (f64, f64) = (0.7, 1.3);
/// Largest |bias| accepted, in units of the standard error of the mean over the trials.
const BIAS_STANDARD_ERRORS: f64 = 4.0;

#[test]
fn reported_standard_deviations_are_honest_over_a_monte_carlo() {
    use legcal_identify::{four_step_planned, plan, uncertainty};
    use legcal_tests::ErrorStats;
    use rayon::prelude::*;

    let scenario = Scenario::paper_like();
    let results: Vec<([f64; 7], [f64; 7])> = (0..HONESTY_TRIALS)
        .into_par_iter()
        .map(|seed| {
            let set = generate(&scenario, 500 + seed).unwrap();
            let (plan, _) = plan(&set.photos).unwrap();
            let estimate = four_step_planned(&set.photos, &plan).unwrap();
            let std = uncertainty::std_devs(&uncertainty::propagate(&set.photos, &plan).unwrap());
            (errors(&estimate.params, &scenario.truth), std.to_array())
        })
        .collect();
    let stats = ErrorStats::of(&results.iter().map(|r| r.0).collect::<Vec<_>>());
    for (i, name) in PARAM_NAMES.iter().enumerate() {
        let reported = results.iter().map(|r| r.1[i]).sum::<f64>() / results.len() as f64;
        let ratio = stats.std[i] / reported;
        assert!(
            ratio >= STD_RATIO_RANGE.0 && ratio <= STD_RATIO_RANGE.1,
            "{name}: empirical std {:.4} mm, reported {:.4} mm, ratio {ratio:.2}",
            stats.std[i] * 1e3,
            reported * 1e3
        );
        let standard_error = stats.std[i] / (HONESTY_TRIALS as f64).sqrt();
        assert!(
            stats.bias[i].abs() <= BIAS_STANDARD_ERRORS * standard_error,
            "{name}: bias {:.4} mm over {} standard errors of {:.4} mm",
            stats.bias[i] * 1e3,
            BIAS_STANDARD_ERRORS,
            standard_error * 1e3
        );
    }
}
