//! The bars' axes from their limb lines, parallelogram by parallelogram, each checked
//! against the prior.

use legcal_model::{Bar, Side};
use nalgebra::{Vector2, Vector3};

use crate::axis::{self, Axis};
use crate::fine::LimbLine;
use crate::predict::{BarPrediction, Prior};
use crate::{BarMeasurement, PhotoMeasurement, PRIOR_ANGLE_DEG, PRIOR_DISTANCE_M};

/// A gross check of a measured bar against the prior, on what the photo measures: the plane
/// through the optical centre and the bar's centre line (the bisector of its limb planes),
/// which its apparent width does not move. The plane must pass within `PRIOR_DISTANCE_M` of
/// the prior's bar middle (measured across the line of sight at the prior's depth) and its
/// line in the image turn within `PRIOR_ANGLE_DEG` of the prior's; else the search took something else for the
/// bar. The depth of the measured axis, which comes from the width, decides nothing: a bar
/// whose width is misread (shading, backdrop, blur) keeps its centre line. `Err` with the
/// reason.
fn check_against_prior(
    prediction: &BarPrediction,
    axis: &Axis,
    prior: &Prior,
) -> Result<(), String> {
    let middle = prior_middle(prediction, prior);
    let (Some(measured), Some(predicted)) = (
        centre_plane(axis),
        middle.cross(&prediction.u_in_cam).try_normalize(1e-12),
    ) else {
        return Err("left out: the bar's axis passes through the optical centre".to_string());
    };
    // The prior's middle's distance from the measured plane: across the line of sight there.
    let distance = measured.dot(&middle).abs();
    // The angle between the two lines in the image: between the planes' traces on it.
    let trace = |n: &Vector3<f64>| Vector2::new(n.x, n.y).try_normalize(1e-12);
    let angle = match (trace(&measured), trace(&predicted)) {
        (Some(a), Some(b)) => a.dot(&b).abs().clamp(0.0, 1.0).acos().to_degrees(),
        _ => 90.0,
    };
    if distance > PRIOR_DISTANCE_M || angle > PRIOR_ANGLE_DEG {
        return Err(format!(
            "left out: the measured centre line is {:.0} mm (at the prior's depth) and {angle:.1}° from the prior's; something else was taken for the bar",
            distance * 1e3
        ));
    }
    Ok(())
}

/// The prior's middle of the bar `prediction` (camera frame, m).
fn prior_middle(prediction: &BarPrediction, prior: &Prior) -> Vector3<f64> {
    prediction.top_in_cam.coords + prediction.u_in_cam * (prior.params.l / 2.0)
}

/// The unit normal of the plane through the optical centre and the measured axis (its centre
/// line); `None` for an axis through the optical centre.
fn centre_plane(axis: &Axis) -> Option<Vector3<f64>> {
    axis.point.cross(&axis.u).try_normalize(1e-12)
}

/// The measured bar must lie nearer its own predicted place than the other bar of its leg's:
/// the two are parallel, a spacing apart, and a search that found only one of them (the leg
/// nearly edge-on, one bar behind the other, or one lost in the floor's texture) can take it
/// for either. Such a bar is left out (reported missing) rather than given to the wrong side:
/// a bar measured on the other's place is wrong data the refinement cannot tell from a
/// bad parameter.
fn check_own_side(
    prediction: &BarPrediction,
    partner: &BarPrediction,
    axis: &Axis,
    prior: &Prior,
) -> Result<(), String> {
    let Some(measured) = centre_plane(axis) else {
        return Ok(()); // left out by the gross check already
    };
    // Each prior middle's distance from the measured plane, across the line of sight there.
    let [own, other] = [prediction, partner].map(|p| measured.dot(&prior_middle(p, prior)).abs());
    if other < own {
        return Err(format!(
            "left out: the measured centre line is nearer where the other bar of its leg is predicted ({:.0} mm) than its own place ({:.0} mm); the search may have taken one bar for the other",
            other * 1e3,
            own * 1e3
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
        // Only from a refined prior, which predicts each bar to a fraction of the spacing:
        // the a-priori one can be off by more (and the first look's refinement leaves out a
        // bar on the wrong side as an outlier, which sends its photo to the second look).
        let partner = if k == 0 { minus } else { plus };
        if prior.refined {
            if let Err(reason) = check_own_side(&predicted[b], &predicted[partner], &axis, prior) {
                out.missing.push((Bar::new(leg, side), reason));
                continue;
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use legcal_model::{LegGeometry, Params};
    use nalgebra::{Isometry3, Point3, Rotation3};

    /// A bar 1 m in front of the camera, across the view, and the prior that predicts it.
    fn predicted() -> (BarPrediction, Prior) {
        let params = Params::from_array([0.5, 1.57, 1.22, 2.79, 0.16, 0.16, 1.0]);
        let prediction = BarPrediction {
            leg: 0,
            side: Side::Plus,
            top_in_cam: Point3::new(-0.5, 0.1, 1.0),
            u_in_cam: Vector3::x(),
            stations: Vec::new(),
        };
        let prior = Prior {
            params,
            legs: LegGeometry::paper_like(),
            cam_from_base: Isometry3::identity(),
            refined: false,
        };
        (prediction, prior)
    }

    /// The axis through `middle` along `u`, as the measurement reports it.
    fn axis_through(middle: Vector3<f64>, u: Vector3<f64>) -> Axis {
        let point = middle - u * middle.dot(&u);
        Axis { u, point }
    }

    #[test]
    fn a_bar_whose_depth_is_far_off_keeps_its_centre_line_and_passes() {
        // Its width misread by 40 %: the axis 400 mm deeper along the same plane through the
        // optical centre (the regression: such bars were left out by their depth).
        let (prediction, prior) = predicted();
        let middle = Vector3::new(0.0, 0.1, 1.0);
        let axis = axis_through(middle * 1.4, Vector3::x());
        assert_eq!(check_against_prior(&prediction, &axis, &prior), Ok(()));
    }

    #[test]
    fn a_bar_measured_where_the_other_bar_of_its_leg_is_predicted_is_left_out() {
        // The other bar 80 mm beside it, parallel: a search that found only that one and
        // gave it to this side passes the gross check (80 mm, 0°) but not this one.
        let (prediction, prior) = predicted();
        let partner = BarPrediction {
            side: Side::Minus,
            top_in_cam: prediction.top_in_cam + Vector3::new(0.0, 0.08, 0.0),
            ..prediction.clone()
        };
        let middle = Vector3::new(0.0, 0.1, 1.0);
        let own = axis_through(middle, Vector3::x());
        assert_eq!(check_own_side(&prediction, &partner, &own, &prior), Ok(()));
        // 30 mm off towards the partner is still its own.
        let near = axis_through(middle + Vector3::new(0.0, 0.03, 0.0), Vector3::x());
        assert_eq!(check_own_side(&prediction, &partner, &near, &prior), Ok(()));
        let taken = axis_through(middle + Vector3::new(0.0, 0.08, 0.0), Vector3::x());
        assert_eq!(check_against_prior(&prediction, &taken, &prior), Ok(()));
        let error = check_own_side(&prediction, &partner, &taken, &prior).unwrap_err();
        assert!(
            error.contains("nearer where the other bar of its leg is predicted (0 mm) than its own place (79 mm)"),
            "{error}"
        );
    }

    #[test]
    fn a_centre_line_far_across_the_line_of_sight_or_turned_is_left_out() {
        let (prediction, prior) = predicted();
        let shifted = axis_through(Vector3::new(0.0, 0.1 + 0.25, 1.0), Vector3::x());
        let error = check_against_prior(&prediction, &shifted, &prior).unwrap_err();
        // 250 mm across at 1 m, seen from the plane tilted by the shift: 236 mm, 0° turned.
        assert!(
            error.contains("236 mm") && error.contains(" 0.0°"),
            "{error}"
        );
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 15f64.to_radians());
        let turned = axis_through(Vector3::new(0.0, 0.1, 1.0), turn * Vector3::x());
        let error = check_against_prior(&prediction, &turned, &prior).unwrap_err();
        assert!(
            error.contains(" 0 mm") && error.contains("15.0°"),
            "{error}"
        );
    }
}
