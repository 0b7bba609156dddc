//! Maximum-likelihood refinement of the I4 parameters and the camera pose from the limb lines.
//!
//! The four steps (`legcal-identify`) use each bar's axis, whose depth comes from the bar's
//! apparent width: the weakest measurement of the photos. This stage goes back to what the
//! photos measure, the limb lines, and fits the whole mechanism to all of them at once:
//!
//! - unknowns: the seven parameters, `cam_from_base` (a rotation vector applied on the left of
//!   the starting rotation, and the translation), and nuisance unknowns that absorb what the
//!   edge model and the camera calibration may get wrong: the bars' effective radius, a
//!   constant edge bias `b` (px, positive outwards: every limb seen `b` px outside the true
//!   one), and the intrinsics ([`Intrinsics`]): held; every intrinsic with the board
//!   calibration's covariance as prior (through its principal modes, acting on the measured end
//!   points); or a free focal scale `κ` (`f_true = f·(1 + κ)`) and principal point shift;
//! - model: for each photo, the direct kinematics at its encoders, each bar's axis
//!   (`legcal_model::bar_axis`), its two limb planes (`legcal_model::limb_plane_normals`),
//!   moved outwards by `b/f`;
//! - residuals: for each measured limb line, the signed distances (px) of its two measured end
//!   points from the predicted line, whitened by their covariance (from the limb line's 3×3
//!   covariance); the prior's residuals (standard-normal modes);
//! - robust: Huber weights on each limb's whitened residual (iteratively reweighted), and
//!   limbs beyond 10 robust σ left out (weight 0);
//! - uncertainty: the inverse information matrix, the limb part scaled by the a-posteriori
//!   variance factor `χ²/(m − n)` when it exceeds 1; and the Cramér–Rao bound of the same
//!   problem for edge points of a given noise (`crb_sigma_px`), with the nuisance unknowns free
//!   and held.
//!
//! The encoders are metric and exact, so the scale comes from the mechanism: a wrong width
//! (edge bias, radius) or focal length moves every bar's depth in a way the closed kinematic
//! loops cannot follow, and the refinement can tell them apart. The derivation:
//! `docs/math/refinement.md`.

#![warn(missing_docs)]

use std::collections::BTreeMap;

use legcal_dataset::{LimbObservation, Photo};
use legcal_lsq::{numeric_jacobian, solve, Options as SolverOptions, Report};
use legcal_model::{bar_axis, direct, limb_plane_normals, Bar, LegGeometry, Params, Side};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix2, Translation3, UnitQuaternion};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

mod information;
pub use information::{photo_information, PhotoInformation};

/// The unknowns, in the order of the full vector: the seven parameters (m, 0–6), the camera
/// rotation vector applied on the left of the starting rotation (rad, 7–9) and translation of
/// `cam_from_base` (m, 10–12), `radius_change` (m, 13), `edge_bias_px` (14), `focal_scale`
/// (15), the principal point shift (px, 16–17), the intrinsics' principal modes (18–29). Only
/// the estimated ones enter the solver.
pub const UNKNOWN_NAMES: [&str; FULL] = [
    "H",
    "q02",
    "q03",
    "q04",
    "S",
    "D",
    "L",
    "cam_rot_x",
    "cam_rot_y",
    "cam_rot_z",
    "cam_t_x",
    "cam_t_y",
    "cam_t_z",
    "radius_change",
    "edge_bias_px",
    "focal_scale",
    "cx_shift_px",
    "cy_shift_px",
    "camera_mode_1",
    "camera_mode_2",
    "camera_mode_3",
    "camera_mode_4",
    "camera_mode_5",
    "camera_mode_6",
    "camera_mode_7",
    "camera_mode_8",
    "camera_mode_9",
    "camera_mode_10",
    "camera_mode_11",
    "camera_mode_12",
];
const ROTATION: usize = 7;
const TRANSLATION: usize = 10;
const RADIUS: usize = 13;
const BIAS: usize = 14;
const SCALE: usize = 15;
const CX: usize = 16;
const CY: usize = 17;
/// The first of the intrinsics' principal modes ([`Intrinsics::Prior`]).
const MODES: usize = 18;
/// At most this many intrinsics (fx, fy, cx, cy and 8 distortion coefficients).
pub const MAX_MODES: usize = 12;
const FULL: usize = MODES + MAX_MODES;

/// Central-difference steps of the numerical Jacobian, per unknown (m, rad, px, unitless).
const STEPS: [f64; FULL] = [
    1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-7, 1e-7, 1e-7, 1e-6, 1e-6, 1e-6, 1e-6, 1e-3, 1e-6,
    1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3,
];

/// The intrinsics in `Camera::params()` order.
const INTRINSIC_NAMES: [&str; MAX_MODES] = [
    "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
];

/// A limb whose whitened residual norm exceeds this many robust standard deviations is left
/// out (weight 0): a wrong edge or a bar taken for another, not noise.
const REJECT_SIGMAS: f64 = 10.0;

/// Median of a χ² variable with 2 degrees of freedom (the squared norm of a limb's two
/// whitened residuals): turns the median into a robust variance.
const CHI2_2_MEDIAN: f64 = 1.386_294_361;

/// How the refinement treats the camera's intrinsics.
#[derive(Clone, Debug)]
pub enum Intrinsics {
    /// Held at the calibration's values; the parameters' standard deviations leave the
    /// camera's own uncertainty out.
    Fixed,
    /// Every intrinsic estimated with the board calibration as a Gaussian prior (`camera` and
    /// the covariance of its `Camera::params()`): the camera's uncertainty, distortion
    /// included, propagates into the parameters, and the leg photos may sharpen it. The
    /// unknowns are the prior's principal modes (`δθ = V Λ^½ z`, `z ~ N(0, I)`), acting on the
    /// measured end points through `∂x/∂θ` of the undistortion.
    Prior {
        /// The board calibration's camera: the prior's mean.
        camera: legcal_lens::Camera,
        /// Covariance of its [`legcal_lens::Camera::params`] (n × n, at most [`MAX_MODES`]).
        covariance: DMatrix<f64>,
    },
    /// Focal scale and principal point estimated from the leg photos alone (distortion held).
    Free,
}

impl Intrinsics {
    /// The board calibration as the prior; a camera taken as exact (no covariance) has none.
    pub fn prior(calibrated: &legcal_lens::CalibratedCamera) -> Result<Intrinsics, RefineError> {
        let covariance =
            calibrated
                .covariance
                .clone()
                .ok_or_else(|| RefineError::IntrinsicsCovariance {
                    reason: "the camera has no covariance".to_string(),
                })?;
        Ok(Intrinsics::Prior {
            camera: calibrated.camera.clone(),
            covariance,
        })
    }

    /// `fixed`, `prior` or `free`.
    pub fn name(&self) -> &'static str {
        match self {
            Intrinsics::Fixed => "fixed",
            Intrinsics::Prior { .. } => "prior",
            Intrinsics::Free => "free",
        }
    }
}

/// How the bars' apparent widths enter the refinement.
///
/// A bar's two limb lines fix its centre line and its apparent width. The centre line is
/// what the photos measure well; the width is the weakest measurement (it moves with the
/// shading, the backdrop on each side, the blur and the edge model), and it is not needed:
/// the encoders and the closed loops give depth and scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Widths {
    /// Each bar in each photo has its own apparent width: an edge offset (px, outwards on
    /// both limbs) that changes linearly along the bar (`b + c·t`, `t` the end point's place
    /// along the bar's measured stretch, −1 to 1), solved in closed form for every trial
    /// estimate (variable projection: `b` and `c` enter the end distances linearly with
    /// coefficients fixed by the measured end points, so the projection is a constant linear
    /// map). The bars' widths and their taper inform nothing, only their centre lines; the
    /// effective radius and the common edge bias are not estimated.
    Free,
    /// The widths predicted from one effective radius and one common edge bias (both
    /// estimated): every bar's width informs its depth.
    Modelled,
}

impl Widths {
    /// `free` or `modelled`.
    pub fn name(self) -> &'static str {
        match self {
            Widths::Free => "free",
            Widths::Modelled => "modelled",
        }
    }
}

/// The edge-point noise (px) [`Options::new`] computes the Cramér–Rao bound for.
pub const CRB_SIGMA_PX: f64 = 0.1;

/// What to estimate and how.
#[derive(Clone, Debug)]
pub struct Options {
    /// The bars as `i4.toml`'s `[legs]` gives them: a priori radius, half spacings, spacing
    /// directions (base frame).
    pub legs: LegGeometry,
    /// The calibrated focal length (px) that turns normalized coordinates into pixels.
    pub focal_px: f64,
    /// How the intrinsics are treated.
    pub intrinsics: Intrinsics,
    /// How the bars' apparent widths enter.
    pub widths: Widths,
    /// With [`Widths::Modelled`]: estimate `radius_change` (else the bars keep
    /// `legs.bar_radius`).
    pub estimate_radius: bool,
    /// With [`Widths::Modelled`]: estimate `edge_bias_px` (else 0).
    pub estimate_edge_bias: bool,
    /// Huber threshold on a limb's whitened residual norm, in robust standard deviations;
    /// `None` for plain least squares.
    pub huber_k: Option<f64>,
    /// Edge-point noise (px) for the Cramér–Rao bound.
    pub crb_sigma_px: f64,
    /// With `huber_k`: the first pass is weighted too, by the Huber weights of the start's
    /// residuals, instead of plain least squares, so that limbs on wrong edges, thousands of
    /// their σ off, do not lead it ([`refine_staged`]).
    pub robust_start: bool,
}

impl Options {
    /// Widths free, intrinsics as given, Huber at 3σ, bound for 0.1 px points.
    pub fn new(legs: LegGeometry, focal_px: f64, intrinsics: Intrinsics) -> Options {
        Options {
            legs,
            focal_px,
            intrinsics,
            widths: Widths::Free,
            estimate_radius: true,
            estimate_edge_bias: true,
            huber_k: Some(3.0),
            crb_sigma_px: CRB_SIGMA_PX,
            robust_start: false,
        }
    }
}

/// Why the refinement cannot run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// No photo has a bar with its limb lines.
    #[error("no bar carries its limb lines (\"limbs\" in axes.json): the refinement weighs the limb lines; measure the photos with `legcal legs`")]
    NoLimbLines,
    /// Fewer limb lines than unknowns.
    #[error("{limbs} limb lines for {unknowns} unknowns: too few to refine")]
    TooFewLimbs {
        /// Limb lines usable.
        limbs: usize,
        /// Unknowns estimated.
        unknowns: usize,
    },
    /// The starting point places no photo with limb lines.
    #[error("the starting parameters cannot place the plate for any photo: {reason}")]
    NoPose {
        /// Why the last such photo could not be placed.
        reason: String,
    },
    /// The photos do not determine every unknown.
    #[error("the information matrix is singular: {which} cannot be told apart from the rest with these photos")]
    Singular {
        /// The unknown ([`UNKNOWN_NAMES`]) that weighs most in the undetermined direction.
        which: String,
    },
    /// The [`Intrinsics::Prior`] covariance is of the wrong shape or not finite.
    #[error("the intrinsics' covariance is unusable ({reason}); refine with the intrinsics held or free")]
    IntrinsicsCovariance {
        /// What is wrong with it.
        reason: String,
    },
    /// A solve ended without a usable estimate.
    #[error("the refinement did not converge ({termination})")]
    NotConverged {
        /// The solver's termination reason.
        termination: String,
    },
}

/// The starting point (the four steps).
#[derive(Clone, Copy, Debug)]
pub struct Start {
    /// The seven parameters (m).
    pub params: Params,
    /// The camera pose: base frame → camera frame.
    pub cam_from_base: Isometry3<f64>,
}

/// One unknown's estimate, standard deviation and Cramér–Rao bounds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Unknown {
    /// Its name ([`UNKNOWN_NAMES`], or an intrinsic's in [`Refined::intrinsics_change`]).
    pub name: String,
    /// The estimate, in the unknown's unit: m for the parameters, `cam_t_*` and
    /// `radius_change`; rad for `cam_rot_*` (the rotation vector applied on the left of the
    /// starting rotation); px for `edge_bias_px` and the shifts; unitless for `focal_scale`
    /// and the standard-normal `camera_mode_*`.
    #[serde(deserialize_with = "legcal_dataset::axes::lenient_number")]
    pub value: f64,
    /// Its standard deviation (same unit).
    #[serde(deserialize_with = "legcal_dataset::axes::lenient_number")]
    pub std: f64,
    /// Bound with every nuisance unknown estimated (NaN in [`Refined::intrinsics_change`],
    /// `null` in files).
    #[serde(deserialize_with = "legcal_dataset::axes::lenient_number")]
    pub crb: f64,
    /// Bound with the nuisance unknowns held at their estimates (kinematics and pose only).
    pub crb_nuisance_held: Option<f64>,
}

/// One limb line's residual at the estimate.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LimbResidual {
    /// The photo.
    pub image: String,
    /// The bar (`leg` 1-based and `side` ±1 in the file).
    #[serde(flatten)]
    pub bar: Bar,
    /// Limb 1 or 2 (the order of `axes.json`).
    pub limb: usize,
    /// Signed distances of the measured end points from the predicted line (px, positive
    /// towards the bar).
    pub ends_px: [f64; 2],
    /// Norm of the two whitened residuals before weighting (units of the limb's own standard
    /// deviation).
    pub normalized: f64,
    /// Huber weight (1 = not down-weighted, 0 = left out as an outlier).
    pub weight: f64,
}

/// One bar's edge offset in one photo ([`Widths::Free`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WidthOffset {
    /// The photo.
    pub image: String,
    /// The bar (`leg` 1-based and `side` ±1 in the file).
    #[serde(flatten)]
    pub bar: Bar,
    /// The offset at the middle of the measured stretch, px, positive outwards: the measured
    /// limbs lie this far outside the predicted ones (half the apparent width's excess), at the
    /// estimate.
    pub offset_px: f64,
    /// How much the offset grows from the middle to the stretch's end `t = 1` (px).
    pub taper_px: f64,
}

/// One photo's residuals.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PhotoResidual {
    /// The photo.
    pub image: String,
    /// Its limb lines in the refinement.
    pub limbs: usize,
    /// RMS of its limbs' end distances (two per limb, unweighted, outliers included), px.
    pub rms_px: f64,
    /// Largest end distance, px.
    pub worst_px: f64,
    /// Limbs whose Huber weight fell below 1.
    pub downweighted: usize,
}

/// The refined estimate and its report.
#[derive(Clone, Debug)]
pub struct Refined {
    /// The seven parameters (m).
    pub params: Params,
    /// The camera pose: base frame → camera frame.
    pub cam_from_base: Isometry3<f64>,
    /// Effective bar radius, m: `legs.bar_radius` plus `radius_change`.
    pub radius_m: f64,
    /// Edge bias, px, positive outwards (0 when not estimated).
    pub edge_bias_px: f64,
    /// `κ` of `f_true = f·(1 + κ)` (with a prior: the mean of `fx`'s and `fy`'s relative
    /// changes; 0 when the intrinsics are held).
    pub focal_scale: f64,
    /// Its standard deviation (`None` when the intrinsics are held).
    pub focal_scale_std: Option<f64>,
    /// Principal point shift `(cx, cy)`, px, true minus calibrated (0 when held).
    pub principal_shift_px: [f64; 2],
    /// With [`Intrinsics::Prior`]: the change of each intrinsic (`fx`, `fy`, `cx`, `cy` px,
    /// then the distortion coefficients) from the board calibration, with its std (`crb` NaN).
    pub intrinsics_change: Vec<Unknown>,
    /// Every estimated unknown (names as [`UNKNOWN_NAMES`]).
    pub unknowns: Vec<Unknown>,
    /// Standard deviations of the seven parameters (m).
    pub std: Params,
    /// Their Cramér–Rao bounds for edge points of `crb_sigma_px`, nuisance unknowns estimated
    /// (m).
    pub crb: Params,
    /// The same with the nuisance unknowns held (m).
    pub crb_nuisance_held: Params,
    /// How the widths entered ([`Options::widths`]).
    pub widths: Widths,
    /// The bound with the widths free ([`Widths::Free`]; the intrinsics as estimated), m: equal
    /// to `crb` when the widths were free.
    pub crb_widths_free: Params,
    /// The bound with the widths modelled ([`Widths::Modelled`], radius and edge bias
    /// estimated), m: equal to `crb` when the widths were modelled.
    pub crb_widths_modelled: Params,
    /// With [`Widths::Free`]: every bar's edge offset at the estimate (empty otherwise).
    pub width_offsets: Vec<WidthOffset>,
    /// χ² of the limb residuals over its degrees of freedom (1 when the limb covariances are
    /// right).
    pub variance_factor: f64,
    /// The same with the widths modelled (one effective radius and edge bias), from one
    /// Gauss–Newton step of that problem from the estimate: how far the limb lines, widths
    /// included, exceed their covariances. The factor for whatever takes its depth from the
    /// widths (the bars' axes); equal to `variance_factor` when the widths were modelled.
    pub variance_factor_widths_modelled: f64,
    /// The bars' radius their apparent widths agree with at the estimate, m: the radius alone
    /// fitted to the limb lines, widths modelled without an edge bias, every other unknown held
    /// at the estimate (in either width treatment). NaN where the widths do not tell it. An
    /// edge model that sees the bars narrower (or wider) than they are puts them farther
    /// (nearer): what takes its depth from the widths (the bars' axes) comes nearer the
    /// mechanism's depths with this radius.
    pub radius_of_widths_m: f64,
    /// The bars' radius of `Options::legs` (`i4.toml`'s), which the limb stage measured the
    /// axes with, m.
    pub configured_radius_m: f64,
    /// Every limb line's residual at the estimate.
    pub limbs: Vec<LimbResidual>,
    /// Per-photo residuals, worst RMS first.
    pub photos: Vec<PhotoResidual>,
    /// Photos left out because the starting parameters cannot place their plate.
    pub photos_left_out: Vec<String>,
    /// The solver's report of the last reweighted pass.
    pub report: Report,
    /// Covariance over the estimated unknowns (the order of `unknowns`; the limb part scaled
    /// by `variance_factor` when it exceeds 1, and the spread of the bars' centre lines added:
    /// see `centre_spread_px`).
    pub covariance: DMatrix<f64>,
    /// The bars' centre lines' spread beyond their noise at the estimate, px: the RMS over
    /// the bars with both limbs of each bar's mean antisymmetric end distance (half the
    /// difference of its two limbs' offsets), less what the limbs' own covariances give it.
    /// A bar's centre line that is off by a shading bias the edge model does not know moves
    /// all of its points together, which the per-point variance factor does not cover: the
    /// covariance includes it as each bar's centre shifted independently by this much.
    pub centre_spread_px: f64,
}

impl Refined {
    /// The camera as refined from `calibrated` (the board calibration the refinement started
    /// from): with the prior treatment each intrinsic moved by its change, with the free one
    /// the focal lengths scaled by `1 + κ` and the principal point shifted; `calibrated` itself
    /// when the intrinsics were held, or when the moved intrinsics are not a camera.
    pub fn camera(&self, calibrated: &legcal_lens::Camera) -> legcal_lens::Camera {
        let mut params = calibrated.params();
        if !self.intrinsics_change.is_empty() {
            for (p, change) in params.iter_mut().zip(&self.intrinsics_change) {
                *p += change.value;
            }
        } else if self.focal_scale_std.is_some() {
            params[0] *= 1.0 + self.focal_scale;
            params[1] *= 1.0 + self.focal_scale;
            params[2] += self.principal_shift_px[0];
            params[3] += self.principal_shift_px[1];
        }
        calibrated
            .with_params(&params)
            .unwrap_or_else(|_| calibrated.clone())
    }
}

/// One limb line, ready to be compared with the model.
struct Measurement {
    photo: usize,
    leg: usize,
    side: Side,
    limb: usize,
    /// Which of `limb_plane_normals`' two normals this limb is.
    predicted_index: usize,
    /// The measured end points, homogeneous normalized coordinates.
    ends: [Vector3<f64>; 2],
    /// How each end point moves per unit of each principal mode of the intrinsics.
    end_modes: [Vec<Vector2<f64>>; 2],
    /// `L⁻¹` with `L Lᵀ` the covariance of the two end distances (px²).
    whitening: Matrix2<f64>,
    /// Each end point's place `t` along its bar's measured stretch (−1 to 1; 0 until the bar's
    /// limbs are all in).
    along: [f64; 2],
    /// The same for the Cramér–Rao bound's edge-point noise.
    crb_whitening: Matrix2<f64>,
}

/// Predicted limb-plane normals of each bar of a photo, by (leg, side).
type PredictedLimbs = BTreeMap<(usize, Side), [Vector3<f64>; 2]>;

/// The problem: measurements, photos' encoders, starting rotation and options.
struct Problem<'a> {
    photos: Vec<(&'a Photo, Vec<usize>)>,
    measurements: Vec<Measurement>,
    /// The measurements of each bar in each photo (one edge offset each when the widths are
    /// free).
    bars: Vec<Vec<usize>>,
    rotation0: UnitQuaternion<f64>,
    options: &'a Options,
    /// Principal modes of the intrinsics' prior in use.
    modes: usize,
    /// [`Widths::Free`]: one edge offset per bar, projected out.
    widths_free: bool,
}

impl Problem<'_> {
    fn params(full: &[f64]) -> Params {
        Params::from_array(std::array::from_fn(|i| full[i]))
    }

    fn cam_from_base(&self, full: &[f64]) -> Isometry3<f64> {
        let omega = Vector3::new(full[ROTATION], full[ROTATION + 1], full[ROTATION + 2]);
        let rotation = UnitQuaternion::from_scaled_axis(omega) * self.rotation0;
        Isometry3::from_parts(
            Translation3::new(
                full[TRANSLATION],
                full[TRANSLATION + 1],
                full[TRANSLATION + 2],
            ),
            rotation,
        )
    }

    /// The predicted limb lines of one photo's bars, as normals in the calibrated camera's
    /// normalized coordinates scaled so that `n·(x, y, 1)` is the signed distance towards the
    /// bar (normalized units). `None` where the kinematics have no solution.
    fn predict(&self, full: &[f64], photo: &Photo) -> Option<PredictedLimbs> {
        let params = Self::params(full);
        let pose = direct(&params, &photo.q).ok()?;
        let cam_from_base = self.cam_from_base(full);
        let f = self.options.focal_px;
        let radius = self.options.legs.bar_radius + full[RADIUS];
        let (kappa, dx, dy) = (full[SCALE], full[CX] / f, full[CY] / f);
        let bias = full[BIAS] / f;
        let mut out = BTreeMap::new();
        for bar in &photo.bars {
            let axis = bar_axis(
                &params,
                &self.options.legs,
                &photo.q,
                &pose,
                bar.bar.leg,
                bar.bar.side,
            )
            .transformed(&cam_from_base);
            let normals = limb_plane_normals(&axis.point, &axis.dir, radius)?;
            out.insert(
                (bar.bar.leg, bar.bar.side),
                normals.map(|n| {
                    let mut m = Vector3::new(n.x, n.y, n.z * (1.0 + kappa) - n.x * dx - n.y * dy);
                    let scale = (m.x * m.x + m.y * m.y).sqrt();
                    m /= scale;
                    m.z += bias;
                    m
                }),
            );
        }
        Some(out)
    }

    /// The signed end distances (px) of every measurement.
    fn distances(&self, full: &[f64]) -> Option<Vec<[f64; 2]>> {
        let f = self.options.focal_px;
        let mut out = vec![[0.0; 2]; self.measurements.len()];
        for (photo, indices) in &self.photos {
            let predicted = self.predict(full, photo)?;
            for &i in indices {
                let m = &self.measurements[i];
                let n = predicted.get(&(m.leg, m.side))?[m.predicted_index];
                out[i] = [0, 1].map(|k| {
                    let mut e = m.ends[k];
                    for (z, shift) in full[MODES..MODES + self.modes].iter().zip(&m.end_modes[k]) {
                        e.x += z * shift.x;
                        e.y += z * shift.y;
                    }
                    f * n.dot(&e)
                });
            }
        }
        Some(out)
    }

    /// Prior residuals of the intrinsic unknowns (the principal modes are standard normal).
    fn priors(&self, full: &[f64]) -> Vec<f64> {
        full[MODES..MODES + self.modes].to_vec()
    }

    /// Whitened, weighted residuals, then the priors. With `widths_free`, each bar's edge
    /// offset is first solved from its limbs ([`Problem::offsets`]) and added to their end
    /// distances.
    fn residuals(
        &self,
        full: &[f64],
        weights: &[f64],
        crb: bool,
        widths_free: bool,
    ) -> Option<DVector<f64>> {
        let white = self.whitened(full, weights, crb, widths_free)?;
        let mut r = Vec::with_capacity(2 * white.len() + self.modes);
        for (v, w) in white.iter().zip(weights) {
            r.push(v.x * w.sqrt());
            r.push(v.y * w.sqrt());
        }
        r.extend(self.priors(full));
        Some(DVector::from_vec(r))
    }

    /// Each measurement's whitened end distances, unweighted; with `widths_free`, after
    /// adding its bar's offset (solved with `weights`).
    fn whitened(
        &self,
        full: &[f64],
        weights: &[f64],
        crb: bool,
        widths_free: bool,
    ) -> Option<Vec<Vector2<f64>>> {
        let distances = self.distances_with_widths(full, weights, crb, widths_free)?;
        Some(self.whiten(&distances, crb))
    }

    /// The end distances (px) of every measurement; with `widths_free`, each bar's offset and
    /// taper (solved with `weights`) added.
    fn distances_with_widths(
        &self,
        full: &[f64],
        weights: &[f64],
        crb: bool,
        widths_free: bool,
    ) -> Option<Vec<[f64; 2]>> {
        let distances = self.distances(full)?;
        Some(if widths_free {
            self.with_widths(distances, weights, crb)
        } else {
            distances
        })
    }

    /// End distances (the order of the measurements) whitened by each limb's covariance.
    fn whiten(&self, distances: &[[f64; 2]], crb: bool) -> Vec<Vector2<f64>> {
        self.measurements
            .iter()
            .zip(distances)
            .map(|(m, d)| {
                let whitening = if crb { m.crb_whitening } else { m.whitening };
                whitening * Vector2::new(d[0], d[1])
            })
            .collect()
    }

    /// Each bar's edge offset and taper `(b, c)` (px, the order of `bars`): the weighted
    /// least-squares solution of `W (d + b·1 + c·t) ≈ 0` over its limbs' ends; the taper 0 where
    /// the ends do not tell it from the offset, both 0 for a bar whose limbs all have weight 0.
    fn offsets(&self, distances: &[[f64; 2]], weights: &[f64], crb: bool) -> Vec<[f64; 2]> {
        self.bars
            .iter()
            .map(|group| {
                let mut normal = Matrix2::zeros();
                let mut rhs = Vector2::zeros();
                for &i in group {
                    let m = &self.measurements[i];
                    let whitening = if crb { m.crb_whitening } else { m.whitening };
                    let a = whitening * Matrix2::new(1.0, m.along[0], 1.0, m.along[1]);
                    let c = whitening * Vector2::new(distances[i][0], distances[i][1]);
                    normal += a.transpose() * a * weights[i];
                    rhs -= a.transpose() * c * weights[i];
                }
                width_solution(&normal, &rhs)
            })
            .collect()
    }

    /// The bars' groups with both limbs kept (weight above 0), each with its measurements.
    fn two_limbed(&self, weights: &[f64]) -> Vec<&[usize]> {
        self.bars
            .iter()
            .filter(|group| {
                [0, 1].iter().all(|&limb| {
                    group
                        .iter()
                        .any(|&i| self.measurements[i].limb == limb && weights[i] > 0.0)
                })
            })
            .map(Vec::as_slice)
            .collect()
    }

    /// A bar's mean antisymmetric end distance (px: limb 0's ends counted +, limb 1's −, over
    /// its kept measurements' ends) and that mean's variance from the limbs' covariances.
    fn centre_offset(
        &self,
        group: &[usize],
        distances: &[[f64; 2]],
        weights: &[f64],
    ) -> (f64, f64) {
        let (mut sum, mut variance, mut n) = (0.0, 0.0, 0.0);
        for &i in group.iter().filter(|&&i| weights[i] > 0.0) {
            let m = &self.measurements[i];
            let sign = if m.limb == 0 { 1.0 } else { -1.0 };
            sum += sign * (distances[i][0] + distances[i][1]);
            // 1ᵀ Σ 1 with Σ = (WᵀW)⁻¹ the two ends' covariance.
            if let Some(cov) = (m.whitening.transpose() * m.whitening).try_inverse() {
                variance += cov.sum();
            }
            n += 2.0;
        }
        (sum / n, variance / (n * n))
    }

    /// [`Refined::centre_spread_px`] from the end distances at the estimate (widths applied),
    /// the noise taken from the limbs' own covariances (not scaled by the variance factor:
    /// the shifts raise it, and the noise subtracted with it took 35 % of the spread away on
    /// synthetic lines).
    fn centre_spread(&self, distances: &[[f64; 2]], weights: &[f64]) -> f64 {
        let groups = self.two_limbed(weights);
        if groups.len() < 2 {
            return 0.0;
        }
        let (mut square, mut noise) = (0.0, 0.0);
        for group in &groups {
            let (offset, variance) = self.centre_offset(group, distances, weights);
            square += offset * offset;
            noise += variance;
        }
        ((square - noise) / groups.len() as f64).max(0.0).sqrt()
    }

    /// The covariance of the estimated unknowns from each two-limbed bar's centre line shifted
    /// by an independent error of `spread` px: the estimate's response to one bar's shift,
    /// `Δx = −(JᵀJ)⁻¹ Jᵀ g` with `g` the residuals' change (widths re-solved, whitened and
    /// weighted as the residuals are), summed as `spread² Σ Δx Δxᵀ`.
    fn centre_covariance(
        &self,
        j: &DMatrix<f64>,
        weights: &[f64],
        spread: f64,
    ) -> Result<DMatrix<f64>, RefineError> {
        let n = j.ncols();
        let normal = j.transpose() * j;
        let Some(inverse) = normal.clone().try_inverse() else {
            return Ok(DMatrix::zeros(n, n));
        };
        let mut total = DMatrix::<f64>::zeros(n, n);
        for group in self.two_limbed(weights) {
            let mut shift = vec![[0.0; 2]; self.measurements.len()];
            for &i in group {
                let sign = if self.measurements[i].limb == 0 {
                    1.0
                } else {
                    -1.0
                };
                shift[i] = [sign, sign];
            }
            // The residuals are linear in the distances: the change is that of the shift alone.
            let shift = if self.widths_free {
                self.with_widths(shift, weights, false)
            } else {
                shift
            };
            let white = self.whiten(&shift, false);
            let mut g = DVector::<f64>::zeros(j.nrows());
            for (k, (v, w)) in white.iter().zip(weights).enumerate() {
                g[2 * k] = v.x * w.sqrt();
                g[2 * k + 1] = v.y * w.sqrt();
            }
            let dx = -(&inverse * (j.transpose() * g));
            total += &dx * dx.transpose();
        }
        Ok(total * (spread * spread))
    }

    /// The end distances with each bar's offset and taper (solved with `weights`) added.
    fn with_widths(
        &self,
        mut distances: Vec<[f64; 2]>,
        weights: &[f64],
        crb: bool,
    ) -> Vec<[f64; 2]> {
        for (group, [b, c]) in self.bars.iter().zip(self.offsets(&distances, weights, crb)) {
            for &i in group {
                let along = self.measurements[i].along;
                distances[i] = [0, 1].map(|k| distances[i][k] + b + c * along[k]);
            }
        }
        distances
    }
}

/// The offset and taper from their 2×2 normal equations: both where they are well apart, the
/// offset alone where the ends' places do not separate them (a bar measured over a point).
fn width_solution(normal: &Matrix2<f64>, rhs: &Vector2<f64>) -> [f64; 2] {
    if normal[(0, 0)] <= 0.0 {
        return [0.0, 0.0];
    }
    let det = normal.determinant();
    if det > 1e-9 * normal[(0, 0)] * normal[(1, 1)].max(f64::MIN_POSITIVE) {
        if let Some(inverse) = normal.try_inverse() {
            let x = inverse * rhs;
            return [x.x, x.y];
        }
    }
    [rhs.x / normal[(0, 0)], 0.0]
}

/// Sets each end point's place `t` along the bar's measured stretch for the measurements
/// `group` of one bar: along the mean direction of its limb lines, about the middle of its end
/// points, scaled so that the farthest end is at ±1.
fn set_along(measurements: &mut [Measurement], group: &[usize]) {
    let mut direction = Vector2::zeros();
    let mut middle = Vector2::zeros();
    for &i in group {
        let [a, b] = measurements[i].ends.map(|e| Vector2::new(e.x, e.y));
        let d = b - a;
        direction += if direction.dot(&d) < 0.0 { -d } else { d };
        middle += (a + b) / (2.0 * group.len() as f64);
    }
    let Some(direction) = direction.try_normalize(1e-15) else {
        return;
    };
    let place = |e: &Vector3<f64>| (Vector2::new(e.x, e.y) - middle).dot(&direction);
    let half = group
        .iter()
        .flat_map(|&i| measurements[i].ends.iter().map(|e| place(e).abs()))
        .fold(0.0, f64::max);
    if half <= 0.0 {
        return;
    }
    for &i in group {
        let ends = measurements[i].ends;
        measurements[i].along = ends.map(|e| place(&e) / half);
    }
}

/// The estimated unknowns' indices in the full vector, the widths treated as `widths` says.
fn active_unknowns(options: &Options, modes: usize, widths: Widths) -> Vec<usize> {
    let mut active: Vec<usize> = (0..RADIUS).collect();
    if widths == Widths::Modelled && options.estimate_radius {
        active.push(RADIUS);
    }
    if widths == Widths::Modelled && options.estimate_edge_bias {
        active.push(BIAS);
    }
    match options.intrinsics {
        Intrinsics::Fixed => {}
        Intrinsics::Prior { .. } => active.extend(MODES..MODES + modes),
        Intrinsics::Free => active.extend([SCALE, CX, CY]),
    }
    active
}

/// `L⁻¹` for a 2×2 covariance, `None` unless positive definite.
fn whitening_of(covariance: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    covariance.cholesky()?.l().try_inverse()
}

/// [`refine`] in two stages, for a start that plain [`refine`] cannot recover from: first with
/// the intrinsics held, which cannot shrink the image (every residual, the wrong edges' too,
/// falls as the image shrinks towards the principal point, and a board prior's cost for that
/// is finite); then with `options.intrinsics` from that estimate, the first pass weighted by the
/// Huber weights there (`robust_start`), where the wrong edges stand out. With the intrinsics
/// held in `options`, one stage weighted from the start.
pub fn refine_staged(
    photos: &[Photo],
    start: &Start,
    options: &Options,
) -> Result<Refined, RefineError> {
    let mut second = options.clone();
    second.robust_start = true;
    if matches!(options.intrinsics, Intrinsics::Fixed) {
        return refine(photos, start, &second);
    }
    let mut held = options.clone();
    held.intrinsics = Intrinsics::Fixed;
    let first = refine(photos, start, &held)?;
    let from = Start {
        params: first.params,
        cam_from_base: first.cam_from_base,
    };
    refine(photos, &from, &second)
}

/// Refines the four steps' estimate from the photos' limb lines.
pub fn refine(photos: &[Photo], start: &Start, options: &Options) -> Result<Refined, RefineError> {
    let full0 = start_vector(start);
    let modes_of_prior = PriorModes::of(options)?;
    let mut problem = Problem {
        photos: Vec::new(),
        measurements: Vec::new(),
        rotation0: start.cam_from_base.rotation,
        bars: Vec::new(),
        options,
        modes: modes_of_prior.as_ref().map_or(0, |m| m.matrix.ncols()),
        widths_free: options.widths == Widths::Free,
    };
    let left_out = add_measurements(
        &mut problem,
        photos,
        &full0,
        &start.params,
        modes_of_prior.as_ref(),
    );
    if problem.measurements.is_empty() {
        if !left_out.images.is_empty() {
            return Err(RefineError::NoPose {
                reason: left_out.last_reason,
            });
        }
        return Err(RefineError::NoLimbLines);
    }
    let layout = Layout::new(
        full0,
        active_unknowns(options, problem.modes, options.widths),
    );
    let offsets = if problem.widths_free {
        2 * problem.bars.len()
    } else {
        0
    };
    if problem.measurements.len() * 2 < 2 * layout.active.len() + offsets {
        return Err(RefineError::TooFewLimbs {
            limbs: problem.measurements.len(),
            unknowns: layout.active.len() + offsets,
        });
    }
    let solved = solve_reweighted(&problem, &layout)?;
    let full = layout.unpack(&solved.x);
    let uncertainty = uncertainty(&problem, &layout, &solved)?;
    let radius_of_widths_m = radius_of_widths(&problem, &full, &solved.weights)
        .map_or(f64::NAN, |change| options.legs.bar_radius + change);

    let unknowns = unknowns_of(&layout, &full, &uncertainty);
    let seven = |values: &dyn Fn(usize) -> f64| Params::from_array(std::array::from_fn(values));
    let std = seven(&|i| unknowns[i].std);
    let crb = seven(&|i| unknowns[i].crb);
    let crb_nuisance_held = seven(&|i| unknowns[i].crb_nuisance_held.unwrap_or(f64::NAN));
    let limbs = limb_residuals(&problem, photos, &full, &solved.weights);
    let width_offsets = width_offsets(&problem, photos, &full, &solved.weights);
    let (crb_widths_free, crb_widths_modelled) = match options.widths {
        Widths::Free => (crb, Params::from_array(uncertainty.crb_other_widths)),
        Widths::Modelled => (Params::from_array(uncertainty.crb_other_widths), crb),
    };
    let per_photo = photo_residuals(&problem, &limbs);
    let intrinsics = intrinsics_estimate(
        &problem,
        modes_of_prior.as_ref().map(|m| &m.matrix),
        &layout,
        &full,
        &uncertainty.covariance,
    );
    Ok(Refined {
        params: Problem::params(&full),
        cam_from_base: problem.cam_from_base(&full),
        radius_m: options.legs.bar_radius + full[RADIUS],
        edge_bias_px: full[BIAS],
        focal_scale: intrinsics.focal_scale,
        focal_scale_std: intrinsics.focal_scale_std,
        principal_shift_px: intrinsics.principal_shift_px,
        intrinsics_change: intrinsics.change,
        unknowns,
        std,
        crb,
        crb_nuisance_held,
        widths: options.widths,
        crb_widths_free,
        crb_widths_modelled,
        width_offsets,
        variance_factor: uncertainty.variance_factor,
        variance_factor_widths_modelled: uncertainty.variance_factor_widths_modelled,
        radius_of_widths_m,
        configured_radius_m: options.legs.bar_radius,
        limbs,
        photos: per_photo,
        photos_left_out: left_out.images,
        report: solved.report,
        covariance: uncertainty.covariance,
        centre_spread_px: uncertainty.centre_spread_px,
    })
}

/// The full vector at the start: the four steps' parameters and camera translation; the
/// rotation vector (applied on the left of the starting rotation) and every nuisance unknown 0.
fn start_vector(start: &Start) -> [f64; FULL] {
    let mut full0 = [0.0; FULL];
    full0[..7].copy_from_slice(&start.params.to_array());
    full0[TRANSLATION..TRANSLATION + 3]
        .copy_from_slice(start.cam_from_base.translation.vector.as_slice());
    full0
}

/// The estimated unknowns within the full vector ([`UNKNOWN_NAMES`] order): the solver's `x`
/// holds the `active` entries in their order, the others keep their starting values.
struct Layout {
    /// The full vector at the start.
    full0: [f64; FULL],
    /// Indices in the full vector of the entries of `x`.
    active: Vec<usize>,
    /// The numerical Jacobian's step for each entry of `x` (from [`STEPS`]).
    steps: Vec<f64>,
}

impl Layout {
    fn new(full0: [f64; FULL], active: Vec<usize>) -> Layout {
        let steps = active.iter().map(|&i| STEPS[i]).collect();
        Layout {
            full0,
            active,
            steps,
        }
    }

    /// `x` at the start.
    fn pack_start(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.active.len(),
            self.active.iter().map(|&i| self.full0[i]),
        )
    }

    /// The full vector for `x`.
    fn unpack(&self, x: &DVector<f64>) -> [f64; FULL] {
        let mut full = self.full0;
        for (k, &i) in self.active.iter().enumerate() {
            full[i] = x[k];
        }
        full
    }

    /// Where full-vector entry `i` sits in `x`, if estimated.
    fn position(&self, i: usize) -> Option<usize> {
        self.active.iter().position(|&a| a == i)
    }
}

/// Photos the starting parameters cannot place, and why the last of them could not be placed.
struct LeftOut {
    images: Vec<String>,
    last_reason: String,
}

/// Fills `problem` with the photos' limb lines, each associated with the predicted normal
/// nearest to it at the start (`full0`).
fn add_measurements<'a>(
    problem: &mut Problem<'a>,
    photos: &'a [Photo],
    full0: &[f64],
    start_params: &Params,
    modes_of_prior: Option<&PriorModes>,
) -> LeftOut {
    let mut left_out = LeftOut {
        images: Vec::new(),
        last_reason: String::new(),
    };
    for (p, photo) in photos.iter().enumerate() {
        if photo.bars.iter().all(|b| b.limbs.is_none()) {
            continue;
        }
        let Some(predicted) = problem.predict(full0, photo) else {
            left_out.last_reason = match direct(start_params, &photo.q) {
                Err(e) => e.to_string(),
                Ok(_) => "a bar passes through the optical centre".to_string(),
            };
            left_out.images.push(photo.image.clone());
            continue;
        };
        let measurements =
            photo_measurements(problem.options, modes_of_prior, p, photo, &predicted);
        let first = problem.measurements.len();
        let indices: Vec<usize> = (first..first + measurements.len()).collect();
        let mut bars: BTreeMap<(usize, Side), Vec<usize>> = BTreeMap::new();
        for (i, m) in indices.iter().zip(&measurements) {
            bars.entry((m.leg, m.side)).or_default().push(*i);
        }
        problem.measurements.extend(measurements);
        for group in bars.into_values() {
            set_along(&mut problem.measurements, &group);
            problem.bars.push(group);
        }
        if !indices.is_empty() {
            problem.photos.push((photo, indices));
        }
    }
    left_out
}

/// The measurements of photo `p`'s limb lines; a limb whose end points the intrinsics' modes
/// cannot move, or whose covariance is not positive definite, is left out.
fn photo_measurements(
    options: &Options,
    modes_of_prior: Option<&PriorModes>,
    p: usize,
    photo: &Photo,
    predicted: &PredictedLimbs,
) -> Vec<Measurement> {
    let mut out = Vec::new();
    for bar in &photo.bars {
        let (Some(limbs), Some(normals)) =
            (&bar.limbs, predicted.get(&(bar.bar.leg, bar.bar.side)))
        else {
            continue;
        };
        for (k, limb) in limbs.iter().enumerate() {
            let predicted_index = if limb.normal.dot(&normals[0].normalize())
                >= limb.normal.dot(&normals[1].normalize())
            {
                0
            } else {
                1
            };
            let ends = limb.ends.map(|e| Vector3::new(e.x, e.y, 1.0));
            let Some(end_modes) = end_modes_of(options, modes_of_prior, limb) else {
                continue;
            };
            let Some((whitening, crb_whitening)) = whitenings(options, limb, &ends) else {
                continue;
            };
            out.push(Measurement {
                photo: p,
                leg: bar.bar.leg,
                side: bar.bar.side,
                limb: k,
                predicted_index,
                ends,
                end_modes,
                whitening,
                along: [0.0; 2],
                crb_whitening,
            });
        }
    }
    out
}

/// How the limb's two end points move per unit of each principal mode of the intrinsics' prior
/// (empty without a prior); `None` where an end point cannot be projected or undistorted.
fn end_modes_of(
    options: &Options,
    modes_of_prior: Option<&PriorModes>,
    limb: &LimbObservation,
) -> Option<[Vec<Vector2<f64>>; 2]> {
    match (&options.intrinsics, modes_of_prior) {
        (Intrinsics::Prior { camera, .. }, Some(modes)) => {
            let shifts = |e: &Vector2<f64>| end_point_modes(camera, modes, e);
            match (shifts(&limb.ends[0]), shifts(&limb.ends[1])) {
                (Some(a), Some(b)) => Some([a, b]),
                _ => None,
            }
        }
        _ => Some([Vec::new(), Vec::new()]),
    }
}

/// The whitening of the limb's two end distances (px) from its line covariance, and the same
/// for the Cramér–Rao bound's edge points of `crb_sigma_px`; `None` unless both are positive
/// definite.
fn whitenings(
    options: &Options,
    limb: &LimbObservation,
    ends: &[Vector3<f64>; 2],
) -> Option<(Matrix2<f64>, Matrix2<f64>)> {
    let f = options.focal_px;
    let scale2 = limb.normal.x.powi(2) + limb.normal.y.powi(2);
    let covariance = Matrix2::from_fn(|a, b| {
        f * f * (ends[a].transpose() * limb.cov * ends[b])[(0, 0)] / scale2
    });
    let n = limb.n_points.max(2) as f64;
    let sigma2 = options.crb_sigma_px.powi(2);
    let crb_covariance = Matrix2::new(4.0, -2.0, -2.0, 4.0) * (sigma2 / n);
    match (whitening_of(&covariance), whitening_of(&crb_covariance)) {
        (Some(whitening), Some(crb_whitening)) => Some((whitening, crb_whitening)),
        _ => None,
    }
}

/// The last solve: the estimate (`x` of the [`Layout`]), the final Huber weights per
/// measurement, and the solver's report.
struct Solved {
    x: DVector<f64>,
    weights: Vec<f64>,
    report: Report,
}

/// Levenberg–Marquardt, then up to five reweighted passes (Huber, limbs beyond
/// [`REJECT_SIGMAS`] left out) until no weight changes by 0.01.
fn solve_reweighted(problem: &Problem, layout: &Layout) -> Result<Solved, RefineError> {
    let mut x = layout.pack_start();
    let mut weights = vec![1.0; problem.measurements.len()];
    if let (true, Some(k)) = (problem.options.robust_start, problem.options.huber_k) {
        let norms = normalized_norms(problem, &layout.unpack(&x), &weights);
        weights = huber_weights(&norms, k, robust_scale(&norms));
    }
    let solver_options = SolverOptions {
        max_iterations: 100,
        cost_tolerance: 1e-12,
        step_tolerance: 1e-12,
        ..SolverOptions::default()
    };
    let mut report = None;
    let huber_k = problem.options.huber_k;
    let passes = if huber_k.is_some() { 6 } else { 1 };
    for _ in 0..passes {
        let model = |x: &DVector<f64>| {
            let free = problem.widths_free;
            let r = problem.residuals(&layout.unpack(x), &weights, false, free)?;
            let j = numeric_jacobian(
                |y| problem.residuals(&layout.unpack(y), &weights, false, free),
                x,
                &layout.steps,
            )?;
            Some((r, j))
        };
        let solution = solve(x.clone(), model, &solver_options);
        if !solution.report.usable {
            return Err(RefineError::NotConverged {
                termination: format!("{:?}", solution.report.termination),
            });
        }
        x = solution.x;
        report = Some(solution.report);
        let Some(k) = huber_k else { break };
        let norms = normalized_norms(problem, &layout.unpack(&x), &weights);
        let next = huber_weights(&norms, k, robust_scale(&norms));
        let change = next
            .iter()
            .zip(&weights)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        weights = next;
        if change < 0.01 {
            break;
        }
    }
    let Some(report) = report else {
        return Err(RefineError::NotConverged {
            termination: "no pass ran".to_string(),
        });
    };
    Ok(Solved { x, weights, report })
}

/// Huber weights of the limbs' whitened residual norms `rho` for threshold `k` robust
/// standard deviations of `scale`: 1 within `k`, `k·scale/rho` up to [`REJECT_SIGMAS`], 0 beyond.
fn huber_weights(norms: &[f64], k: f64, scale: f64) -> Vec<f64> {
    norms
        .iter()
        .map(|&rho| {
            if rho <= k * scale {
                1.0
            } else if rho <= REJECT_SIGMAS * scale {
                k * scale / rho
            } else {
                0.0
            }
        })
        .collect()
}

/// Covariances over the estimated unknowns (the order of [`Layout::active`]).
struct Uncertainty {
    /// The estimate's, limb part scaled by the variance factor when it exceeds 1.
    covariance: DMatrix<f64>,
    /// The Cramér–Rao bound's, every nuisance unknown estimated.
    crb_covariance: DMatrix<f64>,
    /// Positions in `x` of the kinematics and pose unknowns.
    core: Vec<usize>,
    /// The Cramér–Rao bound's over `core` only (nuisance unknowns, the widths among them,
    /// held).
    crb_core: DMatrix<f64>,
    /// The seven parameters' bounds (m) with the widths treated the other way
    /// ([`Widths::Free`] ↔ [`Widths::Modelled`]), the other nuisance unknowns as estimated.
    crb_other_widths: [f64; 7],
    /// χ² of the weighted limb residuals over their degrees of freedom.
    variance_factor: f64,
    /// The same with the widths modelled ([`Refined::variance_factor_widths_modelled`]).
    variance_factor_widths_modelled: f64,
    /// [`Refined::centre_spread_px`].
    centre_spread_px: f64,
}

/// The information matrices at the estimate, the limbs (scaled by the variance factor) and the
/// priors, inverted; and the bounds with the widths held and treated the other way.
fn uncertainty(
    problem: &Problem,
    layout: &Layout,
    solved: &Solved,
) -> Result<Uncertainty, RefineError> {
    let (x, weights) = (&solved.x, &solved.weights);
    let full = layout.unpack(x);
    let limb_rows = 2 * problem.measurements.len();
    let ones = vec![1.0; weights.len()];
    let free = problem.widths_free;
    let jacobian = |layout: &Layout, crb: bool, widths_free: bool| {
        let w = if crb { &ones } else { weights };
        numeric_jacobian(
            |y| problem.residuals(&layout.unpack(y), w, crb, widths_free),
            &layout.pack_start(),
            &layout.steps,
        )
    };
    // The same unknowns, starting at the estimate; and those of the other width treatment.
    let here = Layout::new(full, layout.active.clone());
    let other_widths = if free { Widths::Modelled } else { Widths::Free };
    let other = Layout::new(
        full,
        active_unknowns(problem.options, problem.modes, other_widths),
    );
    let (Some(j), Some(j_crb), Some(j_other)) = (
        jacobian(&here, false, free),
        jacobian(&here, true, free),
        jacobian(&other, true, !free),
    ) else {
        return Err(RefineError::NotConverged {
            termination: "the model has no value near the estimate".to_string(),
        });
    };
    let chi2 = problem
        .residuals(&full, weights, false, free)
        .map_or(f64::INFINITY, |r| {
            r.rows(0, limb_rows.min(r.len())).norm_squared()
        });
    let kept = weights.iter().filter(|w| **w > 0.0).count();
    // Two width unknowns (offset, taper) per bar with a limb kept.
    let offsets = if free {
        2 * problem
            .bars
            .iter()
            .filter(|group| group.iter().any(|&i| weights[i] > 0.0))
            .count()
    } else {
        0
    };
    let dof = (2.0 * kept as f64 - (layout.active.len() + offsets) as f64).max(1.0);
    let variance_factor = chi2 / dof;
    let variance_factor_widths_modelled = if free {
        let modelled = Layout::new(
            full,
            active_unknowns(problem.options, problem.modes, Widths::Modelled),
        );
        modelled_variance_factor(problem, &modelled, weights, kept).unwrap_or(f64::NAN)
    } else {
        variance_factor
    };
    // Never tighter than the limb covariances themselves say (a factor below 1 is luck, or
    // covariances that overstate the noise).
    let mut covariance = invert_information(
        &information(&j, limb_rows, variance_factor.max(1.0)),
        &layout.active,
    )?;
    let centre_spread_px = problem
        .distances_with_widths(&full, weights, false, free)
        .map_or(0.0, |d| problem.centre_spread(&d, weights));
    if centre_spread_px > 0.0 {
        covariance += problem.centre_covariance(&j, weights, centre_spread_px)?;
    }
    let crb_information = information(&j_crb, limb_rows, 1.0);
    let crb_covariance = invert_information(&crb_information, &layout.active)?;
    let other_information = information(&j_other, limb_rows, 1.0);
    let other_covariance = invert_information(&other_information, &other.active)?;
    let crb_other_widths = std::array::from_fn(|i| other_covariance[(i, i)].sqrt());
    // The bound with every nuisance unknown held: the kinematics and pose columns of the
    // problem whose widths are modelled (offsets held at 0, not projected out).
    let modelled = if free {
        (&other_information, &other.active)
    } else {
        (&crb_information, &layout.active)
    };
    let core_of = |active: &[usize]| -> Vec<usize> {
        (0..active.len()).filter(|&k| active[k] < RADIUS).collect()
    };
    let modelled_core = core_of(modelled.1);
    let crb_core = invert_information(
        &modelled
            .0
            .select_rows(&modelled_core)
            .select_columns(&modelled_core),
        modelled.1,
    )?;
    Ok(Uncertainty {
        covariance,
        crb_covariance,
        core: core_of(&layout.active),
        crb_core,
        crb_other_widths,
        variance_factor,
        variance_factor_widths_modelled,
        centre_spread_px,
    })
}

/// χ² over its degrees of freedom of the limb lines with the widths modelled, after one
/// Gauss–Newton step of that problem from `layout`'s start (the widths-free estimate, radius
/// change and edge bias 0): the problem is nearly linear there, so the step lands at its
/// minimum to first order. `None` where the model has no value or the step cannot be solved.
fn modelled_variance_factor(
    problem: &Problem,
    layout: &Layout,
    weights: &[f64],
    kept: usize,
) -> Option<f64> {
    let x = layout.pack_start();
    let step = modelled_step(problem, layout, weights, &x)?;
    let after = problem.residuals(&layout.unpack(&(x - step)), weights, false, false)?;
    let limb_rows = 2 * problem.measurements.len();
    let chi2 = after.rows(0, limb_rows.min(after.len())).norm_squared();
    Some(chi2 / (2.0 * kept as f64 - layout.active.len() as f64).max(1.0))
}

/// [`Refined::radius_of_widths_m`]: the radius change (m, from `Options::legs`') that fits the
/// limb lines, widths modelled with the edge bias 0, every other unknown held at the estimate
/// `full`, weighted by `weights`; three Gauss–Newton steps of the one unknown from the
/// estimate's radius. `None` where the model has no value or the widths do not move with the
/// radius.
fn radius_of_widths(problem: &Problem, full: &[f64; FULL], weights: &[f64]) -> Option<f64> {
    let mut start = *full;
    start[BIAS] = 0.0;
    let layout = Layout::new(start, vec![RADIUS]);
    let mut x = layout.pack_start();
    for _ in 0..3 {
        x -= modelled_step(problem, &layout, weights, &x)?;
    }
    x[0].is_finite().then_some(x[0])
}

/// One Gauss–Newton step of the limb lines with the widths modelled (not projected out), over
/// the unknowns of `layout` at `x`, weighted by `weights`: the step to subtract from `x`. `None`
/// where the model has no value or `JᵀJ` is not positive definite.
fn modelled_step(
    problem: &Problem,
    layout: &Layout,
    weights: &[f64],
    x: &DVector<f64>,
) -> Option<DVector<f64>> {
    let residuals = |y: &DVector<f64>| problem.residuals(&layout.unpack(y), weights, false, false);
    let r = residuals(x)?;
    let j = numeric_jacobian(residuals, x, &layout.steps)?;
    Some(
        (j.transpose() * &j)
            .cholesky()?
            .solve(&(j.transpose() * &r)),
    )
}

/// `JᵀJ` of the limb rows (the first `limb_rows`) divided by `factor`, plus the priors'.
fn information(j: &DMatrix<f64>, limb_rows: usize, factor: f64) -> DMatrix<f64> {
    let limbs = j.rows(0, limb_rows);
    let priors = j.rows(limb_rows, j.nrows() - limb_rows);
    limbs.transpose() * limbs / factor + priors.transpose() * priors
}

/// The inverse of an information matrix over the unknowns `active` (full-vector indices, to
/// name the one a singular matrix cannot determine).
fn invert_information(info: &DMatrix<f64>, active: &[usize]) -> Result<DMatrix<f64>, RefineError> {
    // Scale to unit diagonal before inverting: the unknowns span many orders of magnitude.
    let d = DVector::from_iterator(
        info.nrows(),
        info.diagonal().iter().map(|v| 1.0 / v.max(1e-300).sqrt()),
    );
    let scaled = DMatrix::from_fn(info.nrows(), info.ncols(), |a, b| {
        info[(a, b)] * d[a] * d[b]
    });
    let svd = scaled.clone().svd(true, true);
    if svd.singular_values.min() < 1e-13 * svd.singular_values.max() {
        let k = svd.singular_values.imin();
        let worst = svd.v_t.as_ref().map_or(0, |v| {
            (0..info.nrows())
                .max_by(|&a, &b| v[(k, a)].abs().total_cmp(&v[(k, b)].abs()))
                .unwrap_or(0)
        });
        return Err(RefineError::Singular {
            which: UNKNOWN_NAMES[active[worst]].to_string(),
        });
    }
    let inverse = scaled.try_inverse().ok_or_else(|| RefineError::Singular {
        which: "the unknowns".to_string(),
    })?;
    Ok(DMatrix::from_fn(info.nrows(), info.ncols(), |a, b| {
        inverse[(a, b)] * d[a] * d[b]
    }))
}

/// Every estimated unknown with its value, std and bounds.
fn unknowns_of(layout: &Layout, full: &[f64], uncertainty: &Uncertainty) -> Vec<Unknown> {
    layout
        .active
        .iter()
        .enumerate()
        .map(|(k, &i)| Unknown {
            name: UNKNOWN_NAMES[i].to_string(),
            value: full[i],
            std: uncertainty.covariance[(k, k)].sqrt(),
            crb: uncertainty.crb_covariance[(k, k)].sqrt(),
            crb_nuisance_held: uncertainty
                .core
                .iter()
                .position(|&c| c == k)
                .map(|c| uncertainty.crb_core[(c, c)].sqrt()),
        })
        .collect()
}

/// Each measured limb's residual at the estimate (the order of `problem.measurements`), its
/// bar's edge offset included when the widths are free.
fn limb_residuals(
    problem: &Problem,
    photos: &[Photo],
    full: &[f64],
    weights: &[f64],
) -> Vec<LimbResidual> {
    let distances = problem
        .distances_with_widths(full, weights, false, problem.widths_free)
        .unwrap_or_default();
    let norms: Vec<f64> = if distances.len() == problem.measurements.len() {
        problem
            .whiten(&distances, false)
            .iter()
            .map(|v| v.norm())
            .collect()
    } else {
        vec![f64::INFINITY; problem.measurements.len()]
    };
    problem
        .measurements
        .iter()
        .zip(&distances)
        .zip(norms.iter().zip(weights))
        .map(|((m, d), (rho, w))| LimbResidual {
            image: photos[m.photo].image.clone(),
            bar: Bar::new(m.leg, m.side),
            limb: m.limb + 1,
            ends_px: *d,
            normalized: *rho,
            weight: *w,
        })
        .collect()
}

/// Every bar's edge offset at the estimate when the widths are free (empty otherwise).
fn width_offsets(
    problem: &Problem,
    photos: &[Photo],
    full: &[f64],
    weights: &[f64],
) -> Vec<WidthOffset> {
    let Some(distances) = problem.distances(full).filter(|_| problem.widths_free) else {
        return Vec::new();
    };
    problem
        .bars
        .iter()
        .zip(problem.offsets(&distances, weights, false))
        .filter_map(|(group, [offset_px, taper_px])| {
            let m = &problem.measurements[*group.first()?];
            Some(WidthOffset {
                image: photos[m.photo].image.clone(),
                bar: Bar::new(m.leg, m.side),
                offset_px,
                taper_px,
            })
        })
        .collect()
}

/// Each photo's residuals, worst RMS first.
fn photo_residuals(problem: &Problem, limbs: &[LimbResidual]) -> Vec<PhotoResidual> {
    let mut per_photo: Vec<PhotoResidual> = problem
        .photos
        .iter()
        .map(|(photo, indices)| {
            let values: Vec<f64> = indices.iter().flat_map(|&i| limbs[i].ends_px).collect();
            PhotoResidual {
                image: photo.image.clone(),
                limbs: indices.len(),
                rms_px: (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt(),
                worst_px: values.iter().fold(0.0, |m, v| m.max(v.abs())),
                downweighted: indices.iter().filter(|&&i| limbs[i].weight < 1.0).count(),
            }
        })
        .collect();
    per_photo.sort_by(|a, b| b.rms_px.total_cmp(&a.rms_px));
    per_photo
}

/// The intrinsics as refined (all 0 when held).
struct IntrinsicsEstimate {
    /// `κ` of `f_true = f·(1 + κ)` (with a prior: the mean of `fx`'s and `fy`'s relative
    /// changes).
    focal_scale: f64,
    /// Its standard deviation, when estimated.
    focal_scale_std: Option<f64>,
    /// Principal point shift (px).
    principal_shift_px: [f64; 2],
    /// With a prior: each intrinsic's change with its std.
    change: Vec<Unknown>,
}

/// The focal scale and principal point shift, with the focal scale's std; with a prior, the
/// change of every intrinsic (`modes · z`) and its std.
fn intrinsics_estimate(
    problem: &Problem,
    modes_of_prior: Option<&DMatrix<f64>>,
    layout: &Layout,
    full: &[f64],
    covariance: &DMatrix<f64>,
) -> IntrinsicsEstimate {
    match (&problem.options.intrinsics, modes_of_prior) {
        (Intrinsics::Prior { camera, .. }, Some(modes)) => {
            let z = DVector::from_column_slice(&full[MODES..MODES + problem.modes]);
            let change = modes * &z;
            let a = (modes.row(0) / camera.fx + modes.row(1) / camera.fy) * 0.5;
            let block: Vec<usize> = (0..problem.modes)
                .filter_map(|m| layout.position(MODES + m))
                .collect();
            let cov_z = covariance.select_rows(&block).select_columns(&block);
            let variance = (&a * &cov_z * a.transpose())[(0, 0)];
            let cov_theta = modes * &cov_z * modes.transpose();
            let intrinsics_change = INTRINSIC_NAMES
                .iter()
                .zip(0..change.len())
                .map(|(name, i)| Unknown {
                    name: name.to_string(),
                    value: change[i],
                    std: cov_theta[(i, i)].max(0.0).sqrt(),
                    crb: f64::NAN,
                    crb_nuisance_held: None,
                })
                .collect();
            IntrinsicsEstimate {
                focal_scale: (change[0] / camera.fx + change[1] / camera.fy) / 2.0,
                focal_scale_std: Some(variance.max(0.0).sqrt()),
                principal_shift_px: [change[2], change[3]],
                change: intrinsics_change,
            }
        }
        (Intrinsics::Free, _) => IntrinsicsEstimate {
            focal_scale: full[SCALE],
            focal_scale_std: layout.position(SCALE).map(|k| covariance[(k, k)].sqrt()),
            principal_shift_px: [full[CX], full[CY]],
            change: Vec::new(),
        },
        _ => IntrinsicsEstimate {
            focal_scale: 0.0,
            focal_scale_std: None,
            principal_shift_px: [0.0, 0.0],
            change: Vec::new(),
        },
    }
}

/// `V Λ^½` of the intrinsics' covariance (columns: the principal modes, largest first, those
/// with a positive variance only): `δθ = V Λ^½ z` with `z ~ N(0, I)`.
fn principal_modes(
    camera: &legcal_lens::Camera,
    covariance: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RefineError> {
    let n = camera.params().len();
    if covariance.nrows() != n || covariance.ncols() != n || n > MAX_MODES {
        return Err(RefineError::IntrinsicsCovariance {
            reason: format!(
                "{}×{} for {n} intrinsics",
                covariance.nrows(),
                covariance.ncols()
            ),
        });
    }
    if !covariance.iter().all(|v| v.is_finite()) {
        return Err(RefineError::IntrinsicsCovariance {
            reason: "a value is not finite".to_string(),
        });
    }
    let symmetric = (covariance + covariance.transpose()) * 0.5;
    let eigen = symmetric.symmetric_eigen();
    let largest = eigen.eigenvalues.max();
    let mut order: Vec<usize> = (0..n)
        .filter(|&k| eigen.eigenvalues[k] > 1e-15 * largest.max(0.0))
        .collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let columns: Vec<DVector<f64>> = order
        .iter()
        .map(|&k| eigen.eigenvectors.column(k) * eigen.eigenvalues[k].sqrt())
        .collect();
    if columns.is_empty() {
        return Ok(DMatrix::zeros(n, 0));
    }
    Ok(DMatrix::from_columns(&columns))
}

/// Step (in units of a standard-normal mode) of the central differences of [`end_point_modes`].
const MODE_STEP: f64 = 1e-3;

/// The intrinsics' principal modes (`V Λ^½`, [`principal_modes`]) and the cameras moved by
/// `±MODE_STEP` along each (`None` where the moved intrinsics are invalid), built once: a
/// camera's construction searches its distortion's fold.
struct PriorModes {
    matrix: DMatrix<f64>,
    shifted: Vec<Option<[legcal_lens::Camera; 2]>>,
}

impl PriorModes {
    fn new(camera: &legcal_lens::Camera, matrix: DMatrix<f64>) -> PriorModes {
        let theta = camera.params();
        let at = |mode: usize, h: f64| -> Option<legcal_lens::Camera> {
            let shifted: Vec<f64> = theta
                .iter()
                .enumerate()
                .map(|(i, t)| t + h * matrix[(i, mode)])
                .collect();
            camera.with_params(&shifted).ok()
        };
        let shifted = (0..matrix.ncols())
            .map(|mode| Some([at(mode, MODE_STEP)?, at(mode, -MODE_STEP)?]))
            .collect();
        PriorModes { matrix, shifted }
    }

    /// The prior's modes for `options`' intrinsics (`None` unless [`Intrinsics::Prior`]).
    fn of(options: &Options) -> Result<Option<PriorModes>, RefineError> {
        match &options.intrinsics {
            Intrinsics::Prior { camera, covariance } => Ok(Some(PriorModes::new(
                camera,
                principal_modes(camera, covariance)?,
            ))),
            Intrinsics::Fixed | Intrinsics::Free => Ok(None),
        }
    }
}

/// How the undistorted end point `x` (normalized) moves per unit of each principal mode: the
/// pixel it came from is held and the intrinsics change (`∂x/∂θ · V Λ^½`, central differences).
fn end_point_modes(
    camera: &legcal_lens::Camera,
    modes: &PriorModes,
    x: &Vector2<f64>,
) -> Option<Vec<Vector2<f64>>> {
    let pixel = camera.project(&nalgebra::Point3::new(x.x, x.y, 1.0))?;
    modes
        .shifted
        .iter()
        .map(|pair| {
            let [plus, minus] = pair.as_ref()?;
            Some(
                (plus.undistort_normalized(pixel)? - minus.undistort_normalized(pixel)?)
                    / (2.0 * MODE_STEP),
            )
        })
        .collect()
}

/// Each limb's whitened residual norm (unweighted; the bars' edge offsets, when the widths are
/// free, solved with `weights`).
fn normalized_norms(problem: &Problem, full: &[f64], weights: &[f64]) -> Vec<f64> {
    match problem.whitened(full, weights, false, problem.widths_free) {
        Some(white) => white.iter().map(|v| v.norm()).collect(),
        None => vec![f64::INFINITY; problem.measurements.len()],
    }
}

/// A robust standard deviation of the whitened residuals from the median squared norm.
fn robust_scale(norms: &[f64]) -> f64 {
    let mut squares: Vec<f64> = norms.iter().map(|r| r * r).collect();
    squares.sort_by(f64::total_cmp);
    let median = squares.get(squares.len() / 2).copied().unwrap_or(1.0);
    (median / CHI2_2_MEDIAN).sqrt().max(1e-12)
}
