//! A whole synthetic dataset in the layout of `docs/dataset.md`: leg photos with their encoder
//! readings, checkerboard photos, a straightness line, `i4.toml`, `truth.json`, and beside them
//! `truth-limbs.json` (every bar's analytic limb lines and their visible parts, per photo).
//!
//! Everything is checked before the first file is written (poses reachable, every photo sees
//! a bar), and the dataset is written into a temporary sibling folder renamed into place at the
//! end: a failure never leaves half a dataset.

use std::path::{Path, PathBuf};

use legcal_dataset::config::{BoardConfig, CameraPrior, LegsConfig};
use legcal_dataset::{legs_csv, matrix_of, I4Config, ToolStamp, TruthFile};
use legcal_lens::Camera;
use legcal_model::{inverse, Pose};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::axes::{from_rows, generate, AxisNoise, Scenario, SynthError, SyntheticSet};
use crate::board::{board_poses, Board};
use crate::i4_scene::{
    i4_scene, limbs_truth, printed_half_extent, role_of_tag, Background, LimbsFile, ObjectRole,
    PhotoTruth, SceneStyle,
};
use crate::scene::{render, Imaging, Lighting, Object, RayGrid, Scene, Shape, Surface};
use crate::scene_file::{CameraRecord, SceneFile};

/// Everything that defines a rendered dataset.
#[derive(Clone, Debug)]
pub struct Preset {
    /// Mechanism, prior, true camera placement, pose sets.
    pub scenario: Scenario,
    /// The true intrinsics.
    pub camera: Camera,
    /// How far `[camera_prior]` in `i4.toml` is from the true placement: position (m) and
    /// viewing direction (degrees).
    pub camera_prior_error: (f64, f64),
    /// Blur, noise and anti-aliasing of every photo.
    pub imaging: Imaging,
    /// The scene around the mechanism in the leg photos.
    pub style: SceneStyle,
    /// The calibration board of the board photos.
    pub board: Board,
    /// How many board photos.
    pub board_photos: usize,
    /// Board distances from the camera, m.
    pub board_distance: (f64, f64),
    /// Largest tilt of a board photo's board about its x and y axes (degrees).
    pub board_tilt_deg: f64,
    /// Straightness line: start of `C_a` (base frame), direction, length (m) and points.
    pub straightness: Option<(Point3<f64>, Vector3<f64>, f64, usize)>,
    /// The leg photos to take (`legs.csv` rows, e.g. a `legcal plan`) instead of the
    /// scenario's pose sets.
    pub plan: Option<Vec<legcal_dataset::LegRow>>,
}

impl Preset {
    /// The paper-like set: truth = the paper's identified values, prior = its a priori values,
    /// 1024×768 with a 3.6 mm lens (fx ≈ 780 px, k1 = −0.30), 5 photos per locked actuator + 20
    /// free, 26 board photos (what fits the sample's 25 MB), the plate board visible in the leg
    /// photos, a bright floor.
    pub fn paper_like() -> Preset {
        let mut scenario = Scenario::paper_like();
        scenario.noise = AxisNoise::NONE;
        Preset {
            scenario,
            camera: Camera::new(
                1024,
                768,
                780.0,
                780.0,
                515.3,
                380.2,
                &[-0.30, 0.10, 0.0005, -0.0003, -0.015],
            )
            .unwrap_or_else(|_| unreachable!("the preset's intrinsics are valid")),
            camera_prior_error: (0.02, 2.0),
            imaging: Imaging {
                edge_samples: 8,
                blur_sigma_px: 0.7,
                electrons_per_level: 100.0,
                read_noise: 1.0,
            },
            style: SceneStyle::paper_like(),
            board: Board::chessboard(9, 6, 0.025),
            board_photos: 26,
            board_distance: (0.3, 0.65),
            board_tilt_deg: 35.0,
            // Diagonal in x, y and z: a line along x_B alone moves every carriage alike and comes
            // out straight through any parameters.
            straightness: Some((
                Point3::new(-0.25, 0.30, -0.85),
                Vector3::new(1.0, 0.3, 0.2),
                0.5,
                11,
            )),
            plan: None,
        }
    }
}

/// Why a dataset cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The poses or the camera placement cannot be generated.
    #[error(transparent)]
    Poses(#[from] SynthError),
    /// A leg photo would show no bar.
    #[error("{image}: the camera at {position:?} m (base frame) sees no bar of the robot at plate pose C_a = {c_a:?} m, δ = {delta} m; aim the camera at the legs")]
    NoBarVisible {
        /// The photo.
        image: String,
        /// The camera's position (m, base frame).
        position: [f64; 3],
        /// The plate's `C_a` (m, base frame).
        c_a: [f64; 3],
        /// The plate's slide `δ` (m).
        delta: f64,
    },
    /// A point of the straightness line has no inverse kinematics.
    #[error("straightness point {index} (C_a = {c_a:?} m) is out of reach: {reason}; shorten or move the line")]
    StraightnessUnreachable {
        /// The point, 1-based.
        index: usize,
        /// Its `C_a` (m, base frame).
        c_a: [f64; 3],
        /// Why it is out of reach.
        reason: String,
    },
    /// The board photos' poses cannot be generated (the reason).
    #[error("board photos: {0}")]
    Boards(String),
    /// The output folder holds files and replacing it was not asked for.
    #[error(
        "{path}: exists and is not empty; choose another folder or pass --force to replace it"
    )]
    WouldOverwrite {
        /// The output folder.
        path: PathBuf,
    },
    /// A file or folder cannot be written.
    #[error("{path}: {message}")]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The system's error.
        message: String,
    },
}

/// What was written.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Leg photos written.
    pub leg_photos: usize,
    /// Board photos written.
    pub board_photos: usize,
    /// Size of the dataset folder (bytes).
    pub bytes: u64,
}

/// One photo to render.
struct Shot {
    image: String,
    scene: Scene,
    seed: u64,
}

/// The leg photos before rendering: their scenes, and the truth of every bar's limbs.
struct LegPhotos {
    shots: Vec<Shot>,
    truth: Vec<PhotoTruth>,
}

/// Everything a dataset is made of before a pixel is rendered, and the random stream left for
/// what comes after the photos (the perturbed camera prior).
struct Plan {
    set: SyntheticSet,
    legs: LegPhotos,
    boards: Vec<Shot>,
    straightness: Vec<[f64; 4]>,
    rng: ChaCha8Rng,
}

/// Draws the whole dataset but its pixels. Every random draw comes from one stream, in this
/// order: the leg photos (each its scene's seed, then its noise seed), the board poses' seed,
/// the wall's seed, each board photo's noise seed; [`simulate`] then draws the camera prior.
fn plan(preset: &Preset, seed: u64) -> Result<Plan, SimulateError> {
    let scenario = &preset.scenario;
    let set = match &preset.plan {
        Some(rows) => from_rows(scenario, rows, seed)?,
        None => generate(scenario, seed)?,
    };
    // Every random draw below comes from `rng`, in this order.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1e65);
    let legs = leg_photos(preset, &set, &mut rng)?;
    let straightness = match preset.straightness {
        Some(line) => straightness_rows(&scenario.truth, line)?,
        None => Vec::new(),
    };
    let board_poses = board_poses(
        &preset.camera,
        &preset.board,
        preset.board_photos,
        preset.board_distance,
        preset.board_tilt_deg,
        rng.gen(),
    )
    .map_err(|e| SimulateError::Boards(e.to_string()))?;
    let wall_seed: u64 = rng.gen();
    let boards = board_poses
        .iter()
        .enumerate()
        .map(|(k, pose)| Shot {
            image: format!("camera/{:04}.png", k + 1),
            // The board is photographed in front of a grey wall, whatever is under the robot.
            scene: board_scene(&preset.board, pose, Background::Dark, wall_seed ^ k as u64),
            seed: rng.gen(),
        })
        .collect();
    Ok(Plan {
        set,
        legs,
        boards,
        straightness,
        rng,
    })
}

/// The scene of every photo `simulate(preset, seed, …)` renders, leg photos first, as files for
/// another renderer (`legcal simulate --export-scenes`).
pub fn scene_files(preset: &Preset, seed: u64) -> Result<Vec<SceneFile>, SimulateError> {
    let plan = plan(preset, seed)?;
    let legs =
        plan.legs.shots.iter().map(|shot| {
            SceneFile::of_scene(&shot.scene, &preset.camera, &shot.image, &role_of_tag)
        });
    let boards = plan.boards.iter().map(|shot| {
        SceneFile::of_scene(&shot.scene, &preset.camera, &shot.image, &|tag| {
            if tag == BOARD_TAG {
                ObjectRole::Board
            } else {
                ObjectRole::Wall
            }
        })
    });
    Ok(legs.chain(boards).collect())
}

/// Renders and writes the dataset. `progress(done, total)` is called after each photo.
pub fn simulate(
    preset: &Preset,
    seed: u64,
    out: &Path,
    replace: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Summary, SimulateError> {
    let occupied = out.exists()
        && std::fs::read_dir(out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true);
    if occupied && !replace {
        return Err(SimulateError::WouldOverwrite {
            path: out.to_path_buf(),
        });
    }
    let scenario = &preset.scenario;
    let Plan {
        set,
        legs,
        boards,
        straightness,
        mut rng,
    } = plan(preset, seed)?;

    // Write into a sibling folder, renamed into place at the end.
    let staging = staging_folder(out);
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| write_error(&staging, &e))?;
    }
    for sub in ["legs", "camera"] {
        let dir = staging.join(sub);
        std::fs::create_dir_all(&dir).map_err(|e| write_error(&dir, &e))?;
    }
    render_photos(preset, &staging, &legs.shots, &boards, progress)?;

    let tool = ToolStamp::of_this_process();
    let prior_placement = perturbed_placement(scenario, preset.camera_prior_error, &mut rng);
    let counts = (legs.shots.len(), boards.len());
    let texts = [
        ("i4.toml", i4_toml(preset, prior_placement, &tool)),
        ("legs.csv", legs_csv::to_csv(&set.rows)),
        ("truth.json", truth_json(preset, &set.cam_from_base)),
        (
            "truth-limbs.json",
            serde_json::to_string(&LimbsFile { photos: legs.truth }).unwrap_or_default(),
        ),
        ("README.md", readme(preset, seed, counts, &tool)),
    ];
    for (name, text) in texts {
        let path = staging.join(name);
        std::fs::write(&path, text).map_err(|e| write_error(&path, &e))?;
    }
    if !straightness.is_empty() {
        let path = staging.join("straightness.csv");
        std::fs::write(&path, straightness_csv(&straightness))
            .map_err(|e| write_error(&path, &e))?;
    }
    if out.exists() {
        std::fs::remove_dir_all(out).map_err(|e| write_error(out, &e))?;
    }
    std::fs::rename(&staging, out).map_err(|e| write_error(out, &e))?;
    Ok(Summary {
        leg_photos: counts.0,
        board_photos: counts.1,
        bytes: folder_bytes(out),
    })
}

fn write_error(path: &Path, e: &dyn std::fmt::Display) -> SimulateError {
    SimulateError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The scene and limb truth of each leg photo, drawing from `rng` its scene's seed, then its
/// noise seed; a photo that sees no bar is an error.
fn leg_photos(
    preset: &Preset,
    set: &SyntheticSet,
    rng: &mut ChaCha8Rng,
) -> Result<LegPhotos, SimulateError> {
    let scenario = &preset.scenario;
    let params = &scenario.truth;
    let cam_from_base = set.cam_from_base;
    let mut shots = Vec::with_capacity(set.rows.len());
    let mut truths = Vec::with_capacity(set.rows.len());
    for (row, pose) in set.rows.iter().zip(&set.poses) {
        let scene = i4_scene(
            params,
            &scenario.legs,
            &row.q,
            pose,
            &cam_from_base,
            &preset.style,
            rng.gen(),
        );
        let truth = limbs_truth(
            params,
            &scenario.legs,
            &row.q,
            pose,
            &cam_from_base,
            &preset.camera,
            &scene,
            &row.image,
        );
        if truth.bars.iter().all(|b| b.visible_fraction <= 0.0) {
            return Err(SimulateError::NoBarVisible {
                image: row.image.clone(),
                position: scenario.camera_position_in_base.coords.into(),
                c_a: pose.c_a_in_base.coords.into(),
                delta: pose.delta,
            });
        }
        truths.push(truth);
        shots.push(Shot {
            image: row.image.clone(),
            scene,
            seed: rng.gen(),
        });
    }
    Ok(LegPhotos {
        shots,
        truth: truths,
    })
}

/// Renders the leg photos, then the board photos, into `staging` as PNG.
fn render_photos(
    preset: &Preset,
    staging: &Path,
    shots: &[Shot],
    boards: &[Shot],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(), SimulateError> {
    let camera = &preset.camera;
    let rays = RayGrid::new(camera);
    let total = shots.len() + boards.len();
    let mut done = 0;
    let save = |name: &str, pixels: Vec<u8>| -> Result<(), SimulateError> {
        let path = staging.join(name);
        let image = image::GrayImage::from_raw(camera.width, camera.height, pixels)
            .ok_or_else(|| write_error(&path, &"image buffer of the wrong size"))?;
        image.save(&path).map_err(|e| write_error(&path, &e))
    };
    for shot in shots.iter().chain(boards) {
        save(
            &shot.image,
            render(&shot.scene, &rays, &preset.imaging, shot.seed),
        )?;
        done += 1;
        progress(done, total);
    }
    Ok(())
}

/// `i4.toml`: the prior, the legs, both boards and the perturbed camera placement.
fn i4_toml(preset: &Preset, prior_placement: CameraPrior, tool: &ToolStamp) -> String {
    let scenario = &preset.scenario;
    let plate_board = preset.style.plate_board.as_ref();
    let config = I4Config {
        prior: scenario.prior,
        legs: LegsConfig::from_geometry(&scenario.legs),
        calibration_board: Some(BoardConfig::chessboard(
            [preset.board.cols, preset.board.rows],
            preset.board.square,
        )),
        plate_board: plate_board.map(|(b, _)| BoardConfig::chessboard([b.cols, b.rows], b.square)),
        camera_prior: Some(prior_placement),
    };
    format!(
        "# Synthetic I4 dataset, written by {} {}\n{}",
        tool.name,
        tool.version,
        config.to_toml()
    )
}

/// `truth.json`: the true parameters, intrinsics, `cam_from_base` and plate board pose.
fn truth_json(preset: &Preset, cam_from_base: &Isometry3<f64>) -> String {
    let (scenario, camera) = (&preset.scenario, &preset.camera);
    let truth = TruthFile {
        params: scenario.truth,
        camera: serde_json::to_value(CameraRecord::of(camera)).ok(),
        cam_from_base: matrix_of(cam_from_base),
        legs: LegsConfig::from_geometry(&scenario.legs),
        plate_board_in_part_a: preset
            .style
            .plate_board
            .as_ref()
            .map(|(_, pose)| matrix_of(pose)),
    };
    truth.to_json()
}

/// `README.md`: what the folder holds (`(leg photos, board photos)`) and the command that
/// made it.
fn readme(
    preset: &Preset,
    seed: u64,
    (leg_photos, board_photos): (usize, usize),
    tool: &ToolStamp,
) -> String {
    let scenario = &preset.scenario;
    let sets = match &preset.plan {
        Some(rows) => {
            let free = rows
                .iter()
                .filter(|r| r.set == legcal_dataset::PoseSet::Free)
                .count();
            format!("from a plan: {} locked, {free} free", rows.len() - free)
        }
        None => format!(
            "{} per locked actuator + {} free",
            scenario.lock_photos, scenario.free_photos
        ),
    };
    format!(
        "# Synthetic I4 dataset\n\n\
         Rendered by legcal {}: truth in `truth.json` (the calibration never reads it), every \
         bar's analytic limb lines and visible parts per photo in `truth-limbs.json`. \
         {} leg photos ({}), {} checkerboard photos, seed {}.\n\n\
         Made by:\n\n    {}\n\n\
         From a checkout of legcal (replacing this folder):\n\n    \
         cargo run --release -p legcal-cli -- {} --force\n",
        tool.version,
        leg_photos,
        sets,
        board_photos,
        seed,
        tool.command_line,
        tool.command_line
            .strip_prefix("legcal ")
            .unwrap_or(&tool.command_line)
            .replace(" --force", "")
    )
}

/// `straightness.csv`: one row of encoder readings (m) per point of the line.
fn straightness_csv(rows: &[[f64; 4]]) -> String {
    let mut text = String::from("q1,q2,q3,q4\n");
    for q in rows {
        text.push_str(&format!("{},{},{},{}\n", q[0], q[1], q[2], q[3]));
    }
    text
}

fn staging_folder(out: &Path) -> PathBuf {
    let mut name = out
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".partial");
    out.with_file_name(name)
}

fn folder_bytes(path: &Path) -> u64 {
    std::fs::read_dir(path)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| match e.file_type() {
                    Ok(t) if t.is_dir() => folder_bytes(&e.path()),
                    _ => e.metadata().map(|m| m.len()).unwrap_or(0),
                })
                .sum()
        })
        .unwrap_or(0)
}

/// Encoder readings along the straight line (true mechanism, `δ = 0`).
fn straightness_rows(
    params: &legcal_model::Params,
    (start, direction, length, points): (Point3<f64>, Vector3<f64>, f64, usize),
) -> Result<Vec<[f64; 4]>, SimulateError> {
    let direction = direction.normalize();
    (0..points.max(2))
        .map(|k| {
            let c_a = start + direction * (length * k as f64 / (points.max(2) - 1) as f64);
            let pose = Pose {
                c_a_in_base: c_a,
                delta: 0.0,
            };
            inverse(params, &pose).map_err(|e| SimulateError::StraightnessUnreachable {
                index: k + 1,
                c_a: c_a.coords.into(),
                reason: e.to_string(),
            })
        })
        .collect()
}

/// The camera placement `i4.toml` states: the true one moved by `error.0` m in a random
/// direction and turned by about `error.1` degrees.
fn perturbed_placement(
    scenario: &Scenario,
    error: (f64, f64),
    rng: &mut ChaCha8Rng,
) -> CameraPrior {
    let random_unit = |rng: &mut ChaCha8Rng| loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        if v.norm() > 0.1 && v.norm() <= 1.0 {
            return v.normalize();
        }
    };
    let position = scenario.camera_position_in_base + random_unit(rng) * error.0;
    let sight = scenario.camera_look_at_in_base - scenario.camera_position_in_base;
    let turn = UnitQuaternion::from_scaled_axis(random_unit(rng) * error.1.to_radians());
    let look_at = position + turn * sight;
    CameraPrior {
        position: position.coords.into(),
        look_at: look_at.coords.into(),
        image_up: scenario.camera_up_in_base.into(),
    }
}

/// Tag of a board photo's board (its wall is tagged 2).
const BOARD_TAG: u32 = 1;

/// A board photo: the board in front of a textured wall 2.5 m away, lit from the camera.
pub fn board_scene(
    board: &Board,
    cam_from_board: &Isometry3<f64>,
    background: Background,
    seed: u64,
) -> Scene {
    let (mean, contrast) = match background {
        Background::Dark => (0.35, 0.06),
        Background::Bright => (0.8, 0.08),
    };
    Scene {
        objects: vec![
            Object {
                shape: Shape::Plane {
                    cam_from_plane: *cam_from_board,
                    half: Some(printed_half_extent(board)),
                },
                surface: Surface::Checker {
                    board: board.clone(),
                    dark: 0.1,
                    light: 0.92,
                },
                tag: BOARD_TAG,
            },
            Object {
                shape: Shape::Plane {
                    cam_from_plane: Isometry3::from_parts(
                        Translation3::new(0.0, 0.0, 2.5),
                        UnitQuaternion::identity(),
                    ),
                    half: None,
                },
                surface: Surface::Texture {
                    mean,
                    contrast,
                    scale: 0.2,
                    seed,
                },
                tag: 2,
            },
        ],
        lighting: Lighting {
            to_light: Vector3::new(0.2, -0.3, -1.0).normalize(),
            ambient: 0.35,
            exposure: 240.0,
            sky: 15.0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exported_scenes_name_every_bar_once_and_read_back() {
        let mut preset = Preset::paper_like();
        preset.scenario.lock_photos = 2;
        preset.scenario.free_photos = 2;
        preset.board_photos = 5;
        let files = scene_files(&preset, 3).unwrap();
        assert_eq!(files.len(), 4 * 2 + 2 + 5);
        for file in &files[..10] {
            let mut bars: Vec<(usize, i32)> = file
                .objects
                .iter()
                .filter(|o| o.role == ObjectRole::Bar)
                .map(|o| (o.leg.unwrap(), o.side.unwrap()))
                .collect();
            bars.sort();
            let expected: Vec<(usize, i32)> =
                (1..=4).flat_map(|leg| [(leg, -1), (leg, 1)]).collect();
            assert_eq!(bars, expected, "{}", file.image);
        }
        for file in &files[10..] {
            assert!(file.image.starts_with("camera/"), "{}", file.image);
            assert_eq!(
                file.objects
                    .iter()
                    .filter(|o| o.role == ObjectRole::Board)
                    .count(),
                1
            );
        }
        let text = files[0].to_json();
        let back: SceneFile = serde_json::from_str(&text).unwrap();
        assert_eq!(back.to_json(), text);
    }
}
