//! Where each bar should appear: prior kinematics, rough camera placement, the photo's
//! encoders, and the calibrated camera.

use legcal_lens::Camera;
use legcal_model::{bar_axis, direct, limb_plane_normals, Joints, LegGeometry, Params, Side};
use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use crate::LimbsError;

/// One place across a bar: its centre in the photo, the unit normal of the bar there (from the
/// first limb to the second), and the half-width (px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Station {
    /// Distance along the axis from the upper sphere centre, m.
    pub s: f64,
    /// Centre of the bar's silhouette, pixels (distorted).
    pub centre: Vector2<f64>,
    /// Unit normal of the bar in the image, from the first limb to the second.
    pub normal: Vector2<f64>,
    /// Half-width of the silhouette, px.
    pub half_width: f64,
}

/// The predicted image of one bar.
#[derive(Clone, Debug)]
pub struct BarPrediction {
    /// 0-based leg.
    pub leg: usize,
    /// Which bar of the leg's parallelogram.
    pub side: Side,
    /// Upper sphere centre, camera frame, m.
    pub top_in_cam: Point3<f64>,
    /// Unit direction of the axis (base → plate), camera frame.
    pub u_in_cam: Vector3<f64>,
    /// The stations along the bar, inside the photo, from the upper end.
    pub stations: Vec<Station>,
}

/// What prediction needs besides the encoders; and whether it is the refinement of what a
/// first look measured (a second look), which predicts each bar to a fraction of a pixel:
/// then the two bars of a leg seen one behind the other, which no search tells apart, are
/// placed where predicted, and the one in front is fitted with the part of the other that
/// shows beside it.
#[derive(Clone, Debug)]
pub struct Prior {
    /// The kinematic parameters.
    pub params: Params,
    /// The legs' geometry (bar radius, m, among it).
    pub legs: LegGeometry,
    /// The base frame's pose in the camera frame (base → camera), m.
    pub cam_from_base: Isometry3<f64>,
    /// Whether this is a refinement of what a first look measured (a second look).
    pub refined: bool,
}

/// Image spacing of the stations along a bar, px.
pub const STATION_SPACING_PX: f64 = 5.0;
/// Bar ends left out, as multiples of the bar radius from each sphere centre (the joints).
pub const END_EXCLUSION_RADII: f64 = 3.0;

/// Limb points of a cylinder at axis point `x` (camera frame): the two tangent points seen
/// from the optical centre, in the plane through `x` normal to `u`. Left out within 1 % of
/// the cylinder's surface, where the limbs are ill-defined.
fn limb_points(x: &Point3<f64>, u: &Vector3<f64>, r: f64) -> Option<[Point3<f64>; 2]> {
    if (x.coords - u * x.coords.dot(u)).norm() <= r * 1.01 {
        return None;
    }
    Some(limb_plane_normals(x, u, r)?.map(|n| x - n * r))
}

/// Stations along the bar, inside the image with a margin, the joint ends left out.
pub fn stations(
    camera: &Camera,
    top: &Point3<f64>,
    u: &Vector3<f64>,
    length: f64,
    r: f64,
) -> Vec<Station> {
    let project_inside = |p: &Point3<f64>| {
        camera.project(p).filter(|q| {
            q.x >= 0.0
                && q.y >= 0.0
                && q.x <= camera.width as f64 - 1.0
                && q.y <= camera.height as f64 - 1.0
        })
    };
    let (s0, s1) = (END_EXCLUSION_RADII * r, length - END_EXCLUSION_RADII * r);
    if s1 <= s0 {
        return Vec::new();
    }
    // Image length of the bar, for the sampling step (projected ends may be outside).
    let coarse: Vec<Vector2<f64>> = (0..=50)
        .filter_map(|k| camera.project(&(top + u * (s0 + (s1 - s0) * k as f64 / 50.0))))
        .collect();
    let image_length: f64 = coarse.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let count = ((image_length / STATION_SPACING_PX).ceil() as usize).clamp(2, 2000);
    let mut out = Vec::with_capacity(count);
    for k in 0..=count {
        let s = s0 + (s1 - s0) * k as f64 / count as f64;
        let x = top + u * s;
        let Some([l0, l1]) = limb_points(&x, u, r) else {
            continue;
        };
        let (Some(p0), Some(p1), Some(c)) =
            (project_inside(&l0), project_inside(&l1), camera.project(&x))
        else {
            continue;
        };
        let ds = 1e-3;
        let (Some(a), Some(b)) = (camera.project(&(x - u * ds)), camera.project(&(x + u * ds)))
        else {
            continue;
        };
        let along = (b - a).normalize();
        let mut normal = Vector2::new(-along.y, along.x);
        if normal.dot(&(p1 - p0)) < 0.0 {
            normal = -normal;
        }
        let half_width = (p1 - p0).dot(&normal).abs() / 2.0;
        // The silhouette's centre: midway between the limbs along the normal.
        let centre = c + normal * (((p0 + p1) / 2.0 - c).dot(&normal));
        if !(half_width.is_finite() && half_width > 0.5) {
            continue;
        }
        out.push(Station {
            s,
            centre,
            normal,
            half_width,
        });
    }
    out
}

/// The predicted bars of one photo, or why there are none (the prior pose is unreachable).
pub fn predict(
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
) -> Result<Vec<BarPrediction>, LimbsError> {
    let pose = direct(&prior.params, q).map_err(|e| LimbsError::PriorUnreachable(e.to_string()))?;
    let mut bars = Vec::with_capacity(8);
    for leg in 0..4 {
        for side in Side::BOTH {
            let axis = bar_axis(&prior.params, &prior.legs, q, &pose, leg, side)
                .transformed(&prior.cam_from_base);
            let stations = stations(
                camera,
                &axis.point,
                &axis.dir,
                prior.params.l,
                prior.legs.bar_radius,
            );
            bars.push(BarPrediction {
                leg,
                side,
                top_in_cam: axis.point,
                u_in_cam: axis.dir,
                stations,
            });
        }
    }
    Ok(bars)
}
