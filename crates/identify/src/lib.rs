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

pub mod plan;
pub mod step1;
pub mod step2;
pub mod step34;
pub mod uncertainty;

use legcal_dataset::{Photo, Warning};
use legcal_model::frames::cam_from_base_from_axes;
use legcal_model::Params;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

pub use plan::{lock_groups, plan, LockGroup, Plan, Reading, LOCK_TOLERANCE_M};

/// Why the identification cannot run on these observations. Each variant names the actuator,
/// photos or quantity at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error("no photo with set lock{actuator}: step 1 needs at least 2 photos with actuator {actuator} locked while the others move")]
    NoLockSet { actuator: usize },
    #[error("set lock{actuator} holds one photo ({image}): step 1 needs at least 2 photos with actuator {actuator} locked")]
    LockSetTooSmall { actuator: usize, image: String },
    #[error("set lock{actuator} is not locked: q{actuator} takes {positions} values from {low:.6} to {high:.6} m, and {image} (q{actuator} = {q:.6} m) shares its value with no other lock{actuator} photo (within 10 µm); fix its set or its encoder reading")]
    LockNotHeld {
        actuator: usize,
        image: String,
        q: f64,
        low: f64,
        high: f64,
        positions: usize,
    },
    #[error("actuator {actuator} locked at q{actuator} = {q_locked:.6} m: leg {actuator}'s side {side:+} bar is seen in {seen} of its photos ({}), step 1 needs at least 2", images.join(", "))]
    TooFewBarsInGroup {
        actuator: usize,
        q_locked: f64,
        side: i8,
        seen: usize,
        images: Vec<String>,
    },
    #[error("actuator {actuator} locked at q{actuator} = {q_locked:.6} m: the side {side:+} bar axes are (nearly) parallel, so they pin down no joint centre; move the plate further between these photos ({})", images.join(", "))]
    DegenerateLockGroup {
        actuator: usize,
        q_locked: f64,
        side: i8,
        images: Vec<String>,
    },
    #[error("step 1 cannot find the rails: {reason}")]
    DegenerateRails { reason: String },
    #[error("step 2 is degenerate: {reason}")]
    DegenerateStep2 { reason: String },
    #[error("step 3 needs at least 2 photos with both legs of a pair seen (legs 1–2: {pair_a}, legs 3–4: {pair_b})")]
    TooFewPosesForLength { pair_a: usize, pair_b: usize },
    #[error("step 3 cannot find L: {reason}")]
    DegenerateLength { reason: String },
    #[error("step 4 needs photos with both legs of a pair (for S: {s_values}) and legs 1, 3 or 2, 4 (for D: {d_values}) seen")]
    TooFewPosesForPlate { s_values: usize, d_values: usize },
}

/// The report of the four steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FourStepReport {
    pub step1: step1::Step1Report,
    pub step2: step2::Step2Report,
    pub step3: step34::Step3Report,
    pub step4: step34::Step4Report,
}

/// The four-step estimate.
#[derive(Clone, Debug)]
pub struct FourStep {
    pub params: Params,
    /// The base frame in the camera frame (origin `A1⁰`).
    pub cam_from_base: Isometry3<f64>,
    pub report: FourStepReport,
}

/// Runs the paper's four steps on planned photos.
pub fn four_step_planned(photos: &[Photo], plan: &Plan) -> Result<FourStep, IdentifyError> {
    let s1 = step1::step1(photos, &plan.groups)?;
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
