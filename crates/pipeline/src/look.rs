//! The limb stage over a dataset: the first look at every leg photo, predicted from i4.toml's
//! prior; the four steps and the refinement from what it found; the second look, predicted
//! from that refinement, at the photos where bars were missed or limbs left out; the
//! refinement again when the second look changed anything. `legcal legs` and `legcal run`
//! both run exactly this.

use std::path::{Path, PathBuf};

use legcal_dataset::{legs_csv, Photo};
use legcal_identify::{four_step_planned, plan_with_legs, FourStep};
use legcal_lens::Camera;
use legcal_limbs::{measure_photo_in, PhotoMeasurement, Prior, SearchRange, Workspace};
use legcal_refine::{RefineError, Refined, Start};
use rayon::prelude::*;

use crate::record::{refinement_gates, VARIANCE_FACTOR_GATE};
use crate::refinement::Refiner;
use crate::{Inputs, Observer, PipelineError, Stages};

/// A folder for overlays and the image format's extension (`png`, `jpg`).
pub type Overlays<'a> = Option<(&'a Path, &'a str)>;

/// What the limb stage gave for a dataset.
#[derive(Clone, Debug, Default)]
pub struct Measured {
    /// Photos with at least one bar, in legs.csv's order.
    pub photos: Vec<Photo>,
    /// Photos with none (unreadable, or no bar found).
    pub excluded: Vec<String>,
    /// Photos that could not be measured at all, and why (unreadable, not an image, not this
    /// camera's size): a subset of `excluded`.
    pub unusable: Vec<(String, String)>,
    /// Per photo and bar, in photo order; each starts with its photo's name and a colon.
    pub warnings: Vec<String>,
    /// The number of bars in `photos`.
    pub bars_found: usize,
}

/// The outcome of one photo.
struct PhotoOutcome {
    /// The bars found, or why the photo could not be measured.
    photo: Result<Photo, String>,
    warnings: Vec<String>,
}

/// The prior of the limb stage: i4.toml's parameters, legs and camera placement.
pub fn prior_of(inputs: &Inputs) -> Result<Prior, PipelineError> {
    let config_path = inputs.config_path();
    let camera_prior = inputs.config.camera_prior.as_ref().ok_or_else(|| {
        PipelineError::Input(format!(
            "{}: [camera_prior] is missing: give the camera's rough position, look_at and image_up in the base frame",
            config_path.display()
        ))
    })?;
    let cam_from_base = camera_prior.cam_from_base().ok_or_else(|| {
        PipelineError::Input(format!(
            "{}: [camera_prior] does not define a placement (look_at equal to position, or image_up along the line of sight)",
            config_path.display()
        ))
    })?;
    Ok(Prior {
        params: inputs.config.prior,
        legs: inputs.config.legs.geometry(),
        cam_from_base,
        refined: false,
    })
}

/// The first look: every photo of legs.csv measured (in parallel), predicted from `prior`.
pub fn first_look(
    inputs: &Inputs,
    prior: &Prior,
    camera: &Camera,
    overlays: Overlays,
    observer: &dyn Observer,
) -> Result<Measured, PipelineError> {
    measure_rows(
        &inputs.dataset,
        prior,
        &inputs.rows,
        camera,
        overlays,
        observer,
    )
}

/// Measures the leg photos of `rows` (in parallel, progress to `observer`), predicted from
/// `prior`; overlays go to `overlays.0` with the file extension `overlays.1`.
pub fn measure_rows(
    dataset: &Path,
    prior: &Prior,
    rows: &[legs_csv::LegRow],
    camera: &Camera,
    overlays: Overlays,
    observer: &dyn Observer,
) -> Result<Measured, PipelineError> {
    if let Some((dir, _)) = overlays {
        std::fs::create_dir_all(dir)
            .map_err(|e| PipelineError::Input(format!("cannot create {}: {e}", dir.display())))?;
    }
    observer.begin("measuring legs", rows.len());
    let range = SearchRange::default();
    let outcomes: Vec<PhotoOutcome> = rows
        .par_iter()
        .map_init(Workspace::default, |workspace, row| {
            let outcome = measure_row(workspace, dataset, row, camera, prior, &range, overlays);
            observer.step();
            outcome
        })
        .collect();
    observer.end();
    let mut measured = Measured::default();
    for (row, outcome) in rows.iter().zip(outcomes) {
        measured.warnings.extend(outcome.warnings);
        match outcome.photo {
            Ok(photo) if !photo.bars.is_empty() => {
                measured.bars_found += photo.bars.len();
                measured.photos.push(photo);
            }
            Ok(_) => measured.excluded.push(row.image.clone()),
            Err(why) => {
                measured.excluded.push(row.image.clone());
                measured.unusable.push((row.image.clone(), why));
            }
        }
    }
    Ok(measured)
}

impl Measured {
    /// An error when no photo of the `photos` listed has a bar.
    pub fn require_bars(&self, dataset: &Path, photos: usize) -> Result<(), PipelineError> {
        if self.photos.is_empty() {
            return Err(PipelineError::NoBar {
                photos,
                dataset: dataset.to_path_buf(),
            });
        }
        Ok(())
    }
}

/// A photo in grey levels, checked against the camera's image size, or why not.
pub fn read_photo(path: &Path, camera: &Camera) -> Result<image::GrayImage, String> {
    // Checked before opening: a FIFO or a device would block the read or never end.
    match std::fs::metadata(path) {
        Ok(meta) if meta.is_file() => {}
        Ok(_) => return Err("not a regular file".to_string()),
        Err(e) => return Err(format!("cannot be read ({e})")),
    }
    let grey = image::open(path)
        .map_err(|e| format!("cannot be read ({e})"))?
        .to_luma8();
    if (grey.width(), grey.height()) != (camera.width, camera.height) {
        return Err(format!(
            "{}×{} px, but the camera is {}×{}",
            grey.width(),
            grey.height(),
            camera.width,
            camera.height
        ));
    }
    Ok(grey)
}

/// Reads the photo at `path` and measures it with the limb stage (encoders `q`): its grey
/// levels and the measurement, or why not.
pub fn measure_photo(
    workspace: &mut Workspace,
    path: &Path,
    camera: &Camera,
    prior: &Prior,
    q: &legcal_model::Joints,
    range: &SearchRange,
) -> Result<(image::GrayImage, PhotoMeasurement), String> {
    let grey = read_photo(path, camera)?;
    let pixels: Vec<f32> = grey.as_raw().iter().map(|&v| v as f32).collect();
    let measured =
        measure_photo_in(workspace, &pixels, camera, prior, q, range).map_err(|e| e.to_string())?;
    Ok((grey, measured))
}

/// Measures one photo: its bars, its warnings, its overlay.
fn measure_row(
    workspace: &mut Workspace,
    dataset: &Path,
    row: &legs_csv::LegRow,
    camera: &Camera,
    prior: &Prior,
    range: &SearchRange,
    overlays: Overlays,
) -> PhotoOutcome {
    let skipped = |why: String| PhotoOutcome {
        warnings: vec![format!("{}: {why}; photo skipped", row.image)],
        photo: Err(why),
    };
    let path = dataset.join(&row.image);
    let (grey, measured) = match measure_photo(workspace, &path, camera, prior, &row.q, range) {
        Ok(measured) => measured,
        Err(why) => return skipped(why),
    };
    let mut warnings: Vec<String> = measured
        .missing
        .iter()
        .map(|(bar, why)| format!("{}: {bar} not found: {why}", row.image))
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
        photo: Ok(Photo {
            image: row.image.clone(),
            q: row.q,
            set: row.set,
            bars,
        }),
        warnings,
    }
}

/// The overlay file of a photo: its dataset path flattened, with `extension`; `_` is doubled
/// first, so that two photos never share an overlay (`legs/x_y.png` → `legs_x__y`,
/// `legs_x/y.png` → `legs__x_y`).
pub fn overlay_name(image: &str, extension: &str) -> String {
    let flat = image.replace('_', "__").replace(['/', '\\'], "_");
    match flat.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}.{extension}"),
        None => format!("{flat}.{extension}"),
    }
}

/// Every leg must be seen in some photo, else its parameters are unknown.
pub fn check_every_leg_seen(photos: &[Photo], dataset: &Path) -> Result<(), PipelineError> {
    for leg in 0..4 {
        if !photos
            .iter()
            .any(|p| p.bars.iter().any(|b| b.bar.leg == leg))
        {
            return Err(PipelineError::LegNotSeen {
                leg: leg + 1,
                dataset: dataset.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// What a second look changed.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SecondLook {
    /// The photos looked at again.
    pub photos: Vec<String>,
    /// Those whose bars were replaced, and how.
    pub improved: Vec<String>,
}

/// The four steps, the refinement and the second look.
#[derive(Clone, Debug)]
pub struct Identified {
    /// The paper's four steps on the first look's bars.
    pub four: FourStep,
    /// Step 0's warnings on the photos as the second look left them (bars missing, …).
    pub plan_warnings: Vec<String>,
    /// The first refinement (from the four steps, or from the prior when that ran away), which
    /// the second look is predicted from.
    pub first: Refined,
    /// What the second look did.
    pub look: SecondLook,
    /// The refinement after the second look (`first` again when it changed nothing).
    pub refined: Refined,
    /// What was done when a refinement ran away ([`refine_from_either`]), one sentence each.
    pub refinement_notes: Vec<String>,
}

impl Identified {
    /// Where the refinements after the second look start: the first refinement's estimate.
    pub fn refined_start(&self) -> Start {
        Start {
            params: self.first.params,
            cam_from_base: self.first.cam_from_base,
        }
    }

    /// Step 0's warnings, the refinements' notes and the limb stage's, in that order.
    pub fn warnings(&self, measured: &Measured) -> Vec<String> {
        let mut warnings = self.plan_warnings.clone();
        warnings.extend(self.refinement_notes.iter().cloned());
        warnings.extend(measured.warnings.iter().cloned());
        warnings
    }
}

/// The four steps and the refinement on `measured`, a second look from that refinement, and
/// the refinement again when the second look replaced any photo's bars. `measured` is updated
/// with the second look's bars.
pub fn identify_and_look_again(
    inputs: &Inputs,
    camera: &Camera,
    refiner: &Refiner,
    overlays: Overlays,
    measured: &mut Measured,
    stages: &mut Stages,
    observer: &dyn Observer,
) -> Result<Identified, PipelineError> {
    let photos = measured.photos.clone();
    let legs = inputs.config.legs.geometry();
    let plan = |photos: &[Photo]| plan_with_legs(photos, Some(&legs));
    let (four, first_plan_warnings) = stages.time(observer, "four steps", || {
        let (plan, plan_warnings) = plan(&photos).map_err(PipelineError::Plan)?;
        let four = four_step_planned(&photos, &plan).map_err(PipelineError::FourSteps)?;
        Ok::<_, PipelineError>((four, plan_warnings))
    })?;
    let start = Start {
        params: four.params,
        cam_from_base: four.cam_from_base,
    };
    let prior = prior_of(inputs)?;
    let prior_start = Start {
        params: prior.params,
        cam_from_base: prior.cam_from_base,
    };
    let (first, start_note) = stages.time(observer, "refinement", || {
        refine_from_either(refiner, &photos, ("the four steps", &start), &prior_start).map_err(
            |error| PipelineError::Refinement {
                error,
                axes: Box::new(legcal_dataset::AxesFile::from_photos(
                    &photos,
                    Some(legcal_dataset::ToolStamp::of_this_process()),
                )),
            },
        )
    })?;
    let look = stages.time_infallible(observer, "second look", || {
        second_look(inputs, camera, overlays, measured, &first, observer)
    });
    // The bars missing from each photo, as the second look left them.
    let plan_warnings = plan(&measured.photos).map_or(first_plan_warnings, |(_, w)| w);
    let start = Start {
        params: first.params,
        cam_from_base: first.cam_from_base,
    };
    let (refined, again_note) = stages.time(observer, "refinement again", || {
        if look.improved.is_empty() {
            Ok((first.clone(), None))
        } else {
            refine_from_either(
                refiner,
                &measured.photos,
                ("the first refinement", &start),
                &prior_start,
            )
            .map_err(PipelineError::RefinementAgain)
        }
    })?;
    Ok(Identified {
        four,
        plan_warnings: plan_warnings.iter().map(|w| w.to_string()).collect(),
        first,
        look,
        refined,
        refinement_notes: start_note.into_iter().chain(again_note).collect(),
    })
}

/// Whether a refinement ran away: its limb residuals over the quality gate
/// ([`VARIANCE_FACTOR_GATE`]), or it did not converge; or its start could not place the plate
/// in any photo (four steps whose depths, from the widths, are decimetres off).
fn ran_away(result: &Result<Refined, RefineError>) -> bool {
    match result {
        Ok(refined) => refined.variance_factor > VARIANCE_FACTOR_GATE,
        Err(error) => matches!(
            error,
            RefineError::NotConverged { .. } | RefineError::NoPose { .. }
        ),
    }
}

/// The refinement from `start` (the four steps' estimate, or the first refinement's after the
/// second look); when it runs away (its limb residuals over the variance-factor gate, no
/// convergence, or a start that places the plate in no photo), again in two stages
/// (`Refiner::refine_staged`: the intrinsics held, then the chosen treatment with its first
/// pass weighted) from `start`, then from the prior, until one passes the refinement's gates.
/// Of all the attempts, the one with fewer failed gates is kept (then the smaller variance
/// factor). Limbs on wrong edges can lead the plain first pass to shrink the image
/// (`docs/math/refinement.md`, Robustness). Where the first attempt does not run away, it is
/// the result, as before; the note says what was done otherwise, and which was kept.
pub fn refine_from_either(
    refiner: &Refiner,
    photos: &[Photo],
    (start_name, start): (&str, &Start),
    prior: &Start,
) -> Result<(Refined, Option<String>), RefineError> {
    let first = refiner.refine(photos, start);
    if !ran_away(&first) {
        return first.map(|r| (r, None));
    }
    let why = match &first {
        Ok(refined) => refinement_gates(refined).join("; "),
        Err(error) => error.to_string(),
    };
    let rank = |r: &Refined| (refinement_gates(r).len(), r.variance_factor);
    let mut best: Option<(String, Refined)> = first
        .ok()
        .map(|r| (format!("the refinement from {start_name}"), r));
    let mut tried = Vec::new();
    for (name, from) in [(start_name, start), ("the prior", prior)] {
        match refiner.refine_staged(photos, from) {
            Ok(again) => {
                let failed = refinement_gates(&again);
                let passed = failed.is_empty();
                tried.push(if passed {
                    format!("from {name}: passes its gates")
                } else {
                    format!("from {name}: fails too ({})", failed.join("; "))
                });
                if best.as_ref().is_none_or(|(_, b)| rank(&again) < rank(b)) {
                    best = Some((format!("the two stages from {name}"), again));
                }
                if passed {
                    break;
                }
            }
            Err(error) => tried.push(format!("from {name}: {error}")),
        }
    }
    let note = format!(
        "the refinement from {start_name} failed ({why}); refined again in two stages (the intrinsics held, then weighted from there): {}",
        tried.join("; ")
    );
    match best {
        Some((kept, refined)) => Ok((refined, Some(format!("{note}; kept: {kept}")))),
        None => Err(RefineError::NotConverged { termination: note }),
    }
}

/// A second look, predicted from `refined` (the parameters and camera pose fitted to what the
/// first look found), at the photos where bars were missed or the refinement left limbs out as
/// outliers: where a poor prior placed the search wrongly. A photo's bars (and its warnings)
/// are replaced when the second look found more of them, or when limbs had been left out.
pub fn second_look(
    inputs: &Inputs,
    camera: &Camera,
    overlays: Overlays,
    measured: &mut Measured,
    refined: &Refined,
    observer: &dyn Observer,
) -> SecondLook {
    let left_out = |image: &str| {
        refined
            .limbs
            .iter()
            .any(|l| l.image == image && l.weight == 0.0)
    };
    let retry: Vec<legs_csv::LegRow> = inputs
        .rows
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
        legs: inputs.config.legs.geometry(),
        cam_from_base: refined.cam_from_base,
        refined: true,
    };
    // The second look's overlays go to a folder of their own; those of the photos it replaces
    // are moved over the first look's.
    let second_dir: Option<(PathBuf, &str)> =
        overlays.map(|(dir, extension)| (dir.join("second-look"), extension));
    let again = measure_rows(
        &inputs.dataset,
        &prior,
        &retry,
        camera,
        second_dir.as_ref().map(|(dir, ext)| (dir.as_path(), *ext)),
        observer,
    );
    let Ok(again) = again else {
        return look;
    };
    if again.photos.is_empty() {
        return look;
    }
    let replaced = replace_improved(measured, again.photos, &left_out, &mut look);
    if let (Some((dir, extension)), Some((second, _))) = (overlays, &second_dir) {
        for image in &replaced {
            let name = overlay_name(image, extension);
            let _ = std::fs::rename(second.join(&name), dir.join(&name));
        }
        let _ = std::fs::remove_dir_all(second);
    }
    let order = |image: &str| inputs.rows.iter().position(|r| r.image == image);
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
    measured
        .unusable
        .retain(|(image, _)| !photos.iter().any(|p| &p.image == image));
    measured.bars_found = photos.iter().map(|p| p.bars.len()).sum();
    look
}

/// Puts the second look's photos in place of the first look's where they found more bars or
/// where limbs had been left out; the images replaced.
fn replace_improved(
    measured: &mut Measured,
    again: Vec<Photo>,
    left_out: &dyn Fn(&str) -> bool,
    look: &mut SecondLook,
) -> Vec<String> {
    let mut replaced = Vec::new();
    for photo in again {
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
    replaced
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

/// The factor the bars' axis covariances are scaled by (at least 1): the limb lines'
/// a-posteriori variance factor with the widths modelled, since an axis takes its depth from
/// its bar's width (with the widths free, the refinement's own factor sees only the centre
/// lines, and the axes' covariances scaled by it were too tight: 90 % of the sample's axes
/// within 3σ instead of 97 %).
pub fn axes_covariance_scale(refined: &Refined) -> f64 {
    let factor = refined.variance_factor_widths_modelled;
    if factor.is_finite() {
        factor.max(1.0)
    } else {
        refined.variance_factor.max(1.0)
    }
}

/// The factors [`axes_depth_scale`] keeps: outside them the widths and the refined mechanism
/// disagree by more than an edge model's bias (a bar seen 1 px narrower at 8 px is 0.875),
/// and the axes are left as measured.
pub const DEPTH_SCALE_RANGE: std::ops::RangeInclusive<f64> = 0.5..=2.0;

/// The factor the bars' axes are scaled by about the optical centre, if any: the radius the
/// bars' apparent widths agree with against the refined mechanism over the radius they were
/// measured with (`Refined::radius_of_widths_m` over `configured_radius_m`). An axis's closed
/// form puts its point at a distance proportional to the radius over the apparent width, so an
/// edge model that sees the bars narrower than they are puts the axes farther: one factor for
/// all of them (a bias of so many px moves a narrow bar more than a wide one, which it leaves).
/// `None` where the factor is unknown or outside [`DEPTH_SCALE_RANGE`].
pub fn axes_depth_scale(refined: &Refined) -> Option<f64> {
    let factor = refined.radius_of_widths_m / refined.configured_radius_m;
    (factor.is_finite() && DEPTH_SCALE_RANGE.contains(&factor)).then_some(factor)
}

/// What [`axes_depth_scale`] did, for a printout.
pub fn depth_scale_note(refined: &Refined) -> String {
    let radii = format!(
        "the bars' widths agree with the refined mechanism for a radius of {:.3} mm (i4.toml: {:.3} mm)",
        refined.radius_of_widths_m * 1e3,
        refined.configured_radius_m * 1e3
    );
    match axes_depth_scale(refined) {
        Some(factor) => format!("axes scaled by {factor:.4} about the optical centre: {radii}"),
        None => format!(
            "axes left at their measured depth: {radii}, a ratio outside {:.1}–{:.1} or unknown",
            DEPTH_SCALE_RANGE.start(),
            DEPTH_SCALE_RANGE.end()
        ),
    }
}

/// Scales `photos` as `axes.json` has them after a refinement: the covariances by
/// [`axes_covariance_scale`], the axes by [`axes_depth_scale`].
pub fn scale_for_axes_file(photos: &mut [Photo], refined: &Refined) {
    scale_covariances(photos, axes_covariance_scale(refined));
    if let Some(factor) = axes_depth_scale(refined) {
        scale_depths(photos, factor);
    }
}

/// Scales every bar's axis about the optical centre by `factor`: its point, and its
/// covariance's point rows and columns (the direction is unchanged). The limb lines stay as
/// measured.
pub fn scale_depths(photos: &mut [Photo], factor: f64) {
    for bar in photos.iter_mut().flat_map(|p| p.bars.iter_mut()) {
        bar.axis_in_cam.point.coords *= factor;
        if let Some(cov) = bar.cov.as_mut() {
            for i in 0..6 {
                for j in 0..6 {
                    let rows = if i >= 3 { factor } else { 1.0 };
                    let columns = if j >= 3 { factor } else { 1.0 };
                    cov[(i, j)] *= rows * columns;
                }
            }
        }
    }
}

/// The photos as `axes.json` has them after a refinement, so that its axes can be used on
/// their own (e.g. by `legcal identify`): the covariances scaled by
/// [`axes_covariance_scale`], the axes by [`axes_depth_scale`].
pub fn scaled_photos(photos: &[Photo], refined: &Refined) -> Vec<Photo> {
    let mut scaled = photos.to_vec();
    scale_for_axes_file(&mut scaled, refined);
    scaled
}
