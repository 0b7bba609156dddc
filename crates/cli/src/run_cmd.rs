//! `legcal run`: photos in, I4 parameters out. Camera intrinsics from the board photos, bar
//! axes and limb lines from the leg photos, the paper's four steps, the maximum-likelihood
//! refinement, the validation checks, and `report.html`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use legcal_camera::{board_pose, detect_one, BoardSpec, DetectionOutcome};
use legcal_dataset::output::{check_writable, write_file, Overwrite};
use legcal_dataset::{
    isometry_of, legs_csv, matrix_of, straightness_csv, AxesFile, CameraFile, I4Config, ParamsFile,
    Photo, ToolStamp, TruthFile,
};
use legcal_identify::{four_step_planned, lock_groups, plan, Reading};
use legcal_model::{Params, PARAM_NAMES};
use legcal_refine::{refine, Intrinsics, Options as RefineOptions, Refined, Start};
use legcal_report::html::{self, ModeRow, ParamRow, PhotoRow, ReportInput};
use legcal_report::validate::{
    displacement_gaps, lateral_gaps, straightness, DisplacementTable, LateralTable,
    PlateBoardSighting,
};
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;
use serde_json::json;

use crate::legs_cmd::{measure_dataset, overlay_name, prior_of, scale_covariances, second_look};
use crate::{camera_cmd, Outcome};

/// The dataset `legcal run` uses when none is named.
pub const SAMPLE_DATASET: &str = "calib-data/sample";
/// A posteriori variance factor of the limb residuals above which the result is flagged: the
/// limbs scatter `√25 = 5×` more than their covariance says (a model or association problem).
pub const VARIANCE_FACTOR_GATE: f64 = 25.0;
/// Largest share of limb lines the robust weights may set aside before the result is flagged.
pub const DOWNWEIGHTED_GATE: f64 = 0.10;
/// Largest share of leg photos excluded (no bar found) before the result is flagged.
pub const EXCLUDED_GATE: f64 = 0.25;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntrinsicsMode {
    /// Hold the board calibration's intrinsics; their uncertainty is left out of the std.
    Fixed,
    /// Estimate focal scale and principal point with the board calibration as a prior.
    Prior,
    /// Estimate focal scale and principal point from the leg photos alone.
    Free,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The dataset folder (i4.toml, camera/, legs/, legs.csv); calib-data/sample when omitted.
    dataset: Option<PathBuf>,
    /// Output folder (camera.json, axes.json, i4-params.json, report.html, overlays/);
    /// out/<dataset name> when omitted.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Reuse an earlier camera calibration (camera.json) instead of calibrating from camera/.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// How the refinement treats the intrinsics.
    #[arg(long, value_enum, default_value_t = IntrinsicsMode::Prior)]
    intrinsics: IntrinsicsMode,
    /// Compare with a ground truth (truth.json of a synthetic dataset); used by default for the
    /// sample. The calibration never reads it.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Do not write the overlays (each photo with predicted and fitted limbs).
    #[arg(long)]
    no_overlays: bool,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
    /// Print i4-params.json on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// The output files of a run.
struct Outputs {
    dir: PathBuf,
    camera: PathBuf,
    camera_yaml: PathBuf,
    axes: PathBuf,
    params: PathBuf,
    report: PathBuf,
    overlays: PathBuf,
}

impl Outputs {
    fn in_dir(dir: &Path) -> Outputs {
        Outputs {
            dir: dir.to_path_buf(),
            camera: dir.join("camera.json"),
            camera_yaml: dir.join("camera.yml"),
            axes: dir.join("axes.json"),
            params: dir.join("i4-params.json"),
            report: dir.join("report.html"),
            overlays: dir.join("overlays"),
        }
    }
}

/// A stage's name and wall time (s).
struct Stages(Vec<(String, f64)>);

impl Stages {
    fn time<T>(&mut self, name: &str, work: impl FnOnce() -> Result<T>) -> Result<T> {
        let start = Instant::now();
        let value = work()?;
        let seconds = start.elapsed().as_secs_f64();
        eprintln!("{name}: {seconds:.1} s");
        self.0.push((name.to_string(), seconds));
        Ok(value)
    }
}

pub fn run(args: &Args) -> Result<Outcome> {
    let total = Instant::now();
    let (dataset, truth_path) = match &args.dataset {
        Some(d) => (d.clone(), args.truth.clone()),
        None => {
            let sample = PathBuf::from(SAMPLE_DATASET);
            if !sample.join("i4.toml").is_file() {
                bail!("no DATASET given and {SAMPLE_DATASET}/i4.toml is not here: run from the repository root, or name a dataset folder (legcal run DATASET --out DIR)");
            }
            let truth = args
                .truth
                .clone()
                .or_else(|| Some(sample.join("truth.json")).filter(|t| t.is_file()));
            (sample, truth)
        }
    };
    let out_dir = args.out.clone().unwrap_or_else(|| {
        let name = dataset
            .file_name()
            .map_or("dataset".into(), |n| n.to_string_lossy().to_string());
        PathBuf::from("out").join(name)
    });
    let outputs = Outputs::in_dir(&out_dir);
    let overwrite = if args.force {
        Overwrite::Allow
    } else {
        Overwrite::Refuse
    };
    // Check everything that can be checked before the long work.
    for path in [&outputs.axes, &outputs.params, &outputs.report] {
        check_writable(path, overwrite)?;
    }
    if args.camera.is_none() {
        check_writable(&outputs.camera, overwrite)?;
        check_writable(&outputs.camera_yaml, overwrite)?;
    }
    if !args.no_overlays && outputs.overlays.exists() && !args.force {
        bail!(
            "{} exists; pass --force to overwrite its overlays, --no-overlays, or choose another --out",
            outputs.overlays.display()
        );
    }
    let config_path = dataset.join("i4.toml");
    let config = I4Config::load(&config_path)?;
    let rows = legs_csv::load(&dataset.join("legs.csv"))?;
    // The pose sets can be checked from legs.csv alone, before any photo is measured.
    let readings: Vec<Reading> = rows
        .iter()
        .map(|r| Reading {
            image: &r.image,
            q: &r.q,
            set: r.set,
        })
        .collect();
    lock_groups(&readings).with_context(|| {
        format!(
            "{}: the pose sets cannot be identified",
            dataset.join("legs.csv").display()
        )
    })?;
    let straightness_path = dataset.join("straightness.csv");
    let straightness_rows = if straightness_path.is_file() {
        Some(straightness_csv::load(&straightness_path)?)
    } else {
        None
    };
    let truth = truth_path
        .as_deref()
        .map(|path| -> Result<(Params, Option<Isometry3<f64>>)> {
            let t = TruthFile::load(path)?;
            Ok((t.params, isometry_of(&t.cam_from_base)))
        })
        .transpose()?;
    let board = match (&args.camera, &config.calibration_board) {
        (Some(_), _) => None,
        (None, Some(b)) => Some(camera_cmd::board_spec(b)),
        (None, None) => bail!(
            "{}: no [calibration_board]: add it (inner_corners, square) to calibrate from {}/camera, or pass --camera camera.json",
            config_path.display(),
            dataset.display()
        ),
    };
    std::fs::create_dir_all(&outputs.dir)
        .with_context(|| format!("cannot create {}", outputs.dir.display()))?;
    let mut stages = Stages(Vec::new());
    let mut warnings: Vec<String> = Vec::new();

    // 1. Camera.
    let camera_file = stages.time("camera", || match (&args.camera, &board) {
        (Some(path), _) => Ok(CameraFile::load(path)?),
        (None, Some(board)) => {
            let folder = dataset.join("camera");
            let (file, result) = camera_cmd::calibrate(&folder, board, false)?;
            write_file(&outputs.camera, &file.to_json(), overwrite)?;
            legcal_camera::yaml::write_opencv_yaml(&outputs.camera_yaml, &result.calibration)?;
            Ok(file)
        }
        (None, None) => unreachable!("checked above"),
    })?;
    for skipped in &camera_file.skipped {
        warnings.push(format!("{}: {}", skipped.image, skipped.reason));
    }
    let camera = camera_file
        .camera()
        .context("the camera calibration is not a usable camera")?;

    // 2. Legs.
    let overlays = (!args.no_overlays).then_some((outputs.overlays.as_path(), "jpg"));
    let prior = prior_of(&dataset, &config)?;
    let mut measured = stages.time("legs", || {
        measure_dataset(&dataset, &prior, &rows, &camera, overlays)
    })?;
    let photos = measured.photos.clone();
    check_every_leg_seen(&photos, &dataset)?;

    // 3. The four steps.
    let (four, first_plan_warnings) = stages.time("four steps", || {
        let (plan, plan_warnings) = plan(&photos).context("cannot identify from the leg photos")?;
        let four = four_step_planned(&photos, &plan)
            .context("the paper's four steps failed on the leg photos")?;
        Ok((four, plan_warnings))
    })?;

    // 4. Refinement: the chosen treatment of the intrinsics, and the other two for the report.
    let focal_px = (camera.fx * camera.fy).sqrt();
    let prior_intrinsics = Intrinsics::prior_from(&camera_file)
        .context("the camera calibration cannot serve as the refinement's prior")?;

    let intrinsics_of = |mode: IntrinsicsMode| match mode {
        IntrinsicsMode::Fixed => Intrinsics::Fixed,
        IntrinsicsMode::Prior => prior_intrinsics.clone(),
        IntrinsicsMode::Free => Intrinsics::Free,
    };
    let start = Start {
        params: four.params,
        cam_from_base: four.cam_from_base,
    };
    let refine_with = |photos: &[Photo], start: &Start, mode: IntrinsicsMode| {
        let options = RefineOptions::new(config.legs.geometry(), focal_px, intrinsics_of(mode));
        refine(photos, start, &options)
    };
    // Where the refinement fails, the axes are written all the same, for `legcal identify`.
    let failed_refinement = |e: legcal_refine::RefineError| -> anyhow::Error {
        let file = AxesFile::from_photos(&photos, Some(ToolStamp::of_this_process()));
        let written = write_file(&outputs.axes, &file.to_json(), overwrite).is_ok();
        let hint = if written {
            format!(
                "; the bar axes are in {}: `legcal identify --axes {} --config {} --out {}` gives the paper's four steps alone",
                outputs.axes.display(),
                outputs.axes.display(),
                config_path.display(),
                outputs.dir.display()
            )
        } else {
            String::new()
        };
        anyhow::anyhow!("the refinement failed: {e}{hint}")
    };
    let first = stages.time("refinement", || {
        refine_with(&photos, &start, args.intrinsics).map_err(failed_refinement)
    })?;

    // 4b. A second look at the photos where bars were missed or limbs left out.
    let look = stages.time("second look", || {
        Ok(second_look(
            &dataset,
            &config,
            &rows,
            &camera,
            overlays,
            &mut measured,
            &first,
        ))
    })?;
    let photos = measured.photos.clone();
    // What the limb stage finally gave: axes.json, and its warnings.
    let axes_file = AxesFile::from_photos(&photos, Some(ToolStamp::of_this_process()));
    let (photos, axes_warnings) = axes_file.check(&outputs.axes, Some(&rows))?;
    // The bars missing from each photo, as the second look left them.
    let plan_warnings = plan(&photos).map_or(first_plan_warnings, |(_, w)| w);
    warnings.extend(plan_warnings.iter().map(|w| w.to_string()));
    warnings.extend(measured.warnings.iter().cloned());
    warnings.extend(
        axes_warnings
            .iter()
            .filter(|w| !w.to_string().contains("absent from axes.json"))
            .map(|w| w.to_string()),
    );
    let start = Start {
        params: first.params,
        cam_from_base: first.cam_from_base,
    };
    let (refined, modes) = stages.time("refinement again", || {
        let refined = if look.improved.is_empty() {
            first.clone()
        } else {
            refine_with(&photos, &start, args.intrinsics)
                .context("the refinement failed after the second look")?
        };
        let modes: Vec<(IntrinsicsMode, Option<Refined>)> = [
            IntrinsicsMode::Fixed,
            IntrinsicsMode::Prior,
            IntrinsicsMode::Free,
        ]
        .into_iter()
        .map(|m| {
            if m == args.intrinsics {
                (m, Some(refined.clone()))
            } else {
                (m, refine_with(&photos, &start, m).ok())
            }
        })
        .collect();
        Ok((refined, modes))
    })?;
    // axes.json with the covariances scaled by the limb lines' a-posteriori variance factor, so
    // that its axes can be used on their own (e.g. by `legcal identify`).
    let mut scaled = photos.clone();
    scale_covariances(&mut scaled, refined.variance_factor.max(1.0));
    let axes_file = AxesFile::from_photos(&scaled, Some(ToolStamp::of_this_process()));
    write_file(&outputs.axes, &axes_file.to_json(), overwrite)?;
    for name in &refined.photos_left_out {
        warnings.push(format!(
            "{name}: the four-step parameters cannot place the plate for its encoders; left out of the refinement"
        ));
    }

    // 5. Validation.
    let prior_cam_from_base = config
        .camera_prior
        .as_ref()
        .and_then(|c| c.cam_from_base())
        .unwrap_or(four.cam_from_base);
    let mut posed: Vec<(&str, Params, Isometry3<f64>)> = vec![
        ("a priori", config.prior, prior_cam_from_base),
        ("four steps", four.params, four.cam_from_base),
        ("refined", refined.params, refined.cam_from_base),
    ];
    if let Some((params, Some(pose))) = truth {
        posed.push(("truth", params, pose));
    }
    let models: Vec<(&str, Params)> = posed.iter().map(|(n, p, _)| (*n, *p)).collect();
    let sightings = match &config.plate_board {
        Some(b) => stages.time("plate board", || {
            let spec = camera_cmd::board_spec(b);
            Ok(plate_board_sightings(&dataset, &photos, &spec, &camera))
        })?,
        None => Vec::new(),
    };
    let displacements = displacement_gaps(&sightings, &models);
    let lateral = lateral_gaps(&sightings, &posed);
    let straight = straightness_rows
        .as_deref()
        .map(|rows| straightness(rows, &models))
        .unwrap_or_default();

    // 6. Gates, files, report.
    let gates = quality_gates(&camera_file, &refined, measured.excluded.len(), rows.len());
    let downweighted: Vec<String> = refined
        .limbs
        .iter()
        .filter(|l| l.weight < 1.0)
        .map(|l| {
            let what = if l.weight > 0.0 {
                format!("weight {:.2}", l.weight)
            } else {
                "left out".to_string()
            };
            format!(
                "{} leg {} side {:+} limb {} ({:.1}σ, {what})",
                l.image, l.leg, l.side, l.limb, l.normalized
            )
        })
        .collect();
    let file = ParamsFile {
        params: refined.params,
        std: Some(refined.std),
        prior: config.prior,
        cam_from_base: matrix_of(&refined.cam_from_base),
        method: "refined".to_string(),
        residuals: json!({
            "four_step": {"params": four.params, "report": four.report},
            "refinement": {
                "intrinsics": intrinsics_of(args.intrinsics).name(),
                "unknowns": refined.unknowns,
                "intrinsics_change": refined.intrinsics_change,
                "crb_sigma_px": 0.1,
                "variance_factor": refined.variance_factor,
                "solver": refined.report,
                "photos": refined.photos,
                "downweighted": downweighted,
            },
            "validation": {"displacements": displacements, "across_line_of_sight": lateral, "straightness": straight},
            "second_look": {"photos": look.photos, "improved": look.improved},
            "stages_s": stages.0,
            "warnings": warnings,
            "failed_gates": gates,
        }),
        tool: ToolStamp::of_this_process(),
    };
    write_file(&outputs.params, &file.to_json(), overwrite)?;
    let param_rows: Vec<ParamRow> = (0..7)
        .map(|i| ParamRow {
            name: PARAM_NAMES[i].to_string(),
            prior: config.prior.to_array()[i],
            four_step: four.params.to_array()[i],
            refined: refined.params.to_array()[i],
            std: refined.std.to_array()[i],
            crb: refined.crb.to_array()[i],
            crb_nuisance_held: refined.crb_nuisance_held.to_array()[i],
            truth: truth.map(|t| t.0.to_array()[i]),
        })
        .collect();
    let mode_rows: Vec<ModeRow> = modes
        .iter()
        .map(|(mode, r)| ModeRow {
            mode: format!("{mode:?}").to_lowercase(),
            result: r.as_ref().map(|r| html::ModeResult {
                focal_scale: r.focal_scale_std.map(|std| (r.focal_scale, std)),
                params: r.params.to_array(),
                std: r.std.to_array(),
            }),
        })
        .collect();
    let overlay_dir = (!args.no_overlays).then_some("overlays");
    let photo_rows: Vec<PhotoRow> = refined
        .photos
        .iter()
        .map(|p| PhotoRow {
            image: p.image.clone(),
            limbs: p.limbs,
            rms_px: p.rms_px,
            worst_px: p.worst_px,
            downweighted: p.downweighted,
            overlay: overlay_dir.map(|d| format!("{d}/{}", overlay_name(&p.image, "jpg"))),
        })
        .collect();
    let mut nuisance: Vec<(String, String)> = refined
        .unknowns
        .iter()
        .filter(|u| u.crb_nuisance_held.is_none() && !u.name.starts_with("camera_mode"))
        .map(|u| (u.name.to_string(), format!("{:.6} ± {:.6}", u.value, u.std)))
        .collect();
    nuisance.extend(refined.intrinsics_change.iter().map(|u| {
        (
            format!("change of {} (from the board calibration)", u.name),
            format!("{:+.6} ± {:.6}", u.value, u.std),
        )
    }));
    let report = html::render(&ReportInput {
        dataset: dataset.display().to_string(),
        command_line: ToolStamp::of_this_process().command_line,
        camera: camera_summary(&camera_file),
        params: param_rows.clone(),
        nuisance,
        variance_factor: refined.variance_factor,
        intrinsics_modes: mode_rows,
        chosen_mode: format!("{:?}", args.intrinsics).to_lowercase(),
        focal_prior_std: (camera_file.std.fx + camera_file.std.fy) / 2.0 / focal_px,
        photos: photo_rows,
        limb_residuals_px: refined.limbs.iter().flat_map(|l| l.ends_px).collect(),
        downweighted: downweighted.clone(),
        excluded: measured.excluded.clone(),
        displacements: displacements.clone(),
        lateral: lateral.clone(),
        plate_sightings: sightings.len(),
        straightness: straight.clone(),
        stages: stages.0.clone(),
        failed_gates: gates.clone(),
        warnings: warnings.clone(),
    });
    write_file(&outputs.report, &report, overwrite)?;
    let seconds = total.elapsed().as_secs_f64();
    if args.json {
        println!("{}", file.to_json());
    } else {
        print!(
            "{}",
            summary(
                &param_rows,
                &refined,
                displacements.as_ref(),
                lateral.as_ref()
            )
        );
        if !look.photos.is_empty() {
            println!(
                "second look at {} photos from the refined estimate: {} improved",
                look.photos.len(),
                look.improved.len()
            );
        }
        println!(
            "{} bars in {} photos ({} excluded); {} limb lines, {} down-weighted; {:.1} s in all",
            measured.bars_found,
            photos.len(),
            measured.excluded.len(),
            refined.limbs.len(),
            downweighted.len(),
            seconds
        );
        println!(
            "written: {}, {}, {}{}",
            outputs.params.display(),
            outputs.axes.display(),
            outputs.report.display(),
            if args.camera.is_none() {
                format!(", {}", outputs.camera.display())
            } else {
                String::new()
            }
        );
    }
    if !warnings.is_empty() {
        eprintln!("{} warnings (listed in the report):", warnings.len());
        for w in warnings.iter().take(10) {
            eprintln!("warning: {w}");
        }
        if warnings.len() > 10 {
            eprintln!("… and {} more", warnings.len() - 10);
        }
    }
    Ok(Outcome::of_gates(&gates))
}

/// Every leg must be seen in some photo, else its parameters are unknown.
fn check_every_leg_seen(photos: &[Photo], dataset: &Path) -> Result<()> {
    for leg in 0..4 {
        if !photos.iter().any(|p| p.bars.iter().any(|b| b.leg == leg)) {
            bail!(
                "leg {} was found in none of the photos of {}: check the overlays, [camera_prior] and [legs] in i4.toml, and that the camera sees that leg",
                leg + 1,
                dataset.display()
            );
        }
    }
    Ok(())
}

/// The plate board's origin in each photo where it is found (in parallel, with a progress bar).
fn plate_board_sightings(
    dataset: &Path,
    photos: &[Photo],
    board: &BoardSpec,
    camera: &legcal_lens::Camera,
) -> Vec<PlateBoardSighting> {
    let bar = ProgressBar::new(photos.len() as u64).with_style(
        ProgressStyle::with_template("plate board {bar:30} {pos}/{len} photos {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let sightings: Vec<Option<PlateBoardSighting>> = photos
        .par_iter()
        .map(|photo| {
            let found = match detect_one(&dataset.join(&photo.image), board) {
                DetectionOutcome::Found(d) => {
                    board_pose(&d, board, camera)
                        .ok()
                        .map(|pose| PlateBoardSighting {
                            image: photo.image.clone(),
                            q: photo.q,
                            origin_in_cam: pose.cam_from_board * Point3::origin(),
                            rms_px: pose.rms_px,
                            origin_covariance: pose.origin_covariance,
                        })
                }
                _ => None,
            };
            bar.inc(1);
            found
        })
        .collect();
    bar.finish_and_clear();
    sightings.into_iter().flatten().collect()
}

fn quality_gates(
    camera: &CameraFile,
    refined: &Refined,
    excluded: usize,
    photos: usize,
) -> Vec<String> {
    let mut failed = Vec::new();
    if camera.rms_px > camera_cmd::RMS_GATE_PX {
        failed.push(format!(
            "camera: RMS reprojection error {:.3} px is over {} px",
            camera.rms_px,
            camera_cmd::RMS_GATE_PX
        ));
    }
    if refined.variance_factor > VARIANCE_FACTOR_GATE {
        failed.push(format!(
            "refinement: the limb residuals are {:.1}× their expected size (variance factor {:.1}, gate {VARIANCE_FACTOR_GATE})",
            refined.variance_factor.sqrt(),
            refined.variance_factor
        ));
    }
    let down = refined.limbs.iter().filter(|l| l.weight < 1.0).count();
    if down as f64 > DOWNWEIGHTED_GATE * refined.limbs.len() as f64 {
        failed.push(format!(
            "refinement: {down} of {} limb lines down-weighted as outliers (gate {:.0} %)",
            refined.limbs.len(),
            DOWNWEIGHTED_GATE * 100.0
        ));
    }
    if excluded as f64 > EXCLUDED_GATE * photos as f64 {
        failed.push(format!(
            "legs: {excluded} of {photos} photos had no bar found (gate {:.0} %)",
            EXCLUDED_GATE * 100.0
        ));
    }
    failed
}

fn camera_summary(file: &CameraFile) -> Vec<(String, String)> {
    let used = file.views.iter().filter(|v| v.used).count();
    vec![
        ("image".into(), format!("{}×{} px", file.width, file.height)),
        (
            "views used".into(),
            format!("{used} of {}", file.views.len()),
        ),
        ("RMS reprojection".into(), format!("{:.3} px", file.rms_px)),
        (
            "fx, fy".into(),
            format!(
                "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                file.fx, file.std.fx, file.fy, file.std.fy
            ),
        ),
        (
            "cx, cy".into(),
            format!(
                "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                file.cx, file.std.cx, file.cy, file.std.cy
            ),
        ),
        ("dist".into(), format!("{:.5?}", file.dist)),
    ]
}

/// What a user sees first: prior, four steps, refined ± std, the bound, and the truth when given.
fn summary(
    rows: &[ParamRow],
    refined: &Refined,
    gaps: Option<&DisplacementTable>,
    lateral: Option<&LateralTable>,
) -> String {
    let with_truth = rows.iter().all(|r| r.truth.is_some());
    let mut text = String::from("I4 parameters (m; std, bound and errors in mm)\n");
    text.push_str(&format!(
        "{:<5} {:>10} {:>10} {:>10} {:>8} {:>8}",
        "", "prior", "four steps", "refined", "std", "CRB"
    ));
    if with_truth {
        text.push_str(&format!(
            " {:>10} {:>11} {:>11}",
            "truth", "4-step err", "refined err"
        ));
    }
    text.push('\n');
    for r in rows {
        text.push_str(&format!(
            "{:<5} {:>10.5} {:>10.5} {:>10.5} {:>8.4} {:>8.4}",
            r.name,
            r.prior,
            r.four_step,
            r.refined,
            r.std * 1e3,
            r.crb * 1e3
        ));
        if let Some(t) = r.truth {
            text.push_str(&format!(
                " {:>10.5} {:>11.3} {:>11.4}",
                t,
                (r.four_step - t) * 1e3,
                (r.refined - t) * 1e3
            ));
        }
        text.push('\n');
    }
    text.push_str(&format!(
        "nuisance: edge bias {:+.4} px, effective radius {:.4} mm, focal scale {:+.2e}; limb residuals {:.2}× their expected size\n",
        refined.edge_bias_px,
        refined.radius_m * 1e3,
        refined.focal_scale,
        refined.variance_factor.sqrt()
    ));
    if let Some(table) = gaps {
        let parts: Vec<String> = table
            .models
            .iter()
            .zip(&table.rms_m)
            .map(|(m, r)| format!("{m} {:.3}", r * 1e3))
            .collect();
        text.push_str(&format!(
            "plate displacement gaps, RMS mm: {} (the board's own noise: {:.3})\n",
            parts.join(", "),
            table.noise_rms_m * 1e3
        ));
        let against_truth: Vec<String> = ["four steps", "refined"]
            .iter()
            .filter_map(|m| {
                table.between(m, "truth").map(|(rms, worst)| {
                    format!("{m} {:.4} (largest {:.4})", rms * 1e3, worst * 1e3)
                })
            })
            .collect();
        if !against_truth.is_empty() {
            text.push_str(&format!(
                "  the models' displacements against the truth's, RMS mm: {}\n",
                against_truth.join(", ")
            ));
        }
    }
    if let Some(table) = lateral {
        let parts: Vec<String> = table
            .models
            .iter()
            .zip(&table.rms_m)
            .map(|(m, r)| format!("{m} {:.4}", r * 1e3))
            .collect();
        text.push_str(&format!(
            "  across the line of sight, RMS mm: {} (the board's own noise: {:.4})\n",
            parts.join(", "),
            table.noise_rms_m * 1e3
        ));
    }
    text
}
