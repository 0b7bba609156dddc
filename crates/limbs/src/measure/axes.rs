//! The bars' axes from their limb lines, parallelogram by parallelogram, each checked
//! against the prior.

use legcal_model::{Bar, Side};

use crate::axis::{self, Axis};
use crate::fine::LimbLine;
use crate::predict::{BarPrediction, Prior};
use crate::{BarMeasurement, PhotoMeasurement, PRIOR_ANGLE_DEG, PRIOR_DISTANCE_M};

/// A gross check of a measured axis against the prior: it must pass within
/// `PRIOR_DISTANCE_M` of the predicted one at the bar's middle and point within
/// `PRIOR_ANGLE_DEG` of it; else the search took something else for the bar (a cable on the
/// floor has a bar's width in the photo but not its depth). `Err` with the reason.
fn check_against_prior(
    prediction: &BarPrediction,
    axis: &Axis,
    prior: &Prior,
) -> Result<(), String> {
    let middle = prediction.top_in_cam + prediction.u_in_cam * (prior.params.l / 2.0);
    let offset = middle.coords - axis.point;
    let distance = (offset - axis.u * offset.dot(&axis.u)).norm();
    let angle = axis
        .u
        .dot(&prediction.u_in_cam)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    if distance > PRIOR_DISTANCE_M || angle > PRIOR_ANGLE_DEG {
        return Err(format!(
            "left out: the measured axis is {:.0} mm and {angle:.1}° from the prior's; something else was taken for the bar",
            distance * 1e3
        ));
    }
    Ok(())
}

/// How many edge points both limb lines used.
fn points_used(limbs: &[LimbLine; 2]) -> usize {
    limbs[0].points_used + limbs[1].points_used
}

/// The RMS of both limbs' edge points' distances to their lines, px.
fn edge_rms_px(limbs: &[LimbLine; 2]) -> f64 {
    ((limbs[0].rms_px.powi(2) * limbs[0].points_used as f64
        + limbs[1].rms_px.powi(2) * limbs[1].points_used as f64)
        / points_used(limbs) as f64)
        .sqrt()
}

/// The axes of leg `leg`'s two bars (`plus`, `minus`: their indices in `predicted`) from
/// their limb lines, into `out.bars`, or why not into `out.missing`.
fn parallelogram(
    leg: usize,
    [plus, minus]: [usize; 2],
    predicted: &[BarPrediction],
    lines: &[Option<[LimbLine; 2]>],
    prior: &Prior,
    out: &mut PhotoMeasurement,
) {
    let hint = predicted[plus].u_in_cam;
    let pair = [
        lines[plus].as_ref().map(|l| [&l[0], &l[1]]),
        lines[minus].as_ref().map(|l| [&l[0], &l[1]]),
    ];
    let results = axis::axes(&pair, prior.legs.bar_radius, &hint);
    for (k, (b, side)) in [(plus, Side::Plus), (minus, Side::Minus)]
        .into_iter()
        .enumerate()
    {
        let (Some((axis, covariance)), Some(limbs)) = (results[k], lines[b].clone()) else {
            if lines[b].is_some() {
                out.missing
                    .push((Bar::new(leg, side), "the limb planes are parallel".into()));
            }
            continue;
        };
        if let Err(reason) = check_against_prior(&predicted[b], &axis, prior) {
            out.missing.push((Bar::new(leg, side), reason));
            continue;
        }
        out.bars.push(BarMeasurement {
            leg,
            side,
            u: axis.u,
            point: axis.point,
            covariance,
            edge_rms_px: edge_rms_px(&limbs),
            n_points: points_used(&limbs),
            limbs,
        });
    }
}

/// Every leg's bar axes from the bars' limb lines (in the prediction's order), into
/// `out.bars`, or why not into `out.missing`.
pub(super) fn axes(
    predicted: &[BarPrediction],
    lines: &[Option<[LimbLine; 2]>],
    prior: &Prior,
    out: &mut PhotoMeasurement,
) {
    for leg in 0..4 {
        let index = |side: Side| {
            predicted
                .iter()
                .position(|p| p.leg == leg && p.side == side)
        };
        if let (Some(plus), Some(minus)) = (index(Side::Plus), index(Side::Minus)) {
            parallelogram(leg, [plus, minus], predicted, lines, prior, out);
        }
    }
}
