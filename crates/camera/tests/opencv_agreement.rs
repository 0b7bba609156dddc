//! The pure-Rust camera model agrees with OpenCV's `projectPoints`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_lens::Camera;
use nalgebra::Point3;
use opencv::core::{Mat, MatTraitConst, Point2d, Point3d, Vector};

/// Largest difference between our projection and OpenCV's, px.
const AGREEMENT_TOLERANCE_PX: f64 = 1e-6;

fn opencv_project(camera: &Camera, points: &[Point3<f64>]) -> Vec<Point2d> {
    let object: Vector<Point3d> = points.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let k = Mat::from_slice_2d(&[
        [camera.fx, 0.0, camera.cx],
        [0.0, camera.fy, camera.cy],
        [0.0, 0.0, 1.0],
    ])
    .unwrap();
    let dist = Mat::from_slice(camera.dist()).unwrap().try_clone().unwrap();
    let zero = Mat::from_slice(&[0.0f64, 0.0, 0.0])
        .unwrap()
        .try_clone()
        .unwrap();
    let mut image: Vector<Point2d> = Vector::new();
    let mut jacobian = Mat::default();
    opencv::calib3d::project_points(
        &object,
        &zero,
        &zero,
        &k,
        &dist,
        &mut image,
        &mut jacobian,
        0.0,
    )
    .unwrap();
    assert_eq!(jacobian.rows() as usize, 2 * points.len());
    image.iter().collect()
}

#[test]
fn projections_agree_with_opencv_for_5_and_8_coefficients() {
    let cameras = [
        Camera::new(
            1024,
            768,
            780.0,
            782.0,
            515.3,
            380.2,
            &[-0.30, 0.10, 0.0005, -0.0003, -0.015],
        )
        .unwrap(),
        Camera::new(
            1024,
            768,
            900.0,
            900.0,
            515.0,
            380.0,
            &[0.5, -0.1, 0.001, 0.0005, 0.0, 0.8, 0.05, 0.0],
        )
        .unwrap(),
        Camera::new(
            640,
            480,
            535.9,
            535.9,
            342.3,
            235.6,
            &[-0.266, -0.0386, 0.00178, -0.00028, 0.238],
        )
        .unwrap(),
    ];
    for camera in &cameras {
        let mut points = Vec::new();
        for i in 0..21 {
            for k in 0..15 {
                let x = -0.6 + 1.2 * i as f64 / 20.0;
                let y = -0.45 + 0.9 * k as f64 / 14.0;
                points.push(Point3::new(x * 1.3, y * 1.3, 1.3));
            }
        }
        let theirs = opencv_project(camera, &points);
        let mut worst = 0.0f64;
        for (p, q) in points.iter().zip(&theirs) {
            let ours = camera.project(p).unwrap();
            worst = worst.max(((ours.x - q.x).powi(2) + (ours.y - q.y).powi(2)).sqrt());
        }
        assert!(
            worst <= AGREEMENT_TOLERANCE_PX,
            "worst difference {worst:e} px for {camera:?}"
        );
    }
}
