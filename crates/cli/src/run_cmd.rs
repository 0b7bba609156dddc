//! `legcal run`: photos in, I4 parameters out (the stages: `legcal_pipeline::run`). This file
//! reads the arguments, checks the outputs can be written, and writes and prints the result.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use legcal_dataset::output::{write_file, Overwrite};
use legcal_dataset::ToolStamp;
use legcal_pipeline::{
    CameraSource, Inputs, IntrinsicsMode, PipelineError, RunOptions, RunResult, Truth,
};

use crate::{legs_cmd, Outcome, Ui};
use legcal_dataset::transaction::Transaction;

/// The dataset `legcal run` uses when none is named.
pub const SAMPLE_DATASET: &str = "calib-data/sample";

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The dataset folder (i4.toml, camera/, legs/, legs.csv); calib-data/sample when omitted.
    dataset: Option<PathBuf>,
    /// Output folder (camera.json, axes.json, i4-params.json, report.html, overlays/);
    /// out/<dataset name> when omitted.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Reuse an earlier camera calibration instead of calibrating from camera/: legcal's
    /// camera.json, or an OpenCV .yml/.xml, ROS camera_info .yaml, Kalibr camchain.yaml or mrcal
    /// .cameramodel (docs/camera-files.md).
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
    /// Replace an earlier run's output folder.
    #[arg(long)]
    force: bool,
    /// Go on without the photos of legs.csv that cannot be used (unreadable, not an image,
    /// another camera's size): a warning instead of a failed quality gate (exit code 1).
    #[arg(long)]
    allow_missing_photos: bool,
    /// Read photos that legs.csv names outside the dataset folder (absolute, or with `..`).
    #[arg(long)]
    allow_outside_dataset: bool,
    /// Print i4-params.json on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// The output files of a run.
struct Outputs {
    camera: PathBuf,
    axes: PathBuf,
    params: PathBuf,
    report: PathBuf,
    overlays: PathBuf,
}

impl Outputs {
    fn in_dir(dir: PathBuf) -> Outputs {
        Outputs {
            camera: dir.join("camera.json"),
            axes: dir.join("axes.json"),
            params: dir.join("i4-params.json"),
            report: dir.join("report.html"),
            overlays: dir.join("overlays"),
        }
    }
}

/// The dataset and the truth to compare with: the sample and its truth when none is named.
fn dataset_of(args: &Args) -> Result<(PathBuf, Option<PathBuf>)> {
    if let Some(d) = &args.dataset {
        return Ok((d.clone(), args.truth.clone()));
    }
    let sample = PathBuf::from(SAMPLE_DATASET);
    if !sample.join("i4.toml").is_file() {
        bail!("no DATASET given and {SAMPLE_DATASET}/i4.toml is not here: run from the repository root, or name a dataset folder (legcal run DATASET --out DIR)");
    }
    let truth = args
        .truth
        .clone()
        .or_else(|| Some(sample.join("truth.json")).filter(|t| t.is_file()));
    Ok((sample, truth))
}

/// What `legcal run` writes into its folder; a folder that holds anything else is not
/// replaced (it is not a run's folder).
const RUN_OUTPUTS: [&str; 8] = [
    "camera.json",
    "camera.yml",
    "camera-ros.yaml",
    "camera.cameramodel",
    "axes.json",
    "i4-params.json",
    "report.html",
    "overlays",
];

/// Refuses an output folder that would destroy the dataset or files no run wrote, or that
/// exists without `--force`.
fn check_out_dir(out_dir: &Path, dataset: &Path, force: bool) -> Result<()> {
    let absolute = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (out_abs, dataset_abs) = (absolute(out_dir), absolute(dataset));
    if dataset_abs.starts_with(&out_abs) {
        bail!(
            "--out {} is the dataset folder or contains it: a run replaces its output folder whole; choose another --out",
            out_dir.display()
        );
    }
    let Ok(entries) = std::fs::read_dir(out_dir) else {
        if out_dir.exists() {
            bail!(
                "{} exists and is not a folder; choose another --out",
                out_dir.display()
            );
        }
        return Ok(());
    };
    let mut entries = entries.flatten().peekable();
    if entries.peek().is_some() && !force {
        bail!(
            "{} exists; pass --force to replace it with this run's outputs, or choose another --out",
            out_dir.display()
        );
    }
    for entry in entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !RUN_OUTPUTS.contains(&name.as_str()) {
            bail!(
                "{} holds {name}, which legcal run does not write; a run replaces its folder whole: choose another --out",
                out_dir.display()
            );
        }
    }
    Ok(())
}

pub fn run(args: &Args, ui: &Ui) -> Result<Outcome> {
    let (dataset, truth_path) = dataset_of(args)?;
    let out_dir = args.out.clone().unwrap_or_else(|| {
        let name = dataset
            .file_name()
            .map_or("dataset".into(), |n| n.to_string_lossy().to_string());
        PathBuf::from("out").join(name)
    });
    // Check everything that can be checked before the long work.
    check_out_dir(&out_dir, &dataset, args.force)?;
    let inputs = Inputs::load(&dataset)?;
    inputs.check_pose_sets()?;
    inputs.check_photo_paths(args.allow_outside_dataset)?;
    let truth = truth_path.as_deref().map(Truth::load).transpose()?;
    let camera_source = args
        .camera
        .clone()
        .map_or(CameraSource::Calibrate, CameraSource::File);
    if matches!(camera_source, CameraSource::Calibrate) {
        legcal_pipeline::camera::calibration_board(&inputs)?;
    }
    // Everything is written into a staging folder beside --out, moved into place at the end.
    let transaction = crate::transaction(ui, Transaction::folder(&out_dir))?;
    transaction.ensure_space(output_bytes(inputs.rows.len(), !args.no_overlays))?;
    let staged = Outputs::in_dir(transaction.dir().to_path_buf());
    let options = RunOptions {
        camera: camera_source,
        intrinsics: args.intrinsics,
        truth,
        overlays: (!args.no_overlays).then(|| staged.overlays.clone()),
        allow_missing_photos: args.allow_missing_photos,
    };
    let result = match legcal_pipeline::run(&inputs, &options, &ui.progress(true)) {
        Ok(result) => result,
        Err(failure) => {
            ui.warnings(&failure.warnings, "until then");
            if let PipelineError::Refinement { error, .. } = failure.error {
                bail!(
                    "the refinement failed: {error}; `legcal legs {} --camera CAMERA.json --out axes.json` and `legcal identify --axes axes.json --config {}` give the paper's four steps alone",
                    inputs.dataset.display(),
                    inputs.config_path().display()
                );
            }
            return Err(failure.error.into());
        }
    };
    write_outputs(&result, &staged)?;
    transaction.commit()?;
    print_result(&result, &Outputs::in_dir(out_dir), args, ui);
    Ok(Outcome::of_gates(&result.failed_gates))
}

/// About how many bytes a run's outputs take for `photos` leg photos: axes.json (33 KB a photo
/// with its limb lines on the sample, 40 allowed), the overlays (68 KB a 1024×768 JPEG and
/// 11 KB a worst-bar crop on the sample, 150 allowed) and 1 MB for the rest.
fn output_bytes(photos: usize, overlays: bool) -> u64 {
    let per_photo = if overlays { 40_000 + 150_000 } else { 40_000 };
    photos as u64 * per_photo + 1_000_000
}

/// Writes camera.json (the calibration made here, or the one given, converted), the camera for
/// OpenCV, ROS and mrcal beside it, axes.json, i4-params.json and report.html into `outputs`'
/// folder.
fn write_outputs(result: &RunResult, outputs: &Outputs) -> Result<()> {
    let overwrite = Overwrite::Allow;
    write_file(&outputs.camera, &result.camera.file.to_json(), overwrite)?;
    for (path, text) in
        legcal_pipeline::camera::companion_files(&outputs.camera, &result.camera.file)
    {
        write_file(&path, &text, overwrite)?;
    }
    write_file(&outputs.axes, &result.axes_file().to_json(), overwrite)?;
    write_file(&outputs.params, &result.params_file().to_json(), overwrite)?;
    let report = result.report_html(ToolStamp::of_this_process().command_line);
    write_file(&outputs.report, &report, overwrite)?;
    Ok(())
}

/// The summary (or i4-params.json with `--json`) on stdout, the warnings on stderr; with
/// `--verbose`, a line per photo and per down-weighted limb line on stderr first.
fn print_result(result: &RunResult, outputs: &Outputs, args: &Args, ui: &Ui) {
    legs_cmd::print_photos(&result.measured, ui);
    for limb in &result.downweighted {
        ui.detail(format_args!("down-weighted: {limb}"));
    }
    if args.json {
        println!("{}", result.params_file().to_json());
    } else {
        print!("{}", result.summary());
        println!(
            "written: {}, {}, {}, {}",
            outputs.params.display(),
            outputs.axes.display(),
            outputs.report.display(),
            outputs.camera.display()
        );
    }
    ui.warnings(&result.warnings, "(listed in the report)");
}
