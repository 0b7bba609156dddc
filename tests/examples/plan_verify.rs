//! Verifies a `legcal plan` over renders of it: the errors of `legcal run` against
//! `truth.json`, beside the plan's predicted std at the edge noise measured on the renders.
//!
//! `plan_verify --plan plan.csv --config i4.toml --camera camera.json DATASET...` (each a
//! `legcal simulate --plan plan.csv` render with the `out/` of `legcal run`); see
//! `benches/plan_verify.sh`.
//!
//! The edge noise: the refinement is run again from the run's own estimate on its
//! `out/axes.json` (intrinsics with the board calibration as prior); its limb residuals
//! (widths projected out) against the covariance an ideal fit of `N` edge points of noise σ
//! gives (`Var d_k = 4σ²/N`, `Cov(d₁, d₂) = −2σ²/N`) estimate σ: `σ̂² = Σ w dᵀΣ₁⁻¹d / dof`,
//! `dof = 2·limbs − unknowns − 2·bars`, pooled over the renders; and the information-
//! equivalent noise, the uniform σ that gives the refinement's information under its own limb
//! covariances, variance factor and weights. The prediction is made at each (not scaled from
//! 0.1 px: the intrinsics' prior does not scale with the edge noise).
//! It is given twice: made at the prior (what `legcal plan` printed before any photo), and at
//! the truth (the same photos of the true mechanism from the true camera placement, what a
//! perfect prior would predict). Beside it, for each render, the refinement's own bound at σ̂
//! on the photos as measured (`legcal_refine::photo_information` at the run's estimate, the
//! render's board calibration as prior), the run's reported std, and the error of the
//! render's board calibration against the true intrinsics in units of its covariance.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::collections::BTreeMap;
use std::path::PathBuf;

use legcal_dataset::plan_config::PlanConfig;
use legcal_dataset::{isometry_of, legs_csv, AxesFile, CameraFile, I4Config, TruthFile};
use legcal_model::PARAM_NAMES;
use legcal_pipeline::look::refine_from_either;
use legcal_pipeline::record::RunParamsFile;
use legcal_pipeline::refinement::{IntrinsicsMode, Refiner};
use legcal_plan::{check, tolerance_range, Setup};
use legcal_refine::{photo_information, Intrinsics, Options, Start};
use legcal_tests::errors;
use nalgebra::{DMatrix, DVector};

const PLAN_SIGMA_PX: f64 = 0.1;
/// Median of χ² with 2 degrees of freedom.
const CHI2_2_MEDIAN: f64 = 1.386_294_361;

fn value_of(args: &[String], name: &str) -> PathBuf {
    let k = args
        .iter()
        .position(|a| a == name)
        .unwrap_or_else(|| panic!("{name} missing"));
    PathBuf::from(&args[k + 1])
}

/// A limb: photo, leg, side, limb 1 or 2.
type LimbKey = (String, usize, i8, usize);
/// A bar: photo, leg, side.
type BarKey = (String, usize, i8);

/// What one render says beside its errors.
struct Measured {
    /// σ̂² (px²) and its degrees of freedom.
    sigma2: f64,
    /// The information-equivalent edge noise (px²): the uniform noise that gives the
    /// refinement's information with the limbs' own covariances and weights.
    equivalent2: f64,
    dof: f64,
    /// The refinement's information at its estimate on the measured photos, for edge points
    /// of [`PLAN_SIGMA_PX`]: the limbs' (summed over the photos) and the priors'; the first
    /// 13 rows are the parameters and `cam_from_base`.
    limbs: DMatrix<f64>,
    prior: DMatrix<f64>,
    /// Mahalanobis² of the board calibration's error against the true intrinsics, and the
    /// number of intrinsics.
    camera_d2: Option<(f64, usize)>,
}

/// The std of the seven parameters for the information `prior + limbs·(0.1 px / σ)²`, over
/// the rows `keep` (every row when `None`).
fn bound(prior: &DMatrix<f64>, limbs: &DMatrix<f64>, sigma: f64, keep: Option<usize>) -> [f64; 7] {
    let info = prior + limbs * (PLAN_SIGMA_PX / sigma).powi(2);
    let n = keep.unwrap_or(info.nrows());
    let info = info.view((0, 0), (n, n)).into_owned();
    let d = DVector::from_iterator(n, info.diagonal().iter().map(|v| 1.0 / v.sqrt()));
    let scaled = DMatrix::from_fn(n, n, |a, b| info[(a, b)] * d[a] * d[b]);
    let inverse = scaled.cholesky().unwrap().inverse();
    std::array::from_fn(|i| inverse[(i, i)].sqrt() * d[i])
}

/// The board calibration's error against `truth.json`'s camera, in units of its covariance.
fn camera_error(
    calibrated: &legcal_lens::CalibratedCamera,
    truth: &TruthFile,
) -> Option<(f64, usize)> {
    let t = truth.camera.as_ref()?;
    let mut true_params: Vec<f64> = ["fx", "fy", "cx", "cy"]
        .iter()
        .map(|k| t[*k].as_f64())
        .collect::<Option<_>>()?;
    true_params.extend(
        t["dist"]
            .as_array()?
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN)),
    );
    let found = calibrated.camera.params();
    let n = found.len();
    true_params.resize(n, 0.0);
    let e = DVector::from_iterator(n, (0..n).map(|i| found[i] - true_params[i]));
    let c = calibrated.covariance.as_ref()?.clone().cholesky()?;
    Some((e.dot(&c.solve(&e)), n))
}

/// σ̂², its degrees of freedom and the bound's information from one render's refinement,
/// refitted from its estimate.
fn measure(dir: &std::path::Path, file: &RunParamsFile, truth: &TruthFile) -> Option<Measured> {
    let rows = legs_csv::load(&dir.join("legs.csv")).ok()?;
    let axes_path = dir.join("out/axes.json");
    let axes = AxesFile::load(&axes_path).ok()?;
    let (photos, _) = axes.check(&axes_path, Some(&rows)).ok()?;
    let calibrated = CameraFile::load(&dir.join("out/camera.json"))
        .ok()?
        .intrinsics()
        .ok()?;
    let config = I4Config::load(&dir.join("i4.toml")).ok()?;
    let options = Options::new(
        config.legs.geometry(),
        calibrated.camera.focal_px(),
        Intrinsics::prior(&calibrated).ok()?,
    );
    let start = Start {
        params: file.params,
        cam_from_base: isometry_of(&file.cam_from_base)?,
    };
    // As `legcal run` does: in two stages where the plain refinement runs away (limbs on wrong
    // edges in axes.json lead its first pass even from the run's estimate).
    let refiner =
        Refiner::of_legs(config.legs.geometry(), &calibrated, IntrinsicsMode::Prior).ok()?;
    let (result, _) =
        refine_from_either(&refiner, &photos, ("the run's estimate", &start), &start).ok()?;
    let at = Start {
        params: result.params,
        cam_from_base: result.cam_from_base,
    };
    let mut crb_options = options.clone();
    crb_options.crb_sigma_px = PLAN_SIGMA_PX;
    let information = photo_information(&photos, &at, &crb_options).ok()?;
    let mut limbs = DMatrix::zeros(information.prior.nrows(), information.prior.ncols());
    for m in &information.photos {
        limbs += m;
    }
    // Per limb: its edge points, their scatter about it (px), and the edge noise (px²) that
    // would give its measured covariance in the ideal model (`Var d_k = 4σ²/N`, the mean of
    // its two ends).
    let f = calibrated.camera.focal_px();
    let mut points: BTreeMap<LimbKey, (f64, f64, f64)> = BTreeMap::new();
    for photo in &photos {
        for bar in &photo.bars {
            for (k, limb) in bar.limbs.iter().flatten().enumerate() {
                let key = (
                    photo.image.clone(),
                    bar.bar.leg,
                    bar.bar.side.signum(),
                    k + 1,
                );
                let n = limb.n_points.max(2) as f64;
                let scale2 = limb.normal.x.powi(2) + limb.normal.y.powi(2);
                let var = limb.ends.map(|e| {
                    let e = nalgebra::Vector3::new(e.x, e.y, 1.0);
                    f * f * (e.transpose() * limb.cov * e)[(0, 0)] / scale2
                });
                points.insert(key, (n, limb.rms_px, (var[0] + var[1]) / 2.0 * n / 4.0));
            }
        }
    }
    // Per limb `q = N (d₁² + d₂² + d₁d₂)/3` (px²): its χ² at edge points of 1 px.
    let q_of = |limb: &legcal_refine::LimbResidual| -> Option<f64> {
        let key = (
            limb.image.clone(),
            limb.bar.leg,
            limb.bar.side.signum(),
            limb.limb,
        );
        let (n, _, _) = points.get(&key).copied()?;
        let [d1, d2] = limb.ends_px;
        Some(n * (d1 * d1 + d2 * d2 + d1 * d2) / 3.0)
    };
    let (mut chi2, mut huber, mut slope, mut kept) = (0.0, 0.0, 0.0, 0usize);
    let mut bars = std::collections::BTreeSet::new();
    for limb in &result.limbs {
        let q = q_of(limb)?;
        let w = limb.weight;
        // ψ = w·r of the vector Huber function: its derivative is 1 inside the threshold;
        // beyond it, w across the residual and 0 along it.
        slope += if w >= 1.0 { 1.0 } else { w / 2.0 };
        huber += w * w * q;
        if w > 0.0 {
            chi2 += w * q;
            kept += 1;
            bars.insert((limb.image.clone(), limb.bar.leg, limb.bar.side.signum()));
        }
    }
    let unknowns = result.unknowns.len() as f64;
    let dof = 2.0 * kept as f64 - unknowns - 2.0 * bars.len() as f64;
    let all_dof = 2.0 * result.limbs.len() as f64 - unknowns - 2.0 * bars.len() as f64;
    slope /= result.limbs.len() as f64;
    // The Huber estimator's effective noise: E[ψ²]/E[ψ']² (Huber 1981, §6.2).
    let huber = huber / all_dof / (slope * slope);
    // The two modes the widths leave of a bar's four end distances: its centre line's shift
    // (the limbs' difference, mean of the two ends) and rotation (half their difference); for
    // independent edge points of noise σ, `N s²/2` and `N r²/6` both have mean σ².
    // Each bar's limbs: end distances (px), edge points, weight.
    let mut by_bar: BTreeMap<BarKey, Vec<([f64; 2], f64, f64)>> = BTreeMap::new();
    for limb in &result.limbs {
        let key = (limb.image.clone(), limb.bar.leg, limb.bar.side.signum());
        let (n, _, _) = points
            .get(&(key.0.clone(), key.1, key.2, limb.limb))
            .copied()?;
        by_bar
            .entry(key)
            .or_default()
            .push((limb.ends_px, n, limb.weight));
    }
    let (mut shift, mut rotation, mut clean) = (0.0, 0.0, 0usize);
    let mut per_bar = Vec::new();
    for limbs in by_bar.values().filter(|l| l.len() == 2) {
        let ((a, na, wa), (b, nb, wb)) = (limbs[0], limbs[1]);
        let n = 2.0 / (1.0 / na + 1.0 / nb);
        let (d1, d2) = (a[0] - b[0], a[1] - b[1]);
        let (s2, r2) = (
            n * ((d1 + d2) / 2.0).powi(2) / 2.0,
            n * ((d1 - d2) / 2.0).powi(2) / 6.0,
        );
        per_bar.push(s2 + r2);
        if wa >= 1.0 && wb >= 1.0 {
            shift += s2;
            rotation += r2;
            clean += 1;
        }
    }
    per_bar.sort_by(f64::total_cmp);
    let median = per_bar[per_bar.len() / 2] / CHI2_2_MEDIAN;
    let scatter = points.values().map(|(_, r, _)| r * r).sum::<f64>() / points.len() as f64;
    // The uniform noise that gives the refinement's information with the limbs' own
    // covariances (scaled by its variance factor) and weights: Σ N / Σ w N/σ_i².
    let (mut all_points, mut weighted) = (0.0, 0.0);
    for limb in &result.limbs {
        let key = (
            limb.image.clone(),
            limb.bar.leg,
            limb.bar.side.signum(),
            limb.limb,
        );
        let (n, _, var) = points.get(&key).copied()?;
        all_points += n;
        weighted += limb.weight * n / var;
    }
    let equivalent = result.variance_factor * all_points / weighted;
    println!(
        "{}: edge noise (px) χ² {:.4}, Huber-effective {:.4}, median {:.4}, information-equivalent {:.4} (variance factor {:.2}); clean bars' centre line shift {:.4}, rotation {:.4} ({clean} bars); edge points' scatter about their limb lines {:.4}",
        dir.display(),
        (chi2 / dof).sqrt(),
        huber.sqrt(),
        median.sqrt(),
        equivalent.sqrt(),
        result.variance_factor,
        (shift / clean as f64).sqrt(),
        (rotation / clean as f64).sqrt(),
        scatter.sqrt()
    );
    Some(Measured {
        sigma2: chi2 / dof,
        equivalent2: equivalent,
        dof,
        limbs,
        prior: information.prior,
        camera_d2: camera_error(&calibrated, truth),
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let plan_path = value_of(&args, "--plan");
    let config_path = value_of(&args, "--config");
    let camera_path = value_of(&args, "--camera");
    let flags = ["--plan", "--config", "--camera"];
    let dirs: Vec<PathBuf> = args
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(k, a)| !flags.contains(&a.as_str()) && !flags.contains(&args[k - 1].as_str()))
        .map(|(_, a)| PathBuf::from(a))
        .collect();

    let config = I4Config::load(&config_path).unwrap();
    let rows = legs_csv::load(&plan_path).unwrap();
    let camera = CameraFile::load(&camera_path)
        .unwrap()
        .intrinsics()
        .unwrap();
    let setup = Setup {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base: config.camera_prior.unwrap().cam_from_base().unwrap(),
        camera,
        ranges: PlanConfig::load(&config_path).unwrap(),
        edge_noise_px: PLAN_SIGMA_PX,
    };

    let (mut errs, mut stds, mut measured, mut failed) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut truth_setup = None;
    for dir in &dirs {
        let truth = TruthFile::load(&dir.join("truth.json")).unwrap();
        let Ok(text) = std::fs::read_to_string(dir.join("out/i4-params.json")) else {
            failed.push(dir.display().to_string());
            continue;
        };
        let file: RunParamsFile = serde_json::from_str(&text).unwrap();
        // A run that failed a quality gate says its estimate is not to be used: counted as a
        // failure, not as an error.
        let gates: serde_json::Value = serde_json::from_str(&text).unwrap();
        if let Some(gates) = gates["residuals"]["failed_gates"]
            .as_array()
            .filter(|g| !g.is_empty())
        {
            failed.push(format!("{} (failed gate: {gates:?})", dir.display()));
            continue;
        }
        let e = errors(&file.params, &truth.params);
        let std = file.std.unwrap().to_array();
        let Some(m) = measure(dir, &file, &truth) else {
            failed.push(format!("{} (refit)", dir.display()));
            continue;
        };
        println!(
            "{}: errors µm {:?}, edge noise {:.4} px ({:.0} dof), board calibration error² {}",
            dir.display(),
            e.map(|v| (v * 1e7).round() / 10.0),
            m.sigma2.sqrt(),
            m.dof,
            m.camera_d2.map_or("?".to_string(), |(d2, n)| format!(
                "{d2:.1} ({n} intrinsics)"
            ))
        );
        errs.push(e);
        stds.push(std);
        measured.push(m);
        if truth_setup.is_none() {
            let mut at_truth = setup.clone();
            at_truth.params = truth.params;
            at_truth.cam_from_base = isometry_of(&truth.cam_from_base).unwrap();
            truth_setup = Some(at_truth);
        }
    }
    let n = errs.len();
    println!(
        "\n{n} renders of {} ({} failed: {failed:?})",
        plan_path.display(),
        failed.len()
    );
    if n == 0 {
        return;
    }
    let predict = |setup: &Setup, noise: f64| {
        let mut s = setup.clone();
        s.edge_noise_px = noise;
        check(&s, &rows, &[1.0; 7]).unwrap().prediction.diagnostics
    };
    let mean = |f: &dyn Fn(usize) -> [f64; 7]| -> [f64; 7] {
        std::array::from_fn(|i| (0..n).map(|r| f(r)[i]).sum::<f64>() / n as f64)
    };
    let reported = mean(&|r| stds[r]);
    let rms: [f64; 7] =
        std::array::from_fn(|i| (errs.iter().map(|e| e[i] * e[i]).sum::<f64>() / n as f64).sqrt());
    let camera: Vec<(f64, usize)> = measured.iter().filter_map(|m| m.camera_d2).collect();
    println!(
        "board calibration error² per intrinsic (1 when its covariance is right): {:.2} over {} renders",
        camera.iter().map(|(d2, _)| d2).sum::<f64>()
            / camera.iter().map(|(_, k)| *k as f64).sum::<f64>(),
        camera.len()
    );
    let pooled = |f: &dyn Fn(&Measured) -> f64| {
        let v: Vec<f64> = measured.iter().map(f).collect();
        (
            (v.iter().sum::<f64>() / n as f64).sqrt(),
            v.iter().cloned().fold(f64::MAX, f64::min).sqrt(),
            v.iter().cloned().fold(0.0, f64::max).sqrt(),
        )
    };
    // The median render's χ² noise: the pooled mean of σ̂² is raised by the few renders with
    // limbs near the rejection threshold.
    let median_chi2 = {
        let mut v: Vec<f64> = measured.iter().map(|m| m.sigma2).collect();
        v.sort_by(f64::total_cmp);
        let (_, low, high) = pooled(&|m| m.sigma2);
        (v[v.len() / 2].sqrt(), low, high)
    };
    let mut worst_lines = Vec::new();
    for (name, (sigma, low, high)) in [
        ("information-equivalent", pooled(&|m| m.equivalent2)),
        (
            "χ² of the limbs against the ideal covariance",
            pooled(&|m| m.sigma2),
        ),
        ("the median render's χ²", median_chi2),
    ] {
        let at_prior = predict(&setup, sigma);
        let at_truth = predict(truth_setup.as_ref().unwrap(), sigma);
        let scaled = predict(&setup, PLAN_SIGMA_PX)
            .std
            .map(|v| v * sigma / PLAN_SIGMA_PX);
        let run_bound = mean(&|r| bound(&measured[r].prior, &measured[r].limbs, sigma, None));
        let run_held = mean(&|r| bound(&measured[r].prior, &measured[r].limbs, sigma, Some(13)));
        println!(
            "\nedge noise ({name}): {sigma:.4} px (per render {low:.4}–{high:.4}); std in mm at that noise, the ratios RMS error / std"
        );
        println!(
            "| param | predicted (plan, prior) | predicted at truth | run's bound | mean reported std | RMS error | RMS / predicted | RMS / predicted at truth | RMS / run's bound | predicted at truth, intrinsics held | run's bound, intrinsics held | 0.1 px prediction scaled |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
        for i in 0..7 {
            println!(
                "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} | {:.4} |",
                PARAM_NAMES[i],
                at_prior.std[i] * 1e3,
                at_truth.std[i] * 1e3,
                run_bound[i] * 1e3,
                reported[i] * 1e3,
                rms[i] * 1e3,
                rms[i] / at_prior.std[i],
                rms[i] / at_truth.std[i],
                rms[i] / run_bound[i],
                at_truth.std_intrinsics_held[i] * 1e3,
                run_held[i] * 1e3,
                scaled[i] * 1e3,
            );
        }
        worst_lines.push((name, at_prior.std, at_truth.std));
        if setup.ranges.has_tolerance() {
            let mut s = setup.clone();
            s.edge_noise_px = sigma;
            let range = tolerance_range(&s, &rows).unwrap();
            println!(
                "over [plan] prior_tolerance ({} mechanisms): | param | min | max | RMS / min | RMS / max |",
                range.evaluated
            );
            for i in 0..7 {
                println!(
                    "| {} | {:.4} | {:.4} | {:.2} | {:.2} |",
                    PARAM_NAMES[i],
                    range.min[i] * 1e3,
                    range.max[i] * 1e3,
                    rms[i] / range.min[i],
                    rms[i] / range.max[i]
                );
            }
        }
    }
    let z: [f64; 7] = std::array::from_fn(|i| {
        (errs
            .iter()
            .zip(&stds)
            .map(|(e, s)| (e[i] / s[i]).powi(2))
            .sum::<f64>()
            / n as f64)
            .sqrt()
    });
    println!(
        "RMS(error / reported std): {:?}",
        z.map(|v| (v * 100.0).round() / 100.0)
    );
    // The mean error against its own standard error: a bias common to the renders (the same
    // mechanism, camera and plan) would show here.
    let bias: [f64; 7] = std::array::from_fn(|i| errs.iter().map(|e| e[i]).sum::<f64>() / n as f64);
    let t: [f64; 7] = std::array::from_fn(|i| {
        let var = errs.iter().map(|e| (e[i] - bias[i]).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        bias[i] / (var / n as f64).sqrt()
    });
    let scatter: [f64; 7] = std::array::from_fn(|i| {
        (errs.iter().map(|e| (e[i] - bias[i]).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt()
    });
    println!(
        "mean error µm {:?}, in units of its standard error {:?}; std of the errors about their mean µm {:?}",
        bias.map(|v| (v * 1e7).round() / 10.0),
        t.map(|v| (v * 10.0).round() / 10.0),
        scatter.map(|v| (v * 1e7).round() / 10.0)
    );
    let worst = |v: &[f64; 7]| v.iter().cloned().fold(0.0, f64::max);
    for (name, at_prior, at_truth) in worst_lines {
        println!(
            "worst: RMS error {:.4} mm, predicted at the {name} noise {:.4} mm (plan) / {:.4} mm (at truth)",
            worst(&rms) * 1e3,
            worst(&at_prior) * 1e3,
            worst(&at_truth) * 1e3,
        );
    }
}
