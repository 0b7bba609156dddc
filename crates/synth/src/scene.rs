//! A small ray tracer for the I4 scene and checkerboards, built for sub-pixel edge truth.
//!
//! Geometry is in the camera frame; the camera is at the origin. Rays come from a [`RayGrid`]:
//! the exact inverse of the camera model ([`Camera::undistort_normalized`]) at every pixel
//! corner, bilinearly interpolated inside a pixel (the interpolation error of a 3.6 mm lens's
//! undistortion over one pixel is below 1e-3 px).
//!
//! Anti-aliasing is adaptive and exact enough for 0.01 px edge truth: each pixel first looks at
//! its four corners and its centre. If all five see the same region (object and face, or board
//! square), the pixel is smooth and takes a weighted mean of their shades (corners 1/8 each,
//! centre 1/2). Otherwise an edge crosses the pixel (a straight edge through a square always
//! separates its corners) and the pixel is the mean of `edge_samples²` samples on a regular grid
//! (box filter). Shading: Lambert with one directional light plus ambient, so a bar darkens
//! towards its limbs as a real one does.

use legcal_lens::Camera;
use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::board::{gaussian_blur, Board};

/// Undistorted normalized coordinates of every pixel corner of a camera.
pub struct RayGrid {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// `(width + 1) × (height + 1)` corners; corner `(i, k)` is pixel point `(i − ½, k − ½)`.
    corners: Vec<Option<Vector2<f64>>>,
}

impl RayGrid {
    /// The grid of `camera`, every corner undistorted exactly.
    pub fn new(camera: &Camera) -> RayGrid {
        let (w, h) = (camera.width, camera.height);
        let corners = (0..=h)
            .into_par_iter()
            .flat_map_iter(|k| {
                (0..=w).map(move |i| {
                    camera.undistort_normalized(Vector2::new(i as f64 - 0.5, k as f64 - 0.5))
                })
            })
            .collect();
        RayGrid {
            width: w,
            height: h,
            corners,
        }
    }

    fn corner(&self, i: u32, k: u32) -> Option<Vector2<f64>> {
        self.corners[(k * (self.width + 1) + i) as usize]
    }

    /// Ray (not unit) through pixel point `(px + du, py + dv)`, `du, dv ∈ [−½, ½]`.
    fn ray(&self, px: u32, py: u32, du: f64, dv: f64) -> Option<Vector3<f64>> {
        let (a, b) = (du + 0.5, dv + 0.5);
        let c00 = self.corner(px, py)?;
        let c10 = self.corner(px + 1, py)?;
        let c01 = self.corner(px, py + 1)?;
        let c11 = self.corner(px + 1, py + 1)?;
        let xy = c00 * ((1.0 - a) * (1.0 - b))
            + c10 * (a * (1.0 - b))
            + c01 * ((1.0 - a) * b)
            + c11 * (a * b);
        Some(Vector3::new(xy.x, xy.y, 1.0))
    }
}

/// A primitive, camera frame.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Open cylinder between two points (the ends are meant to be covered by spheres).
    Cylinder {
        /// Centre of one end (m).
        a: Point3<f64>,
        /// Centre of the other end (m).
        b: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// A sphere.
    Sphere {
        /// Its centre (m).
        centre: Point3<f64>,
        /// Its radius (m).
        radius: f64,
    },
    /// Box with half extents along its own axes; `cam_from_box` places it.
    Cuboid {
        /// The box frame (centred, axes along its edges) in the camera frame.
        cam_from_box: Isometry3<f64>,
        /// Half extents along the box's x, y, z (m).
        half: Vector3<f64>,
    },
    /// Rectangle `|x| ≤ half.0, |y| ≤ half.1` of the plane `z = 0` of `cam_from_plane`
    /// (infinite when `half` is `None`).
    Plane {
        /// The plane's frame in the camera frame.
        cam_from_plane: Isometry3<f64>,
        /// Half extents along the plane's x and y (m).
        half: Option<(f64, f64)>,
    },
}

/// What a surface looks like.
#[derive(Clone, Debug)]
pub enum Surface {
    /// Uniform albedo in `[0, 1]`.
    Matte(f64),
    /// A printed checkerboard (planes only): the board frame of `docs/dataset.md` is the plane's
    /// frame; dark and light albedos; outside the printed squares a light margin of one square.
    Checker {
        /// The printed board.
        board: Board,
        /// Albedo of the dark squares.
        dark: f64,
        /// Albedo of the light squares and the margin.
        light: f64,
    },
    /// Smooth value-noise texture (planes only): albedo `mean ± contrast`, feature size `scale`
    /// (m).
    Texture {
        /// Mean albedo.
        mean: f64,
        /// Largest departure from the mean albedo.
        contrast: f64,
        /// Feature size (m, in the plane).
        scale: f64,
        /// Seed of the noise lattice.
        seed: u64,
    },
}

/// One object of the scene; `tag` names it for coverage truth (several objects may share one).
#[derive(Clone, Debug)]
pub struct Object {
    /// Its geometry (camera frame).
    pub shape: Shape,
    /// What it looks like.
    pub surface: Surface,
    /// The name [`Scene::tag_along`] reports for it.
    pub tag: u32,
}

/// Lighting and the sensor's exposure.
#[derive(Clone, Debug)]
pub struct Lighting {
    /// Unit direction towards the light, camera frame.
    pub to_light: Vector3<f64>,
    /// Fraction of the light that is ambient (reaches every surface).
    pub ambient: f64,
    /// Grey level of a white surface facing the light.
    pub exposure: f64,
    /// Grey level where a ray hits nothing.
    pub sky: f64,
}

/// What one photo sees: objects in the camera frame and their lighting.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The objects; a ray takes the nearest hit.
    pub objects: Vec<Object>,
    /// The light and exposure.
    pub lighting: Lighting,
}

/// A ray's first hit: distance along the (non-unit) ray, unit normal, object index, and the
/// region (face or board square) for the anti-aliasing decision.
#[derive(Clone, Copy, Debug)]
struct Hit {
    t: f64,
    normal: Vector3<f64>,
    object: usize,
    region: u64,
    albedo: f64,
}

/// A region identifier of a ray: which object (and face or square) it sees; `u64::MAX` is
/// nothing or outside the camera model.
fn region_key(hit: &Option<Hit>) -> u64 {
    match hit {
        Some(h) => ((h.object as u64) << 40) ^ h.region,
        None => u64::MAX,
    }
}

impl Scene {
    /// First intersection of the ray `t·d, t > 0` with the scene.
    fn trace(&self, d: &Vector3<f64>) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (index, object) in self.objects.iter().enumerate() {
            let limit = best.map_or(f64::INFINITY, |h| h.t);
            if let Some((t, normal, local, face)) = intersect(&object.shape, d, limit) {
                let (albedo, square) = surface_at(&object.surface, local);
                best = Some(Hit {
                    t,
                    normal,
                    object: index,
                    region: (square << 3) | face,
                    albedo,
                });
            }
        }
        best
    }

    fn shade(&self, d: &Vector3<f64>, hit: &Option<Hit>) -> f64 {
        let l = &self.lighting;
        match hit {
            None => l.sky,
            Some(h) => {
                let facing = if h.normal.dot(d) > 0.0 {
                    -h.normal
                } else {
                    h.normal
                };
                let diffuse = facing.dot(&l.to_light).max(0.0);
                l.exposure * h.albedo * (l.ambient + (1.0 - l.ambient) * diffuse)
            }
        }
    }

    /// Tag of what the ray sees, `None` for nothing.
    pub fn tag_along(&self, d: &Vector3<f64>) -> Option<u32> {
        self.trace(d).map(|h| self.objects[h.object].tag)
    }

    /// Distance along the unit ray `d` to the first hit and its tag.
    pub fn first_hit(&self, d: &Vector3<f64>) -> Option<(f64, u32)> {
        let unit = d.normalize();
        self.trace(&unit).map(|h| (h.t, self.objects[h.object].tag))
    }
}

/// Intersection with one shape before `limit`: distance, unit outward normal, the hit in the
/// shape's own frame (planes: for the texture), and the face (boxes: `2·axis + side`, else 0).
fn intersect(
    shape: &Shape,
    d: &Vector3<f64>,
    limit: f64,
) -> Option<(f64, Vector3<f64>, Vector3<f64>, u64)> {
    const EPS: f64 = 1e-9;
    match shape {
        Shape::Sphere { centre, radius } => {
            let c = centre.coords;
            let dd = d.dot(d);
            let b = d.dot(&c);
            let disc = b * b - dd * (c.dot(&c) - radius * radius);
            if disc < 0.0 {
                return None;
            }
            let t = (b - disc.sqrt()) / dd;
            if t <= EPS || t >= limit {
                return None;
            }
            let p = d * t;
            Some((t, (p - c) / *radius, Vector3::zeros(), 0))
        }
        Shape::Cylinder { a, b, radius } => {
            let axis = b - a;
            let length = axis.norm();
            let w = axis / length;
            let m = -a.coords;
            let d_perp = d - w * d.dot(&w);
            let m_perp = m - w * m.dot(&w);
            let qa = d_perp.dot(&d_perp);
            let qb = m_perp.dot(&d_perp);
            let qc = m_perp.dot(&m_perp) - radius * radius;
            let disc = qb * qb - qa * qc;
            if disc < 0.0 || qa <= 0.0 {
                return None;
            }
            let root = disc.sqrt();
            for t in [(-qb - root) / qa, (-qb + root) / qa] {
                if t <= EPS || t >= limit {
                    continue;
                }
                let s = (m + d * t).dot(&w);
                if (0.0..=length).contains(&s) {
                    let radial = m_perp + d_perp * t;
                    return Some((t, radial / *radius, Vector3::new(s, 0.0, 0.0), 0));
                }
            }
            None
        }
        Shape::Cuboid { cam_from_box, half } => {
            let inverse = cam_from_box.inverse();
            let o = inverse.translation.vector;
            let dl = inverse.rotation * d;
            let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut face = 0;
            for axis in 0..3 {
                if dl[axis].abs() < 1e-15 {
                    if o[axis].abs() > half[axis] {
                        return None;
                    }
                    continue;
                }
                let t1 = (-half[axis] - o[axis]) / dl[axis];
                let t2 = (half[axis] - o[axis]) / dl[axis];
                let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
                if lo > t_near {
                    t_near = lo;
                    face = axis;
                }
                t_far = t_far.min(hi);
            }
            if t_near > t_far || t_near <= EPS || t_near >= limit {
                return None;
            }
            let mut normal_local = Vector3::zeros();
            normal_local[face] = -dl[face].signum();
            let side = u64::from(normal_local[face] > 0.0);
            Some((
                t_near,
                cam_from_box.rotation * normal_local,
                Vector3::zeros(),
                2 * face as u64 + side,
            ))
        }
        Shape::Plane {
            cam_from_plane,
            half,
        } => {
            let n = cam_from_plane.rotation * Vector3::z();
            let origin = cam_from_plane.translation.vector;
            let denominator = n.dot(d);
            if denominator.abs() < 1e-15 {
                return None;
            }
            let t = n.dot(&origin) / denominator;
            if t <= EPS || t >= limit || !t.is_finite() {
                return None;
            }
            let local = cam_from_plane
                .inverse_transform_point(&Point3::from(d * t))
                .coords;
            if let Some((hx, hy)) = half {
                if local.x.abs() > *hx || local.y.abs() > *hy {
                    return None;
                }
            }
            Some((t, n, local, 0))
        }
    }
}

/// Albedo and region of a surface at a local point.
fn surface_at(surface: &Surface, local: Vector3<f64>) -> (f64, u64) {
    match surface {
        Surface::Matte(albedo) => (*albedo, 0),
        Surface::Checker { board, dark, light } => match board.printed_at(local.x, local.y) {
            // Every square (or print texel) its own region, so that a corner between four
            // squares is sampled.
            Some((true, region)) => (*dark, 2 + region),
            Some((false, region)) => (*light, 2 + region),
            None => (*light, 1),
        },
        Surface::Texture {
            mean,
            contrast,
            scale,
            seed,
        } => {
            let v = value_noise(local.x / scale, local.y / scale, *seed) * 0.7
                + value_noise(local.x / scale * 3.1, local.y / scale * 3.1, seed ^ 0x9e37) * 0.3;
            ((mean + contrast * (2.0 * v - 1.0)).clamp(0.0, 1.0), 0)
        }
    }
}

/// Smooth value noise in `[0, 1]` on a unit lattice (cubic-smoothed bilinear interpolation of
/// hashed lattice values).
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (smooth(fx), smooth(fy));
    let lattice = |i: i64, k: i64| -> f64 {
        let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (k as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
        h ^= h >> 33;
        h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
        h ^= h >> 33;
        (h >> 11) as f64 / (1u64 << 53) as f64
    };
    let (i, k) = (x0 as i64, y0 as i64);
    let top = lattice(i, k) * (1.0 - sx) + lattice(i + 1, k) * sx;
    let bottom = lattice(i, k + 1) * (1.0 - sx) + lattice(i + 1, k + 1) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// How the scene becomes pixels.
#[derive(Clone, Copy, Debug)]
pub struct Imaging {
    /// Samples per axis in a pixel an edge crosses (8: 64 samples).
    pub edge_samples: u32,
    /// Standard deviation of the Gaussian PSF, px (0: none).
    pub blur_sigma_px: f64,
    /// Electrons per grey level (shot noise: σ² = signal/gain in grey levels²); 0: no shot noise.
    pub electrons_per_level: f64,
    /// Read noise, grey levels.
    pub read_noise: f64,
}

impl Imaging {
    /// Geometry only: no blur, no noise.
    pub const EXACT: Imaging = Imaging {
        edge_samples: 8,
        blur_sigma_px: 0.0,
        electrons_per_level: 0.0,
        read_noise: 0.0,
    };
}

/// The linear (unquantised, noise-free, unblurred) image and, when `coverage_of` names a tag,
/// the fraction of each pixel's samples that see that tag.
pub fn render_linear(
    scene: &Scene,
    rays: &RayGrid,
    edge_samples: u32,
    coverage_of: Option<u32>,
) -> (Vec<f64>, Vec<f64>) {
    let (w, h) = (rays.width, rays.height);
    let s = edge_samples.max(1);
    // Corner traces are shared by four pixels: trace each row of corners once.
    let corner_hits: Vec<(f64, u64, Option<u32>)> = (0..=h)
        .into_par_iter()
        .flat_map_iter(|k| {
            (0..=w).map(move |i| match rays.corner(i, k) {
                Some(xy) => {
                    let d = Vector3::new(xy.x, xy.y, 1.0);
                    let hit = scene.trace(&d);
                    (
                        scene.shade(&d, &hit),
                        region_key(&hit),
                        hit.map(|h| scene.objects[h.object].tag),
                    )
                }
                None => (0.0, u64::MAX - 1, None),
            })
        })
        .collect();
    let corner = |i: u32, k: u32| &corner_hits[(k * (w + 1) + i) as usize];
    let pixels: Vec<(f64, f64)> = (0..h)
        .into_par_iter()
        .flat_map_iter(|py| {
            (0..w).map(move |px| {
                let corners = [
                    corner(px, py),
                    corner(px + 1, py),
                    corner(px, py + 1),
                    corner(px + 1, py + 1),
                ];
                let centre = rays.ray(px, py, 0.0, 0.0).map(|d| {
                    let hit = scene.trace(&d);
                    (
                        scene.shade(&d, &hit),
                        region_key(&hit),
                        hit.map(|h| scene.objects[h.object].tag),
                    )
                });
                let uniform = match &centre {
                    Some(c) => corners.iter().all(|k| k.1 == c.1),
                    None => false,
                };
                let covered = |tag: Option<u32>| {
                    f64::from(u8::from(coverage_of.is_some() && tag == coverage_of))
                };
                if uniform {
                    let c = centre.as_ref().map_or((0.0, 0, None), |c| *c);
                    let value = 0.5 * c.0 + corners.iter().map(|k| k.0).sum::<f64>() / 8.0;
                    return (value, covered(c.2));
                }
                let mut value = 0.0;
                let mut coverage = 0.0;
                for b in 0..s {
                    for a in 0..s {
                        let du = (a as f64 + 0.5) / s as f64 - 0.5;
                        let dv = (b as f64 + 0.5) / s as f64 - 0.5;
                        if let Some(d) = rays.ray(px, py, du, dv) {
                            let hit = scene.trace(&d);
                            value += scene.shade(&d, &hit);
                            coverage += covered(hit.map(|h| scene.objects[h.object].tag));
                        }
                    }
                }
                let n = (s * s) as f64;
                (value / n, coverage / n)
            })
        })
        .collect();
    pixels.into_iter().unzip()
}

/// Renders an 8-bit grey photo: geometry and shading, PSF, shot and read noise, quantisation.
/// The same inputs give the same bytes on any number of threads.
pub fn render(scene: &Scene, rays: &RayGrid, imaging: &Imaging, seed: u64) -> Vec<u8> {
    let (w, h) = (rays.width as usize, rays.height as usize);
    let (mut image, _) = render_linear(scene, rays, imaging.edge_samples, None);
    if imaging.blur_sigma_px > 0.0 {
        image = gaussian_blur(&image, w, h, imaging.blur_sigma_px);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    image
        .iter()
        .map(|&value| {
            let shot = if imaging.electrons_per_level > 0.0 {
                value.max(0.0) / imaging.electrons_per_level
            } else {
                0.0
            };
            let sigma = (shot + imaging.read_noise * imaging.read_noise).sqrt();
            let n: f64 = if sigma > 0.0 {
                let z: f64 = StandardNormal.sample(&mut rng);
                sigma * z
            } else {
                0.0
            };
            (value + n).round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pinhole() -> Camera {
        Camera::new(200, 150, 400.0, 400.0, 99.5, 74.5, &[0.0; 5]).unwrap()
    }

    fn lighting() -> Lighting {
        Lighting {
            to_light: Vector3::new(0.0, 0.0, -1.0),
            ambient: 0.3,
            exposure: 200.0,
            sky: 20.0,
        }
    }

    #[test]
    fn a_sphere_is_where_it_projects_and_its_area_is_exact() {
        let camera = pinhole();
        let rays = RayGrid::new(&camera);
        let scene = Scene {
            objects: vec![Object {
                shape: Shape::Sphere {
                    centre: Point3::new(0.0, 0.0, 2.0),
                    radius: 0.1,
                },
                surface: Surface::Matte(1.0),
                tag: 7,
            }],
            lighting: lighting(),
        };
        let (_, coverage) = render_linear(&scene, &rays, 8, Some(7));
        // The silhouette of a sphere of radius r at distance c is a circle of angular radius
        // asin(r/c): area π (f tan(asin(r/c)))² px².
        let angle = (0.1f64 / 2.0).asin();
        let expected = std::f64::consts::PI * (400.0 * angle.tan()).powi(2);
        let area: f64 = coverage.iter().sum();
        assert!(
            (area - expected).abs() / expected < 2e-3,
            "area {area} expected {expected}"
        );
    }

    #[test]
    fn same_seed_same_bytes() {
        let camera = pinhole();
        let rays = RayGrid::new(&camera);
        let scene = Scene {
            objects: vec![Object {
                shape: Shape::Cylinder {
                    a: Point3::new(-0.2, -0.1, 2.0),
                    b: Point3::new(0.2, 0.1, 2.5),
                    radius: 0.02,
                },
                surface: Surface::Matte(0.8),
                tag: 1,
            }],
            lighting: lighting(),
        };
        let imaging = Imaging {
            edge_samples: 4,
            blur_sigma_px: 0.8,
            electrons_per_level: 20.0,
            read_noise: 1.5,
        };
        let first = render(&scene, &rays, &imaging, 5);
        let second = render(&scene, &rays, &imaging, 5);
        assert_eq!(first, second);
        assert_ne!(first, render(&scene, &rays, &imaging, 6));
    }
}
