//! `legcal camera`: intrinsics from a folder of checkerboard photos, written to `camera.json`
//! and, beside it, the same camera for OpenCV (`.yml`), ROS (`-ros.yaml`) and mrcal
//! (`.cameramodel`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use legcal_camera::BoardSpec;
use legcal_dataset::camera_formats;
use legcal_dataset::output::{check_writable, write_file};
use legcal_dataset::I4Config;
use legcal_pipeline::camera;

use crate::{overwrite_of, Outcome, Ui};
use legcal_dataset::transaction::Transaction;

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
    /// Output file; the camera for OpenCV (STEM.yml), ROS (STEM-ros.yaml) and mrcal
    /// (STEM.cameramodel) is written beside it.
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
        return Ok(BoardSpec::chessboard(cols, rows, square));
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
    Ok(camera::board_spec(&board))
}

pub fn run_command(args: &Args, ui: &Ui) -> Result<Outcome> {
    let overwrite = overwrite_of(args.force);
    let mut outputs = vec![args.out.clone()];
    outputs.extend(camera_formats::companions(&args.out).map(|(path, _)| path));
    for path in &outputs {
        check_writable(path, overwrite)?;
    }
    let board = board_of(args)?;
    let transaction = crate::transaction(ui, Transaction::files(&outputs))?;
    let stage = camera::calibrate(&args.folder, &board, args.rational, &ui.progress(true))?;
    let file = &stage.file;
    write_file(&transaction.staged(&args.out), &file.to_json(), overwrite)?;
    for (path, text) in camera::companion_files(&args.out, file) {
        write_file(&transaction.staged(&path), &text, overwrite)?;
    }
    transaction.commit()?;
    for skipped in &file.skipped {
        ui.warn(format_args!("{}: {}", skipped.image, skipped.reason));
    }
    if let Some(few) = stage.few_views() {
        ui.warn(few);
    }
    if args.json {
        println!("{}", file.to_json());
    } else {
        print!("{}", camera::summary(file));
        let shown: Vec<String> = outputs.iter().map(|p| p.display().to_string()).collect();
        println!("written: {}", shown.join(", "));
    }
    Ok(Outcome::of_gates(&Vec::from_iter(stage.failed_gate())))
}
