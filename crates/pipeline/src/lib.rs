//! The legcal calibration run as a library: photos in, the seven I4 parameters out.
//!
//! Each stage is a function with typed input and output; [`run`] chains them in this order:
//!
//! | stage | function | from | to |
//! |---|---|---|---|
//! | inputs | [`Inputs::load`] | the dataset folder | [`Inputs`] (i4.toml, legs.csv, straightness.csv) |
//! | camera | [`camera::calibrate`] or [`camera::load`] | board photos or `camera.json` | [`camera::CameraStage`] |
//! | first look | [`look::first_look`] | leg photos, [`legcal_limbs::Prior`] from i4.toml | [`look::Measured`] |
//! | four steps, refinement, second look | [`look::identify_and_look_again`] | [`look::Measured`] | [`look::Identified`] |
//! | refinement in every treatment of the intrinsics | [`refinement::all_modes`] | photos, start | [`refinement::Modes`] |
//! | validation | [`validation::validate`] | photos, models | [`validation::Validation`] |
//! | worst bars | [`worst_bar::worst_bars`], [`worst_bar::write_crops`] | the refinement's limb residuals, photos | [`worst_bar::WorstBar`]s, crops beside the overlays |
//! | result | [`RunResult`] | all of the above | `i4-params.json`, `report.html`, the printout |
//!
//! `legcal legs` runs the first look and [`look::identify_and_look_again`] (the same second
//! look as `legcal run`), `legcal run` everything. Progress goes to an [`Observer`]; nothing
//! here prints. The library writes only the overlays (while measuring, when asked, and the
//! worst bars' crops into `overlays/worst-bar/` after the refinement); every other file is the
//! caller's to write from the result.

#![warn(missing_docs)]

pub mod camera;
pub mod camera_section;
pub mod look;
mod plate_board;
pub mod record;
pub mod refinement;
pub mod validation;
pub mod worst_bar;

use std::path::{Path, PathBuf};
use std::time::Instant;

use legcal_dataset::{
    isometry_of, legs_csv, straightness_csv, AxesFile, DatasetError, I4Config, LegRow, TruthFile,
};
use legcal_identify::{lock_groups, IdentifyError, Reading};
use legcal_model::{Joints, Params};
use legcal_refine::RefineError;
use nalgebra::Isometry3;

pub use camera::CameraStage;
pub use look::{Identified, Measured, SecondLook};
pub use record::RunResult;
pub use refinement::{IntrinsicsMode, Modes, Refiner};
pub use validation::Validation;

/// Why a run cannot go on; each names the file or the stage and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A dataset file is unreadable or wrong.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// An input is missing or does not make sense (the message names the file).
    #[error("{0}")]
    Input(String),
    /// The camera cannot be calibrated from the board photos.
    #[error("cannot calibrate from {}: {error}", folder.display())]
    Calibration {
        /// The folder of board photos.
        folder: PathBuf,
        /// What went wrong.
        error: legcal_camera::CameraError,
    },
    /// The camera's intrinsics do not make a camera.
    #[error("the camera calibration is not a usable camera: {0}")]
    UnusableCamera(legcal_lens::LensError),
    /// legs.csv's pose sets cannot identify the robot.
    #[error("{}: the pose sets cannot be identified: {error}", path.display())]
    PoseSets {
        /// legs.csv.
        path: PathBuf,
        /// What is wrong with the sets (boxed: the largest of the errors).
        error: Box<IdentifyError>,
    },
    /// No bar in any photo.
    #[error("no bar was found in any of the {photos} photos of {}; check the camera calibration, [camera_prior] in i4.toml, and the overlays (--overlays)", dataset.display())]
    NoBar {
        /// The number of photos listed.
        photos: usize,
        /// The dataset folder.
        dataset: PathBuf,
    },
    /// A leg not seen in any photo: its parameters are unknown.
    #[error("leg {leg} was found in none of the photos of {}: check the overlays, [camera_prior] and [legs] in i4.toml, and that the camera sees that leg", dataset.display())]
    LegNotSeen {
        /// 1-based.
        leg: usize,
        /// The dataset folder.
        dataset: PathBuf,
    },
    /// The photos found cannot be planned into the four steps.
    #[error("cannot identify from the leg photos: {0}")]
    Plan(IdentifyError),
    /// The paper's four steps failed.
    #[error("the paper's four steps failed on the leg photos: {0}")]
    FourSteps(IdentifyError),
    /// The first refinement failed; the bar axes measured so far come with it.
    #[error("the refinement failed: {error}")]
    Refinement {
        /// Why.
        error: RefineError,
        /// The bar axes of the first look, for `legcal identify`.
        axes: Box<AxesFile>,
    },
    /// The refinement after the second look failed.
    #[error("the refinement failed after the second look: {0}")]
    RefinementAgain(RefineError),
}

/// Where the long loops report their progress, and the stages their times. Every method has a
/// default that does nothing ([`Silent`]).
pub trait Observer: Sync {
    /// A loop over `count` items starts (`what`: "measuring legs", "detecting boards", …).
    fn begin(&self, _what: &str, _count: usize) {}
    /// One item of the current loop is done.
    fn step(&self) {}
    /// The current loop is over.
    fn end(&self) {}
    /// A stage ended after `seconds`.
    fn stage(&self, _name: &str, _seconds: f64) {}
}

/// An observer that ignores everything.
pub struct Silent;

impl Observer for Silent {}

/// Stage names and wall times (s), in order.
#[derive(Clone, Debug, Default)]
pub struct Stages(pub Vec<(String, f64)>);

impl Stages {
    /// Runs `work` as the stage `name`, records and reports its time.
    pub fn time<T, E>(
        &mut self,
        observer: &dyn Observer,
        name: &str,
        work: impl FnOnce() -> Result<T, E>,
    ) -> Result<T, E> {
        let start = Instant::now();
        let value = work()?;
        let seconds = start.elapsed().as_secs_f64();
        observer.stage(name, seconds);
        self.0.push((name.to_string(), seconds));
        Ok(value)
    }

    /// [`Stages::time`] for work that cannot fail.
    pub fn time_infallible<T>(
        &mut self,
        observer: &dyn Observer,
        name: &str,
        work: impl FnOnce() -> T,
    ) -> T {
        match self.time(observer, name, || Ok::<T, std::convert::Infallible>(work())) {
            Ok(value) => value,
            Err(never) => match never {},
        }
    }
}

/// What a dataset folder holds before any photo is measured.
#[derive(Clone, Debug)]
pub struct Inputs {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// `i4.toml`.
    pub config: I4Config,
    /// `legs.csv`'s rows.
    pub rows: Vec<LegRow>,
    /// `straightness.csv`'s joints, when the file is there.
    pub straightness: Option<Vec<Joints>>,
}

impl Inputs {
    /// Reads `i4.toml`, `legs.csv` and `straightness.csv` (optional) of `dataset`.
    pub fn load(dataset: &Path) -> Result<Inputs, PipelineError> {
        if !dataset.is_dir() {
            return Err(PipelineError::Input(format!(
                "{}: no such dataset folder (it holds i4.toml, legs.csv, legs/ and camera/)",
                dataset.display()
            )));
        }
        let config = I4Config::load(&dataset.join("i4.toml"))?;
        let rows = legs_csv::load(&dataset.join("legs.csv"))?;
        let straightness_path = dataset.join("straightness.csv");
        let straightness = if straightness_path.is_file() {
            Some(straightness_csv::load(&straightness_path)?)
        } else {
            None
        };
        Ok(Inputs {
            dataset: dataset.to_path_buf(),
            config,
            rows,
            straightness,
        })
    }

    /// The dataset's `i4.toml`.
    pub fn config_path(&self) -> PathBuf {
        self.dataset.join("i4.toml")
    }

    /// Refuses photo paths of legs.csv that leave the dataset folder (absolute, or with
    /// `..`), unless `allow_outside`.
    pub fn check_photo_paths(&self, allow_outside: bool) -> Result<(), PipelineError> {
        if allow_outside {
            return Ok(());
        }
        for row in &self.rows {
            let path = Path::new(&row.image);
            let outside = path.is_absolute()
                || path.components().any(|c| {
                    !matches!(
                        c,
                        std::path::Component::Normal(_) | std::path::Component::CurDir
                    )
                });
            if outside {
                return Err(PipelineError::Input(format!(
                    "{}: photo {:?} is outside the dataset folder; photos are named relative to it (legs/0001.png), or pass --allow-outside-dataset",
                    self.dataset.join("legs.csv").display(),
                    row.image
                )));
            }
        }
        Ok(())
    }

    /// Checks from legs.csv alone, before any photo is measured, that its pose sets can
    /// identify the robot.
    pub fn check_pose_sets(&self) -> Result<(), PipelineError> {
        let readings: Vec<Reading> = self
            .rows
            .iter()
            .map(|r| Reading {
                image: &r.image,
                q: &r.q,
                set: r.set,
            })
            .collect();
        lock_groups(&readings).map_err(|error| PipelineError::PoseSets {
            path: self.dataset.join("legs.csv"),
            error: Box::new(error),
        })?;
        Ok(())
    }
}

/// A ground truth to compare with (a synthetic dataset's `truth.json`; never used to calibrate).
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    /// The true parameters.
    pub params: Params,
    /// The true camera pose, when the file has it.
    pub cam_from_base: Option<Isometry3<f64>>,
}

impl Truth {
    /// Reads `truth.json`.
    pub fn load(path: &Path) -> Result<Truth, PipelineError> {
        let file = TruthFile::load(path)?;
        Ok(Truth {
            params: file.params,
            cam_from_base: isometry_of(&file.cam_from_base),
        })
    }
}

/// Where the camera comes from.
#[derive(Clone, Debug)]
pub enum CameraSource {
    /// Calibrated from the dataset's `camera/` folder with i4.toml's `[calibration_board]`.
    Calibrate,
    /// An earlier calibration (`camera.json`).
    File(PathBuf),
}

/// How to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Where the camera comes from.
    pub camera: CameraSource,
    /// The refinement's treatment of the intrinsics.
    pub intrinsics: IntrinsicsMode,
    /// A truth to compare with.
    pub truth: Option<Truth>,
    /// The folder for the overlays (JPEG), when wanted.
    pub overlays: Option<PathBuf>,
    /// Photos of legs.csv that cannot be used (unreadable, not an image, another camera's
    /// size) are a warning instead of a failed quality gate.
    pub allow_missing_photos: bool,
}

/// A run that stopped: why, and the warnings collected until then (often the reason: every
/// photo of the wrong size, say).
#[derive(Debug)]
pub struct Failure {
    /// Why the run stopped.
    pub error: PipelineError,
    /// The warnings until then.
    pub warnings: Vec<String>,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for Failure {}

/// The whole run: camera, first look, four steps, refinement, second look, refinement in every
/// treatment of the intrinsics, validation; the result for the files, the report and the
/// printout.
pub fn run(
    inputs: &Inputs,
    options: &RunOptions,
    observer: &dyn Observer,
) -> Result<RunResult, Failure> {
    let mut warnings = Vec::new();
    run_collecting(inputs, options, observer, &mut warnings)
        .map_err(|error| Failure { error, warnings })
}

/// [`run`], with the warnings in `warnings` as they come.
fn run_collecting(
    inputs: &Inputs,
    options: &RunOptions,
    observer: &dyn Observer,
    warnings: &mut Vec<String>,
) -> Result<RunResult, PipelineError> {
    let total = Instant::now();
    let mut stages = Stages::default();
    let board = match &options.camera {
        CameraSource::File(_) => None,
        CameraSource::Calibrate => Some(camera::calibration_board(inputs)?),
    };
    let camera = stages.time(observer, "camera", || match (&options.camera, &board) {
        (CameraSource::File(path), _) => camera::load(path),
        (CameraSource::Calibrate, Some(board)) => {
            camera::calibrate(&inputs.dataset.join("camera"), board, false, observer)
        }
        (CameraSource::Calibrate, None) => unreachable!("the board was read above"),
    })?;
    warnings.extend(camera.warnings());
    let overlays = options.overlays.as_deref().map(|dir| (dir, "jpg"));
    let prior = look::prior_of(inputs)?;
    let refiner = Refiner::new(inputs, &camera.intrinsics, options.intrinsics)?;
    let mut measured = stages.time(observer, "legs", || {
        look::first_look(
            inputs,
            &prior,
            &camera.intrinsics.camera,
            overlays,
            observer,
        )
    })?;
    let seen = measured
        .require_bars(&inputs.dataset, inputs.rows.len())
        .and_then(|()| look::check_every_leg_seen(&measured.photos, &inputs.dataset));
    if let Err(e) = seen {
        warnings.extend(measured.warnings);
        return Err(e);
    }
    let identified = look::identify_and_look_again(
        inputs,
        &camera.intrinsics.camera,
        &refiner,
        overlays,
        &mut measured,
        &mut stages,
        observer,
    );
    let identified = match identified {
        Ok(identified) => identified,
        Err(e) => {
            warnings.extend(measured.warnings);
            return Err(e);
        }
    };
    warnings.extend(identified.warnings(&measured));
    let start = identified.refined_start();
    let modes = stages.time_infallible(observer, "other intrinsics", || {
        refinement::all_modes(&refiner, &measured.photos, &start, &identified.refined)
    });
    let validation = validation::validate(
        inputs,
        &camera.intrinsics.camera,
        &measured.photos,
        &identified,
        options.truth.as_ref(),
        &mut stages,
        observer,
    );
    let mut worst_bars = worst_bar::worst_bars(&identified.refined);
    if let Some(dir) = options.overlays.as_deref() {
        let crop_warnings = stages.time_infallible(observer, "worst-bar crops", || {
            worst_bar::write_crops(
                &inputs.dataset,
                &dir.join(worst_bar::CROP_FOLDER),
                &camera.intrinsics.camera,
                &inputs.config.legs.geometry(),
                &identified.refined,
                &measured.photos,
                &mut worst_bars,
            )
        });
        warnings.extend(crop_warnings);
    }
    Ok(RunResult {
        worst_bars,
        ..RunResult::new(
            inputs,
            options,
            camera,
            measured,
            identified,
            modes,
            validation,
            stages,
            std::mem::take(warnings),
            total.elapsed().as_secs_f64(),
        )
    })
}
