//! The refinement on limb lines made from true axes: exact recovery of the parameters, the
//! camera pose and every nuisance unknown from a perturbed start, and honest standard
//! deviations under edge noise.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_model::{Params, PARAM_NAMES};
use legcal_pipeline::look::refine_from_either;
use legcal_pipeline::record::VARIANCE_FACTOR_GATE;
use legcal_pipeline::refinement::{IntrinsicsMode, Refiner};
use legcal_refine::{refine, refine_staged, Intrinsics, Options, Start, Widths};
use legcal_synth::{generate, AxisNoise, Scenario};
use legcal_tests::{errors, with_limb_lines, LimbSynthesis};
use nalgebra::{Isometry3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const FOCAL_PX: f64 = 780.0;
/// Largest parameter error from exact limb lines (m).
const EXACT_TOLERANCE_M: f64 = 1e-8;
/// Largest nuisance errors from exact limb lines: px, relative, m.
const EXACT_BIAS_TOLERANCE_PX: f64 = 1e-5;
const EXACT_SCALE_TOLERANCE: f64 = 1e-8;
const EXACT_RADIUS_TOLERANCE_M: f64 = 1e-8;

fn synthesis(draw_noise: bool) -> LimbSynthesis {
    LimbSynthesis {
        focal_px: FOCAL_PX,
        radius_m: 0.0082,
        edge_bias_px: 0.25,
        bar_offset_px: 0.0,
        side_offset_px: 0.0,
        centre_shift_px: 0.0,
        focal_scale: 6e-4,
        principal_shift_px: [0.8, -0.5],
        noise_px: 0.1,
        draw_noise,
        points: 150,
        half_length_m: 0.3,
    }
}

fn perturbed(params: &Params, cam_from_base: &Isometry3<f64>) -> Start {
    let mut p = params.to_array();
    for (i, v) in p.iter_mut().enumerate() {
        *v += 0.003 * if i % 2 == 0 { 1.0 } else { -1.0 };
    }
    Start {
        params: Params::from_array(p),
        cam_from_base: Isometry3::new(
            Vector3::new(0.002, -0.003, 0.004),
            Vector3::new(0.003, -0.002, 0.001),
        ) * cam_from_base,
    }
}

/// Refines exact limb lines of the paper-like set (seed 3) from a perturbed start, plain least
/// squares, the widths modelled (the synthesis' widths are a radius and an edge bias); checks
/// every parameter within `tolerance_m`.
fn refine_exact(
    intrinsics: Intrinsics,
    tolerance_m: f64,
) -> (
    legcal_refine::Refined,
    legcal_synth::SyntheticSet,
    LimbSynthesis,
) {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let made = synthesis(false);
    let photos = with_limb_lines(&set.photos, &made, &mut ChaCha8Rng::seed_from_u64(1));
    let mut options = Options::new(scenario.legs.clone(), FOCAL_PX, intrinsics);
    options.huber_k = None;
    options.widths = Widths::Modelled;
    let refined = refine(
        &photos,
        &perturbed(&scenario.truth, &set.cam_from_base),
        &options,
    )
    .unwrap();
    let e = errors(&refined.params, &scenario.truth);
    for i in 0..7 {
        assert!(
            e[i].abs() <= tolerance_m,
            "{}: error {:e} m, tolerance {tolerance_m:e} m ({:?})",
            PARAM_NAMES[i],
            e[i],
            refined.report
        );
    }
    (refined, set, made)
}

#[test]
fn exact_limb_lines_give_back_parameters_pose_and_nuisance() {
    let (refined, set, made) = refine_exact(Intrinsics::Free, EXACT_TOLERANCE_M);
    let pose = refined.cam_from_base.inverse() * set.cam_from_base;
    assert!(pose.translation.vector.norm() < EXACT_TOLERANCE_M && pose.rotation.angle() < 1e-8);
    assert!(
        (refined.edge_bias_px - made.edge_bias_px).abs() < EXACT_BIAS_TOLERANCE_PX,
        "bias {}",
        refined.edge_bias_px
    );
    assert!(
        (refined.focal_scale - made.focal_scale).abs() < EXACT_SCALE_TOLERANCE,
        "scale {}",
        refined.focal_scale
    );
    assert!(
        (refined.radius_m - made.radius_m).abs() < EXACT_RADIUS_TOLERANCE_M,
        "radius {}",
        refined.radius_m
    );
    for k in 0..2 {
        assert!((refined.principal_shift_px[k] - made.principal_shift_px[k]).abs() < 1e-4);
    }
}

/// Largest error of the parameters refined from exact limb lines of another radius, Huber
/// weights, either width treatment (m).
const RADIUS_CHANGE_TOLERANCE_M: f64 = 1e-6;
/// Largest error of the radius the exact widths agree with (m) and of the depth scale.
const RADIUS_OF_WIDTHS_TOLERANCE_M: f64 = 1e-7;
const DEPTH_SCALE_TOLERANCE: f64 = 1e-5;
/// Largest distance of an axis measured with the configured radius, once scaled, from the true
/// axis point (m).
const SCALED_AXIS_TOLERANCE_M: f64 = 1e-6;

/// Bars seen 7 % narrower than `i4.toml`'s radius says (the edge model's width bias on
/// photos it did not render): the refinement with the widths free is exact, its
/// `radius_of_widths_m` is the radius the limb lines were made with, and the axes' depth scale
/// is their ratio, which puts the closed-form axes of those limb lines (measured with the
/// configured radius) back on the true axes; with limb lines of the configured radius the scale
/// is 1. With the widths modelled the radius comes out the same.
#[test]
fn the_radius_the_widths_agree_with_scales_the_axes() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let configured = scenario.legs.bar_radius;
    for radius in [0.93 * configured, configured] {
        // Limb lines of the true camera, so that their closed-form axes are exact.
        let mut made = synthesis(false);
        made.radius_m = radius;
        made.edge_bias_px = 0.0;
        made.focal_scale = 0.0;
        made.principal_shift_px = [0.0, 0.0];
        let photos = with_limb_lines(&set.photos, &made, &mut ChaCha8Rng::seed_from_u64(1));
        for widths in [Widths::Free, Widths::Modelled] {
            let mut options = Options::new(scenario.legs.clone(), FOCAL_PX, Intrinsics::Free);
            options.widths = widths;
            let refined = refine(
                &photos,
                &perturbed(&scenario.truth, &set.cam_from_base),
                &options,
            )
            .unwrap();
            let e = errors(&refined.params, &scenario.truth);
            assert!(
                e.iter().all(|e| e.abs() < RADIUS_CHANGE_TOLERANCE_M),
                "{widths:?}: {e:?}"
            );
            assert!(
                (refined.radius_of_widths_m - radius).abs() < RADIUS_OF_WIDTHS_TOLERANCE_M,
                "{widths:?}: radius of the widths {} m, made with {radius} m",
                refined.radius_of_widths_m
            );
            let scale = legcal_pipeline::look::axes_depth_scale(&refined).unwrap();
            assert!(
                (scale - radius / configured).abs() < DEPTH_SCALE_TOLERANCE,
                "{widths:?}: scale {scale}"
            );
        }
        // Every bar's closed-form axis from its limb lines with the configured radius, scaled
        // by the ratio, on the true axis.
        for (photo, truth) in photos.iter().zip(&set.photos) {
            for bar in &photo.bars {
                let limbs = bar.limbs.as_ref().unwrap();
                let measured = legcal_limbs::axis::axis_from_normals(
                    &limbs[0].normal,
                    &limbs[1].normal,
                    configured,
                    &bar.axis_in_cam.dir,
                )
                .unwrap();
                let true_axis = truth.bar(bar.bar.leg, bar.bar.side).unwrap().axis_in_cam;
                let scaled = measured.point * (radius / configured);
                assert!(
                    (scaled - true_axis.point.coords).norm() < SCALED_AXIS_TOLERANCE_M,
                    "{} {:?}: {:?} for {:?}",
                    photo.image,
                    bar.bar,
                    scaled,
                    true_axis.point
                );
            }
        }
    }
}

/// `scale_depths` scales each axis about the optical centre: its point, and its covariance's
/// point rows and columns; the direction and the direction block are unchanged.
#[test]
fn scaling_the_depths_scales_points_and_their_covariance() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let photos = with_limb_lines(
        &set.photos,
        &synthesis(false),
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    let factor = 0.9;
    let mut photos = photos;
    photos[0].bars[0].cov = Some(nalgebra::Matrix6::from_fn(|i, j| {
        1e-6 * (1.0 + i.min(j) as f64) * (1.0 + (i + j) as f64)
    }));
    let mut scaled = photos.clone();
    legcal_pipeline::look::scale_depths(&mut scaled, factor);
    let (before, after) = (&photos[0].bars[0], &scaled[0].bars[0]);
    let relative = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
    assert!(
        (after.axis_in_cam.point.coords - before.axis_in_cam.point.coords * factor).norm() < 1e-15
    );
    assert_eq!(after.axis_in_cam.dir, before.axis_in_cam.dir);
    let (b, a) = (before.cov.unwrap(), after.cov.unwrap());
    for (i, j) in [(4, 4), (1, 4), (4, 1), (1, 1)] {
        assert!(
            b[(i, j)] != 0.0,
            "a covariance entry ({i}, {j}) of 0 tests nothing"
        );
        let expected =
            b[(i, j)] * if i >= 3 { factor } else { 1.0 } * if j >= 3 { factor } else { 1.0 };
        assert!(
            relative(a[(i, j)], expected),
            "({i}, {j}): {} for {expected}",
            a[(i, j)]
        );
    }
}

/// A start that places the plate in no photo (the four steps' L a third of the truth, as on
/// a Mitsuba set whose widths put the bars decimetres off): the refinement is tried from the
/// prior, noted, and ends at the truth.
#[test]
fn a_start_that_places_no_plate_is_refined_again_from_the_prior() {
    let (camera, covariance) = pinhole_prior();
    let calibrated = legcal_lens::CalibratedCamera::new(camera, Some(covariance)).unwrap();
    let (scenario, set, photos) = limb_lines_with_wrong_edges(false);
    let refiner =
        Refiner::of_legs(scenario.legs.clone(), &calibrated, IntrinsicsMode::Prior).unwrap();
    let prior = perturbed(&scenario.truth, &set.cam_from_base);
    let mut unreachable = prior;
    let mut p = unreachable.params.to_array();
    p[6] /= 3.0;
    unreachable.params = Params::from_array(p);
    assert!(
        matches!(
            refiner.refine(&photos, &unreachable),
            Err(legcal_refine::RefineError::NoPose { .. })
        ),
        "the start places a plate"
    );
    let (refined, note) =
        refine_from_either(&refiner, &photos, ("the four steps", &unreachable), &prior).unwrap();
    let note = note.expect("the failed start is noted");
    assert!(
        note.ends_with("kept: the two stages from the prior"),
        "{note}"
    );
    let e = errors(&refined.params, &scenario.truth);
    assert!(
        e.iter().all(|v| v.abs() <= STAGED_TOLERANCE_M),
        "errors {e:?} m; {note}"
    );
}

/// Trials of the honesty check (fixed seeds: deterministic).
const TRIALS: u64 = 40;
/// Accepted range of RMS(error / reported std) per parameter: with 40 trials the RMS of 40
/// unit normals has a sampling spread of about ±11 % (1σ); this is a ±3σ band.
const Z_RMS_RANGE: (f64, f64) = (0.67, 1.33);

#[test]
fn the_reported_std_matches_the_scatter_under_edge_noise() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 4).unwrap();
    let options = Options::new(scenario.legs.clone(), FOCAL_PX, Intrinsics::Free);
    let mut z2 = [0.0; 7];
    for trial in 0..TRIALS {
        let photos = with_limb_lines(
            &set.photos,
            &synthesis(true),
            &mut ChaCha8Rng::seed_from_u64(100 + trial),
        );
        let refined = refine(
            &photos,
            &perturbed(&scenario.truth, &set.cam_from_base),
            &options,
        )
        .unwrap();
        let e = errors(&refined.params, &scenario.truth);
        let std = refined.std.to_array();
        for i in 0..7 {
            z2[i] += (e[i] / std[i]).powi(2);
        }
    }
    for i in 0..7 {
        let z = (z2[i] / TRIALS as f64).sqrt();
        println!("{}: RMS(error/std) {z:.3}", PARAM_NAMES[i]);
        assert!(
            (Z_RMS_RANGE.0..=Z_RMS_RANGE.1).contains(&z),
            "{}: RMS(error/std) = {z:.2} over {TRIALS} trials, accepted {Z_RMS_RANGE:?}",
            PARAM_NAMES[i]
        );
    }
}

/// Largest parameter error from exact limb lines when the intrinsics carry a prior, m. The
/// estimate is the compromise of the prior (focal scale ±6.4e-4) and the limbs (±~1e-4 at
/// 0.1 px per point): it is pulled ~2 % of the way back towards the calibration's focal length,
/// which moves L by ~6 µm.
const PRIOR_TOLERANCE_M: f64 = 1e-5;
/// Largest relative error of the focal scale in that case.
const PRIOR_SCALE_RELATIVE_TOLERANCE: f64 = 0.05;

/// A pinhole calibration 0.5 px uncertain in fx, fy, cx, cy, its distortion known: the camera
/// and the covariance of its parameters.
fn pinhole_prior() -> (legcal_lens::Camera, nalgebra::DMatrix<f64>) {
    let camera =
        legcal_lens::Camera::new(1024, 768, FOCAL_PX, FOCAL_PX, 511.5, 383.5, &[0.0; 5]).unwrap();
    let mut covariance = nalgebra::DMatrix::zeros(9, 9);
    for i in 0..9 {
        covariance[(i, i)] = if i < 4 { 0.25 } else { 1e-10 };
    }
    (camera, covariance)
}

#[test]
fn a_prior_on_the_intrinsics_is_sharpened_by_the_leg_photos() {
    let (camera, covariance) = pinhole_prior();
    let (refined, _, made) = refine_exact(
        Intrinsics::Prior {
            camera: camera.clone(),
            covariance,
        },
        PRIOR_TOLERANCE_M,
    );
    let prior_std = 0.5 / FOCAL_PX;
    let std = refined.focal_scale_std.unwrap();
    assert!(
        (refined.focal_scale - made.focal_scale).abs()
            < PRIOR_SCALE_RELATIVE_TOLERANCE * made.focal_scale,
        "focal scale {} vs {}",
        refined.focal_scale,
        made.focal_scale
    );
    assert!(
        std < prior_std / 2.0,
        "focal scale std {std:e} vs prior {prior_std:e}"
    );
    // The camera as refined is the one the limb lines were made with (the worst-bar crops
    // once drew the prediction with the board calibration's camera, 4.5 px off on Mitsuba).
    let refined_camera = refined.camera(&camera);
    let true_fx = FOCAL_PX * (1.0 + made.focal_scale);
    assert!(
        (refined_camera.fx - true_fx).abs()
            < PRIOR_SCALE_RELATIVE_TOLERANCE * made.focal_scale * FOCAL_PX,
        "refined fx {} vs true {true_fx}",
        refined_camera.fx
    );
    for (refined_c, calibrated_c, shift) in [
        (refined_camera.cx, camera.cx, made.principal_shift_px[0]),
        (refined_camera.cy, camera.cy, made.principal_shift_px[1]),
    ] {
        assert!(
            (refined_c - calibrated_c - shift).abs() < PRINCIPAL_TOLERANCE_PX,
            "refined principal point moved by {} px, the truth by {shift} px",
            refined_c - calibrated_c
        );
    }
}

/// Largest error of the refined principal point when the intrinsics carry a prior, px (measured
/// 0.0005 px; the shift made is 0.8 and −0.5 px).
const PRINCIPAL_TOLERANCE_PX: f64 = 0.005;

/// Each bar's apparent width off by up to this much (px, uniform, both limbs outwards), on top
/// of a radius 2.5 % off, a common edge bias and [`SIDE_OFFSET_PX`]: what physically based
/// renders showed (widths ~7 % off, varying with the backdrop on each side).
const BAR_OFFSET_PX: f64 = 0.5;
/// The side +1 bars' limbs seen this much outside, the side −1 bars' this much inside (px): a
/// width error that the common radius and bias cannot absorb.
const SIDE_OFFSET_PX: f64 = 0.3;
/// Largest parameter error from exact limb lines whose widths are off bar by bar, the widths
/// free (m): the offsets are projected out, so only the taper along each bar, which a px offset
/// does not model, is left.
const WIDTHS_FREE_TOLERANCE_M: f64 = 1e-6;
/// With the widths modelled the same lines move some parameter by more than this (m; 6.1 µm
/// measured): the widths' error is not one a common radius and bias absorb, so the test
/// checks the projection, not a case the old model handled anyway.
const WIDTHS_MODELLED_MOVED_M: f64 = 3e-6;

#[test]
fn apparent_widths_off_bar_by_bar_do_not_move_the_parameters_when_the_widths_are_free() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let made = LimbSynthesis {
        bar_offset_px: BAR_OFFSET_PX,
        side_offset_px: SIDE_OFFSET_PX,
        ..synthesis(false)
    };
    let photos = with_limb_lines(&set.photos, &made, &mut ChaCha8Rng::seed_from_u64(7));
    let start = perturbed(&scenario.truth, &set.cam_from_base);
    let largest_error = |widths: Widths| {
        let mut options = Options::new(scenario.legs.clone(), FOCAL_PX, Intrinsics::Free);
        options.huber_k = None;
        options.widths = widths;
        let refined = refine(&photos, &start, &options).unwrap();
        let e = errors(&refined.params, &scenario.truth);
        println!("widths {}: errors (m) {e:?}", widths.name());
        (e.iter().fold(0.0_f64, |m, v| m.max(v.abs())), refined)
    };
    let (free, refined) = largest_error(Widths::Free);
    assert!(
        free <= WIDTHS_FREE_TOLERANCE_M,
        "widths free: largest error {free:e} m, tolerance {WIDTHS_FREE_TOLERANCE_M:e} m"
    );
    // The offsets found are the widths' error: the common bias and the radius's share (a few
    // tenths of a px), and each bar's own, ±SIDE_OFFSET_PX and uniform in ±BAR_OFFSET_PX.
    let offsets: Vec<f64> = refined.width_offsets.iter().map(|o| o.offset_px).collect();
    let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
    let spread =
        (offsets.iter().map(|o| (o - mean).powi(2)).sum::<f64>() / offsets.len() as f64).sqrt();
    let expected_spread = (BAR_OFFSET_PX.powi(2) / 3.0 + SIDE_OFFSET_PX.powi(2)).sqrt();
    assert!(
        offsets.len() > 200
            && mean > made.edge_bias_px
            && (spread / expected_spread - 1.0).abs() < 0.15,
        "{} offsets, mean {mean} px, spread {spread} px (expected {expected_spread} px)",
        offsets.len()
    );
    let (modelled, _) = largest_error(Widths::Modelled);
    assert!(
        modelled > WIDTHS_MODELLED_MOVED_M,
        "widths modelled: largest error {modelled:e} m, expected above {WIDTHS_MODELLED_MOVED_M:e} m"
    );
    // Both ways the bound is about the same: the widths carry almost no information.
    let free_bound = refined.crb_widths_free.to_array();
    let modelled_bound = refined.crb_widths_modelled.to_array();
    for ((name, a), b) in PARAM_NAMES.iter().zip(free_bound).zip(modelled_bound) {
        assert!(
            a >= b * (1.0 - 1e-9) && a <= b * 1.2,
            "{name}: bound widths free {a:e} m, modelled {b:e} m"
        );
    }
}

/// Largest relative difference between the photos' summed information and the refinement's
/// own bound (the bound is evaluated at the estimate, the information at the truth: exact
/// lines make them the same point).
const INFORMATION_TOLERANCE: f64 = 1e-3;

#[test]
fn the_photos_information_adds_up_to_the_refinements_bound() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let mut made = synthesis(false);
    made.radius_m = scenario.legs.bar_radius;
    made.edge_bias_px = 0.0;
    made.focal_scale = 0.0;
    made.principal_shift_px = [0.0, 0.0];
    let photos = with_limb_lines(&set.photos, &made, &mut ChaCha8Rng::seed_from_u64(1));
    let mut options = Options::new(scenario.legs.clone(), FOCAL_PX, Intrinsics::Free);
    options.huber_k = None;
    let truth = Start {
        params: scenario.truth,
        cam_from_base: set.cam_from_base,
    };
    let refined = refine(&photos, &truth, &options).unwrap();
    let information = legcal_refine::photo_information(&photos, &truth, &options).unwrap();
    assert_eq!(information.photos.len(), photos.len());
    assert_eq!(&information.unknowns[..7], &PARAM_NAMES[..]);
    let all: Vec<usize> = (0..photos.len()).collect();
    let covariance = information.covariance(&all).unwrap();
    let crb = refined.crb.to_array();
    for i in 0..7 {
        let predicted = covariance[(i, i)].sqrt();
        assert!(
            (predicted / crb[i] - 1.0).abs() < INFORMATION_TOLERANCE,
            "{}: information gives {predicted:e} m, the refinement's bound {:e} m",
            PARAM_NAMES[i],
            crb[i]
        );
    }
    // Fewer photos, a larger bound; too few, an error naming an unknown.
    let half: Vec<usize> = (0..photos.len() / 2).collect();
    let covariance_half = information.covariance(&half).unwrap();
    assert!(covariance_half[(6, 6)] > covariance[(6, 6)]);
    assert!(information.covariance(&[0]).is_err());
}

/// Each bar's centre line moved by a uniform draw in ± this (px): what a shading the edge model
/// does not know does to a bar (RMS `CENTRE_SHIFT_PX/√3`, 0.17 px; the Mitsuba renders' bars
/// were 0.28 px RMS off).
const CENTRE_SHIFT_PX: f64 = 0.3;
/// Draws of the shifts (and noise), one refinement each.
const CENTRE_TRIALS: u64 = 8;
/// Accepted RMS of error/std over the draws and parameters. One draw's errors lie mostly
/// along one mode of the parameters (their z's share a sign), so the trials are the samples
/// here: over 8, RMS 0.5–1.5 holds 95 % of the time for an honest std. With the variance
/// factor alone (the shifts' per-bar structure left out) the std is 1.6× smaller (seed 11:
/// RMS 2.89 instead of 1.82).
const CENTRE_Z_RMS: (f64, f64) = (0.5, 1.5);

#[test]
fn centre_lines_shifted_bar_by_bar_are_measured_and_enter_the_std() {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let start = perturbed(&scenario.truth, &set.cam_from_base);
    let run = |centre_shift_px: f64, seed: u64| {
        let made = LimbSynthesis {
            centre_shift_px,
            ..synthesis(true)
        };
        let photos = with_limb_lines(&set.photos, &made, &mut ChaCha8Rng::seed_from_u64(seed));
        let mut options = Options::new(scenario.legs.clone(), FOCAL_PX, Intrinsics::Free);
        options.huber_k = None;
        refine(&photos, &start, &options).unwrap()
    };
    // Noise alone: no spread beyond it.
    let plain = run(0.0, 11);
    assert!(
        plain.centre_spread_px < 0.02,
        "noise alone: centre spread {} px",
        plain.centre_spread_px
    );
    let expected = CENTRE_SHIFT_PX / 3f64.sqrt();
    let mut z2 = Vec::new();
    for seed in 11..11 + CENTRE_TRIALS {
        let shifted = run(CENTRE_SHIFT_PX, seed);
        assert!(
            (shifted.centre_spread_px / expected - 1.0).abs() < 0.2,
            "seed {seed}: centre spread {} px, drawn {expected} px RMS",
            shifted.centre_spread_px
        );
        let e = errors(&shifted.params, &scenario.truth);
        let z: Vec<f64> = (0..7).map(|i| e[i] / shifted.std.to_array()[i]).collect();
        println!(
            "seed {seed}: spread {:.3} px, errors/std {z:.2?}",
            shifted.centre_spread_px
        );
        z2.extend(z.iter().map(|v| v * v));
    }
    let z_rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
    assert!(
        (CENTRE_Z_RMS.0..=CENTRE_Z_RMS.1).contains(&z_rms),
        "RMS(error/std) {z_rms:.2} over {CENTRE_TRIALS} draws, accepted {CENTRE_Z_RMS:?}"
    );
}

/// Limbs measured on a wrong edge: this many px off their bar's limb, every
/// [`WRONG_EDGE_EVERY`]th limb (with their ordinary, sub-pixel covariance).
const WRONG_EDGE_PX: f64 = 25.0;
const WRONG_EDGE_EVERY: usize = 23;
/// Largest parameter error of the two-stage refinement with those wrong edges (m; 6 µm
/// measured).
const STAGED_TOLERANCE_M: f64 = 2e-5;
/// Largest error of its focal scale (measured 1.6e-5).
const FOCAL_SCALE_TOLERANCE: f64 = 1e-4;

/// The paper-like set (seed 3) as limb lines with edge noise, every [`WRONG_EDGE_EVERY`]th limb
/// moved [`WRONG_EDGE_PX`] across (`wrong_edges` false: none moved).
fn limb_lines_with_wrong_edges(
    wrong_edges: bool,
) -> (
    Scenario,
    legcal_synth::SyntheticSet,
    Vec<legcal_dataset::Photo>,
) {
    let mut scenario = Scenario::paper_like();
    scenario.noise = AxisNoise::NONE;
    let set = generate(&scenario, 3).unwrap();
    let mut photos = with_limb_lines(
        &set.photos,
        &synthesis(true),
        &mut ChaCha8Rng::seed_from_u64(5),
    );
    let mut k = 0;
    for limb in photos
        .iter_mut()
        .flat_map(|p| p.bars.iter_mut())
        .filter_map(|b| b.limbs.as_mut())
        .flat_map(|l| l.iter_mut())
    {
        k += 1;
        if wrong_edges && k % WRONG_EDGE_EVERY == 0 {
            let across = Vector2::new(limb.normal.x, limb.normal.y).normalize();
            for end in limb.ends.iter_mut() {
                *end += across * (WRONG_EDGE_PX / FOCAL_PX);
            }
        }
    }
    (scenario, set, photos)
}

#[test]
fn limbs_on_wrong_edges_do_not_shrink_the_image_in_the_two_stage_refinement() {
    let (scenario, set, photos) = limb_lines_with_wrong_edges(true);
    let (camera, covariance) = pinhole_prior();
    let intrinsics = Intrinsics::Prior { camera, covariance };
    let start = perturbed(&scenario.truth, &set.cam_from_base);
    let options = Options::new(scenario.legs.clone(), FOCAL_PX, intrinsics);
    let plain = refine(&photos, &start, &options);
    let weighted = refine_staged(&photos, &start, &options).unwrap();
    let e = errors(&weighted.params, &scenario.truth);
    for i in 0..7 {
        assert!(
            e[i].abs() <= STAGED_TOLERANCE_M,
            "{}: error {:e} m in two stages (variance factor {})",
            PARAM_NAMES[i],
            e[i],
            weighted.variance_factor
        );
    }
    // The image as refined keeps its scale (the synthesis' focal scale is 6e-4).
    assert!(
        (weighted.focal_scale - 6e-4).abs() < FOCAL_SCALE_TOLERANCE,
        "focal scale {} in two stages",
        weighted.focal_scale
    );
    // The defect: plain least squares in the first pass, led by the wrong edges, shrinks the
    // image (measured: focal scale +0.93, L 9 m off), or does not converge.
    if let Ok(plain) = plain {
        assert!(
            plain.variance_factor > VARIANCE_FACTOR_GATE && plain.focal_scale > 0.5,
            "the plain refinement recovered (variance factor {}, focal scale {}): the scenario no longer shows the defect",
            plain.variance_factor,
            plain.focal_scale
        );
    }
}

#[test]
fn the_run_refines_in_two_stages_only_a_refinement_that_ran_away() {
    let (camera, covariance) = pinhole_prior();
    let calibrated = legcal_lens::CalibratedCamera::new(camera, Some(covariance)).unwrap();
    for wrong_edges in [true, false] {
        let (scenario, set, photos) = limb_lines_with_wrong_edges(wrong_edges);
        let refiner =
            Refiner::of_legs(scenario.legs.clone(), &calibrated, IntrinsicsMode::Prior).unwrap();
        let start = perturbed(&scenario.truth, &set.cam_from_base);
        // The prior's start is tried only where the first two-stage attempt fails.
        let (refined, note) =
            refine_from_either(&refiner, &photos, ("the test's start", &start), &start).unwrap();
        if wrong_edges {
            let note = note.expect("a refinement that ran away is noted");
            assert!(
                note.contains("refined again in two stages")
                    && note.ends_with("kept: the two stages from the test's start"),
                "{note}"
            );
            let e = errors(&refined.params, &scenario.truth);
            assert!(
                e.iter().all(|v| v.abs() <= STAGED_TOLERANCE_M),
                "errors {e:?} m; {note}"
            );
        } else {
            // Nothing ran away: the plain refinement's result, untouched.
            assert_eq!(note, None);
            let plain = refiner.refine(&photos, &start).unwrap();
            assert_eq!(refined.params, plain.params);
        }
    }
}
