//! The result of a run, and what is made from it: `i4-params.json`, `axes.json`,
//! `report.html` and the printed summary all read the one [`RunResult`].

use legcal_dataset::{matrix_of, AxesFile, ParamsFile, ToolStamp};
use legcal_identify::FourStepReport;
use legcal_lsq::Report;
use legcal_model::{Params, PARAM_NAMES};
use legcal_refine::Refined;
use legcal_refine::{PhotoResidual, Unknown, WidthOffset, Widths, CRB_SIGMA_PX};
use legcal_report::html::{self, ModeRow, ParamRow, PhotoRow, ReportInput};
use legcal_report::validate::{DisplacementTable, LateralTable, Straightness};
use serde::{Deserialize, Serialize};

use crate::look::{overlay_name, scaled_photos, Identified, Measured, SecondLook};
use crate::validation::Validation;
use crate::worst_bar::{WorstBar, CROP_FOLDER};
use crate::{CameraStage, Inputs, IntrinsicsMode, Modes, RunOptions, Stages, Truth};

/// A posteriori variance factor of the limb residuals above which the result is flagged: the
/// limbs scatter `√25 = 5×` more than their covariance says (a model or association problem).
pub const VARIANCE_FACTOR_GATE: f64 = 25.0;
/// Largest share of limb lines the robust weights may set aside before the result is flagged.
pub const DOWNWEIGHTED_GATE: f64 = 0.10;
/// Largest share of leg photos excluded (no bar found) before the result is flagged.
pub const EXCLUDED_GATE: f64 = 0.25;

/// `i4-params.json`'s `residuals`: how the parameters were found and how good they are.
/// `legcal identify` fills `four_step`, `warnings` and `failed_gates` only.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// The paper's four steps: their parameters and each step's report.
    pub four_step: FourStepRecord,
    /// The refinement, when there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refinement: Option<RefinementRecord>,
    /// The validation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationRecord>,
    /// What the second look did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_look: Option<SecondLook>,
    /// Stage names and wall times (s).
    #[serde(default)]
    pub stages_s: Vec<(String, f64)>,
    /// Every warning.
    pub warnings: Vec<String>,
    /// The quality gates that failed, as sentences.
    pub failed_gates: Vec<String>,
}

/// The four steps' result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FourStepRecord {
    /// The four-step parameters (m, rad for the offsets' angles where applicable).
    pub params: Params,
    /// Each step's report.
    pub report: FourStepReport,
}

/// The refinement's result beyond the parameters.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RefinementRecord {
    /// The treatment of the intrinsics: `fixed`, `prior` or `free`.
    pub intrinsics: String,
    /// Every estimated unknown with its std and bound.
    pub unknowns: Vec<Unknown>,
    /// With the prior treatment: each intrinsic's change from the board calibration.
    pub intrinsics_change: Vec<Unknown>,
    /// The edge-point noise of the Cramér–Rao bound (px).
    pub crb_sigma_px: f64,
    /// How the bars' apparent widths entered: `free` (an edge offset per bar and photo) or
    /// `modelled` (an effective radius and an edge bias).
    pub widths: Widths,
    /// The seven parameters' bounds with the widths free (m, the order of `params`).
    pub crb_widths_free: [f64; 7],
    /// The same with the widths modelled (m).
    pub crb_widths_modelled: [f64; 7],
    /// With the widths free: every bar's edge offset at the estimate.
    pub width_offsets: Vec<WidthOffset>,
    /// χ² of the limb residuals over its degrees of freedom.
    pub variance_factor: f64,
    /// The bars' centre lines' spread beyond their noise, px, included in the std
    /// ([`Refined::centre_spread_px`]); absent (0) in files of earlier versions.
    #[serde(default)]
    pub centre_spread_px: f64,
    /// The last solve.
    pub solver: Report,
    /// Per photo, worst first.
    pub photos: Vec<PhotoResidual>,
    /// The limb lines the robust weights set aside, as sentences.
    pub downweighted: Vec<String>,
}

/// The validation's tables.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ValidationRecord {
    /// Plate displacement gaps per model.
    pub displacements: Option<DisplacementTable>,
    /// The gaps across the line of sight.
    pub across_line_of_sight: Option<LateralTable>,
    /// The straightness of the commanded line per model.
    pub straightness: Vec<Option<Straightness>>,
}

/// `i4-params.json` as the pipeline writes and reads it.
pub type RunParamsFile = ParamsFile<RunRecord>;

/// Everything a run found.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// The dataset folder, as given.
    pub dataset: String,
    /// The prior of i4.toml.
    pub prior: Params,
    /// The truth compared with.
    pub truth: Option<Truth>,
    /// The camera stage.
    pub camera: CameraStage,
    /// The limb stage, after the second look.
    pub measured: Measured,
    /// The four steps, the refinements and the second look.
    pub identified: Identified,
    /// The chosen treatment of the intrinsics.
    pub mode: IntrinsicsMode,
    /// The refinement in each treatment.
    pub modes: Modes,
    /// The validation.
    pub validation: Validation,
    /// Stage times.
    pub stages: Stages,
    /// Every warning, in order: camera, step 0, limb stage, refinement.
    pub warnings: Vec<String>,
    /// The limb lines the robust weights set aside, as sentences.
    pub downweighted: Vec<String>,
    /// The quality gates that failed, as sentences.
    pub failed_gates: Vec<String>,
    /// Whether overlays were written (into `overlays/` beside the report).
    pub overlays: bool,
    /// Each photo's worst bar, worst photo first (with its crop when overlays were written).
    pub worst_bars: Vec<WorstBar>,
    /// Wall time of the whole run (s).
    pub seconds: f64,
}

impl RunResult {
    /// Collects the stages' results; computes the gates and the down-weighted limbs.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        inputs: &Inputs,
        options: &RunOptions,
        camera: CameraStage,
        measured: Measured,
        identified: Identified,
        modes: Modes,
        validation: Validation,
        stages: Stages,
        mut warnings: Vec<String>,
        seconds: f64,
    ) -> RunResult {
        let refined = &identified.refined;
        for name in &refined.photos_left_out {
            warnings.push(format!(
                "{name}: the four-step parameters cannot place the plate for its encoders; left out of the refinement"
            ));
        }
        let mut failed_gates =
            quality_gates(&camera, refined, measured.excluded.len(), inputs.rows.len());
        if let Some(unusable) = unusable_photos(&measured) {
            if options.allow_missing_photos {
                warnings.push(unusable);
            } else {
                failed_gates.push(unusable);
            }
        }
        let downweighted = downweighted(refined);
        let mode = options.intrinsics.for_camera(&camera.intrinsics);
        RunResult {
            dataset: inputs.dataset.display().to_string(),
            prior: inputs.config.prior,
            truth: options.truth,
            camera,
            measured,
            identified,
            mode,
            modes,
            validation,
            stages,
            warnings,
            downweighted,
            failed_gates,
            overlays: options.overlays.is_some(),
            worst_bars: Vec::new(),
            seconds,
        }
    }

    /// The refined result.
    pub fn refined(&self) -> &Refined {
        &self.identified.refined
    }

    /// `axes.json`: the bars as the limb stage finally gave them, their covariances scaled by
    /// the limb lines' a-posteriori variance factor and their depths by the radius their widths
    /// agree with ([`scaled_photos`]), so that they can be used on their own.
    pub fn axes_file(&self) -> AxesFile {
        AxesFile::from_photos(
            &scaled_photos(&self.measured.photos, self.refined()),
            Some(ToolStamp::of_this_process()),
        )
    }

    /// `i4-params.json`.
    pub fn params_file(&self) -> RunParamsFile {
        let (four, refined) = (&self.identified.four, self.refined());
        let validation = &self.validation;
        ParamsFile {
            params: refined.params,
            std: Some(refined.std),
            prior: self.prior,
            cam_from_base: matrix_of(&refined.cam_from_base),
            method: "refined".to_string(),
            residuals: RunRecord {
                four_step: FourStepRecord {
                    params: four.params,
                    report: four.report.clone(),
                },
                refinement: Some(RefinementRecord {
                    intrinsics: self.mode.name().to_string(),
                    unknowns: refined.unknowns.clone(),
                    intrinsics_change: refined.intrinsics_change.clone(),
                    crb_sigma_px: CRB_SIGMA_PX,
                    widths: refined.widths,
                    crb_widths_free: refined.crb_widths_free.to_array(),
                    crb_widths_modelled: refined.crb_widths_modelled.to_array(),
                    width_offsets: refined.width_offsets.clone(),
                    variance_factor: refined.variance_factor,
                    centre_spread_px: refined.centre_spread_px,
                    solver: refined.report.clone(),
                    photos: refined.photos.clone(),
                    downweighted: self.downweighted.clone(),
                }),
                validation: Some(ValidationRecord {
                    displacements: validation.displacements.clone(),
                    across_line_of_sight: validation.lateral.clone(),
                    straightness: validation.straightness.clone(),
                }),
                second_look: Some(self.identified.look.clone()),
                stages_s: self.stages.0.clone(),
                warnings: self.warnings.clone(),
                failed_gates: self.failed_gates.clone(),
            },
            tool: ToolStamp::of_this_process(),
        }
    }

    /// The parameter table: prior, four steps, refined, std, bounds, truth.
    pub fn param_rows(&self) -> Vec<ParamRow> {
        let (four, refined) = (&self.identified.four, self.refined());
        (0..7)
            .map(|i| ParamRow {
                name: PARAM_NAMES[i].to_string(),
                prior: self.prior.to_array()[i],
                four_step: four.params.to_array()[i],
                refined: refined.params.to_array()[i],
                std: refined.std.to_array()[i],
                crb: refined.crb.to_array()[i],
                crb_widths_free: refined.crb_widths_free.to_array()[i],
                crb_widths_modelled: refined.crb_widths_modelled.to_array()[i],
                crb_nuisance_held: refined.crb_nuisance_held.to_array()[i],
                truth: self.truth.map(|t| t.params.to_array()[i]),
            })
            .collect()
    }

    /// `report.html`; `command_line` is the run's.
    pub fn report_html(&self, command_line: String) -> String {
        let refined = self.refined();
        let file = &self.camera.file;
        let validation = &self.validation;
        html::render(&ReportInput {
            dataset: self.dataset.clone(),
            command_line,
            camera: crate::camera::table(file),
            camera_section: crate::camera_section::section(&self.camera),
            params: self.param_rows(),
            nuisance: nuisance_rows(refined),
            variance_factor: refined.variance_factor,
            centre_spread_px: refined.centre_spread_px,
            intrinsics_modes: self.mode_rows(),
            chosen_mode: self.mode.name().to_string(),
            focal_prior_std: file.std.as_ref().map_or(0.0, |s| (s.fx + s.fy) / 2.0)
                / self.camera.intrinsics.camera.focal_px(),
            photos: self.photo_rows(),
            limb_residuals_px: refined.limbs.iter().flat_map(|l| l.ends_px).collect(),
            downweighted: self.downweighted.clone(),
            excluded: self.measured.excluded.clone(),
            displacements: validation.displacements.clone(),
            lateral: validation.lateral.clone(),
            plate_sightings: validation.sightings.len(),
            straightness: validation.straightness.clone(),
            stages: self.stages.0.clone(),
            failed_gates: self.failed_gates.clone(),
            warnings: self.warnings.clone(),
            identifiability: self.identifiability(),
        })
    }

    /// `legcal plan`'s diagnostics on the refined covariance (the intrinsics as treated, and
    /// held: the fixed treatment's covariance); `None` where the covariance is not over the
    /// seven parameters first.
    fn identifiability(&self) -> Option<html::Identifiability> {
        let refined = self.refined();
        let held = self
            .modes
            .iter()
            .find(|(mode, _)| *mode == IntrinsicsMode::Fixed)
            .and_then(|(_, r)| r.as_ref())
            .map_or(&refined.covariance, |r| &r.covariance);
        if refined.covariance.nrows() < 7 || held.nrows() < 7 {
            return None;
        }
        let d = legcal_plan::diagnostics::diagnostics(&refined.covariance, held);
        Some(html::Identifiability {
            std: d.std,
            std_others_known: d.std_others_known,
            singular_values: d.singular_values,
            weakest: d.weakest_in_words(),
            correlations: d
                .correlations
                .iter()
                .map(|&(a, b, rho)| (PARAM_NAMES[a].to_string(), PARAM_NAMES[b].to_string(), rho))
                .collect(),
        })
    }

    fn mode_rows(&self) -> Vec<ModeRow> {
        self.modes
            .iter()
            .map(|(mode, r)| ModeRow {
                mode: mode.name().to_string(),
                result: r.as_ref().map(|r| html::ModeResult {
                    focal_scale: r.focal_scale_std.map(|std| (r.focal_scale, std)),
                    params: r.params.to_array(),
                    std: r.std.to_array(),
                }),
            })
            .collect()
    }

    fn photo_rows(&self) -> Vec<PhotoRow> {
        let overlay_dir = self.overlays.then_some("overlays");
        self.refined()
            .photos
            .iter()
            .map(|p| PhotoRow {
                image: p.image.clone(),
                limbs: p.limbs,
                rms_px: p.rms_px,
                worst_px: p.worst_px,
                downweighted: p.downweighted,
                overlay: overlay_dir
                    .map(|d| format!("{d}/{}", escape_link(&overlay_name(&p.image, "jpg")))),
                worst_bar: self
                    .worst_bars
                    .iter()
                    .find(|w| w.image == p.image)
                    .map(|w| html::WorstBarRow {
                        bar: w.bar.to_string(),
                        limb: w.limb,
                        residual_px: w.residual_px,
                        downweighted: w.downweighted,
                        crop: w
                            .crop
                            .as_ref()
                            .map(|c| format!("overlays/{CROP_FOLDER}/{}", escape_link(c))),
                    }),
            })
            .collect()
    }

    /// What a user sees first: prior, four steps, refined ± std, the bound, the truth when
    /// given, the nuisance unknowns and the validation's gaps.
    pub fn summary(&self) -> String {
        let rows = self.param_rows();
        let mut text = param_table(&rows);
        let refined = self.refined();
        text.push_str(&nuisance_line(refined));
        text.push_str(&validation_lines(&self.validation));
        let look = &self.identified.look;
        if !look.photos.is_empty() {
            text.push_str(&format!(
                "second look at {} photos from the refined estimate: {} improved\n",
                look.photos.len(),
                look.improved.len()
            ));
        }
        text.push_str(&format!(
            "{} bars in {} photos ({} excluded); {} limb lines, {} down-weighted; {:.1} s in all\n",
            self.measured.bars_found,
            self.measured.photos.len(),
            self.measured.excluded.len(),
            refined.limbs.len(),
            self.downweighted.len(),
            self.seconds
        ));
        text
    }
}

/// The summary's line on the nuisance unknowns: the widths' offsets (free) or the edge bias
/// and effective radius (modelled), the focal scale and the limb residuals' size.
fn nuisance_line(refined: &Refined) -> String {
    let widths = match refined.widths {
        Widths::Free => {
            let offsets = &refined.width_offsets;
            let n = offsets.len().max(1) as f64;
            let mean = offsets.iter().map(|o| o.offset_px).sum::<f64>() / n;
            let rms = |v: &dyn Fn(&WidthOffset) -> f64| {
                (offsets.iter().map(|o| v(o).powi(2)).sum::<f64>() / n).sqrt()
            };
            format!(
                "bar widths free: edge offsets mean {mean:+.3} px, RMS {:.3} px, taper RMS {:.3} px over {} bars, the radius they agree with {:.3} mm (axes.json's depths {})",
                rms(&|o| o.offset_px),
                rms(&|o| o.taper_px),
                offsets.len(),
                refined.radius_of_widths_m * 1e3,
                crate::look::axes_depth_scale(refined)
                    .map_or("as measured".to_string(), |f| format!("×{f:.4}"))
            )
        }
        Widths::Modelled => format!(
            "bar widths modelled: edge bias {:+.4} px, effective radius {:.4} mm",
            refined.edge_bias_px,
            refined.radius_m * 1e3
        ),
    };
    format!(
        "nuisance: {widths}; focal scale {:+.2e}; limb residuals {:.2}× their expected size; \
         centre lines {:.3} px apart beyond their noise (in the std)\n",
        refined.focal_scale,
        refined.variance_factor.sqrt(),
        refined.centre_spread_px
    )
}

/// The nuisance unknowns of the report and the intrinsics' change from the board calibration.
fn nuisance_rows(refined: &Refined) -> Vec<(String, String)> {
    let mut nuisance: Vec<(String, String)> = refined
        .unknowns
        .iter()
        .filter(|u| u.crb_nuisance_held.is_none() && !u.name.starts_with("camera_mode"))
        .map(|u| (u.name.to_string(), format!("{:.6} ± {:.6}", u.value, u.std)))
        .collect();
    nuisance.extend(refined.intrinsics_change.iter().map(|u| {
        (
            format!("change of {} (from the board calibration)", u.name),
            format!("{:+.6} ± {:.6}", u.value, u.std),
        )
    }));
    nuisance
}

/// The limb lines the robust weights set aside, as sentences.
fn downweighted(refined: &Refined) -> Vec<String> {
    refined
        .limbs
        .iter()
        .filter(|l| l.weight < 1.0)
        .map(|l| {
            let what = if l.weight > 0.0 {
                format!("weight {:.2}", l.weight)
            } else {
                "left out".to_string()
            };
            format!(
                "{} {} limb {} ({:.1}σ, {what})",
                l.image, l.bar, l.limb, l.normalized
            )
        })
        .collect()
}

/// The photos of legs.csv that could not be used, each with its reason, as one sentence.
fn unusable_photos(measured: &Measured) -> Option<String> {
    if measured.unusable.is_empty() {
        return None;
    }
    let each: Vec<String> = measured
        .unusable
        .iter()
        .map(|(image, why)| format!("{image} ({why})"))
        .collect();
    Some(format!(
        "legs: {} photos of legs.csv could not be used: {} (fix or remove them from legs.csv; --allow-missing-photos goes on without them)",
        measured.unusable.len(),
        each.join(", ")
    ))
}

/// The quality gates that failed, as sentences.
fn quality_gates(
    camera: &CameraStage,
    refined: &Refined,
    excluded: usize,
    photos: usize,
) -> Vec<String> {
    let mut failed: Vec<String> = camera.failed_gate().into_iter().collect();
    failed.extend(refinement_gates(refined));
    if excluded as f64 > EXCLUDED_GATE * photos as f64 {
        failed.push(format!(
            "legs: {excluded} of {photos} photos had no bar found (gate {:.0} %)",
            EXCLUDED_GATE * 100.0
        ));
    }
    failed
}

/// The refinement's own quality gates that failed, as sentences: limb residuals too large for
/// their noise, or too many limbs down-weighted as outliers.
pub(crate) fn refinement_gates(refined: &Refined) -> Vec<String> {
    let mut failed = Vec::new();
    if refined.variance_factor > VARIANCE_FACTOR_GATE {
        failed.push(format!(
            "refinement: the limb residuals are {:.1}× their expected size (variance factor {:.1}, gate {VARIANCE_FACTOR_GATE})",
            refined.variance_factor.sqrt(),
            refined.variance_factor
        ));
    }
    let down = refined.limbs.iter().filter(|l| l.weight < 1.0).count();
    if down as f64 > DOWNWEIGHTED_GATE * refined.limbs.len() as f64 {
        failed.push(format!(
            "refinement: {down} of {} limb lines down-weighted as outliers (gate {:.0} %)",
            refined.limbs.len(),
            DOWNWEIGHTED_GATE * 100.0
        ));
    }
    failed
}

/// The parameter table of the summary (m; std, bound and errors in mm).
fn param_table(rows: &[ParamRow]) -> String {
    let with_truth = rows.iter().all(|r| r.truth.is_some());
    let mut text = String::from(
        "I4 parameters (m; std, bounds and errors in mm; CRB: the Cramér–Rao bound for 0.1 px edge points with the bars' widths free, CRB w: with the widths modelled)\n",
    );
    text.push_str(&format!(
        "{:<5} {:>10} {:>10} {:>10} {:>8} {:>8} {:>8}",
        "", "prior", "four steps", "refined", "std", "CRB", "CRB w"
    ));
    if with_truth {
        text.push_str(&format!(
            " {:>10} {:>11} {:>11}",
            "truth", "4-step err", "refined err"
        ));
    }
    text.push('\n');
    for r in rows {
        text.push_str(&format!(
            "{:<5} {:>10.5} {:>10.5} {:>10.5} {:>8.4} {:>8.4} {:>8.4}",
            r.name,
            r.prior,
            r.four_step,
            r.refined,
            r.std * 1e3,
            r.crb_widths_free * 1e3,
            r.crb_widths_modelled * 1e3
        ));
        if let Some(t) = r.truth {
            text.push_str(&format!(
                " {:>10.5} {:>11.3} {:>11.4}",
                t,
                (r.four_step - t) * 1e3,
                (r.refined - t) * 1e3
            ));
        }
        text.push('\n');
    }
    text
}

/// The summary's lines on the plate displacements: each model's gaps, against the truth's,
/// and across the line of sight.
fn validation_lines(validation: &Validation) -> String {
    let mut text = String::new();
    if let Some(table) = &validation.displacements {
        text.push_str(&format!(
            "plate displacement gaps, RMS mm: {} (the board's own noise: {:.3})\n",
            rms_mm(&table.models, &table.rms_m, 3),
            table.noise_rms_m * 1e3
        ));
        let against_truth: Vec<String> = ["four steps", "refined"]
            .iter()
            .filter_map(|m| {
                table.between(m, "truth").map(|(rms, worst)| {
                    format!("{m} {:.4} (largest {:.4})", rms * 1e3, worst * 1e3)
                })
            })
            .collect();
        if !against_truth.is_empty() {
            text.push_str(&format!(
                "  the models' displacements against the truth's, RMS mm: {}\n",
                against_truth.join(", ")
            ));
        }
    }
    if let Some(table) = &validation.lateral {
        text.push_str(&format!(
            "  across the line of sight, RMS mm: {} (the board's own noise: {:.4})\n",
            rms_mm(&table.models, &table.rms_m, 4),
            table.noise_rms_m * 1e3
        ));
    }
    text
}

/// "model value, model value, …" with each RMS (m) in mm to `decimals` places.
fn rms_mm(models: &[String], rms_m: &[f64], decimals: usize) -> String {
    let parts: Vec<String> = models
        .iter()
        .zip(rms_m)
        .map(|(m, r)| format!("{m} {:.decimals$}", r * 1e3))
        .collect();
    parts.join(", ")
}

/// A file name as a relative link: every byte outside `A–Z a–z 0–9 - . _ ~` percent-encoded
/// (a `#` or `?` in a photo's name would otherwise cut the link).
fn escape_link(name: &str) -> String {
    name.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}
