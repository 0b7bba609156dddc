//! `legcal plan`: which leg photos to take, and the accuracy they will give, before taking
//! them (`docs/plan.md`); with `--check`, the same prediction for photos already chosen.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use legcal_dataset::output::{check_writable, name_without_extension, write_file};
use legcal_dataset::plan_config::PlanConfig;
use legcal_dataset::{legs_csv, CameraFile, I4Config, LegRow, ToolStamp};
use legcal_model::PARAM_NAMES;
use legcal_plan::html::{page, Page};
use legcal_plan::{
    check, nominal_camera, plan, std_table_mm, tolerance_range, PlanOptions, Setup, ToleranceRange,
};

use crate::{overwrite_of, Outcome, Ui};

#[derive(clap::Args, Debug)]
#[command(after_long_help = PLAN_SESSION)]
pub struct Args {
    /// The dataset folder (its i4.toml, and camera.json or legs.csv when present) or an
    /// i4.toml; it needs a [plan] section (docs/dataset.md).
    dataset_or_config: PathBuf,
    /// Photos in the plan.
    #[arg(long, default_value_t = 40)]
    photos: usize,
    /// The plan (legs.csv layout); plan.html is written beside it (same stem).
    #[arg(long, default_value = "plan.csv")]
    out: PathBuf,
    /// Predict for these photos (a legs.csv) instead of planning; writes only the page.
    #[arg(long)]
    check: Option<PathBuf>,
    /// A board calibration (camera.json) whose intrinsics and covariance the prediction uses;
    /// default: the dataset's camera.json, else [plan]'s image_size and focal_px.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Edge-point noise the bound is computed for, px.
    #[arg(long, default_value_t = legcal_refine::CRB_SIGMA_PX)]
    edge_noise_px: f64,
    /// Weight of a parameter in the criterion max_i w_i·std_i, "NAME=W" (e.g. L=0.5);
    /// repeatable; the others weigh 1.
    #[arg(long = "weight", value_parser = parse_weight)]
    weights: Vec<(usize, f64)>,
    /// Photos in each locked set at least.
    #[arg(long, default_value_t = 3)]
    lock_min: usize,
    /// Seed of the candidate poses.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
}

const PLAN_SESSION: &str = "\
Plan 40 photos for the sample's robot and camera, render them, calibrate:

  legcal plan calib-data/sample --photos 40 --out /tmp/plan/plan.csv
  legcal simulate --plan /tmp/plan/plan.csv --out /tmp/plan/render --seed 1
  legcal run /tmp/plan/render --truth /tmp/plan/render/truth.json

What the sample's own photos give, and which add least:

  legcal plan calib-data/sample --check calib-data/sample/legs.csv --out /tmp/plan/check.csv";

fn parse_weight(text: &str) -> Result<(usize, f64), String> {
    let (name, value) = text
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=W, got {text:?}"))?;
    let index = PARAM_NAMES
        .iter()
        .position(|p| p.eq_ignore_ascii_case(name.trim()))
        .ok_or_else(|| format!("{name:?} is not one of {}", PARAM_NAMES.join(", ")))?;
    let w: f64 = value
        .trim()
        .parse()
        .map_err(|e| format!("weight {value:?}: {e}"))?;
    if !(w > 0.0 && w.is_finite()) {
        return Err(format!("weight {w} must be a positive number"));
    }
    Ok((index, w))
}

/// The setup from a dataset folder or an i4.toml, and the folder.
fn setup_of(args: &Args) -> Result<(Setup, PathBuf)> {
    let (config_path, folder) = if args.dataset_or_config.is_dir() {
        (
            args.dataset_or_config.join("i4.toml"),
            args.dataset_or_config.clone(),
        )
    } else {
        let folder = args
            .dataset_or_config
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        (args.dataset_or_config.clone(), folder)
    };
    let config = I4Config::load(&config_path)?;
    let ranges = PlanConfig::load(&config_path)?;
    let placement = config.camera_prior.with_context(|| {
        format!(
            "{}: no [camera_prior]; `legcal plan` predicts the photos from where the camera will be (position, look_at, image_up)",
            config_path.display()
        )
    })?;
    let cam_from_base = placement
        .cam_from_base()
        .with_context(|| format!("{}: [camera_prior] is degenerate", config_path.display()))?;
    let camera_file = args
        .camera
        .clone()
        .or_else(|| Some(folder.join("camera.json")).filter(|p| p.is_file()));
    let camera = match &camera_file {
        Some(path) => CameraFile::load(path)?
            .intrinsics()
            .with_context(|| format!("{}: unusable intrinsics", path.display()))?,
        None => nominal_camera(&ranges)?,
    };
    anyhow::ensure!(
        args.edge_noise_px > 0.0 && args.edge_noise_px.is_finite(),
        "--edge-noise-px must be a positive number of pixels"
    );
    let setup = Setup {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base,
        camera,
        ranges,
        edge_noise_px: args.edge_noise_px,
    };
    Ok((setup, folder))
}

/// The std's range over `[plan] prior_tolerance` when it gives one, with what it is printed.
fn range_over_tolerance(setup: &Setup, rows: &[LegRow]) -> Result<Option<ToleranceRange>> {
    if !setup.ranges.has_tolerance() {
        println!(
            "([plan] prior_tolerance gives no parameter a tolerance: the std is predicted at the prior only)"
        );
        return Ok(None);
    }
    let range = tolerance_range(setup, rows)?;
    println!(
        "the std at the prior, and its range over {} mechanisms within [plan] prior_tolerance{}:",
        range.evaluated,
        range.left_out()
    );
    Ok(Some(range))
}

/// The std table's columns of the range, when there is one.
fn range_columns(range: &Option<ToleranceRange>) -> Vec<(&'static str, [f64; 7])> {
    range
        .iter()
        .flat_map(|r| [("tolerance min", r.min), ("tolerance max", r.max)])
        .collect()
}

/// The page beside the plan: `.csv` replaced by `.html`, any other name given `.html` (a dot
/// inside the name, `plan.v2`, is not an extension to replace).
fn page_beside(plan: &Path) -> PathBuf {
    let stem = name_without_extension(plan, ".csv").unwrap_or_else(|| "plan".to_string());
    plan.with_file_name(format!("{stem}.html"))
}

pub fn run(args: &Args, _ui: &Ui) -> Result<Outcome> {
    let overwrite = overwrite_of(args.force);
    let html_path = page_beside(&args.out);
    if args.check.is_none() {
        check_writable(&args.out, overwrite)?;
    }
    check_writable(&html_path, overwrite)?;
    let (setup, folder) = setup_of(args)?;
    let mut weights = [1.0; 7];
    for (i, w) in &args.weights {
        weights[*i] = *w;
    }
    let tool = ToolStamp::of_this_process();
    let made_by = format!("{} {}: {}", tool.name, tool.version, tool.command_line);
    if let Some(rows_path) = &args.check {
        let rows = legs_csv::load(rows_path)?;
        let checked = check(&setup, &rows, &weights)?;
        println!(
            "{} photos of {} ({} that a plan would not choose); predicted std (mm) at {} px edge points:",
            rows.len(),
            rows_path.display(),
            checked.unusable.len(),
            setup.edge_noise_px
        );
        let range = range_over_tolerance(&setup, &rows)?;
        let mut columns = vec![("std", checked.prediction.diagnostics.std)];
        columns.extend(range_columns(&range));
        println!("{}", std_table_mm(&columns));
        let mut notes: Vec<String> = checked
            .unusable
            .iter()
            .map(|(image, why)| format!("{image}: {why}"))
            .collect();
        for (image, std) in checked.least_useful.iter().take(10) {
            let worst = std.iter().fold(0.0f64, |a, b| a.max(*b));
            notes.push(format!(
                "{image} adds least: without it (and those above) the worst std is {:.4} mm",
                worst * 1e3
            ));
        }
        for note in &notes {
            println!("{note}");
        }
        let title = format!("Prediction for {}", rows_path.display());
        let text = page(&Page {
            title: &title,
            made_by: &made_by,
            prediction: &checked.prediction,
            compare: None,
            rows: &rows,
            notes: &notes,
            edge_noise_px: setup.edge_noise_px,
            tolerance: range.as_ref(),
        });
        write_file(&html_path, &text, overwrite)?;
        println!("written: {}", html_path.display());
        return Ok(Outcome::Ok);
    }
    let mut options = PlanOptions::new(args.photos);
    options.lock_min = args.lock_min;
    options.weights = weights;
    options.seed = args.seed;
    let planned = plan(&setup, &options)?;
    // The dataset's own photos, for comparison, when it has them.
    let own = folder.join("legs.csv");
    let compare = if own.is_file() {
        let rows = legs_csv::load(&own)?;
        check(&setup, &rows, &weights).ok().map(|c| {
            (
                format!("{} ({} photos)", own.display(), rows.len()),
                c.prediction.diagnostics.std,
            )
        })
    } else {
        None
    };
    let std = planned.prediction.diagnostics.std;
    println!(
        "{} photos chosen from {} usable poses of {} drawn ({} exchanges after the greedy pass); predicted std (mm) at {} px edge points:",
        planned.rows.len(),
        planned.usable,
        planned.drawn,
        planned.swaps,
        setup.edge_noise_px
    );
    let range = range_over_tolerance(&setup, &planned.rows)?;
    let mut columns = vec![("plan", std)];
    columns.extend(range_columns(&range));
    if let Some((_, other)) = &compare {
        columns.push(("dataset's own", *other));
    }
    println!("{}", std_table_mm(&columns));
    let d = &planned.prediction.diagnostics;
    println!(
        "weakest combination {} (singular value {:.3}); strongest correlation {}",
        d.weakest_in_words(),
        d.singular_values[6],
        d.correlations
            .first()
            .map(|(a, b, r)| format!("{}–{} {r:+.3}", PARAM_NAMES[*a], PARAM_NAMES[*b]))
            .unwrap_or_default()
    );
    let notes: Vec<String> = planned
        .rejected
        .iter()
        .map(|(why, n)| format!("{n} poses drawn rejected: {why}"))
        .collect();
    let csv = format!(
        "# plan written by {made_by}\n{}",
        legs_csv::to_csv(&planned.rows)
    );
    write_file(&args.out, &csv, overwrite)?;
    let title = format!("Plan of {} photos", planned.rows.len());
    let text = page(&Page {
        title: &title,
        made_by: &made_by,
        prediction: &planned.prediction,
        compare: compare.as_ref().map(|(name, std)| (name.as_str(), *std)),
        rows: &planned.rows,
        notes: &notes,
        edge_noise_px: setup.edge_noise_px,
        tolerance: range.as_ref(),
    });
    write_file(&html_path, &text, overwrite)?;
    println!("written: {}, {}", args.out.display(), html_path.display());
    Ok(Outcome::Ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_is_beside_the_plan_whatever_its_name() {
        let page = |plan: &str| page_beside(Path::new(plan)).to_string_lossy().into_owned();
        assert_eq!(page("out/plan.csv"), "out/plan.html");
        assert_eq!(page("out/plan.v2"), "out/plan.v2.html");
        assert_eq!(page("plan40.CSV"), "plan40.html");
    }
}
