//! `legcal legs`: limb edges of every bar in each leg photo, and the bars' axes (axes.json).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use legcal_dataset::output::{check_writable, write_file, Overwrite};
use legcal_dataset::{legs_csv, AxesFile, CameraFile, I4Config, Photo, ToolStamp};
use legcal_limbs::{measure_photo_in, Prior, SearchRange, Workspace};
use rayon::prelude::*;

use crate::Outcome;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The dataset folder (i4.toml, legs.csv, legs/).
    dataset: PathBuf,
    /// The camera calibration (camera.json, as `legcal camera` writes it).
    #[arg(long)]
    camera: PathBuf,
    /// Output axes.json.
    #[arg(long)]
    out: PathBuf,
    /// Also write, into this folder, each photo with the predicted (blue), searched (yellow)
    /// and fitted (green, magenta) limbs drawn.
    #[arg(long)]
    overlays: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
}

/// The outcome of one photo.
struct PhotoOutcome {
    photo: Option<Photo>,
    warnings: Vec<String>,
}

pub fn run(args: &Args) -> Result<Outcome> {
    let overwrite = if args.force {
        Overwrite::Allow
    } else {
        Overwrite::Refuse
    };
    check_writable(&args.out, overwrite)?;
    let config = I4Config::load(&args.dataset.join("i4.toml"))?;
    let rows = legs_csv::load(&args.dataset.join("legs.csv"))?;
    let camera = CameraFile::load(&args.camera)?.camera().with_context(|| {
        format!(
            "{}: the intrinsics are not a usable camera",
            args.camera.display()
        )
    })?;
    let overlays = args.overlays.as_deref().map(|dir| (dir, "png"));
    let prior = prior_of(&args.dataset, &config)?;
    let mut measured = measure_dataset(&args.dataset, &prior, &rows, &camera, overlays)?;
    // Refine the camera pose (with the kinematics) from what was found, predict again and look
    // again where the first look missed bars or found outliers.
    match first_refinement(&measured.photos, &config, &camera) {
        Ok(first) => {
            let look = second_look(
                &args.dataset,
                &config,
                &rows,
                &camera,
                overlays,
                &mut measured,
                &first,
            );
            if !look.photos.is_empty() {
                eprintln!(
                    "second look at {} photos, predicted from the refined camera pose and parameters: {} improved",
                    look.photos.len(),
                    look.improved.len()
                );
            }
            let last = if look.improved.is_empty() {
                Some(first)
            } else {
                first_refinement(&measured.photos, &config, &camera).ok()
            };
            if let Some(last) = last {
                let factor = last.variance_factor.max(1.0);
                scale_covariances(&mut measured.photos, factor);
                eprintln!(
                    "covariances scaled by {factor:.2}: the limb lines' a-posteriori variance factor against the refined mechanism"
                );
            }
        }
        Err(e) => eprintln!("note: no second look at the photos and no a-posteriori covariance scale (the first look does not identify the robot: {e:#})"),
    }
    for warning in &measured.warnings {
        eprintln!("warning: {warning}");
    }
    let file = AxesFile::from_photos(&measured.photos, Some(ToolStamp::of_this_process()));
    write_file(&args.out, &file.to_json(), overwrite)?;
    println!(
        "{} bars in {} of {} photos written to {}",
        measured.bars_found,
        measured.photos.len(),
        rows.len(),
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

/// What the limb stage gave for a dataset.
pub struct Measured {
    /// Photos with at least one bar.
    pub photos: Vec<Photo>,
    /// Photos with none (unreadable, or no bar found).
    pub excluded: Vec<String>,
    /// Per photo and bar, in photo order.
    pub warnings: Vec<String>,
    pub bars_found: usize,
}

/// The prior of the limb stage: i4.toml's parameters, legs and camera placement.
pub fn prior_of(dataset: &Path, config: &I4Config) -> Result<Prior> {
    let config_path = dataset.join("i4.toml");
    let camera_prior = config.camera_prior.as_ref().with_context(|| {
        format!(
            "{}: [camera_prior] is missing: give the camera's rough position, look_at and image_up in the base frame",
            config_path.display()
        )
    })?;
    Ok(Prior {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base: camera_prior.cam_from_base().with_context(|| {
            format!(
                "{}: [camera_prior] does not define a placement (look_at equal to position, or image_up along the line of sight)",
                config_path.display()
            )
        })?,
        refined: false,
    })
}

/// Measures the leg photos of `rows` (in parallel, with a progress bar), predicted from
/// `prior`; overlays go to `overlays.0` with the file extension `overlays.1`.
pub fn measure_dataset(
    dataset: &Path,
    prior: &Prior,
    rows: &[legs_csv::LegRow],
    camera: &legcal_lens::Camera,
    overlays: Option<(&Path, &str)>,
) -> Result<Measured> {
    if let Some((dir, _)) = overlays {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let bar = ProgressBar::new(rows.len() as u64).with_style(
        ProgressStyle::with_template("measuring legs {bar:30} {pos}/{len} photos {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let range = SearchRange::default();
    let outcomes: Vec<PhotoOutcome> = rows
        .par_iter()
        .map_init(Workspace::default, |workspace, row| {
            let outcome = measure_row(workspace, dataset, row, camera, prior, &range, overlays);
            bar.inc(1);
            outcome
        })
        .collect();
    bar.finish_and_clear();

    let mut measured = Measured {
        photos: Vec::new(),
        excluded: Vec::new(),
        warnings: Vec::new(),
        bars_found: 0,
    };
    for (row, outcome) in rows.iter().zip(outcomes) {
        measured.warnings.extend(outcome.warnings);
        match outcome.photo {
            Some(photo) if !photo.bars.is_empty() => {
                measured.bars_found += photo.bars.len();
                measured.photos.push(photo);
            }
            _ => measured.excluded.push(row.image.clone()),
        }
    }
    if measured.photos.is_empty() {
        anyhow::bail!(
            "no bar was found in any of the {} photos of {}; check the camera calibration, [camera_prior] in i4.toml, and the overlays (--overlays)",
            rows.len(),
            dataset.display()
        );
    }
    Ok(measured)
}

/// What a second look changed.
#[derive(Clone, Debug, Default)]
pub struct SecondLook {
    /// The photos looked at again.
    pub photos: Vec<String>,
    /// Those whose bars were replaced, and how.
    pub improved: Vec<String>,
}

/// A second look, predicted from `refined` (the parameters and camera pose fitted to what the
/// first look found), at the photos where bars were missed or the refinement left limbs out as
/// outliers: where a poor prior placed the search wrongly. A photo's bars (and its warnings)
/// are replaced when the second look found more of them, or when limbs had been left out.
pub fn second_look(
    dataset: &Path,
    config: &I4Config,
    rows: &[legs_csv::LegRow],
    camera: &legcal_lens::Camera,
    overlays: Option<(&Path, &str)>,
    measured: &mut Measured,
    refined: &legcal_refine::Refined,
) -> SecondLook {
    let left_out = |image: &str| {
        refined
            .limbs
            .iter()
            .any(|l| l.image == image && l.weight == 0.0)
    };
    let retry: Vec<legs_csv::LegRow> = rows
        .iter()
        .filter(|row| {
            let bars = measured
                .photos
                .iter()
                .find(|p| p.image == row.image)
                .map_or(0, |p| p.bars.len());
            bars < 8 || left_out(&row.image)
        })
        .cloned()
        .collect();
    let mut look = SecondLook {
        photos: retry.iter().map(|r| r.image.clone()).collect(),
        improved: Vec::new(),
    };
    if retry.is_empty() {
        return look;
    }
    let prior = Prior {
        params: refined.params,
        legs: config.legs.geometry(),
        cam_from_base: refined.cam_from_base,
        refined: true,
    };
    // The second look's overlays go to a folder of their own; those of the photos it replaces
    // are moved over the first look's.
    let second_dir = overlays.map(|(dir, extension)| (dir.join("second-look"), extension));
    let measured_again = measure_dataset(
        dataset,
        &prior,
        &retry,
        camera,
        second_dir
            .as_ref()
            .map(|(dir, extension)| (dir.as_path(), *extension)),
    );
    let Ok(again) = measured_again else {
        return look;
    };
    let mut replaced = Vec::new();
    for photo in again.photos {
        match measured.photos.iter_mut().find(|p| p.image == photo.image) {
            Some(old) if photo.bars.len() > old.bars.len() || left_out(&old.image) => {
                look.improved.push(format!(
                    "{}: {} bars, {} before",
                    photo.image,
                    photo.bars.len(),
                    old.bars.len()
                ));
                replaced.push(photo.image.clone());
                *old = photo;
            }
            Some(_) => {}
            None => {
                look.improved.push(format!(
                    "{}: {} bars, none before",
                    photo.image,
                    photo.bars.len()
                ));
                replaced.push(photo.image.clone());
                measured.photos.push(photo);
            }
        }
    }
    if let (Some((dir, extension)), Some((second, _))) = (overlays, &second_dir) {
        for image in &replaced {
            let name = overlay_name(image, extension);
            let _ = std::fs::rename(second.join(&name), dir.join(&name));
        }
        let _ = std::fs::remove_dir_all(second);
    }
    let order = |image: &str| rows.iter().position(|r| r.image == image);
    measured.photos.sort_by_key(|p| order(&p.image));
    // Warnings name their photo first: "legs/0001.png: …".
    let is_replaced = |w: &String| {
        replaced.iter().any(|image| {
            w.strip_prefix(image.as_str())
                .is_some_and(|rest| rest.starts_with(':'))
        })
    };
    measured.warnings.retain(|w| !is_replaced(w));
    measured
        .warnings
        .extend(again.warnings.into_iter().filter(|w| is_replaced(w)));
    let photos = &measured.photos;
    measured
        .excluded
        .retain(|image| !photos.iter().any(|p| &p.image == image));
    measured.bars_found = photos.iter().map(|p| p.bars.len()).sum();
    look
}

/// Multiplies every bar's and limb's covariance by `factor`: the a-posteriori variance factor
/// of the limb lines against the refined mechanism (`χ²/dof`), when the limb stage's own
/// covariances are too small (they miss part of the error that is correlated along a limb;
/// `docs/math/limbs.md`).
pub fn scale_covariances(photos: &mut [Photo], factor: f64) {
    for bar in photos.iter_mut().flat_map(|p| p.bars.iter_mut()) {
        if let Some(cov) = bar.cov.as_mut() {
            *cov *= factor;
        }
        if let Some(limbs) = bar.limbs.as_mut() {
            for limb in limbs.iter_mut() {
                limb.cov *= factor;
            }
        }
    }
}

/// The refinement a second look is predicted from: the four steps, then the refinement with
/// the intrinsics held.
pub fn first_refinement(
    photos: &[Photo],
    config: &I4Config,
    camera: &legcal_lens::Camera,
) -> Result<legcal_refine::Refined> {
    let (four, _) = legcal_identify::four_step(photos)?;
    let options = legcal_refine::Options::new(
        config.legs.geometry(),
        (camera.fx * camera.fy).sqrt(),
        legcal_refine::Intrinsics::Fixed,
    );
    let start = legcal_refine::Start {
        params: four.params,
        cam_from_base: four.cam_from_base,
    };
    Ok(legcal_refine::refine(photos, &start, &options)?)
}

/// The overlay file of a photo: its dataset path flattened, with `extension`.
pub fn overlay_name(image: &str, extension: &str) -> String {
    let flat = image.replace(['/', '\\'], "_");
    match flat.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}.{extension}"),
        None => format!("{flat}.{extension}"),
    }
}

fn measure_row(
    workspace: &mut Workspace,
    dataset: &Path,
    row: &legs_csv::LegRow,
    camera: &legcal_lens::Camera,
    prior: &Prior,
    range: &SearchRange,
    overlays: Option<(&Path, &str)>,
) -> PhotoOutcome {
    let path = dataset.join(&row.image);
    let grey = match image::open(&path) {
        Ok(image) => image.to_luma8(),
        Err(e) => {
            return PhotoOutcome {
                photo: None,
                warnings: vec![format!(
                    "{}: cannot be read ({e}); photo skipped",
                    row.image
                )],
            }
        }
    };
    if (grey.width(), grey.height()) != (camera.width, camera.height) {
        return PhotoOutcome {
            photo: None,
            warnings: vec![format!(
                "{}: {}×{} px, but the camera is {}×{}; photo skipped",
                row.image,
                grey.width(),
                grey.height(),
                camera.width,
                camera.height
            )],
        };
    }
    let pixels: Vec<f32> = grey.as_raw().iter().map(|&v| v as f32).collect();
    let measured = match measure_photo_in(workspace, &pixels, camera, prior, &row.q, range) {
        Ok(m) => m,
        Err(e) => {
            return PhotoOutcome {
                photo: None,
                warnings: vec![format!("{}: {e}; photo skipped", row.image)],
            }
        }
    };
    let mut warnings: Vec<String> = measured
        .missing
        .iter()
        .map(|(leg, side, why)| {
            format!(
                "{}: leg {} side {:+} not found: {why}",
                row.image,
                leg + 1,
                side.sign() as i8
            )
        })
        .collect();
    if let Some((dir, extension)) = overlays {
        let overlay =
            legcal_limbs::overlay::draw(grey.as_raw(), grey.width(), grey.height(), &measured);
        let name = dir.join(overlay_name(&row.image, extension));
        if let Err(e) = overlay.save(&name) {
            warnings.push(format!("{}: overlay not written ({e})", name.display()));
        }
    }
    let bars = measured.bars.iter().map(|b| b.observation()).collect();
    PhotoOutcome {
        photo: Some(Photo {
            image: row.image.clone(),
            q: row.q,
            set: row.set,
            bars,
        }),
        warnings,
    }
}
