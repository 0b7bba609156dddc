//! Study: the refinement of one `legcal run` output from several starts (the four steps, the
//! prior, the truth), with the intrinsics' prior, held, and in two stages
//! (`legcal_refine::refine_staged`), to see where it runs away.
//!
//! `SCALE=F refine_starts DATASET` (a dataset with `truth.json` and the `out/` of `legcal
//! run`): `out/axes.json`'s covariances are scaled by the run's variance factor (widths
//! modelled); `SCALE` divides them by `F` again, to refine what the run refined.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use legcal_dataset::{isometry_of, legs_csv, AxesFile, CameraFile, I4Config, TruthFile};
use legcal_refine::{refine, refine_staged, Intrinsics, Options, Start};
use legcal_tests::errors;
fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    let rows = legs_csv::load(&dir.join("legs.csv")).unwrap();
    let axes_path = dir.join("out/axes.json");
    let axes = AxesFile::load(&axes_path).unwrap();
    let (mut photos, _) = axes.check(&axes_path, Some(&rows)).unwrap();
    // axes.json's covariances are scaled by the run's variance factor (widths modelled):
    // SCALE undoes it, to see the refinement as the run saw it.
    let scale: f64 = std::env::var("SCALE").map_or(1.0, |s| s.parse().unwrap());
    legcal_pipeline::look::scale_covariances(&mut photos, 1.0 / scale);
    let calibrated = CameraFile::load(&dir.join("out/camera.json"))
        .unwrap()
        .intrinsics()
        .unwrap();
    let config = I4Config::load(&dir.join("i4.toml")).unwrap();
    let truth = TruthFile::load(&dir.join("truth.json")).unwrap();
    let text = std::fs::read_to_string(dir.join("out/i4-params.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let four: legcal_model::Params =
        serde_json::from_value(v["residuals"]["four_step"]["params"].clone()).unwrap();
    let prior_pose = config
        .camera_prior
        .as_ref()
        .unwrap()
        .cam_from_base()
        .unwrap();
    let truth_pose = isometry_of(&truth.cam_from_base).unwrap();
    let starts = [
        ("four steps, prior pose", four, prior_pose),
        ("prior", config.prior, prior_pose),
        ("truth", truth.params, truth_pose),
        ("truth params, prior pose", truth.params, prior_pose),
    ];
    for (mode_name, intrinsics) in [
        ("prior", Intrinsics::prior(&calibrated).unwrap()),
        ("fixed", Intrinsics::Fixed),
        ("staged", Intrinsics::prior(&calibrated).unwrap()),
    ] {
        for (name, params, pose) in &starts {
            let mut options = Options::new(
                config.legs.geometry(),
                calibrated.camera.focal_px(),
                intrinsics.clone(),
            );
            options.robust_start = mode_name == "robust";
            let t = std::time::Instant::now();
            let start = Start {
                params: *params,
                cam_from_base: *pose,
            };
            let result = if mode_name == "staged" {
                refine_staged(&photos, &start, &options)
            } else {
                refine(&photos, &start, &options)
            };
            match result {
                Ok(r) => println!(
                    "{mode_name:>6} {name:>26}: vf {:8.2} cost {:.3e} -> {:.3e} focal {:+.2e} errors µm {:?} iters {:?} ({:.1} s)",
                    r.variance_factor,
                    r.report.initial_cost,
                    r.report.final_cost,
                    r.focal_scale,
                    errors(&r.params, &truth.params).map(|e| (e * 1e7).round() / 10.0),
                    r.report.iterations,
                    t.elapsed().as_secs_f64()
                ),
                Err(e) => println!("{mode_name:>6} {name:>26}: {e}"),
            }
        }
    }
}
