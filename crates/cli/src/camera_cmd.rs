//! `legcal camera`: intrinsics from a folder of checkerboard photos, written to `camera.json`
//! and an OpenCV YAML beside it.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use legcal_camera::{run, BoardSpec, CalibrationOptions, CameraRun};
use legcal_dataset::camera_file::{
    BoardRecord, IntrinsicsStd, ProjectionUncertainty, SkippedRecord, ViewRecord,
};
use legcal_dataset::config::BoardConfig;
use legcal_dataset::output::{check_writable, write_file, Overwrite};
use legcal_dataset::{CameraFile, I4Config, ToolStamp};

use crate::Outcome;

/// RMS reprojection error above which the calibration is flagged (exit code 1), px.
pub const RMS_GATE_PX: f64 = 1.0;
/// Fewer used views than this earns a warning: 20–30 photos are needed for 0.05 % focal errors.
pub const FEW_VIEWS: usize = 10;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of checkerboard photos (*.png, *.jpg, *.pgm, *.tif).
    folder: PathBuf,
    /// The dataset's i4.toml; the board comes from its [calibration_board].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Board as inner corners COLSxROWS (e.g. 9x6); overrides the config.
    #[arg(long, value_parser = parse_board)]
    board: Option<(u32, u32)>,
    /// Square size in metres (with --board).
    #[arg(long)]
    square: Option<f64>,
    /// Output file; an OpenCV YAML with the same stem and .yml is written beside it.
    #[arg(long)]
    out: PathBuf,
    /// Fit OpenCV's rational distortion model (k4–k6) too.
    #[arg(long)]
    rational: bool,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
    /// Print camera.json on stdout instead of the report.
    #[arg(long)]
    json: bool,
}

fn parse_board(text: &str) -> Result<(u32, u32), String> {
    let (c, r) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{text:?}: expected COLSxROWS of inner corners, e.g. 9x6"))?;
    let parse = |s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|_| format!("{text:?}: expected COLSxROWS of inner corners, e.g. 9x6"))
    };
    let (c, r) = (parse(c)?, parse(r)?);
    if c < 2 || r < 2 {
        return Err(format!(
            "{text:?}: a board needs at least 2x2 inner corners"
        ));
    }
    Ok((c, r))
}

fn board_of(args: &Args) -> Result<BoardSpec> {
    if let Some((cols, rows)) = args.board {
        let Some(square) = args.square else {
            bail!("--board needs --square (the square size in metres, e.g. --square 0.025)");
        };
        if !(square > 0.0) {
            bail!("--square {square} must be a positive size in metres");
        }
        return Ok(BoardSpec { cols, rows, square });
    }
    let Some(config) = &args.config else {
        bail!("no board given: pass --config DATASET/i4.toml (with [calibration_board]) or --board COLSxROWS --square METRES");
    };
    let config = I4Config::load(config)?;
    let Some(board) = config.calibration_board else {
        bail!(
            "{} has no [calibration_board]; add inner_corners = [cols, rows] and square, or pass --board and --square",
            args.config.as_deref().unwrap_or(Path::new("")).display()
        );
    };
    Ok(board_spec(&board))
}

/// The detector's board for an i4.toml board (`[calibration_board]`, `[plate_board]`).
pub fn board_spec(board: &BoardConfig) -> BoardSpec {
    BoardSpec {
        cols: board.inner_corners[0],
        rows: board.inner_corners[1],
        square: board.square,
    }
}

pub fn run_command(args: &Args) -> Result<Outcome> {
    let overwrite = if args.force {
        Overwrite::Allow
    } else {
        Overwrite::Refuse
    };
    let yaml_path = args.out.with_extension("yml");
    check_writable(&args.out, overwrite)?;
    check_writable(&yaml_path, overwrite)?;
    let board = board_of(args)?;
    let (file, result) = calibrate(&args.folder, &board, args.rational)?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    write_file(&args.out, &file.to_json(), overwrite)?;
    legcal_camera::yaml::write_opencv_yaml(&yaml_path, &result.calibration)?;
    for skipped in &file.skipped {
        eprintln!("warning: {}: {}", skipped.image, skipped.reason);
    }
    let used = file.views.iter().filter(|v| v.used).count();
    if used < FEW_VIEWS {
        eprintln!("warning: only {used} views used; 20–30 photos filling the image at varied tilts give focal errors of about 0.05 %");
    }
    if args.json {
        println!("{}", file.to_json());
    } else {
        print!("{}", report(&file));
        println!(
            "written: {} and {}",
            args.out.display(),
            yaml_path.display()
        );
    }
    if file.rms_px > RMS_GATE_PX {
        eprintln!(
            "quality gate failed: RMS reprojection error {:.3} px is over {RMS_GATE_PX} px",
            file.rms_px
        );
        return Ok(Outcome::GateFailed);
    }
    Ok(Outcome::Ok)
}

/// Detects the boards (with a progress bar) and calibrates; the file content and the run.
pub fn calibrate(
    folder: &Path,
    board: &BoardSpec,
    rational: bool,
) -> Result<(CameraFile, CameraRun)> {
    let count = legcal_camera::list_images(folder)?.0.len();
    let bar = ProgressBar::new(count as u64).with_style(
        ProgressStyle::with_template("detecting boards {bar:30} {pos}/{len} photos {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let options = CalibrationOptions {
        rational,
        ..CalibrationOptions::default()
    };
    let result = run(folder, board, &options, &|| bar.inc(1))
        .with_context(|| format!("cannot calibrate from {}", folder.display()))?;
    bar.finish_and_clear();
    Ok((camera_file(&result, board, folder), result))
}

fn relative(path: &Path, folder: &Path) -> String {
    let shown = folder
        .parent()
        .and_then(|p| path.strip_prefix(p).ok())
        .unwrap_or(path);
    shown.display().to_string()
}

fn camera_file(result: &CameraRun, board: &BoardSpec, folder: &Path) -> CameraFile {
    let calibration = &result.calibration;
    let camera = &calibration.camera;
    let std = &calibration.std;
    let mut views: Vec<ViewRecord> = calibration
        .views
        .iter()
        .map(|v| ViewRecord {
            image: relative(&v.image, folder),
            used: v.used,
            rms_px: v.rms_px.is_finite().then_some(v.rms_px),
            worst_px: v.worst_px.is_finite().then_some(v.worst_px),
            rejection: v.rejection.clone(),
        })
        .collect();
    // Rejected first, then the used views worst first; ties by file name.
    views.sort_by(|a, b| {
        a.used
            .cmp(&b.used)
            .then(b.rms_px.unwrap_or(0.0).total_cmp(&a.rms_px.unwrap_or(0.0)))
            .then(a.image.cmp(&b.image))
    });
    let n = std.len();
    CameraFile {
        width: camera.width,
        height: camera.height,
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        dist: camera.dist().to_vec(),
        rms_px: calibration.rms_px,
        std: IntrinsicsStd {
            fx: std[0],
            fy: std[1],
            cx: std[2],
            cy: std[3],
            dist: std[4..].to_vec(),
        },
        covariance: Some(
            (0..n)
                .map(|r| (0..n).map(|c| calibration.covariance[(r, c)]).collect())
                .collect(),
        ),
        projection_uncertainty: Some(ProjectionUncertainty {
            expected_rms_px: result.uncertainty.expected_rms_px,
            centre_px: result.uncertainty.centre_px,
            edges_px: result.uncertainty.edges_px,
            corners_px: result.uncertainty.corners_px,
            covered_fraction: result.uncertainty.covered_fraction,
        }),
        board: Some(BoardRecord {
            inner_corners: [board.cols, board.rows],
            square: board.square,
        }),
        views,
        skipped: result
            .skipped
            .iter()
            .map(|(p, reason)| SkippedRecord {
                image: relative(p, folder),
                reason: reason.clone(),
            })
            .collect(),
        tool: Some(ToolStamp::of_this_process()),
    }
}

/// What mrcal prints: RMS and worst residual, outliers and which, per-view residuals worst
/// first, standard deviations, projection uncertainty.
pub fn report(file: &CameraFile) -> String {
    let used: Vec<&ViewRecord> = file.views.iter().filter(|v| v.used).collect();
    let worst = used
        .iter()
        .filter_map(|v| v.worst_px.map(|w| (w, v.image.as_str())))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let mut text = format!(
        "camera {}×{}, {} views used of {} with a board, {} files skipped\n",
        file.width,
        file.height,
        used.len(),
        file.views.len(),
        file.skipped.len()
    );
    text.push_str(&format!("RMS reprojection error {:.3} px", file.rms_px));
    if let Some((w, image)) = worst {
        text.push_str(&format!(", worst corner {w:.3} px ({image})"));
    }
    text.push('\n');
    let s = &file.std;
    text.push_str(&format!(
        "fx {:10.3} ± {:.3}   fy {:10.3} ± {:.3}\ncx {:10.3} ± {:.3}   cy {:10.3} ± {:.3}  (px)\n",
        file.fx, s.fx, file.fy, s.fy, file.cx, s.cx, file.cy, s.cy
    ));
    let names = ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"];
    let dist: Vec<String> = file
        .dist
        .iter()
        .zip(&s.dist)
        .zip(names)
        .map(|((d, sd), name)| format!("{name} {d:.5} ± {sd:.5}"))
        .collect();
    text.push_str(&format!("{}\n", dist.join(", ")));
    if let Some(u) = &file.projection_uncertainty {
        text.push_str(&format!(
            "projection uncertainty: centre {:.3} px, edges {:.3} px, corners {:.3} px; expected RMS over the covered {:.0} % of the image {:.3} px\n",
            u.centre_px,
            u.edges_px,
            u.corners_px,
            100.0 * u.covered_fraction,
            u.expected_rms_px
        ));
    }
    text.push_str("views, worst first:\n");
    for view in &file.views {
        match (&view.rejection, view.rms_px) {
            (Some(reason), _) => {
                text.push_str(&format!("  {:<32} rejected: {reason}\n", view.image))
            }
            (None, Some(rms)) => text.push_str(&format!(
                "  {:<32} {rms:.3} px RMS, worst {:.3} px\n",
                view.image,
                view.worst_px.unwrap_or(f64::NAN)
            )),
            (None, None) => {}
        }
    }
    text
}
