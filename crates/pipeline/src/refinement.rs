//! The maximum-likelihood refinement as the run uses it: one [`Refiner`] (the legs, the focal
//! length, the chosen treatment of the intrinsics) for every refinement of a run, and the
//! refinement in each of the three treatments for the report.

use legcal_dataset::Photo;
use legcal_lens::CalibratedCamera;
use legcal_model::LegGeometry;
use legcal_refine::{refine, refine_staged, Intrinsics, Options, RefineError, Refined, Start};

use crate::{Inputs, PipelineError};

/// How the refinement treats the intrinsics.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntrinsicsMode {
    /// Hold the board calibration's intrinsics; their uncertainty is left out of the std.
    Fixed,
    /// Estimate focal scale and principal point with the board calibration as a prior.
    Prior,
    /// Estimate focal scale and principal point from the leg photos alone.
    Free,
}

impl IntrinsicsMode {
    /// All three, in the report's order.
    pub const ALL: [IntrinsicsMode; 3] = [
        IntrinsicsMode::Fixed,
        IntrinsicsMode::Prior,
        IntrinsicsMode::Free,
    ];

    /// The treatment a run gives `camera` when this one is asked for: a camera taken as exact
    /// (no covariance) has no prior to estimate its intrinsics against, so `prior` holds them.
    pub fn for_camera(self, camera: &CalibratedCamera) -> IntrinsicsMode {
        match (self, &camera.covariance) {
            (IntrinsicsMode::Prior, None) => IntrinsicsMode::Fixed,
            _ => self,
        }
    }

    /// `fixed`, `prior` or `free`.
    pub fn name(self) -> &'static str {
        match self {
            IntrinsicsMode::Fixed => "fixed",
            IntrinsicsMode::Prior => "prior",
            IntrinsicsMode::Free => "free",
        }
    }
}

/// Everything a refinement of this run needs but the photos and the start.
#[derive(Clone, Debug)]
pub struct Refiner {
    legs: LegGeometry,
    focal_px: f64,
    /// The board calibration as the prior of [`IntrinsicsMode::Prior`]; [`Intrinsics::Fixed`]
    /// for a camera taken as exact (no covariance), whose intrinsics are then held.
    prior: Intrinsics,
    /// The treatment chosen for the result.
    pub mode: IntrinsicsMode,
}

impl Refiner {
    /// The refiner of a dataset's legs with this camera; `mode` is the treatment of the result.
    pub fn new(
        inputs: &Inputs,
        camera: &CalibratedCamera,
        mode: IntrinsicsMode,
    ) -> Result<Refiner, PipelineError> {
        Refiner::of_legs(inputs.config.legs.geometry(), camera, mode)
    }

    /// The refiner of these legs with this camera (what [`Refiner::new`] takes from a
    /// dataset's `i4.toml`).
    pub fn of_legs(
        legs: LegGeometry,
        camera: &CalibratedCamera,
        mode: IntrinsicsMode,
    ) -> Result<Refiner, PipelineError> {
        let prior = match camera.covariance {
            None => Intrinsics::Fixed,
            Some(_) => Intrinsics::prior(camera).map_err(|e| {
                PipelineError::Input(format!(
                    "the camera calibration cannot serve as the refinement's prior: {e}"
                ))
            })?,
        };
        let mode = mode.for_camera(camera);
        Ok(Refiner {
            legs,
            focal_px: camera.camera.focal_px(),
            prior,
            mode,
        })
    }

    /// The refinement's treatment of the intrinsics for `mode`.
    pub fn intrinsics(&self, mode: IntrinsicsMode) -> Intrinsics {
        match mode {
            IntrinsicsMode::Fixed => Intrinsics::Fixed,
            IntrinsicsMode::Prior => self.prior.clone(),
            IntrinsicsMode::Free => Intrinsics::Free,
        }
    }

    /// Refines from `start` with the chosen treatment.
    pub fn refine(&self, photos: &[Photo], start: &Start) -> Result<Refined, RefineError> {
        self.refine_in(photos, start, self.mode)
    }

    /// [`Refiner::refine`] in two stages (`legcal_refine::refine_staged`): the intrinsics held
    /// first, then the chosen treatment from there with its first pass weighted.
    pub fn refine_staged(&self, photos: &[Photo], start: &Start) -> Result<Refined, RefineError> {
        refine_staged(photos, start, &self.options(self.mode))
    }

    /// Refines from `start` with the treatment `mode`.
    pub fn refine_in(
        &self,
        photos: &[Photo],
        start: &Start,
        mode: IntrinsicsMode,
    ) -> Result<Refined, RefineError> {
        refine(photos, start, &self.options(mode))
    }

    fn options(&self, mode: IntrinsicsMode) -> Options {
        Options::new(self.legs.clone(), self.focal_px, self.intrinsics(mode))
    }
}

/// The refinement in each treatment of the intrinsics (`None` where it failed), in
/// [`IntrinsicsMode::ALL`]'s order.
pub type Modes = Vec<(IntrinsicsMode, Option<Refined>)>;

/// The chosen treatment's result `chosen` and the other two refined from `start`.
pub fn all_modes(refiner: &Refiner, photos: &[Photo], start: &Start, chosen: &Refined) -> Modes {
    IntrinsicsMode::ALL
        .into_iter()
        .map(|m| {
            if m == refiner.mode {
                (m, Some(chosen.clone()))
            } else {
                (m, refiner.refine_in(photos, start, m).ok())
            }
        })
        .collect()
}
