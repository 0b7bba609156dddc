//! `legcal run`: photos in, I4 parameters out (the stages: `legcal_pipeline::run`). This file
//! reads the arguments, checks the outputs can be written, and writes and prints the result.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use legcal_dataset::output::{check_writable, write_file, Overwrite};
use legcal_dataset::ToolStamp;
use legcal_pipeline::{
    CameraSource, Inputs, IntrinsicsMode, PipelineError, RunOptions, RunResult, Truth,
};

use crate::{overwrite_of, Outcome, Progress};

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
    fn in_dir(dir: PathBuf) -> Outputs {
        Outputs {
            camera: dir.join("camera.json"),
            camera_yaml: dir.join("camera.yml"),
            axes: dir.join("axes.json"),
            params: dir.join("i4-params.json"),
            report: dir.join("report.html"),
            overlays: dir.join("overlays"),
            dir,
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

pub fn run(args: &Args) -> Result<Outcome> {
    let (dataset, truth_path) = dataset_of(args)?;
    let out_dir = args.out.clone().unwrap_or_else(|| {
        let name = dataset
            .file_name()
            .map_or("dataset".into(), |n| n.to_string_lossy().to_string());
        PathBuf::from("out").join(name)
    });
    let outputs = Outputs::in_dir(out_dir);
    let overwrite = overwrite_of(args.force);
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
    let inputs = Inputs::load(&dataset)?;
    inputs.check_pose_sets()?;
    let options = RunOptions {
        camera: args
            .camera
            .clone()
            .map_or(CameraSource::Calibrate, CameraSource::File),
        intrinsics: args.intrinsics,
        truth: truth_path.as_deref().map(Truth::load).transpose()?,
        overlays: (!args.no_overlays).then(|| outputs.overlays.clone()),
    };
    if matches!(options.camera, CameraSource::Calibrate) {
        legcal_pipeline::camera::calibration_board(&inputs)?;
    }
    std::fs::create_dir_all(&outputs.dir)
        .with_context(|| format!("cannot create {}", outputs.dir.display()))?;
    let result = match legcal_pipeline::run(&inputs, &options, &Progress::new()) {
        Ok(result) => result,
        Err(PipelineError::Refinement { error, axes }) => {
            // The axes are written all the same, for `legcal identify`.
            let written = write_file(&outputs.axes, &axes.to_json(), overwrite).is_ok();
            let hint = if written {
                format!(
                    "; the bar axes are in {}: `legcal identify --axes {} --config {} --out {}` gives the paper's four steps alone",
                    outputs.axes.display(),
                    outputs.axes.display(),
                    inputs.config_path().display(),
                    outputs.dir.display()
                )
            } else {
                String::new()
            };
            bail!("the refinement failed: {error}{hint}");
        }
        Err(e) => return Err(e.into()),
    };
    write_outputs(&result, &outputs, overwrite, args.camera.is_none())?;
    print_result(&result, &outputs, args);
    Ok(Outcome::of_gates(&result.failed_gates))
}

/// Writes camera.json and camera.yml (when calibrated here), axes.json, i4-params.json and
/// report.html.
fn write_outputs(
    result: &RunResult,
    outputs: &Outputs,
    overwrite: Overwrite,
    calibrated_here: bool,
) -> Result<()> {
    if calibrated_here {
        write_file(&outputs.camera, &result.camera.file.to_json(), overwrite)?;
        if let Some(calibration) = &result.camera.calibration {
            legcal_camera::yaml::write_opencv_yaml(&outputs.camera_yaml, calibration)?;
        }
    }
    write_file(&outputs.axes, &result.axes_file().to_json(), overwrite)?;
    write_file(&outputs.params, &result.params_file().to_json(), overwrite)?;
    let report = result.report_html(ToolStamp::of_this_process().command_line);
    write_file(&outputs.report, &report, overwrite)?;
    Ok(())
}

/// The summary (or i4-params.json with `--json`) on stdout, the warnings on stderr.
fn print_result(result: &RunResult, outputs: &Outputs, args: &Args) {
    if args.json {
        println!("{}", result.params_file().to_json());
    } else {
        print!("{}", result.summary());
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
    let warnings = &result.warnings;
    if !warnings.is_empty() {
        eprintln!("{} warnings (listed in the report):", warnings.len());
        for w in warnings.iter().take(10) {
            eprintln!("warning: {w}");
        }
        if warnings.len() > 10 {
            eprintln!("… and {} more", warnings.len() - 10);
        }
    }
}
