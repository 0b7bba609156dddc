//! Rigid transforms, lines, and the camera placement from a rough description.
//!
//! Transforms are named `b_from_a` and map coordinates in frame a to frame b:
//! `p_in_cam = cam_from_base * p_in_base`. The camera frame is OpenCV's: x right, y down,
//! z forward.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A 3-D line: a point on it and a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line3 {
    /// A point on the line (m, the line's frame).
    pub point: Point3<f64>,
    /// Unit direction (the line's frame).
    pub dir: Vector3<f64>,
}

impl Line3 {
    /// The line through `point` along `dir` (normalised here). `None` for a zero direction.
    pub fn new(point: Point3<f64>, dir: Vector3<f64>) -> Option<Line3> {
        let norm = dir.norm();
        if !(norm > 0.0) || !norm.is_finite() {
            return None;
        }
        Some(Line3 {
            point,
            dir: dir / norm,
        })
    }

    /// The point of the line nearest to the origin of its frame (for a line in the camera
    /// frame: nearest to the optical centre).
    pub fn nearest_to_origin(&self) -> Point3<f64> {
        let p = self.point.coords;
        Point3::from(p - p.dot(&self.dir) * self.dir)
    }

    /// Distance from `p` to the line.
    pub fn distance_to(&self, p: &Point3<f64>) -> f64 {
        let v = p - self.point;
        (v - v.dot(&self.dir) * self.dir).norm()
    }

    /// The same line in another frame.
    pub fn transformed(&self, b_from_a: &Isometry3<f64>) -> Line3 {
        Line3 {
            point: b_from_a * self.point,
            dir: b_from_a * self.dir,
        }
    }
}

/// Why a camera placement cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlacementError {
    /// `position` and `look_at` coincide: no viewing direction.
    #[error("camera position and look_at coincide")]
    NoViewDirection,
    /// `image_up` is parallel to the viewing direction.
    #[error("image_up is parallel to the viewing direction")]
    UpAlongView,
}

/// `cam_from_base` for a camera at `position` looking at `look_at`, with the base direction
/// `image_up` pointing to the top of the image (`i4.toml`'s `[camera_prior]`).
pub fn cam_from_base_look_at(
    position_in_base: Point3<f64>,
    look_at_in_base: Point3<f64>,
    image_up_in_base: Vector3<f64>,
) -> Result<Isometry3<f64>, PlacementError> {
    let forward = look_at_in_base - position_in_base;
    if !(forward.norm() > 1e-12) {
        return Err(PlacementError::NoViewDirection);
    }
    let z_cam = forward.normalize();
    // Image y points down: the opposite of `image_up`, made perpendicular to the view.
    let down = -(image_up_in_base - image_up_in_base.dot(&z_cam) * z_cam);
    if !(down.norm() > 1e-9 * image_up_in_base.norm().max(1e-300)) {
        return Err(PlacementError::UpAlongView);
    }
    let y_cam = down.normalize();
    let x_cam = y_cam.cross(&z_cam);
    // Rows of cam_from_base's rotation are the camera axes expressed in the base frame.
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
        x_cam.transpose(),
        y_cam.transpose(),
        z_cam.transpose(),
    ]));
    let rotation = UnitQuaternion::from_rotation_matrix(&rotation);
    let translation = -(rotation * position_in_base.coords);
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

/// `cam_from_base` from the three base axes and the origin expressed in the camera frame.
pub fn cam_from_base_from_axes(
    x_b_in_cam: Vector3<f64>,
    y_b_in_cam: Vector3<f64>,
    z_b_in_cam: Vector3<f64>,
    origin_in_cam: Point3<f64>,
) -> Isometry3<f64> {
    let rotation = Rotation3::from_matrix(&Matrix3::from_columns(&[
        x_b_in_cam, y_b_in_cam, z_b_in_cam,
    ]));
    Isometry3::from_parts(
        Translation3::from(origin_in_cam.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_puts_the_target_on_the_optical_axis_and_up_at_the_top() {
        let cam_from_base = cam_from_base_look_at(
            Point3::new(0.0, 0.5, 0.9),
            Point3::new(0.0, 0.5, -0.8),
            Vector3::x(),
        )
        .unwrap();
        let target = cam_from_base * Point3::new(0.0, 0.5, -0.8);
        assert!(target.x.abs() < 1e-12 && target.y.abs() < 1e-12 && target.z > 0.0);
        // A point further along base +x appears higher in the image (smaller y).
        let up = cam_from_base * Point3::new(0.1, 0.5, -0.8);
        assert!(up.y < -0.05, "{up:?}");
        assert!(cam_from_base_look_at(Point3::origin(), Point3::origin(), Vector3::x()).is_err());
        assert!(
            cam_from_base_look_at(Point3::origin(), Point3::new(1.0, 0.0, 0.0), Vector3::x())
                .is_err()
        );
    }

    #[test]
    fn nearest_point_is_perpendicular() {
        let line = Line3::new(Point3::new(1.0, 2.0, 3.0), Vector3::new(0.3, -0.2, 1.0)).unwrap();
        let x0 = line.nearest_to_origin();
        assert!(x0.coords.dot(&line.dir).abs() < 1e-15);
        assert!(line.distance_to(&x0) < 1e-15);
        assert!(Line3::new(Point3::origin(), Vector3::zeros()).is_none());
    }
}
