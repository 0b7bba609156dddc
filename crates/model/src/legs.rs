//! The legs as the camera sees them: two parallel cylindrical bars per parallelogram.
//!
//! With `e_j` the unit direction of leg j's short sides (fixed in the base frame) and `w_j` their
//! half-length, the upper sphere centres are `A_j ± w_j e_j`, the lower ones `B_j ± w_j e_j`; both
//! bars are parallel to `u_j = (B_j − A_j)/L`. Side `+1` is the bar through `A_j + w_j e_j`.

use std::fmt;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::kinematics::{joints_a, joints_b, Joints, Pose};
use crate::{Line3, Params};

/// Which bar of a parallelogram: through `A_j + w_j e_j` (`Plus`) or `A_j − w_j e_j` (`Minus`).
/// Written `+1` / `-1` in files (serde) and messages (`Display`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// The bar through `A_j + w_j e_j` (the dataset's `+1`).
    Plus,
    /// The bar through `A_j − w_j e_j` (the dataset's `−1`).
    Minus,
}

impl Side {
    /// Both sides, `Plus` first.
    pub const BOTH: [Side; 2] = [Side::Plus, Side::Minus];

    /// `+1.0` or `−1.0`.
    pub fn sign(self) -> f64 {
        match self {
            Side::Plus => 1.0,
            Side::Minus => -1.0,
        }
    }

    /// `+1` or `−1`, as files write it.
    pub fn signum(self) -> i8 {
        match self {
            Side::Plus => 1,
            Side::Minus => -1,
        }
    }

    /// From the dataset's `side` value (`+1` or `−1`).
    pub fn from_sign(sign: i64) -> Option<Side> {
        match sign {
            1 => Some(Side::Plus),
            -1 => Some(Side::Minus),
            _ => None,
        }
    }

    /// Index 0 for `Plus`, 1 for `Minus`.
    pub fn index(self) -> usize {
        match self {
            Side::Plus => 0,
            Side::Minus => 1,
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:+}", self.signum())
    }
}

impl Serialize for Side {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_i8(self.signum())
    }
}

impl<'de> Deserialize<'de> for Side {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Side, D::Error> {
        let sign = i64::deserialize(deserializer)?;
        Side::from_sign(sign)
            .ok_or_else(|| serde::de::Error::custom(format!("side {sign}: a side is +1 or -1")))
    }
}

/// One bar of the mechanism: its leg and its side. The one leg/side value of every stage; the
/// leg is 0-based here (an index into the four legs) and 1-based in files (`{"leg": 1,
/// "side": -1}`) and messages (`leg 1 side -1`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Bar {
    /// The leg, 0..4.
    pub leg: usize,
    /// The side.
    pub side: Side,
}

impl Bar {
    /// The bar of leg `leg` (0-based) on `side`.
    pub fn new(leg: usize, side: Side) -> Bar {
        Bar { leg, side }
    }

    /// The leg's number as files and messages give it (1..=4).
    pub fn leg_number(self) -> usize {
        self.leg + 1
    }
}

impl fmt::Display for Bar {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "leg {} side {}", self.leg_number(), self.side)
    }
}

/// How files write a bar.
#[derive(Serialize, Deserialize)]
struct BarRecord {
    leg: usize,
    side: Side,
}

impl Serialize for Bar {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        BarRecord {
            leg: self.leg_number(),
            side: self.side,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Bar {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Bar, D::Error> {
        let record = BarRecord::deserialize(deserializer)?;
        if !(1..=4).contains(&record.leg) {
            return Err(serde::de::Error::custom(format!(
                "leg {}: legs are numbered 1 to 4",
                record.leg
            )));
        }
        Ok(Bar::new(record.leg - 1, record.side))
    }
}

/// The parallelograms' short sides: half-length `w_j` (m) and unit direction `e_j` (base
/// frame), per leg (`i4.toml`'s `[legs]`).
#[derive(Clone, Debug, PartialEq)]
pub struct LegGeometry {
    /// Radius of every bar (m).
    pub bar_radius: f64,
    /// Half-length `w_j` of each leg's short sides (m).
    pub bar_half_spacing: [f64; 4],
    /// Unit direction `e_j` of each leg's short sides (base frame).
    pub bar_spacing_dir_in_base: [Vector3<f64>; 4],
}

impl LegGeometry {
    /// The geometry of the paper-like mechanism: 8 mm bars 80 mm apart along `y_B`.
    pub fn paper_like() -> LegGeometry {
        LegGeometry {
            bar_radius: 0.008,
            bar_half_spacing: [0.04; 4],
            bar_spacing_dir_in_base: [Vector3::y(); 4],
        }
    }
}

/// Unit leg directions `u_j = (B_j − A_j)/L` (base frame), from base to plate.
pub fn leg_directions(params: &Params, q: &Joints, pose: &Pose) -> [Vector3<f64>; 4] {
    let a = joints_a(params, q);
    let b = joints_b(params, pose);
    std::array::from_fn(|j| (b[j] - a[j]) / params.l)
}

/// Axis of one bar (base frame): through the upper sphere centre `A_j + side·w_j e_j`, along
/// `u_j`. `leg` is 0-based.
pub fn bar_axis(
    params: &Params,
    legs: &LegGeometry,
    q: &Joints,
    pose: &Pose,
    leg: usize,
    side: Side,
) -> Line3 {
    let a = joints_a(params, q)[leg];
    let u = leg_directions(params, q, pose)[leg];
    let offset = side.sign() * legs.bar_half_spacing[leg] * legs.bar_spacing_dir_in_base[leg];
    Line3 {
        point: a + offset,
        dir: u,
    }
}

/// Residuals of the mechanism's invariants at one configuration (all zero for a consistent
/// one): `|B1B2| − 2S`, `|B3B4| − 2S`, `(B3 − B1)·y − 2D`, `(B4 − B2)·y − 2D`, the four leg
/// lengths minus `L`, and the pair symmetries `u1·y − u2·y`, `u1·z − u2·z`, `u1·x + u2·x` (and
/// the same for legs 3, 4).
pub fn invariant_residuals(params: &Params, q: &Joints, pose: &Pose) -> Vec<f64> {
    let a = joints_a(params, q);
    let b = joints_b(params, pose);
    let u = leg_directions(params, q, pose);
    let mut r = vec![
        (b[1] - b[0]).norm() - 2.0 * params.s,
        (b[3] - b[2]).norm() - 2.0 * params.s,
        (b[2] - b[0]).y - 2.0 * params.d,
        (b[3] - b[1]).y - 2.0 * params.d,
    ];
    r.extend((0..4).map(|j| (b[j] - a[j]).norm() - params.l));
    for (first, second) in [(0, 1), (2, 3)] {
        r.push(u[first].y - u[second].y);
        r.push(u[first].z - u[second].z);
        r.push(u[first].x + u[second].x);
    }
    r
}

/// The two limbs of a cylinder seen from the optical centre (camera frame): the unit normals
/// of the planes through the centre tangent to the cylinder of radius `r` about the line through
/// `point_on_axis` along unit `u`, oriented towards the axis. With `X0` the axis point nearest
/// the centre (`h = |X0|`, `e = X0/h`, `t = u × e`): `n∓ = (r/h) e ∓ √(1 − r²/h²) t`, so that
/// `n·X0 = r`; the limbs are the lines `X0 − r n + s u`. `None` when the centre is on or inside
/// the cylinder (`h ≤ r`).
pub fn limb_plane_normals(
    point_on_axis: &Point3<f64>,
    u: &Vector3<f64>,
    r: f64,
) -> Option<[Vector3<f64>; 2]> {
    let x0 = point_on_axis.coords - u * point_on_axis.coords.dot(u);
    let h = x0.norm();
    if h <= r {
        return None;
    }
    let e = x0 / h;
    let t = u.cross(&e);
    let (cos, sin) = (r / h, (1.0 - (r / h).powi(2)).sqrt());
    Some([-1.0, 1.0].map(|sign| e * cos + t * (sign * sin)))
}

/// Upper sphere centre of a bar, `A_j + side·w_j e_j` (base frame).
pub fn upper_sphere_centre(
    params: &Params,
    legs: &LegGeometry,
    q: &Joints,
    leg: usize,
    side: Side,
) -> Point3<f64> {
    joints_a(params, q)[leg]
        + side.sign() * legs.bar_half_spacing[leg] * legs.bar_spacing_dir_in_base[leg]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::inverse;

    #[test]
    fn a_bar_is_one_based_with_a_signed_side_in_files_and_messages() {
        let bar = Bar::new(0, Side::Minus);
        assert_eq!(bar.to_string(), "leg 1 side -1");
        assert_eq!(Side::Plus.to_string(), "+1");
        let json = serde_json::to_string(&bar).unwrap();
        assert_eq!(json, r#"{"leg":1,"side":-1}"#);
        assert_eq!(serde_json::from_str::<Bar>(&json).unwrap(), bar);
        for bad in [
            r#"{"leg":0,"side":1}"#,
            r#"{"leg":5,"side":1}"#,
            r#"{"leg":2,"side":0}"#,
        ] {
            assert!(
                serde_json::from_str::<Bar>(bad).is_err(),
                "{bad} was accepted"
            );
        }
    }

    #[test]
    fn invariants_hold_at_a_regular_pose() {
        let params = Params::PAPER_IDENTIFIED;
        let pose = Pose {
            c_a_in_base: Point3::new(0.05, 0.3, -0.75),
            delta: 0.04,
        };
        let q = inverse(&params, &pose).unwrap();
        let worst = invariant_residuals(&params, &q, &pose)
            .into_iter()
            .fold(0.0f64, |m, r| m.max(r.abs()));
        assert!(worst < 1e-12, "worst invariant residual {worst:e}");
    }

    #[test]
    fn bars_pass_through_their_sphere_centres() {
        let params = Params::PAPER_IDENTIFIED;
        let legs = LegGeometry::paper_like();
        let pose = Pose {
            c_a_in_base: Point3::new(-0.1, 0.4, -0.7),
            delta: -0.02,
        };
        let q = inverse(&params, &pose).unwrap();
        let b = joints_b(&params, &pose);
        for (leg, b_leg) in b.iter().enumerate() {
            for side in Side::BOTH {
                let axis = bar_axis(&params, &legs, &q, &pose, leg, side);
                let lower = b_leg + side.sign() * 0.04 * Vector3::y();
                assert!(axis.distance_to(&lower) < 1e-12);
                assert!(axis.dir.z < 0.0, "u points from base to plate");
            }
        }
    }
}
