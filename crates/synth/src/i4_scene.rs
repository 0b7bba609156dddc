//! The I4 as the camera sees it: rails, carriages, the eight bars between their sphere joints,
//! the two plate parts with an optional board, a textured floor, clutter and occluders; and the
//! analytic truth of every bar's limb lines and their visible parts.
//!
//! Tags: bar `(leg j, side)` is `bar_tag(j, side)` (1…8); its joint spheres are tagged
//! apart, so that the bar's truth covers the cylinder only.

use legcal_lens::Camera;
use legcal_model::kinematics::{joints_a, joints_b};
use legcal_model::{bar_axis, limb_plane_normals, Bar, Joints, LegGeometry, Params, Pose, Side};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::board::Board;
use crate::scene::{Lighting, Object, Scene, Shape, Surface};

/// What surrounds the mechanism.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Background {
    /// A dim textured floor (the bars are brighter than it).
    Dark,
    /// A bright textured floor (the bars' shaded limbs are darker than it).
    Bright,
}

/// Appearance of the scene beyond the mechanism's geometry.
#[derive(Clone, Debug)]
pub struct SceneStyle {
    /// The floor under the robot.
    pub background: Background,
    /// Height of the floor, base frame (m, below the plate).
    pub floor_z: f64,
    /// Random boxes and cables lying on the floor.
    pub clutter: usize,
    /// Random spheres floating between the camera and the legs, each hiding part of a bar.
    pub occluders: usize,
    /// A board on plate part a: the board, and `part_a_from_board`.
    pub plate_board: Option<(Board, Isometry3<f64>)>,
    /// Unit direction towards the light, base frame.
    pub to_light_in_base: Vector3<f64>,
    /// Fraction of the light that is ambient (reaches every surface).
    pub ambient: f64,
    /// Grey level of a white surface facing the light.
    pub exposure: f64,
}

impl SceneStyle {
    /// A paper-like scene: a light beside the camera, a bright textured floor (a light sheet
    /// under the robot: the bars' limbs, which a light beside the camera leaves dark, stand
    /// out against it), the plate board visible.
    pub fn paper_like() -> SceneStyle {
        SceneStyle {
            background: Background::Bright,
            floor_z: -1.45,
            clutter: 6,
            occluders: 0,
            plate_board: Some((Board::chessboard(7, 5, 0.02), plate_board_pose())),
            to_light_in_base: Vector3::new(0.05, -0.05, 1.0).normalize(),
            ambient: 0.25,
            exposure: 235.0,
        }
    }
}

/// The board on plate part a: centred 30 mm from `C_a` along `y_B`, on the part's top face,
/// its x along `x_B`.
pub fn plate_board_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.03, PLATE_TOP + 0.0002),
        UnitQuaternion::identity(),
    )
}

/// Top face of each plate part relative to its centre (below the lower joint spheres).
const PLATE_TOP: f64 = -0.013;
/// Joint sphere radius as a multiple of the bar radius.
pub const JOINT_RADIUS_FACTOR: f64 = 1.4;
const BAR_ALBEDO: f64 = 0.78;

/// Tag of bar `(leg, side)`, `leg` 0-based: 1…8.
pub fn bar_tag(leg: usize, side: Side) -> u32 {
    1 + 2 * leg as u32 + side.index() as u32
}

/// What an object of a photo's scene is (for another renderer's materials).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectRole {
    /// One of the eight observed bars.
    Bar,
    /// A joint sphere at a bar's end.
    Joint,
    /// Rails, carriages, short sides, plate parts.
    Mechanism,
    /// The board on plate part a.
    PlateBoard,
    /// The floor under the robot.
    Floor,
    /// Boxes and cables on the floor.
    Clutter,
    /// Spheres between the camera and the legs.
    Occluder,
    /// The checkerboard of a board photo.
    Board,
    /// The wall behind a board photo's board.
    Wall,
}

/// The role of a tag of [`i4_scene`]'s objects.
pub fn role_of_tag(tag: u32) -> ObjectRole {
    match tag {
        1..=8 => ObjectRole::Bar,
        JOINT_TAG => ObjectRole::Joint,
        PLATE_BOARD_TAG => ObjectRole::PlateBoard,
        FLOOR_TAG => ObjectRole::Floor,
        CLUTTER_TAG => ObjectRole::Clutter,
        OCCLUDER_TAG => ObjectRole::Occluder,
        _ => ObjectRole::Mechanism,
    }
}

const JOINT_TAG: u32 = 20;
const MECHANISM_TAG: u32 = 30;
const PLATE_BOARD_TAG: u32 = 40;
const FLOOR_TAG: u32 = 50;
const CLUTTER_TAG: u32 = 60;
const OCCLUDER_TAG: u32 = 70;

/// The scene of one photo, camera frame.
pub fn i4_scene(
    params: &Params,
    legs: &LegGeometry,
    q: &Joints,
    pose: &Pose,
    cam_from_base: &Isometry3<f64>,
    style: &SceneStyle,
    seed: u64,
) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mechanism = Mechanism {
        params,
        legs,
        q,
        pose,
        cam_from_base,
    };
    let mut objects: Vec<Object> = Vec::new();
    push_legs(&mut objects, &mechanism);
    push_rails_and_plate(&mut objects, &mechanism, style);
    // The floor, the clutter and the occluders draw from `rng` in this order.
    push_floor(&mut objects, cam_from_base, style, &mut rng);
    push_clutter(&mut objects, cam_from_base, style, &mut rng);
    push_occluders(&mut objects, &mechanism, style.occluders, &mut rng);
    let to_light = (cam_from_base.rotation * style.to_light_in_base).normalize();
    Scene {
        objects,
        lighting: Lighting {
            to_light,
            ambient: style.ambient,
            exposure: style.exposure,
            sky: 15.0,
        },
    }
}

/// The mechanism in one photo: its parameters and bars, the encoders and plate pose, and where
/// the camera is (`cam_from_base`).
struct Mechanism<'a> {
    params: &'a Params,
    legs: &'a LegGeometry,
    q: &'a Joints,
    pose: &'a Pose,
    cam_from_base: &'a Isometry3<f64>,
}

impl Mechanism<'_> {
    /// A base-frame point in the camera frame.
    fn to_cam(&self, p: Point3<f64>) -> Point3<f64> {
        self.cam_from_base * p
    }
}

/// The bars, their joints, the parallelograms' short sides and the carriages.
fn push_legs(objects: &mut Vec<Object>, m: &Mechanism) {
    let (params, legs) = (m.params, m.legs);
    let a = joints_a(params, m.q);
    let b = joints_b(params, m.pose);
    let r = legs.bar_radius;
    let joint_r = JOINT_RADIUS_FACTOR * r;
    for leg in 0..4 {
        let e = legs.bar_spacing_dir_in_base[leg].normalize() * legs.bar_half_spacing[leg];
        for side in Side::BOTH {
            let axis = bar_axis(params, legs, m.q, m.pose, leg, side);
            let top = axis.point;
            let bottom = axis.point + params.l * axis.dir;
            objects.push(Object {
                shape: Shape::Cylinder {
                    a: m.to_cam(top),
                    b: m.to_cam(bottom),
                    radius: r,
                },
                surface: Surface::Matte(BAR_ALBEDO),
                tag: bar_tag(leg, side),
            });
            for centre in [top, bottom] {
                objects.push(Object {
                    shape: Shape::Sphere {
                        centre: m.to_cam(centre),
                        radius: joint_r,
                    },
                    surface: Surface::Matte(0.6),
                    tag: JOINT_TAG,
                });
            }
        }
        for centre in [a[leg], b[leg]] {
            objects.push(Object {
                shape: Shape::Cylinder {
                    a: m.to_cam(centre - e),
                    b: m.to_cam(centre + e),
                    radius: 0.6 * r,
                },
                surface: Surface::Matte(0.5),
                tag: MECHANISM_TAG,
            });
        }
        // The carriage above joint A_j.
        objects.push(cuboid(
            m.cam_from_base,
            a[leg] + Vector3::new(0.0, 0.0, joint_r + 0.022),
            Vector3::new(0.06, 0.07, 0.02),
            0.45,
            MECHANISM_TAG,
        ));
    }
}

/// The two rails above the carriages, the two plate parts, and the board on part a.
fn push_rails_and_plate(objects: &mut Vec<Object>, m: &Mechanism, style: &SceneStyle) {
    let params = m.params;
    let joint_r = JOINT_RADIUS_FACTOR * m.legs.bar_radius;
    for y in [0.0, 2.0 * params.h] {
        objects.push(cuboid(
            m.cam_from_base,
            Point3::new(0.0, y, joint_r + 0.06),
            Vector3::new(1.6, 0.03, 0.018),
            0.35,
            MECHANISM_TAG,
        ));
    }
    // Plate parts: a spans B1, B2 (y from −70 to +120 mm about C_a), b spans B3, B4.
    let c_a = m.pose.c_a_in_base;
    let c_b = c_a + Vector3::new(m.pose.delta, 2.0 * params.d, 0.0);
    let half_x = params.s + 0.03;
    for (centre, y_low, y_high) in [(c_a, -0.07, 0.12), (c_b, -0.12, 0.07)] {
        objects.push(cuboid(
            m.cam_from_base,
            centre + Vector3::new(0.0, (y_low + y_high) / 2.0, PLATE_TOP - 0.012),
            Vector3::new(half_x, (y_high - y_low) / 2.0, 0.012),
            0.55,
            MECHANISM_TAG,
        ));
    }
    if let Some((board, part_a_from_board)) = &style.plate_board {
        let base_from_board = Translation3::from(c_a.coords) * part_a_from_board;
        objects.push(Object {
            shape: Shape::Plane {
                cam_from_plane: m.cam_from_base * base_from_board,
                half: Some(printed_half_extent(board)),
            },
            surface: Surface::Checker {
                board: board.clone(),
                dark: 0.08,
                light: 0.9,
            },
            tag: PLATE_BOARD_TAG,
        });
    }
}

/// The textured floor at `style.floor_z` (base frame); its texture seed is `rng`'s next draw.
fn push_floor(
    objects: &mut Vec<Object>,
    cam_from_base: &Isometry3<f64>,
    style: &SceneStyle,
    rng: &mut ChaCha8Rng,
) {
    let (mean, contrast) = match style.background {
        Background::Dark => (0.25, 0.08),
        Background::Bright => (0.8, 0.07),
    };
    let floor = Isometry3::translation(0.0, 0.0, style.floor_z);
    objects.push(Object {
        shape: Shape::Plane {
            cam_from_plane: cam_from_base * floor,
            half: None,
        },
        surface: Surface::Texture {
            mean,
            contrast,
            scale: 0.12,
            seed: rng.gen(),
        },
        tag: FLOOR_TAG,
    });
}

/// `style.clutter` random objects on the floor, boxes and cables in turn.
fn push_clutter(
    objects: &mut Vec<Object>,
    cam_from_base: &Isometry3<f64>,
    style: &SceneStyle,
    rng: &mut ChaCha8Rng,
) {
    for k in 0..style.clutter {
        let centre = Point3::new(
            rng.gen_range(-0.8..0.8),
            rng.gen_range(-0.2..1.2),
            style.floor_z,
        );
        let albedo = rng.gen_range(0.05..0.95);
        if k % 2 == 0 {
            let half = Vector3::new(
                rng.gen_range(0.02..0.12),
                rng.gen_range(0.02..0.12),
                rng.gen_range(0.01..0.06),
            );
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), rng.gen_range(0.0..3.2));
            objects.push(Object {
                shape: Shape::Cuboid {
                    cam_from_box: cam_from_base
                        * Isometry3::from_parts(
                            Translation3::from(centre.coords + Vector3::new(0.0, 0.0, half.z)),
                            UnitQuaternion::from_rotation_matrix(&turn),
                        ),
                    half,
                },
                surface: Surface::Matte(albedo),
                tag: CLUTTER_TAG,
            });
        } else {
            // A cable: a straight thin cylinder on the floor (a line that is not a bar).
            let angle: f64 = rng.gen_range(0.0..3.2);
            let half_length = rng.gen_range(0.1..0.4);
            let along = Vector3::new(angle.cos(), angle.sin(), 0.0) * half_length;
            let radius = rng.gen_range(0.004..0.01);
            let lift = Vector3::new(0.0, 0.0, radius);
            objects.push(Object {
                shape: Shape::Cylinder {
                    a: cam_from_base * (centre - along + lift),
                    b: cam_from_base * (centre + along + lift),
                    radius,
                },
                surface: Surface::Matte(albedo),
                tag: CLUTTER_TAG,
            });
        }
    }
}

/// `count` random spheres between the camera and a random bar, each hiding part of it.
fn push_occluders(objects: &mut Vec<Object>, m: &Mechanism, count: usize, rng: &mut ChaCha8Rng) {
    for _ in 0..count {
        let leg = rng.gen_range(0..4);
        let side = if rng.gen_bool(0.5) {
            Side::Plus
        } else {
            Side::Minus
        };
        let axis = bar_axis(m.params, m.legs, m.q, m.pose, leg, side);
        let target = m.to_cam(axis.point + rng.gen_range(0.2..0.8) * m.params.l * axis.dir);
        let centre = Point3::from(target.coords * rng.gen_range(0.4..0.7));
        objects.push(Object {
            shape: Shape::Sphere {
                centre,
                radius: rng.gen_range(0.01..0.025),
            },
            surface: Surface::Matte(rng.gen_range(0.1..0.9)),
            tag: OCCLUDER_TAG,
        });
    }
}

fn cuboid(
    cam_from_base: &Isometry3<f64>,
    centre: Point3<f64>,
    half: Vector3<f64>,
    albedo: f64,
    tag: u32,
) -> Object {
    Object {
        shape: Shape::Cuboid {
            cam_from_box: cam_from_base * Isometry3::translation(centre.x, centre.y, centre.z),
            half,
        },
        surface: Surface::Matte(albedo),
        tag,
    }
}

/// Half extent of the printed board with its one-square margin.
pub fn printed_half_extent(board: &Board) -> (f64, f64) {
    (
        (board.cols as f64 + 3.0) / 2.0 * board.square,
        (board.rows as f64 + 3.0) / 2.0 * board.square,
    )
}

/// One limb line of a bar: the tangent line of the cylinder seen from the optical centre.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LimbTruth {
    /// Unit normal of the interpretation plane (camera frame), oriented towards the bar axis
    /// (`normal·point > 0`): in undistorted normalized coordinates the limb is
    /// `normal·(x, y, 1) = 0`.
    pub normal: [f64; 3],
    /// The limb's end on the cylinder surface at the upper sphere centre's cross-section (m,
    /// camera frame).
    pub start: [f64; 3],
    /// Its end at the lower sphere centre's cross-section (m, camera frame).
    pub end: [f64; 3],
    /// Visible parts as fractions `[s0, s1]` of the way from `start` to `end` (not hidden by
    /// the joints, other objects, or the image border).
    pub visible: Vec<[f64; 2]>,
    /// The same parts' ends in pixels.
    pub visible_px: Vec<[[f64; 2]; 2]>,
}

/// The truth of one bar in one photo.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BarTruth {
    /// The bar (`leg` 1-based and `side` ±1 in the file).
    #[serde(flatten)]
    pub bar: Bar,
    /// The bar's radius (m).
    pub radius: f64,
    /// Axis direction (base → plate), unit vector in the camera frame.
    pub u: [f64; 3],
    /// The axis point nearest the optical centre (m, camera frame).
    pub point: [f64; 3],
    /// The two limbs, ordered by the sign of `(u × point)·normal`: first negative, then positive.
    pub limbs: [LimbTruth; 2],
    /// Fraction of the bar's limb length that is visible (mean of the two limbs).
    pub visible_fraction: f64,
}

/// The truth of one photo.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PhotoTruth {
    /// The photo, relative to the dataset folder (`legs/0001.png`).
    pub image: String,
    /// Its bars (a bar the camera is inside is left out).
    pub bars: Vec<BarTruth>,
}

/// The truth file beside a rendered dataset (`truth-limbs.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LimbsFile {
    /// Every leg photo, in `legs.csv` order.
    pub photos: Vec<PhotoTruth>,
}

/// Points sampled along each limb for the visibility truth.
const VISIBILITY_SAMPLES: usize = 400;

/// Limb truth of every bar in one photo's scene (a bar the camera is inside is left out).
#[allow(clippy::too_many_arguments)] // the photo's full description; grouping it adds nothing
pub fn limbs_truth(
    params: &Params,
    legs: &LegGeometry,
    q: &Joints,
    pose: &Pose,
    cam_from_base: &Isometry3<f64>,
    camera: &Camera,
    scene: &Scene,
    image: &str,
) -> PhotoTruth {
    let mut bars = Vec::with_capacity(8);
    for leg in 0..4 {
        for side in Side::BOTH {
            let axis = bar_axis(params, legs, q, pose, leg, side).transformed(cam_from_base);
            // A bar with the camera inside it has no limbs: it is left out.
            bars.extend(bar_truth(
                &axis.point,
                &axis.dir,
                params.l,
                legs.bar_radius,
                camera,
                scene,
                bar_tag(leg, side),
                leg,
                side,
            ));
        }
    }
    PhotoTruth {
        image: image.to_string(),
        bars,
    }
}

#[allow(clippy::too_many_arguments)] // one bar's full description
fn bar_truth(
    top: &Point3<f64>,
    u: &Vector3<f64>,
    length: f64,
    r: f64,
    camera: &Camera,
    scene: &Scene,
    tag: u32,
    leg: usize,
    side: Side,
) -> Option<BarTruth> {
    // Axis point nearest the optical centre, and the two tangent planes through the centre.
    let x0 = top - u * top.coords.dot(u);
    let normals = limb_plane_normals(top, u, r)?;
    let limbs = normals.map(|n| {
        let start = top - n * r;
        let end = start + u * length;
        let mut visible = Vec::new();
        let mut visible_px = Vec::new();
        let mut run: Option<(f64, Vector2<f64>, f64, Vector2<f64>)> = None;
        for k in 0..=VISIBILITY_SAMPLES {
            let f = k as f64 / VISIBILITY_SAMPLES as f64;
            let on_limb = start + (end - start) * f;
            // Just inside the silhouette: the ray there meets this bar's surface first unless
            // something hides it.
            let inside = on_limb + n * (0.03 * r);
            let seen = camera.project(&on_limb).filter(|p| {
                p.x >= -0.5
                    && p.y >= -0.5
                    && p.x <= camera.width as f64 - 0.5
                    && p.y <= camera.height as f64 - 0.5
            });
            let hit_tag = scene.tag_along(&inside.coords);
            match (seen, hit_tag == Some(tag)) {
                (Some(p), true) => {
                    run = Some(match run {
                        None => (f, p, f, p),
                        Some((f0, p0, _, _)) => (f0, p0, f, p),
                    });
                }
                _ => {
                    if let Some((f0, p0, f1, p1)) = run.take() {
                        visible.push([f0, f1]);
                        visible_px.push([[p0.x, p0.y], [p1.x, p1.y]]);
                    }
                }
            }
        }
        if let Some((f0, p0, f1, p1)) = run {
            visible.push([f0, f1]);
            visible_px.push([[p0.x, p0.y], [p1.x, p1.y]]);
        }
        LimbTruth {
            normal: n.into(),
            start: start.coords.into(),
            end: end.coords.into(),
            visible,
            visible_px,
        }
    });
    let fraction = limbs
        .iter()
        .map(|l| l.visible.iter().map(|[a, b]| b - a).sum::<f64>())
        .sum::<f64>()
        / 2.0;
    Some(BarTruth {
        bar: Bar::new(leg, side),
        radius: r,
        u: (*u).into(),
        point: x0.coords.into(),
        limbs,
        visible_fraction: fraction,
    })
}
