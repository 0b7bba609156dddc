//! Kinematic identification of the I4 from bar axes and encoder readings.
//!
//! Consumes the checked photos of `axes.json` (bar axes in the camera frame, encoder readings,
//! pose sets) and knows nothing of images. The paper's four steps (Renaud et al. 2004, Table 1):
//!
//! 1. [`step1`]: joint centres `A_j⁰` and the base axes in the camera frame (eqs. 2–3);
//! 2. [`step2`]: `(q02, q03, q04, H)` from scalar-product invariance (eqs. 4–5);
//! 3. [`step34::step3`]: `L` from the invariance of `|B1B2|`, `|B3B4|` (eqs. 6–7);
//! 4. [`step34::step4`]: `S`, then `D` from the corrected eq. (8).
//!
//! [`four_step`] runs them and returns the parameters, `cam_from_base`, and a report per step.
//! [`uncertainty::propagate`] turns the axes' covariances into parameter standard deviations.
//! The math is in `docs/math/identification.md`.

#![warn(missing_docs)]

pub mod plan;
pub mod step1;
pub mod step2;
pub mod step34;
pub mod uncertainty;

use legcal_dataset::{Photo, Warning};
use legcal_model::frames::cam_from_base_from_axes;
use legcal_model::{Params, Side};
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

pub use plan::{lock_groups, plan, plan_with_legs, LockGroup, Plan, Reading, LOCK_TOLERANCE_M};

/// Why the identification cannot run on these observations. Each variant names the actuator,
/// photos or quantity at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// No photo has the set `lockj` of an actuator.
    #[error("no photo with set lock{actuator}: step 1 needs at least 2 photos with actuator {actuator} locked while the others move")]
    NoLockSet {
        /// The actuator, 1-based.
        actuator: usize,
    },
    /// An actuator's lock set holds a single photo.
    #[error("set lock{actuator} holds one photo ({image}): step 1 needs at least 2 photos with actuator {actuator} locked")]
    LockSetTooSmall {
        /// The actuator, 1-based.
        actuator: usize,
        /// That photo's file name.
        image: String,
    },
    /// A photo of a lock set shares its locked encoder reading with no other photo of the set.
    #[error("set lock{actuator} is not locked: q{actuator} takes {positions} values from {low:.6} to {high:.6} m, and {image} (q{actuator} = {q:.6} m) shares its value with no other lock{actuator} photo (within 10 µm); fix its set or its encoder reading")]
    LockNotHeld {
        /// The actuator, 1-based.
        actuator: usize,
        /// The photo alone at its reading.
        image: String,
        /// Its reading of the locked actuator (m).
        q: f64,
        /// The set's lowest reading of that actuator (m).
        low: f64,
        /// The set's highest reading (m).
        high: f64,
        /// How many distinct lock positions the set holds.
        positions: usize,
    },
    /// A bar of the locked leg is seen in fewer than 2 photos of its lock group.
    #[error("actuator {actuator} locked at q{actuator} = {q_locked:.6} m: leg {actuator}'s side {side} bar is seen in {seen} of its photos and its other bar in {other_seen} ({}), step 1 needs at least 2 (of this bar, or, with i4.toml's bar spacing, of either): take more photos with actuator {actuator} locked and leg {actuator} in view", images.join(", "))]
    TooFewBarsInGroup {
        /// The actuator (and leg), 1-based.
        actuator: usize,
        /// The group's locked encoder reading (m).
        q_locked: f64,
        /// The bar's side.
        side: Side,
        /// In how many of the group's photos the bar is seen.
        seen: usize,
        /// In how many the other bar of the leg is seen.
        other_seen: usize,
        /// The group's photos.
        images: Vec<String>,
    },
    /// A lock group's bar axes are nearly parallel: they determine no joint centre.
    #[error("actuator {actuator} locked at q{actuator} = {q_locked:.6} m: the side {side} bar axes are (nearly) parallel, so they pin down no joint centre; move the plate further between these photos ({})", images.join(", "))]
    DegenerateLockGroup {
        /// The actuator (and leg), 1-based.
        actuator: usize,
        /// The group's locked encoder reading (m).
        q_locked: f64,
        /// The bar's side.
        side: Side,
        /// The group's photos.
        images: Vec<String>,
    },
    /// Step 1's joint centres do not determine the base axes.
    #[error("step 1 cannot find the rails: {reason}")]
    DegenerateRails {
        /// What is degenerate.
        reason: String,
    },
    /// Step 2's system has no unique solution.
    #[error("step 2 is degenerate: {reason}")]
    DegenerateStep2 {
        /// What is degenerate.
        reason: String,
    },
    /// Too few photos see both legs of a pair for step 3.
    #[error("step 3 needs at least 2 photos with both legs of a pair seen (legs 1–2: {pair_a}, legs 3–4: {pair_b})")]
    TooFewPosesForLength {
        /// Photos with legs 1 and 2 seen (in step 3: pairs of such photos).
        pair_a: usize,
        /// The same for legs 3 and 4.
        pair_b: usize,
    },
    /// Step 3's cost has no usable minimum in `L`.
    #[error("step 3 cannot find L: {reason}")]
    DegenerateLength {
        /// Why.
        reason: String,
    },
    /// Too few photos for step 4's `S` or `D`.
    #[error("step 4 needs photos with both legs of a pair (for S: {s_values}) and legs 1, 3 or 2, 4 (for D: {d_values}) seen")]
    TooFewPosesForPlate {
        /// Values of `S` available (photos with both legs of a pair seen).
        s_values: usize,
        /// Values of `D` available (photos with legs 1, 3 or 2, 4 seen).
        d_values: usize,
    },
}

/// The report of the four steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FourStepReport {
    /// Joint centres and base axes.
    pub step1: step1::Step1Report,
    /// Encoder offsets and `H`.
    pub step2: step2::Step2Report,
    /// `L`.
    pub step3: step34::Step3Report,
    /// `S` and `D`.
    pub step4: step34::Step4Report,
}

/// The four-step estimate.
#[derive(Clone, Debug)]
pub struct FourStep {
    /// The seven parameters (m).
    pub params: Params,
    /// The base frame in the camera frame (origin `A1⁰`).
    pub cam_from_base: Isometry3<f64>,
    /// Each step's report.
    pub report: FourStepReport,
}

/// Runs the paper's four steps on planned photos.
pub fn four_step_planned(photos: &[Photo], plan: &Plan) -> Result<FourStep, IdentifyError> {
    let s1 = step1::step1(photos, &plan.groups, plan.legs.as_ref())?;
    let s2 = step2::step2(&s1.a0_in_cam)?;
    let (l, step3_report) = step34::step3(photos, &s1)?;
    let (s, d, step4_report) = step34::step4(photos, &s1, s2.h, l)?;
    let cam_from_base =
        cam_from_base_from_axes(s1.x_b_in_cam, s1.y_b_in_cam, s1.z_b_in_cam, s1.a0_in_cam[0]);
    Ok(FourStep {
        params: Params {
            h: s2.h,
            q02: s2.q02,
            q03: s2.q03,
            q04: s2.q04,
            s,
            d,
            l,
        },
        cam_from_base,
        report: FourStepReport {
            step1: s1.report,
            step2: s2.report,
            step3: step3_report,
            step4: step4_report,
        },
    })
}

/// Checks the photos, then runs the four steps. Returns the estimate and the warnings.
pub fn four_step(photos: &[Photo]) -> Result<(FourStep, Vec<Warning>), IdentifyError> {
    let (plan, warnings) = plan::plan(photos)?;
    Ok((four_step_planned(photos, &plan)?, warnings))
}
