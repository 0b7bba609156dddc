//! A bar's axis from its two limb planes (known radius), alone or with the other bar of its
//! parallelogram, with a 6×6 covariance over `(u, point)`.
//!
//! With the unit plane normals `n1, n2` oriented towards the bar (`docs/math/limbs.md`):
//! `u = n1 × n2 / |n1 × n2|`, `X0 = 2r (n1 + n2) / |n1 + n2|²`. For a parallelogram the two bars
//! share `u`: it is the direction most nearly orthogonal to all four normals (least singular
//! vector of the stacked normals, each weighted by its precision), and each bar's normals are
//! projected on the plane ⊥ `u` before the closed form. Covariances: first order, by numerical
//! differentiation with respect to each normal's two tangent directions.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};

use crate::fine::LimbLine;

/// An axis in the camera frame.
#[derive(Clone, Copy, Debug)]
pub struct Axis {
    pub u: Vector3<f64>,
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
            let project = |n: &Vector3<f64>| (n - u * n.dot(&u)).normalize();
            (0..2)
                .map(|b| {
                    let (n1, n2) = (project(&normals[2 * b]), project(&normals[2 * b + 1]));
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
