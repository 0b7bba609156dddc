//! A bar's axis from its two limb planes (known radius), alone or with the other bar of its
//! parallelogram, with a 6×6 covariance over `(u, point)`.
//!
//! With the unit plane normals `n1, n2` oriented towards the bar (`docs/math/limbs.md`):
//! `u = n1 × n2 / |n1 × n2|`, `X0 = 2r (n1 + n2) / |n1 + n2|²`. For a parallelogram the two bars
//! share `u`: it is the direction most nearly orthogonal to all four normals (least singular
//! vector of the stacked normals, each weighted by its precision), and each limb plane is turned
//! to contain `u` about the ray through the middle of its measured stretch (`n' ∝ m × u`), where
//! the photo pins it, before the closed form. (Projecting the normals on the plane ⊥ `u`
//! instead turns each plane about the line through the camera ⊥ `u` in it, near `X0`, which
//! lies 0.3–1.2 m from the bar's visible part on the renders: that moved the axis there by the
//! single bar's tilt error times the lever, 3.2 mm in depth on the sample where the single
//! bar's own closed form is 1.1 mm off.) Covariances: first order, by numerical
//! differentiation with respect to each normal's two tangent directions.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};

use crate::fine::LimbLine;

/// An axis in the camera frame.
#[derive(Clone, Copy, Debug)]
pub struct Axis {
    /// Unit direction.
    pub u: Vector3<f64>,
    /// The axis's point nearest the optical centre, m.
    pub point: Vector3<f64>,
}

/// Closed form of one bar from its two normals, `u` towards `direction_hint`.
pub fn axis_from_normals(
    n1: &Vector3<f64>,
    n2: &Vector3<f64>,
    r: f64,
    direction_hint: &Vector3<f64>,
) -> Option<Axis> {
    let cross = n1.cross(n2);
    if cross.norm() < 1e-9 {
        return None;
    }
    let mut u = cross.normalize();
    if u.dot(direction_hint) < 0.0 {
        u = -u;
    }
    let sum = n1 + n2;
    let point = sum * (2.0 * r / sum.norm_squared());
    Some(Axis { u, point })
}

/// The shared direction of a parallelogram from all its normals and their weights.
fn shared_direction(normals: &[(Vector3<f64>, f64)], hint: &Vector3<f64>) -> Option<Vector3<f64>> {
    let mut m = Matrix3::zeros();
    for (n, w) in normals {
        m += n * n.transpose() * *w;
    }
    let eigen = m.symmetric_eigen();
    let k = eigen.eigenvalues.imin();
    let mut u: Vector3<f64> = eigen.eigenvectors.column(k).into_owned();
    if u.dot(hint) < 0.0 {
        u = -u;
    }
    Some(u)
}

/// Axes of a parallelogram's bars, each from its pair of limb lines (either may be missing).
/// Both present: the joint estimate; one: the closed form of that bar.
pub fn axes(
    bars: &[Option<[&LimbLine; 2]>; 2],
    r: f64,
    hint: &Vector3<f64>,
) -> [Option<(Axis, Matrix6<f64>)>; 2] {
    let present: Vec<[&LimbLine; 2]> = bars.iter().flatten().copied().collect();
    if present.is_empty() {
        return [None, None];
    }
    let joint = present.len() == 2;
    // Parameters: two tangent coordinates per normal, in the order of `present`.
    let base: Vec<Vector3<f64>> = present
        .iter()
        .flat_map(|p| [p[0].normal, p[1].normal])
        .collect();
    let tangents: Vec<[Vector3<f64>; 2]> = base
        .iter()
        .map(|n| {
            let helper = if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let t1 = n.cross(&helper).normalize();
            [t1, n.cross(&t1)]
        })
        .collect();
    // The ray through the middle of each limb's measured stretch (undistorted normalized
    // coordinates): where the photo pins the plane.
    let middles: Vec<Vector3<f64>> = present
        .iter()
        .flat_map(|p| {
            p.map(|l| {
                let m = (l.ends[0] + l.ends[1]) / 2.0;
                Vector3::new(m.x, m.y, 1.0)
            })
        })
        .collect();
    let weights: Vec<f64> = present
        .iter()
        .flat_map(|p| {
            p.iter()
                .map(|l| 1.0 / l.covariance.trace().max(1e-18))
                .collect::<Vec<_>>()
        })
        .collect();
    let solve = |normals: &[Vector3<f64>]| -> Option<Vec<Axis>> {
        if joint {
            let weighted: Vec<(Vector3<f64>, f64)> = normals
                .iter()
                .copied()
                .zip(weights.iter().copied())
                .collect();
            let u = shared_direction(&weighted, hint)?;
            // Each plane turned to contain u about its middle ray m: n' ∝ m × u, on n's side.
            let turn = |k: usize| {
                let n = &normals[k];
                let m = middles[k] - n * n.dot(&middles[k]);
                let turned = m.cross(&u);
                let turned = if turned.dot(n) < 0.0 { -turned } else { turned };
                turned.try_normalize(1e-12).unwrap_or(*n)
            };
            (0..2)
                .map(|b| {
                    let (n1, n2) = (turn(2 * b), turn(2 * b + 1));
                    let sum = n1 + n2;
                    Some(Axis {
                        u,
                        point: sum * (2.0 * r / sum.norm_squared()),
                    })
                })
                .collect()
        } else {
            Some(vec![axis_from_normals(&normals[0], &normals[1], r, hint)?])
        }
    };
    let Some(nominal) = solve(&base) else {
        return [None, None];
    };
    let parameters = 2 * base.len();
    let mut jacobians = vec![SMatrix::<f64, 6, 8>::zeros(); nominal.len()];
    let h = 1e-7;
    for k in 0..parameters {
        let (which, t) = (k / 2, k % 2);
        let mut perturbed = base.clone();
        perturbed[which] = (base[which] + tangents[which][t] * h).normalize();
        let Some(moved) = solve(&perturbed) else {
            return [None, None];
        };
        for (b, (a0, a1)) in nominal.iter().zip(&moved).enumerate() {
            let mut column = [0.0; 6];
            for i in 0..3 {
                column[i] = (a1.u[i] - a0.u[i]) / h;
                column[3 + i] = (a1.point[i] - a0.point[i]) / h;
            }
            for (i, v) in column.iter().enumerate() {
                jacobians[b][(i, k)] = *v;
            }
        }
    }
    // Covariance of the tangent coordinates of each normal.
    let mut parameter_cov = SMatrix::<f64, 8, 8>::zeros();
    for which in 0..base.len() {
        let line = present[which / 2][which % 2];
        for a in 0..2 {
            for b in 0..2 {
                parameter_cov[(2 * which + a, 2 * which + b)] =
                    tangents[which][a].dot(&(line.covariance * tangents[which][b]));
            }
        }
    }
    let mut out: [Option<(Axis, Matrix6<f64>)>; 2] = [None, None];
    let mut next = 0;
    for (slot, bar) in bars.iter().enumerate() {
        if bar.is_some() {
            let j = jacobians[next];
            let cov: Matrix6<f64> = j * parameter_cov * j.transpose();
            out[slot] = Some((nominal[next], cov));
            next += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit, Vector2};

    /// The two limb lines of a bar (axis point nearest the camera `x0`, direction `u`) seen
    /// over `s` from `stretch.0` to `stretch.1` m along the axis from `x0`.
    fn limb_lines(x0: Vector3<f64>, u: Vector3<f64>, r: f64, stretch: (f64, f64)) -> [LimbLine; 2] {
        let d = x0.norm();
        let (e, v) = (x0 / d, u.cross(&(x0 / d)));
        [1.0, -1.0].map(|side| {
            let normal = e * (r / d) + v * (side * (1.0 - (r / d).powi(2)).sqrt());
            let at = |s: f64| {
                let t = x0 + u * s - normal * r;
                Vector2::new(t.x / t.z, t.y / t.z)
            };
            LimbLine {
                normal,
                covariance: (Matrix3::identity() - normal * normal.transpose()) * 1e-8,
                rms_px: 0.1,
                points_used: 100,
                ends: [at(stretch.0), at(stretch.1)],
                points_px: Vec::new(),
            }
        })
    }

    /// Distance from the axis `a` to the point `p`, m.
    fn distance(a: &Axis, p: &Vector3<f64>) -> f64 {
        let d = p - a.point;
        (d - a.u * d.dot(&a.u)).norm()
    }

    /// One bar's limb planes turned about the rays through the middle of its measured stretch
    /// (what the photo leaves free: the stretch lies 0.6–1.0 m from the axis point nearest the
    /// camera): the joint axis stays on the true one where the bar was seen.
    #[test]
    fn the_joint_axes_stay_where_the_bars_were_seen() {
        let r = 0.008;
        let u = Vector3::new(0.3, 0.2, 0.9).normalize();
        // The axis point nearest the camera, 0.2 m from it; the bar seen from 0.6 to 1.0 m
        // beyond (0.63–1.0 m deep).
        let w = Vector3::new(0.25, 0.1, 1.2);
        let x0 = w - u * w.dot(&u);
        let offset = u.cross(&x0).normalize() * 0.08;
        let x1 = x0 + offset - u * (x0 + offset).dot(&u);
        let stretch = (0.6, 1.0);
        let mut lines = [limb_lines(x0, u, r, stretch), limb_lines(x1, u, r, stretch)];
        for line in lines[0].iter_mut() {
            let m = (line.ends[0] + line.ends[1]) / 2.0;
            let ray = Unit::new_normalize(Vector3::new(m.x, m.y, 1.0));
            line.normal = Rotation3::from_axis_angle(&ray, 2e-3) * line.normal;
        }
        let bars = [
            Some([&lines[0][0], &lines[0][1]]),
            Some([&lines[1][0], &lines[1][1]]),
        ];
        let [Some((a, _)), Some((b, _))] = axes(&bars, r, &u) else {
            panic!("no axes");
        };
        for (axis, x) in [(a, x0), (b, x1)] {
            // The axis point seen at the middle of the stretch's image (where the photo's
            // points are centred): bisection on the image position along the projected axis.
            let image = |s: f64| {
                let p = x + u * s;
                Vector2::new(p.x / p.z, p.y / p.z)
            };
            let target = (image(stretch.0) + image(stretch.1)) / 2.0;
            let along = image(stretch.1) - image(stretch.0);
            let (mut lo, mut hi) = stretch;
            for _ in 0..60 {
                let mid = (lo + hi) / 2.0;
                if (image(mid) - target).dot(&along) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let seen = x + u * lo;
            assert!(
                distance(&axis, &seen) < 0.01e-3,
                "{:.4} mm from the truth where seen",
                distance(&axis, &seen) * 1e3
            );
        }
    }
}
