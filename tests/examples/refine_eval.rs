//! The four steps and the refinement on a measured `axes.json`, against `truth.json`.
//!
//! `cargo run --release -p legcal-tests --example refine_eval -- DATASET AXES.json CAMERA.json`
//!
//! `MODELLED=1`: the widths modelled (an effective radius and an edge bias) instead of free;
//! with `NOBIAS=1` too, the radius alone.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::{legs_csv, AxesFile, CameraFile, I4Config, TruthFile};
use legcal_identify::four_step;
use legcal_model::PARAM_NAMES;
use legcal_refine::{refine, Intrinsics, Options, Start};
use legcal_tests::errors;

fn main() {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let (dataset, axes_path, camera_path) = (&args[0], &args[1], &args[2]);
    let config = I4Config::load(&dataset.join("i4.toml")).unwrap();
    let truth = TruthFile::load(&dataset.join("truth.json")).unwrap();
    let rows = legs_csv::load(&dataset.join("legs.csv")).unwrap();
    let (photos, _) = AxesFile::load(axes_path)
        .unwrap()
        .check(axes_path, Some(&rows))
        .unwrap();
    let camera = CameraFile::load(camera_path).unwrap();
    let (four, _) = four_step(&photos).unwrap();
    let calibrated = camera.intrinsics().unwrap();
    let focal = calibrated.camera.focal_px();
    let modes = [
        ("fixed", Intrinsics::Fixed),
        ("prior", Intrinsics::prior(&calibrated).unwrap()),
        ("free", Intrinsics::Free),
    ];
    let e4 = errors(&four.params, &truth.params);
    for (name, intrinsics) in modes {
        let mut options = Options::new(config.legs.geometry(), focal, intrinsics);
        if std::env::var("MODELLED").is_ok() {
            options.widths = legcal_refine::Widths::Modelled;
            options.estimate_edge_bias = std::env::var("NOBIAS").is_err();
        }
        let t = std::time::Instant::now();
        let refined = refine(
            &photos,
            &Start {
                params: four.params,
                cam_from_base: four.cam_from_base,
            },
            &options,
        )
        .unwrap();
        let er = errors(&refined.params, &truth.params);
        println!(
            "intrinsics {name}: {:.2} s, {:?} after {} iterations, variance factor {:.3}, bias {:.4} px, radius {:.4} mm, focal scale {:.2e}, shift {:.3?} px",
            t.elapsed().as_secs_f64(),
            refined.report.termination,
            refined.report.iterations,
            refined.variance_factor,
            refined.edge_bias_px,
            refined.radius_m * 1e3,
            refined.focal_scale,
            refined.principal_shift_px
        );
        println!("param  4step_err_mm  refined_err_mm  std_mm  err/std  crb_mm  crb_held_mm");
        let std = refined.std.to_array();
        let crb = refined.crb.to_array();
        let held = refined.crb_nuisance_held.to_array();
        for i in 0..7 {
            println!(
                "{:<5} {:>12.4} {:>14.4} {:>8.4} {:>8.2} {:>7.4} {:>9.4}",
                PARAM_NAMES[i],
                e4[i] * 1e3,
                er[i] * 1e3,
                std[i] * 1e3,
                er[i] / std[i],
                crb[i] * 1e3,
                held[i] * 1e3
            );
        }
        let down = refined.limbs.iter().filter(|l| l.weight < 1.0).count();
        println!("limbs {} down-weighted {}", refined.limbs.len(), down);
        for p in refined.photos.iter().take(3) {
            println!(
                "  {} rms {:.3} px worst {:.3} px",
                p.image, p.rms_px, p.worst_px
            );
        }
    }
}
