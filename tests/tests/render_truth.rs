//! The renderer's geometry against the exact projection: limb edges of bars and checkerboard
//! corners, no blur, no noise.
//!
//! An edge's rendered position along a pixel row (or column) comes from the pixel sum over a
//! window that holds only that edge: with the values `v_before`, `v_after` on its two sides
//! and the window spanning `[a − ½, b + ½]`, the sum is
//! `(x − a + ½)·v_before + (b + ½ − x)·v_after`, which gives `x`. A box-filtered edge crossing a
//! row at `v` averages the crossing over `[v − ½, v + ½]`, which for a straight edge is the
//! crossing at `v`: the comparison is exact up to the edge's curvature over one pixel.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_lens::Camera;
use legcal_model::limb_plane_normals;
use legcal_synth::board::Board;
use legcal_synth::scene::{render_linear, Lighting, Object, RayGrid, Scene, Shape, Surface};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

const BIAS_TOLERANCE_PX: f64 = 0.02;

fn cameras() -> Vec<(&'static str, Camera)> {
    vec![
        (
            "pinhole",
            Camera::new(640, 480, 780.0, 780.0, 319.5, 239.5, &[0.0; 5]).unwrap(),
        ),
        ("3.6 mm lens", legcal_tests::lens_camera()),
    ]
}

/// Position of the one edge inside pixels `a..=b` of a line of values.
fn edge_in_window(values: &[f64], a: usize, b: usize, before: f64, after: f64) -> f64 {
    let sum: f64 = values[a..=b].iter().sum();
    (sum - (b as f64 + 0.5) * after + (a as f64 - 0.5) * before) / (before - after)
}

/// Where the projected 3D segment `p0 → p1` crosses image row `v` (linear between fine
/// samples), if it does.
fn crossing_of_row(camera: &Camera, p0: &Point3<f64>, p1: &Point3<f64>, v: f64) -> Option<f64> {
    let steps = 4000;
    let mut previous: Option<Vector2<f64>> = None;
    for k in 0..=steps {
        let p = p0 + (p1 - p0) * (k as f64 / steps as f64);
        let q = camera.project(&p)?;
        if let Some(prev) = previous {
            if (prev.y - v) * (q.y - v) <= 0.0 && prev.y != q.y {
                let t = (v - prev.y) / (q.y - prev.y);
                return Some(prev.x + t * (q.x - prev.x));
            }
        }
        previous = Some(q);
    }
    None
}

#[test]
fn rendered_limb_edges_sit_on_the_analytic_limb_lines() {
    for (name, camera) in cameras() {
        let rays = RayGrid::new(&camera);
        // Bars running mostly along the image's y, at 1.0–1.6 m, tilted in depth and in the
        // image so that the edge's sub-pixel phase sweeps along the rows.
        let bars = [
            (Point3::new(-0.25, -0.3, 1.0), Point3::new(-0.18, 0.3, 1.5)),
            (Point3::new(0.05, -0.35, 1.3), Point3::new(0.12, 0.35, 1.2)),
            (Point3::new(0.3, -0.25, 1.6), Point3::new(0.22, 0.3, 1.1)),
        ];
        let radius = 0.008;
        let mut offsets = Vec::new();
        for (top, bottom) in bars {
            let scene = Scene {
                objects: vec![Object {
                    shape: Shape::Cylinder {
                        a: top,
                        b: bottom,
                        radius,
                    },
                    surface: Surface::Matte(1.0),
                    tag: 1,
                }],
                lighting: Lighting {
                    to_light: Vector3::z(),
                    ambient: 1.0,
                    exposure: 1.0,
                    sky: 0.0,
                },
            };
            let (_, coverage) = render_linear(&scene, &rays, 8, Some(1));
            let w = camera.width as usize;
            // The analytic limbs: tangent planes through the optical centre.
            let u = (bottom - top).normalize();
            let limbs: Vec<(Point3<f64>, Point3<f64>)> = limb_plane_normals(&top, &u, radius)
                .unwrap()
                .iter()
                .map(|n| (top - n * radius, bottom - n * radius))
                .collect();
            let v_top = camera.project(&top).unwrap().y;
            let v_bottom = camera.project(&bottom).unwrap().y;
            let (v0, v1) = (v_top.min(v_bottom), v_top.max(v_bottom));
            let margin = 0.15 * (v1 - v0);
            for v in ((v0 + margin).ceil() as usize)..((v1 - margin) as usize) {
                let row = &coverage[v * w..(v + 1) * w];
                let mut crossings: Vec<f64> = limbs
                    .iter()
                    .filter_map(|(p0, p1)| crossing_of_row(&camera, p0, p1, v as f64))
                    .collect();
                if crossings.len() != 2 {
                    continue;
                }
                crossings.sort_by(f64::total_cmp);
                let middle = ((crossings[0] + crossings[1]) / 2.0).round() as usize;
                let left_start = (crossings[0] - 3.0).floor() as usize;
                let right_end = (crossings[1] + 3.0).ceil() as usize;
                let left = edge_in_window(row, left_start, middle, 0.0, 1.0);
                let right = edge_in_window(row, middle + 1, right_end, 1.0, 0.0);
                // Signed outward: positive means the rendered bar is wider than the truth.
                offsets.push(crossings[0] - left);
                offsets.push(right - crossings[1]);
            }
        }
        let n = offsets.len() as f64;
        let mean = offsets.iter().sum::<f64>() / n;
        let rms = (offsets.iter().map(|o| o * o).sum::<f64>() / n).sqrt();
        let worst = offsets.iter().fold(0.0f64, |m, o| m.max(o.abs()));
        eprintln!(
            "{name}: {} edge crossings, bias {mean:+.4} px, RMS {rms:.4} px, worst {worst:.4} px",
            offsets.len()
        );
        assert!(
            offsets.len() > 1000,
            "{name}: only {} crossings",
            offsets.len()
        );
        assert!(
            mean.abs() <= BIAS_TOLERANCE_PX,
            "{name}: limb edge bias {mean} px"
        );
        assert!(rms <= 0.05, "{name}: limb edge RMS {rms} px");
    }
}

#[test]
fn rendered_board_corners_sit_on_the_projected_corners() {
    // A pinhole keeps the board's grid lines straight in the image, so that each can be fitted
    // as a line from edge crossings between the corners and the lines intersected.
    let camera = Camera::new(800, 600, 700.0, 702.0, 401.3, 297.8, &[0.0; 5]).unwrap();
    let rays = RayGrid::new(&camera);
    let board = Board::chessboard(9, 6, 0.03);
    let mut errors = Vec::new();
    for (k, (roll, pitch, yaw)) in [(0.25, -0.2, 0.3), (-0.3, 0.15, -0.5), (0.1, 0.35, 0.9)]
        .into_iter()
        .enumerate()
    {
        let cam_from_board = Isometry3::from_parts(
            Translation3::new(0.02 * k as f64, -0.01, 0.75),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI + roll, pitch, yaw),
        );
        let scene = Scene {
            objects: vec![Object {
                shape: Shape::Plane {
                    cam_from_plane: cam_from_board,
                    half: Some((
                        (board.cols as f64 + 3.0) / 2.0 * board.square,
                        (board.rows as f64 + 3.0) / 2.0 * board.square,
                    )),
                },
                surface: Surface::Checker {
                    board: board.clone(),
                    dark: 0.0,
                    light: 1.0,
                },
                tag: 1,
            }],
            lighting: Lighting {
                to_light: Vector3::z(),
                ambient: 1.0,
                exposure: 1.0,
                sky: 1.0,
            },
        };
        let (image, _) = render_linear(&scene, &rays, 8, None);
        let corner = |i: i64, j: i64| {
            let p = Point3::new(
                (i as f64 - (board.cols as f64 - 1.0) / 2.0) * board.square,
                (j as f64 - (board.rows as f64 - 1.0) / 2.0) * board.square,
                0.0,
            );
            camera.project(&(cam_from_board * p)).unwrap()
        };
        // Edge points along the segment between two corners (the middle 40 % of it), searched
        // along rows or columns, whichever crosses the segment more steeply.
        let edge_points = |c0: Vector2<f64>, c1: Vector2<f64>| -> Vec<Vector2<f64>> {
            let d = c1 - c0;
            let along_rows = d.y.abs() > d.x.abs();
            let mut points = Vec::new();
            let (w, _) = (camera.width as usize, camera.height as usize);
            let samples = 12;
            for s in 0..samples {
                let f = 0.3 + 0.4 * s as f64 / (samples - 1) as f64;
                let p = c0 + d * f;
                if along_rows {
                    let v = p.y.round();
                    let x = c0.x + d.x * (v - c0.y) / d.y;
                    let (a, b) = ((x - 2.5).round() as usize, (x + 2.5).round() as usize);
                    let row = &image[v as usize * w..(v as usize + 1) * w];
                    let (before, after) = (row[a - 1].round(), row[b + 1].round());
                    if before == after {
                        continue;
                    }
                    points.push(Vector2::new(edge_in_window(row, a, b, before, after), v));
                } else {
                    let u = p.x.round();
                    let y = c0.y + d.y * (u - c0.x) / d.x;
                    let (a, b) = ((y - 2.5).round() as usize, (y + 2.5).round() as usize);
                    let column: Vec<f64> = (0..camera.height as usize)
                        .map(|r| image[r * w + u as usize])
                        .collect();
                    let (before, after) = (column[a - 1].round(), column[b + 1].round());
                    if before == after {
                        continue;
                    }
                    points.push(Vector2::new(
                        u,
                        edge_in_window(&column, a, b, before, after),
                    ));
                }
            }
            points
        };
        let fit_line = |points: &[Vector2<f64>]| -> (Vector2<f64>, Vector2<f64>) {
            let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
            let mut scatter = nalgebra::Matrix2::zeros();
            for p in points {
                scatter += (p - mean) * (p - mean).transpose();
            }
            let eigen = scatter.symmetric_eigen();
            let k = if eigen.eigenvalues[0] > eigen.eigenvalues[1] {
                0
            } else {
                1
            };
            (mean, eigen.eigenvectors.column(k).into_owned())
        };
        let (cols, rows) = (board.cols as i64, board.rows as i64);
        let row_lines: Vec<_> = (0..rows)
            .map(|j| {
                let points: Vec<_> = (0..cols - 1)
                    .flat_map(|i| edge_points(corner(i, j), corner(i + 1, j)))
                    .collect();
                fit_line(&points)
            })
            .collect();
        let column_lines: Vec<_> = (0..cols)
            .map(|i| {
                let points: Vec<_> = (0..rows - 1)
                    .flat_map(|j| edge_points(corner(i, j), corner(i, j + 1)))
                    .collect();
                fit_line(&points)
            })
            .collect();
        for j in 0..rows {
            for i in 0..cols {
                let (p, d) = row_lines[j as usize];
                let (q, e) = column_lines[i as usize];
                // p + s d = q + t e.
                let m = nalgebra::Matrix2::new(d.x, -e.x, d.y, -e.y);
                let st = m.try_inverse().unwrap() * (q - p);
                errors.push(p + d * st.x - corner(i, j));
            }
        }
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<Vector2<f64>>() / n;
    let rms = (errors.iter().map(|e| e.norm_squared()).sum::<f64>() / n).sqrt();
    eprintln!(
        "board corners: {} corners, bias ({:+.4}, {:+.4}) px, RMS {rms:.4} px",
        errors.len(),
        mean.x,
        mean.y
    );
    assert!(mean.norm() <= BIAS_TOLERANCE_PX, "corner bias {mean:?} px");
    assert!(rms <= BIAS_TOLERANCE_PX, "corner RMS {rms} px");
}
