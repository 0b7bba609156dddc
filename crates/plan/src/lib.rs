//! Which leg photos to take, and how good the calibration will be, before taking them.
//!
//! From what `i4.toml` knows (the prior, the legs, the camera placement, and the `[plan]`
//! section's actuator ranges and workspace) and a camera (a board calibration's, or a nominal
//! one with the focal length's typical uncertainty), [`plan`] draws candidate poses
//! ([`candidates`]: within the ranges, away from singularities, every bar in view, no leg
//! edge-on, [`observe`]), predicts each candidate's limb lines, takes their Fisher
//! information from the refinement's own residual model (`legcal_refine::photo_information`:
//! the widths free, the intrinsics with their prior — the effects the refinement cannot
//! separate are in the bound), and chooses the photos ([`select`]): the locked sets' seeds
//! spread over the leg directions, then greedy and exchange on the worst weighted
//! parameter's predicted std. [`check`] predicts the same for photos already chosen and
//! names those that add least. [`diagnostics`] says why a parameter is weak. The method:
//! `docs/plan.md`.

#![warn(missing_docs)]

pub mod candidates;
pub mod diagnostics;
pub mod html;
pub mod observe;
pub mod select;

use legcal_dataset::plan_config::PlanConfig;
use legcal_dataset::{LegRow, Photo, PoseSet};
use legcal_lens::{CalibratedCamera, Camera};
use legcal_model::{leg_directions, Bar, LegGeometry, Params, PARAM_NAMES};
use legcal_refine::{photo_information, Intrinsics, Options, PhotoInformation, Start};
use nalgebra::{DMatrix, Isometry3, Vector3};
use rayon::prelude::*;

pub use candidates::{Candidate, Pool};
pub use diagnostics::Diagnostics;

/// Everything a prediction is made from.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The parameters the prediction is made at (the prior), m.
    pub params: Params,
    /// The bars (`[legs]`).
    pub legs: LegGeometry,
    /// Where the camera is (`[camera_prior]`).
    pub cam_from_base: Isometry3<f64>,
    /// The camera and the covariance of its intrinsics (the refinement's prior on them).
    pub camera: CalibratedCamera,
    /// The ranges (`[plan]`).
    pub ranges: PlanConfig,
    /// Edge-point noise the bound is computed for, px.
    pub edge_noise_px: f64,
}

/// Why a pose cannot be a photo of the plan.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// An encoder reading outside its actuator's range.
    #[error("actuator {actuator} outside its range")]
    OutOfRange {
        /// The actuator, 1-based.
        actuator: usize,
    },
    /// No inverse or direct kinematics.
    #[error("not reachable: {reason}")]
    Unreachable {
        /// Why.
        reason: String,
    },
    /// Too near a singular pose.
    #[error("near a singular pose: {why}")]
    NearSingular {
        /// Which threshold.
        why: String,
    },
    /// A bar's measured stretch is not inside the image (or too short in it).
    #[error("{bar} out of view")]
    BarOutOfView {
        /// The bar.
        bar: Bar,
    },
    /// The two bars of a leg overlap in the image.
    #[error("leg {leg} seen edge-on (its bars {gap_px:.1} px apart)")]
    LegEdgeOn {
        /// The leg, 1-based.
        leg: usize,
        /// The clear gap between its bars, px (negative: overlapping).
        gap_px: f64,
    },
    /// Bars of two legs cross in the image.
    #[error("{first} crosses {second} in the image")]
    BarsCross {
        /// One bar.
        first: Bar,
        /// The other.
        second: Bar,
    },
}

impl Rejection {
    /// The reason without its numbers, to count rejections by kind.
    pub fn kind(&self) -> String {
        match self {
            Rejection::OutOfRange { actuator } => format!("actuator {actuator} out of range"),
            Rejection::Unreachable { .. } => "not reachable".to_string(),
            Rejection::NearSingular { .. } => "near a singular pose".to_string(),
            Rejection::BarOutOfView { bar } => format!("{bar} out of view"),
            Rejection::LegEdgeOn { leg, .. } => format!("leg {leg} edge-on"),
            Rejection::BarsCross { .. } => "bars of two legs cross".to_string(),
        }
    }
}

/// Why a plan cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Too few usable poses for a set.
    #[error("set {set}: only {found} of {wanted} usable poses among {drawn} drawn in the [plan] ranges (rejected: {}); widen the ranges, or move the camera so that it sees every bar", reasons_text(.reasons))]
    NoCandidates {
        /// `free` or `lockj`.
        set: String,
        /// Usable poses found.
        found: usize,
        /// Needed.
        wanted: usize,
        /// Poses drawn.
        drawn: usize,
        /// Why the others were rejected, with counts.
        reasons: Vec<(String, usize)>,
    },
    /// Fewer photos asked for than the locked sets need.
    #[error("{photos} photos is too few: the four locked sets need {needed} ({per_set} each)")]
    TooFewPhotos {
        /// Asked for.
        photos: usize,
        /// Needed.
        needed: usize,
        /// Per locked set.
        per_set: usize,
    },
    /// The photos do not determine every unknown, or the camera prior is unusable.
    #[error("the refinement's bound: {0}")]
    Bound(#[from] legcal_refine::RefineError),
    /// The camera cannot be built.
    #[error("the camera: {0}")]
    Camera(String),
    /// No mechanism within `[plan] prior_tolerance` gives a bound for the photos.
    #[error("none of the {evaluated} mechanisms within [plan] prior_tolerance of the prior gives a bound for these photos")]
    NoBoundWithinTolerance {
        /// Mechanisms evaluated.
        evaluated: usize,
    },
}

fn reasons_text(reasons: &[(String, usize)]) -> String {
    if reasons.is_empty() {
        return "none".to_string();
    }
    reasons
        .iter()
        .take(4)
        .map(|(why, n)| format!("{n} {why}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A nominal camera from `[plan]`'s `image_size` and `focal_px`: principal point at the
/// centre, no distortion, the focal length known to `focal_rel_std` (fx and fy together) and
/// the principal point to `principal_std_px`.
pub fn nominal_camera(ranges: &PlanConfig) -> Result<CalibratedCamera, PlanError> {
    let (Some([w, h]), Some(f)) = (ranges.image_size, ranges.focal_px) else {
        return Err(PlanError::Camera(
            "[plan] has no image_size and focal_px, and no camera.json was given: add them (e.g. image_size = [1024, 768], focal_px = 780) or pass --camera camera.json".to_string(),
        ));
    };
    let (cx, cy) = ((f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0);
    let camera =
        Camera::new(w, h, f, f, cx, cy, &[0.0; 5]).map_err(|e| PlanError::Camera(e.to_string()))?;
    let n = camera.params().len();
    let mut covariance = DMatrix::zeros(n, n);
    let focal_var = (f * ranges.focal_rel_std).powi(2);
    for a in 0..2 {
        for b in 0..2 {
            covariance[(a, b)] = focal_var;
        }
    }
    covariance[(2, 2)] = ranges.principal_std_px.powi(2);
    covariance[(3, 3)] = ranges.principal_std_px.powi(2);
    CalibratedCamera::new(camera, Some(covariance)).map_err(|e| PlanError::Camera(e.to_string()))
}

/// What the plan should optimise.
#[derive(Clone, Debug)]
pub struct PlanOptions {
    /// Photos in the plan.
    pub photos: usize,
    /// Photos in each locked set at least (step 1 needs 2; the seeds are spread over the leg
    /// directions).
    pub lock_min: usize,
    /// Weight of each parameter in the criterion `max_i w_i std_i`.
    pub weights: [f64; 7],
    /// Free candidates drawn, and locked ones per actuator.
    pub candidates: (usize, usize),
    /// Seed of the candidates' draw.
    pub seed: u64,
}

impl PlanOptions {
    /// `photos` photos, 3 per locked set at least, every parameter weighted 1, 700 free and
    /// 100 locked candidates per actuator, seed 1.
    pub fn new(photos: usize) -> PlanOptions {
        PlanOptions {
            photos,
            lock_min: 3,
            weights: [1.0; 7],
            candidates: (700, 100),
            seed: 1,
        }
    }
}

/// A prediction for a set of photos.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// The identifiability diagnostics (std per parameter and why).
    pub diagnostics: Diagnostics,
    /// The criterion: the worst weighted std, m.
    pub criterion: f64,
    /// How the std falls with the number of photos: `(photos, std per parameter)`.
    pub curve: Vec<(usize, [f64; 7])>,
}

/// A plan: the photos to take and what they will give.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The photos, in the `legs.csv` layout (images `legs/0001.png` …), locked sets first.
    pub rows: Vec<LegRow>,
    /// The prediction.
    pub prediction: Prediction,
    /// The candidates it was chosen from (without their photos' information).
    pub drawn: usize,
    /// Usable candidates.
    pub usable: usize,
    /// Why the other poses drawn were rejected, with counts.
    pub rejected: Vec<(String, usize)>,
    /// Exchanges made after the greedy pass.
    pub swaps: usize,
}

/// The refinement's options for the prediction: widths free, the intrinsics with the
/// camera's covariance as prior (or held when it has none), the bound at `edge_noise_px`.
fn refine_options(setup: &Setup) -> Result<Options, PlanError> {
    let intrinsics = match setup.camera.covariance {
        Some(_) => Intrinsics::prior(&setup.camera)?,
        None => Intrinsics::Fixed,
    };
    let mut options = Options::new(
        setup.legs.clone(),
        setup.camera.camera.focal_px(),
        intrinsics,
    );
    options.crb_sigma_px = setup.edge_noise_px;
    options.huber_k = None;
    Ok(options)
}

/// The information of each photo about the refinement's unknowns at the setup's prior.
pub fn information(setup: &Setup, photos: &[Photo]) -> Result<PhotoInformation, PlanError> {
    let start = Start {
        params: setup.params,
        cam_from_base: setup.cam_from_base,
    };
    Ok(photo_information(photos, &start, &refine_options(setup)?)?)
}

/// The bound for `selected`, and the same with the intrinsics held.
fn prediction_of(
    information: &PhotoInformation,
    selected: &[usize],
    weights: &[f64; 7],
    curve: Vec<(usize, [f64; 7])>,
) -> Result<Prediction, PlanError> {
    let covariance = information.covariance(selected)?;
    let core: Vec<usize> = (0..information.unknowns.len())
        .filter(|&k| information.unknowns[k].starts_with("cam_") || k < 7)
        .collect();
    let mut held_info = information.prior.clone();
    for &p in selected {
        held_info += &information.photos[p];
    }
    let held_info = held_info.select_rows(&core).select_columns(&core);
    let held = held_info
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::from_element(core.len(), core.len(), f64::NAN));
    let diagnostics = diagnostics::diagnostics(&covariance, &held);
    let criterion = (0..7)
        .map(|i| weights[i] * diagnostics.std[i])
        .fold(0.0, f64::max);
    Ok(Prediction {
        diagnostics,
        criterion,
        curve,
    })
}

/// Seeds of one locked set: `count` candidates of `members` spread over the locked leg's
/// direction (farthest-point selection, the first the farthest from the mean).
fn spread(setup: &Setup, pool: &Pool, members: &[usize], leg: usize, count: usize) -> Vec<usize> {
    let direction = |c: usize| -> Vector3<f64> {
        let candidate = &pool.candidates[c];
        leg_directions(&setup.params, &candidate.photo.q, &candidate.pose)[leg]
    };
    let dirs: Vec<Vector3<f64>> = members.iter().map(|&c| direction(c)).collect();
    let mean = dirs.iter().sum::<Vector3<f64>>() / dirs.len().max(1) as f64;
    let mut chosen: Vec<usize> = Vec::new();
    while chosen.len() < count.min(members.len()) {
        let next = (0..members.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| {
                let d = if chosen.is_empty() {
                    (dirs[i] - mean).norm()
                } else {
                    chosen
                        .iter()
                        .map(|&c| (dirs[i] - dirs[c]).norm())
                        .fold(f64::MAX, f64::min)
                };
                (i, d)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((i, _)) = next else { break };
        chosen.push(i);
    }
    chosen.into_iter().map(|i| members[i]).collect()
}

/// Chooses `options.photos` photos from candidates drawn in the setup's ranges.
pub fn plan(setup: &Setup, options: &PlanOptions) -> Result<Plan, PlanError> {
    let needed = 4 * options.lock_min.max(2);
    if options.photos < needed {
        return Err(PlanError::TooFewPhotos {
            photos: options.photos,
            needed,
            per_set: options.lock_min.max(2),
        });
    }
    let pool = candidates::draw_pool(
        setup,
        options.candidates,
        (1, options.lock_min.max(2)),
        options.seed,
    )?;
    let photos: Vec<Photo> = pool.candidates.iter().map(|c| c.photo.clone()).collect();
    let information = information(setup, &photos)?;
    let evaluator =
        select::Evaluator::new(&information.photos, &information.prior, options.weights);
    let sets: Vec<PoseSet> = photos.iter().map(|p| p.set).collect();
    let mut seeds = Vec::new();
    for actuator in 0..4 {
        let members = pool.of_set(PoseSet::Lock(actuator));
        seeds.extend(spread(
            setup,
            &pool,
            &members,
            actuator,
            options.lock_min.max(2),
        ));
    }
    let allowed: Vec<usize> = (0..photos.len()).collect();
    let (mut chosen, curve) = select::greedy(&evaluator, &seeds, &allowed, options.photos);
    let lock_min = options.lock_min.max(2);
    let keep = |chosen: &[usize], position: usize, candidate: usize| -> bool {
        let leaving = sets[chosen[position]];
        if leaving == sets[candidate] || leaving == PoseSet::Free {
            return true;
        }
        chosen.iter().filter(|&&c| sets[c] == leaving).count() > lock_min
    };
    let swaps = select::exchange(&evaluator, &mut chosen, &allowed, 3, &keep);
    // Locked sets first, then free, each in the order chosen.
    chosen.sort_by_key(|&c| match sets[c] {
        PoseSet::Lock(j) => j,
        PoseSet::Free => 4,
    });
    let rows = chosen
        .iter()
        .enumerate()
        .map(|(k, &c)| LegRow {
            image: format!("legs/{:04}.png", k + 1),
            q: photos[c].q,
            set: photos[c].set,
        })
        .collect();
    let prediction = prediction_of(&information, &chosen, &options.weights, curve)?;
    Ok(Plan {
        rows,
        prediction,
        drawn: pool.drawn,
        usable: pool.candidates.len(),
        rejected: pool.rejected,
        swaps,
    })
}

/// The prediction for photos already chosen (`legs.csv` rows).
#[derive(Clone, Debug)]
pub struct Check {
    /// The prediction over the usable rows; its curve is the backward elimination's.
    pub prediction: Prediction,
    /// Rows a plan would not have chosen, and why: kept in the prediction with the bars they
    /// show (a photo whose plate the prior cannot place is left out).
    pub unusable: Vec<(String, Rejection)>,
    /// The photos that add least, least first, with the std left after removing each (and
    /// those before it).
    pub least_useful: Vec<(String, [f64; 7])>,
}

/// What the photos `rows` show at the setup's parameters: the photos whose plate the
/// parameters place (with the bars they show), and the rows a plan would not have chosen, with
/// why.
fn photos_of(setup: &Setup, rows: &[LegRow]) -> (Vec<Photo>, Vec<(String, Rejection)>) {
    let mut photos = Vec::new();
    let mut unusable = Vec::new();
    for row in rows {
        match candidates::check_encoders(setup, &row.q, row.set, &row.image, false) {
            Ok((photo, why)) => {
                photos.push(photo);
                if let Some(why) = why {
                    unusable.push((row.image.clone(), why));
                }
            }
            Err(why) => unusable.push((row.image.clone(), why)),
        }
    }
    (photos, unusable)
}

/// Predicts the bound of the photos `rows` (and the photos that add least).
pub fn check(setup: &Setup, rows: &[LegRow], weights: &[f64; 7]) -> Result<Check, PlanError> {
    let (photos, unusable) = photos_of(setup, rows);
    let information = information(setup, &photos)?;
    let all: Vec<usize> = (0..photos.len()).collect();
    let evaluator = select::Evaluator::new(&information.photos, &information.prior, *weights);
    let removable = |left: &[usize], p: usize| -> bool {
        let set = photos[left[p]].set;
        set == PoseSet::Free || left.iter().filter(|&&c| photos[c].set == set).count() > 2
    };
    let floor = 8.min(photos.len());
    let removed = select::least_useful(&evaluator, &all, floor, &removable);
    let mut curve: Vec<(usize, [f64; 7])> =
        vec![(photos.len(), evaluator.std(&evaluator.total(&all)))];
    for (k, (_, std)) in removed.iter().enumerate() {
        curve.push((photos.len() - k - 1, *std));
    }
    curve.reverse();
    let prediction = prediction_of(&information, &all, weights, curve)?;
    Ok(Check {
        prediction,
        unusable,
        least_useful: removed
            .into_iter()
            .map(|(c, std)| (photos[c].image.clone(), std))
            .collect(),
    })
}

/// The predicted std of a set of photos over mechanisms within the prior's tolerance.
#[derive(Clone, Debug, PartialEq)]
pub struct ToleranceRange {
    /// The half-widths, m (`[plan] prior_tolerance`).
    pub tolerance: [f64; 7],
    /// The smallest and largest std of each parameter over the mechanisms evaluated, m.
    pub min: [f64; 7],
    /// See `min`.
    pub max: [f64; 7],
    /// Mechanisms evaluated (the box's corners and the prior).
    pub evaluated: usize,
    /// Mechanisms at which the photos give no bound (too few of them placed and in view, a
    /// singular or non-finite bound); left out of `min` and `max`. At the others, a photo whose
    /// plate the mechanism cannot place is left out of that mechanism's bound.
    pub failed: usize,
}

impl ToleranceRange {
    /// ` (N left out: …)` when some mechanisms gave no bound, else nothing: to follow a
    /// sentence about the range.
    pub fn left_out(&self) -> String {
        if self.failed == 0 {
            return String::new();
        }
        format!(
            " ({} left out: the photos give no bound there)",
            self.failed
        )
    }
}

/// The std of the photos `rows` (`legs.csv` rows: encoder readings, which a mechanism other
/// than the prior turns into other poses) at the prior and at every corner of the box
/// `prior ± tolerance` (2ᵏ corners for k parameters with a tolerance): the bound depends on
/// where the plate truly goes (`docs/plan.md`). A smooth function's extremes over a box are
/// mostly at its corners; between them it is not searched.
pub fn tolerance_range(setup: &Setup, rows: &[LegRow]) -> Result<ToleranceRange, PlanError> {
    let tolerance = setup.ranges.prior_tolerance.unwrap_or([0.0; 7]);
    let varied: Vec<usize> = (0..7).filter(|&i| tolerance[i] > 0.0).collect();
    let prior = setup.params.to_array();
    let mut range = ToleranceRange {
        tolerance,
        min: [f64::INFINITY; 7],
        max: [0.0; 7],
        evaluated: 0,
        failed: 0,
    };
    // Corner `k` takes `+tolerance` on the parameters whose bit is set; the last is the prior.
    let corners = if varied.is_empty() {
        0
    } else {
        1usize << varied.len()
    };
    // The mechanisms are independent: evaluated in parallel, folded in order.
    let stds: Vec<Option<[f64; 7]>> = (0..=corners)
        .into_par_iter()
        .map(|k| {
            let mut params = prior;
            if k < corners {
                for (bit, &i) in varied.iter().enumerate() {
                    let sign = if (k >> bit) & 1 == 1 { 1.0 } else { -1.0 };
                    params[i] += sign * tolerance[i];
                }
            }
            let mut at = setup.clone();
            at.params = Params::from_array(params);
            let (photos, _) = photos_of(&at, rows);
            let all: Vec<usize> = (0..photos.len()).collect();
            let covariance = information(&at, &photos)
                .and_then(|info| Ok(info.covariance(&all)?))
                .ok()?;
            let std: [f64; 7] = std::array::from_fn(|i| covariance[(i, i)].sqrt());
            std.iter().all(|s| s.is_finite()).then_some(std)
        })
        .collect();
    for std in stds {
        range.evaluated += 1;
        let Some(std) = std else {
            range.failed += 1;
            continue;
        };
        for (i, s) in std.iter().enumerate() {
            range.min[i] = range.min[i].min(*s);
            range.max[i] = range.max[i].max(*s);
        }
    }
    if range.failed == range.evaluated {
        return Err(PlanError::NoBoundWithinTolerance {
            evaluated: range.evaluated,
        });
    }
    Ok(range)
}

/// The seven parameters' names and a std table in mm (for the command line).
pub fn std_table_mm(columns: &[(&str, [f64; 7])]) -> String {
    let mut text = format!("{:<5}", "param");
    for (name, _) in columns {
        text.push_str(&format!(" {name:>14}"));
    }
    text.push('\n');
    for (i, name) in PARAM_NAMES.iter().enumerate() {
        text.push_str(&format!("{name:<5}"));
        for (_, values) in columns {
            text.push_str(&format!(" {:>14.4}", values[i] * 1e3));
        }
        text.push('\n');
    }
    text
}
