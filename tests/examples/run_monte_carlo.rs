//! Aggregates `legcal run` results over rendered datasets: the four-step and refined errors
//! against `truth.json`, and the refined error against the reported standard deviation.
//!
//! `run_monte_carlo [--refit] DATASET...` (each with `truth.json` and the `out/` of `legcal
//! run`); see `benches/run_monte_carlo.sh`. By default the figures are those of
//! `out/i4-params.json`. With `--refit`, the four steps and the refinement are run again here
//! from `out/axes.json` and `out/camera.json` (intrinsics with the board calibration as prior,
//! no second look at the photos), so that a change to the refinement is measured without
//! measuring the photos again.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::{legs_csv, AxesFile, CameraFile, I4Config, TruthFile};
use legcal_identify::four_step;
use legcal_model::{Params, PARAM_NAMES};
use legcal_pipeline::record::RunParamsFile;
use legcal_refine::{refine, Intrinsics, Options, Start};
use legcal_tests::{errors, ErrorStats};

fn main() {
    let mut four = Vec::new();
    let mut refined = Vec::new();
    let mut normalized = Vec::new();
    let mut crb = Vec::new();
    let mut failed = Vec::new();
    let refit = std::env::args().any(|a| a == "--refit");
    for dir in std::env::args()
        .skip(1)
        .filter(|a| a != "--refit")
        .map(PathBuf::from)
    {
        let truth = TruthFile::load(&dir.join("truth.json")).unwrap();
        if !refit {
            let Ok(text) = std::fs::read_to_string(dir.join("out/i4-params.json")) else {
                failed.push(dir.display().to_string());
                continue;
            };
            let file: RunParamsFile = serde_json::from_str(&text).unwrap();
            let four_step: Params = file.residuals.four_step.params;
            let refinement = file.residuals.refinement.unwrap();
            let std = file.std.unwrap().to_array();
            let e = errors(&file.params, &truth.params);
            four.push(errors(&four_step, &truth.params));
            refined.push(e);
            normalized.push(std::array::from_fn::<f64, 7, _>(|i| e[i] / std[i]));
            crb.push(std::array::from_fn::<f64, 7, _>(|i| {
                refinement.unknowns[i].crb
            }));
            println!(
                "{}: refined errors µm {:?}, variance factor {:.2}",
                dir.display(),
                e.map(|v| (v * 1e7).round() / 10.0),
                refinement.variance_factor
            );
            continue;
        }
        let rows = legs_csv::load(&dir.join("legs.csv")).unwrap();
        let axes_path = dir.join("out/axes.json");
        let Ok(axes) = AxesFile::load(&axes_path) else {
            failed.push(dir.display().to_string());
            continue;
        };
        let (photos, _) = axes.check(&axes_path, Some(&rows)).unwrap();
        let camera = CameraFile::load(&dir.join("out/camera.json")).unwrap();
        let config = I4Config::load(&dir.join("i4.toml")).unwrap();
        let Ok((four_step, _)) = four_step(&photos) else {
            failed.push(dir.display().to_string());
            continue;
        };
        let calibrated = camera.intrinsics().unwrap();
        let focal = calibrated.camera.focal_px();
        let intrinsics = Intrinsics::prior(&calibrated).unwrap();

        let options = Options::new(config.legs.geometry(), focal, intrinsics);
        let start = Start {
            params: four_step.params,
            cam_from_base: four_step.cam_from_base,
        };
        let Ok(result) = refine(&photos, &start, &options) else {
            failed.push(dir.display().to_string());
            continue;
        };
        let std = result.std.to_array();
        let e = errors(&result.params, &truth.params);
        four.push(errors(&four_step.params, &truth.params));
        refined.push(e);
        normalized.push(std::array::from_fn::<f64, 7, _>(|i| e[i] / std[i]));
        crb.push(result.crb.to_array());
        println!(
            "{}: refined errors µm {:?}, variance factor {:.2}",
            dir.display(),
            e.map(|v| (v * 1e7).round() / 10.0),
            result.variance_factor
        );
    }
    let n = refined.len();
    println!("\n{n} datasets ({} failed: {:?})", failed.len(), failed);
    let four_stats = ErrorStats::of(&four);
    let refined_stats = ErrorStats::of(&refined);
    let mean_crb: [f64; 7] =
        std::array::from_fn(|i| crb.iter().map(|c| c[i]).sum::<f64>() / n as f64);
    println!("four steps:\n{}", four_stats.table_mm(None));
    println!(
        "refined:\n{}",
        refined_stats.table_mm(Some(("mean CRB mm", &mean_crb)))
    );
    println!("param  refined RMS / four-step RMS   RMS(error/std)");
    for i in 0..7 {
        let z = (normalized.iter().map(|v| v[i] * v[i]).sum::<f64>() / n as f64).sqrt();
        println!(
            "{:<5} {:>14.4} {:>22.2}",
            PARAM_NAMES[i],
            refined_stats.rms[i] / four_stats.rms[i],
            z
        );
    }
}
