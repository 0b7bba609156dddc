//! `legcal legs`: limb edges of every bar in each leg photo, and the bars' axes (axes.json).
//! The same first look, refinement and second look as `legcal run`
//! (`legcal_pipeline::look`).

use std::path::PathBuf;

use anyhow::Result;
use legcal_dataset::output::{check_writable, write_file};
use legcal_dataset::{AxesFile, ToolStamp};
use legcal_model::{Bar, Side};
use legcal_pipeline::look::{self, Measured};
use legcal_pipeline::{camera, Inputs, IntrinsicsMode, Refiner, Stages};

use crate::{overwrite_of, Outcome, Ui};
use legcal_dataset::transaction::Transaction;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The dataset folder (i4.toml, legs.csv, legs/).
    dataset: PathBuf,
    /// The camera calibration (camera.json, as `legcal camera` writes it, or an OpenCV, ROS,
    /// Kalibr or mrcal camera file: docs/camera-files.md).
    #[arg(long)]
    camera: PathBuf,
    /// Output axes.json.
    #[arg(long)]
    out: PathBuf,
    /// Also write, into this folder, each photo with the predicted (blue dots), searched
    /// (yellow dots) and fitted (green, cyan lines, each bar named: 1+ is leg 1 side +1) limbs
    /// drawn, and the bars not found in red where predicted.
    #[arg(long)]
    overlays: Option<PathBuf>,
    /// How the refinement that the second look is predicted from, and that scales the
    /// covariances, treats the intrinsics (as `legcal run`'s option of that name).
    #[arg(long, value_enum, default_value_t = IntrinsicsMode::Prior)]
    intrinsics: IntrinsicsMode,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
    /// Read photos that legs.csv names outside the dataset folder (absolute, or with `..`).
    #[arg(long)]
    allow_outside_dataset: bool,
    /// Print a summary as JSON on stdout (the paths written, photos, bars, exclusions,
    /// warnings) instead of the text; axes.json itself is in the file.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args, ui: &Ui) -> Result<Outcome> {
    let overwrite = overwrite_of(args.force);
    check_writable(&args.out, overwrite)?;
    let inputs = Inputs::load(&args.dataset)?;
    inputs.check_photo_paths(args.allow_outside_dataset)?;
    let transaction = crate::transaction(ui, Transaction::files(std::slice::from_ref(&args.out)))?;
    let camera = camera::load(&args.camera)?;
    let overlays = args.overlays.as_deref().map(|dir| (dir, "png"));
    let prior = look::prior_of(&inputs)?;
    let refiner = Refiner::new(&inputs, &camera.intrinsics, args.intrinsics)?;
    let progress = ui.progress(false);
    let mut measured = look::first_look(
        &inputs,
        &prior,
        &camera.intrinsics.camera,
        overlays,
        &progress,
    )?;
    if let Err(e) = measured.require_bars(&inputs.dataset, inputs.rows.len()) {
        for warning in &measured.warnings {
            ui.warn(warning);
        }
        return Err(e.into());
    }
    // Refine the camera pose (with the kinematics) from what was found, predict again and look
    // again where the first look missed bars or found outliers.
    let identified = look::identify_and_look_again(
        &inputs,
        &camera.intrinsics.camera,
        &refiner,
        overlays,
        &mut measured,
        &mut Stages::default(),
        &progress,
    );
    match identified {
        Ok(identified) => {
            for note in &identified.refinement_notes {
                ui.warn(note);
            }
            let look = &identified.look;
            if !look.photos.is_empty() {
                ui.info(format_args!(
                    "second look at {} photos, predicted from the refined camera pose and parameters: {} improved",
                    look.photos.len(),
                    look.improved.len()
                ));
            }
            look::scale_for_axes_file(&mut measured.photos, &identified.refined);
            ui.info(format_args!(
                "covariances scaled by {:.2}: the limb lines' a-posteriori variance factor against the refined mechanism, widths modelled",
                look::axes_covariance_scale(&identified.refined)
            ));
            ui.info(look::depth_scale_note(&identified.refined));
        }
        Err(e) => ui.info(format_args!("note: no second look at the photos and no a-posteriori covariance scale (the first look does not identify the robot: {e})")),
    }
    print_photos(&measured, ui);
    for warning in &measured.warnings {
        ui.warn(warning);
    }
    let file = AxesFile::from_photos(&measured.photos, Some(ToolStamp::of_this_process()));
    write_file(&transaction.staged(&args.out), &file.to_json(), overwrite)?;
    transaction.commit()?;
    if args.json {
        println!("{}", json_summary(args, &inputs, &measured));
        return Ok(Outcome::Ok);
    }
    println!(
        "{} bars in {} of {} photos written to {}",
        measured.bars_found,
        measured.photos.len(),
        inputs.rows.len(),
        args.out.display()
    );
    if !measured.excluded.is_empty() {
        println!(
            "photos excluded (no bar found): {}",
            measured.excluded.join(", ")
        );
    }
    Ok(Outcome::Ok)
}

/// What `--json` prints: the paths written and what the photos gave (keys in docs/outputs.md).
fn json_summary(args: &Args, inputs: &Inputs, measured: &Measured) -> String {
    let unusable: Vec<serde_json::Value> = measured
        .unusable
        .iter()
        .map(|(photo, reason)| serde_json::json!({"photo": photo, "reason": reason}))
        .collect();
    let summary = serde_json::json!({
        "axes": args.out,
        "overlays": args.overlays,
        "photos": inputs.rows.len(),
        "measured": measured.photos.len(),
        "bars": measured.bars_found,
        "excluded": measured.excluded,
        "unusable": unusable,
        "warnings": measured.warnings,
    });
    serde_json::to_string_pretty(&summary).unwrap_or_default()
}

/// With `--verbose`, a line per photo on stderr: the bars found in it, or why it is excluded.
pub fn print_photos(measured: &Measured, ui: &Ui) {
    if !ui.verbose() {
        return;
    }
    for photo in &measured.photos {
        // The bars of the I4's four legs that the photo does not show.
        let missing: Vec<String> = (0..4)
            .flat_map(|leg| Side::BOTH.map(|side| Bar::new(leg, side)))
            .filter(|bar| !photo.bars.iter().any(|seen| seen.bar == *bar))
            .map(|bar| bar.to_string())
            .collect();
        let missing = if missing.is_empty() {
            String::new()
        } else {
            format!(", missing {}", missing.join(", "))
        };
        ui.detail(format_args!(
            "{}: {} bars{missing}",
            photo.image,
            photo.bars.len()
        ));
    }
    for image in &measured.excluded {
        let reason = measured
            .unusable
            .iter()
            .find(|(unusable, _)| unusable == image)
            .map_or("no bar found", |(_, reason)| reason.as_str());
        ui.detail(format_args!("{image}: excluded ({reason})"));
    }
}
