//! `report.html`: one self-contained page (inline CSS and SVG, no scripts) with the parameter
//! table, the nuisance unknowns, the treatments of the intrinsics, residual plots, the photos
//! worst first with links to their overlays, the validation tables, timings, gates and
//! warnings.

use std::fmt::Write;

use crate::camera::{write_section, CameraSection};
use crate::validate::{DisplacementTable, LateralTable, Straightness};

/// One parameter (m).
#[derive(Clone, Debug)]
pub struct ParamRow {
    /// `H`, `q02`, …
    pub name: String,
    /// The a priori value (m).
    pub prior: f64,
    /// The four steps' estimate (m).
    pub four_step: f64,
    /// The refined estimate (m).
    pub refined: f64,
    /// Its standard deviation (m).
    pub std: f64,
    /// Its Cramér–Rao bound, nuisance unknowns estimated, the widths treated as in the
    /// refinement (m).
    pub crb: f64,
    /// The bound with the bars' widths free (one edge offset per bar and photo), m.
    pub crb_widths_free: f64,
    /// The bound with the widths modelled (an effective radius and an edge bias estimated), m.
    pub crb_widths_modelled: f64,
    /// Its Cramér–Rao bound, nuisance unknowns held (m).
    pub crb_nuisance_held: f64,
    /// The true value, when the dataset has one (m).
    pub truth: Option<f64>,
}

/// The refinement under one treatment of the intrinsics.
#[derive(Clone, Debug)]
pub struct ModeResult {
    /// Estimate and std of the focal scale, when estimated.
    pub focal_scale: Option<(f64, f64)>,
    /// The seven parameters (m).
    pub params: [f64; 7],
    /// Their standard deviations (m).
    pub std: [f64; 7],
}

/// One treatment of the intrinsics in the table of treatments.
#[derive(Clone, Debug)]
pub struct ModeRow {
    /// `fixed`, `prior` or `free`.
    pub mode: String,
    /// `None` when that refinement failed.
    pub result: Option<ModeResult>,
}

/// One photo's limb residuals.
#[derive(Clone, Debug)]
pub struct PhotoRow {
    /// The photo.
    pub image: String,
    /// Limb lines measured in it.
    pub limbs: usize,
    /// RMS of its limb end residuals (px).
    pub rms_px: f64,
    /// Its largest limb end residual (px).
    pub worst_px: f64,
    /// Its limbs down-weighted as outliers.
    pub downweighted: usize,
    /// Relative link to its overlay.
    pub overlay: Option<String>,
    /// Its worst bar, when it has limb residuals.
    pub worst_bar: Option<WorstBarRow>,
}

/// A photo's worst bar: the one whose measured limb end lies farthest from the refined model's
/// limb.
#[derive(Clone, Debug)]
pub struct WorstBarRow {
    /// The bar, as shown (`leg 2 side -1`).
    pub bar: String,
    /// Its limb with that end (1 or 2).
    pub limb: usize,
    /// The end's signed distance from the predicted limb (px, positive towards the bar).
    pub residual_px: f64,
    /// Whether the refinement down-weighted that limb.
    pub downweighted: bool,
    /// Relative link to its zoomed crop, when written.
    pub crop: Option<String>,
}

/// Everything the page shows.
#[derive(Clone, Debug)]
pub struct ReportInput {
    /// The dataset folder.
    pub dataset: String,
    /// The command line that made the report.
    pub command_line: String,
    /// The camera's summary: (what, value as shown).
    pub camera: Vec<(String, String)>,
    /// The camera section's pictures.
    pub camera_section: CameraSection,
    /// The seven parameters.
    pub params: Vec<ParamRow>,
    /// The nuisance unknowns: (name, estimate ± std as shown).
    pub nuisance: Vec<(String, String)>,
    /// χ² of the limb residuals over its degrees of freedom.
    pub variance_factor: f64,
    /// The bars' centre lines' spread beyond their noise (px), included in the std.
    pub centre_spread_px: f64,
    /// The refinement under each treatment of the intrinsics.
    pub intrinsics_modes: Vec<ModeRow>,
    /// The treatment whose result is reported.
    pub chosen_mode: String,
    /// The board calibration's relative focal std.
    pub focal_prior_std: f64,
    /// Worst first.
    pub photos: Vec<PhotoRow>,
    /// Every limb end's residual (px).
    pub limb_residuals_px: Vec<f64>,
    /// The limb lines down-weighted as outliers, as shown.
    pub downweighted: Vec<String>,
    /// Photos left out (no bar found).
    pub excluded: Vec<String>,
    /// The plate displacement check (Table 3), when the plate board was seen in two photos.
    pub displacements: Option<DisplacementTable>,
    /// The same across the line of sight.
    pub lateral: Option<LateralTable>,
    /// Photos in which the plate board was found.
    pub plate_sightings: usize,
    /// The straightness check per parameter set (Table 4); empty without `straightness.csv`.
    pub straightness: Vec<Option<Straightness>>,
    /// Each stage's duration: (stage, s).
    pub stages: Vec<(String, f64)>,
    /// The quality gates that failed.
    pub failed_gates: Vec<String>,
    /// Everything the run warned about.
    pub warnings: Vec<String>,
    /// Which parameters the data used determine weakly, and why (`legcal plan`'s
    /// diagnostics on the refinement's covariance), when computed.
    pub identifiability: Option<Identifiability>,
}

/// The identifiability of the seven parameters from the photos used.
#[derive(Clone, Debug)]
pub struct Identifiability {
    /// Each parameter's std (m).
    pub std: [f64; 7],
    /// The std each would have if the six others were known (m).
    pub std_others_known: [f64; 7],
    /// Singular values of the scaled information of the seven parameters, largest first
    /// (camera pose, intrinsics and widths marginalised; 1 = independent).
    pub singular_values: [f64; 7],
    /// The weakest combination, in words.
    pub weakest: String,
    /// The strongest correlations: the two parameters' names and the correlation.
    pub correlations: Vec<(String, String, f64)>,
}

const PARAM_NAMES: [&str; 7] = ["H", "q02", "q03", "q04", "S", "D", "L"];

pub(crate) fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A histogram of `values` as an SVG (px on the x axis).
fn histogram_svg(values: &[f64], label: &str) -> String {
    let (width, height, margin) = (560.0, 200.0, 30.0);
    if values.is_empty() {
        return String::new();
    }
    let mut sorted: Vec<f64> = values.iter().map(|v| v.abs()).collect();
    sorted.sort_by(f64::total_cmp);
    let limit = sorted[(sorted.len() * 99 / 100).min(sorted.len() - 1)].max(1e-3);
    let bins = 41usize;
    let mut counts = vec![0usize; bins];
    for v in values {
        let k = ((v / limit + 1.0) / 2.0 * bins as f64).floor();
        let k = (k.max(0.0) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let peak = *counts.iter().max().unwrap_or(&1) as f64;
    let bar_w = (width - 2.0 * margin) / bins as f64;
    let mut svg = format!(
        r#"<svg width="{width}" height="{height}" xmlns="http://www.w3.org/2000/svg"><rect width="100%" height="100%" fill="white"/>"#
    );
    for (k, c) in counts.iter().enumerate() {
        let h = (height - 2.0 * margin) * *c as f64 / peak;
        let _ = write!(
            svg,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#4a78b5"/>"##,
            margin + k as f64 * bar_w,
            height - margin - h,
            bar_w * 0.9,
            h
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{margin}" y="{:.0}" font-size="11">−{limit:.3}</text><text x="{:.0}" y="{:.0}" font-size="11" text-anchor="middle">0 ({label})</text><text x="{:.0}" y="{:.0}" font-size="11" text-anchor="end">+{limit:.3}</text></svg>"#,
        height - 10.0,
        width / 2.0,
        height - 10.0,
        width - margin,
        height - 10.0
    );
    svg
}

/// One bar of [`bars_svg`].
#[derive(Clone, Debug)]
pub(crate) struct BarRow {
    /// What the bar is of (a photo's name).
    pub label: String,
    /// Its length (px); `None` draws no bar and says "rejected".
    pub value: Option<f64>,
    /// Drawn red instead of blue.
    pub highlight: bool,
}

/// Horizontal bars (px), in the order given, each value as text of class `class`.
pub(crate) fn bars_svg(rows: &[BarRow], class: &str) -> String {
    let row_h = 14.0;
    let (width, margin) = (560.0, 130.0);
    let height = row_h * rows.len() as f64 + 20.0;
    let peak = rows.iter().filter_map(|r| r.value).fold(1e-6, f64::max);
    let mut svg = format!(
        r#"<svg width="{width}" height="{height}" xmlns="http://www.w3.org/2000/svg"><rect width="100%" height="100%" fill="white"/>"#
    );
    for (i, row) in rows.iter().enumerate() {
        let y = 5.0 + i as f64 * row_h;
        let _ = write!(
            svg,
            r#"<text x="{:.0}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"#,
            margin - 4.0,
            y + 10.0,
            escape(&row.label)
        );
        match row.value {
            Some(value) => {
                let w = (width - margin - 60.0) * value / peak;
                let fill = if row.highlight { "#c0504d" } else { "#4a78b5" };
                let _ = write!(
                    svg,
                    r#"<rect x="{margin}" y="{:.1}" width="{w:.1}" height="{:.1}" fill="{fill}"/><text class="{class}" x="{:.1}" y="{:.1}" font-size="10">{value:.3}</text>"#,
                    y + 2.0,
                    row_h - 4.0,
                    margin + w + 4.0,
                    y + 10.0
                );
            }
            None => {
                let _ = write!(
                    svg,
                    r##"<text x="{:.1}" y="{:.1}" font-size="10" fill="#888">rejected</text>"##,
                    margin + 4.0,
                    y + 10.0
                );
            }
        }
    }
    svg.push_str("</svg>");
    svg
}

/// Horizontal bars of per-photo RMS (px), worst first; red: a limb down-weighted.
fn photo_bars_svg(photos: &[PhotoRow]) -> String {
    let rows: Vec<BarRow> = photos
        .iter()
        .map(|p| BarRow {
            label: p.image.clone(),
            value: Some(p.rms_px),
            highlight: p.downweighted > 0,
        })
        .collect();
    bars_svg(&rows, "photo-rms")
}

/// The page: every section in reading order.
pub fn render(input: &ReportInput) -> String {
    let mut page = String::new();
    write_header(&mut page, input);
    write_parameters(&mut page, input);
    if let Some(identifiability) = &input.identifiability {
        write_identifiability(&mut page, identifiability);
    }
    write_camera(&mut page, input);
    write_residuals(&mut page, input);
    page.push_str("<h2>Validation (paper, Tables 3 and 4)</h2>");
    match &input.displacements {
        Some(table) => {
            write_displacements(&mut page, table, input.plate_sightings);
            if let Some(lateral) = &input.lateral {
                write_lateral(&mut page, lateral);
            }
        }
        None => page.push_str("<p>No plate displacement check: fewer than two photos show the plate board, or i4.toml has no [plate_board].</p>"),
    }
    write_straightness(&mut page, &input.straightness);
    write_stages_and_warnings(&mut page, input);
    page.push_str("</body></html>\n");
    page
}

/// Which parameters the data determine weakly: std against std with the others known,
/// singular values, the weakest combination and the strongest correlations.
fn write_identifiability(page: &mut String, d: &Identifiability) {
    page.push_str("<h2>Identifiability of the data used</h2><p>From the refinement's covariance: each parameter's std beside the std it would have if the six others were known (their ratio is what the correlations cost), the singular values of the scaled information of the seven (camera pose, intrinsics and bar widths marginalised; 1 = independent, near 0 = a combination the photos hardly determine), and the strongest correlations. <code>legcal plan --check legs.csv</code> tells which photos would help.</p><table><tr><th>param</th><th>std (mm)</th><th>the six others known (mm)</th><th>ratio</th></tr>");
    for (i, name) in legcal_model::PARAM_NAMES.iter().enumerate() {
        let _ = write!(
            page,
            "<tr><td>{name}</td><td>{:.4}</td><td>{:.4}</td><td>{:.2}</td></tr>",
            d.std[i] * 1e3,
            d.std_others_known[i] * 1e3,
            d.std[i] / d.std_others_known[i]
        );
    }
    let _ = write!(
        page,
        "</table><p>Singular values: {}. The weakest combination: {}.</p><table><tr><th>pair</th><th>correlation</th></tr>",
        d.singular_values
            .iter()
            .map(|s| format!("{s:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
        escape(&d.weakest)
    );
    for (a, b, rho) in &d.correlations {
        let _ = write!(
            page,
            "<tr><td>{}–{}</td><td>{rho:+.3}</td></tr>",
            escape(a),
            escape(b)
        );
    }
    page.push_str("</table>");
}

/// The head, the title with the command line, and the quality gates.
fn write_header(page: &mut String, input: &ReportInput) {
    let _ = write!(
        page,
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>legcal report: {}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}table{{border-collapse:collapse;margin:0.5em 0 1.5em}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right;font-variant-numeric:tabular-nums}}th{{background:#f0f0f0}}td:first-child{{text-align:left}}.bad{{color:#b00}}.ok{{color:#070}}code{{background:#f4f4f4;padding:1px 4px}}</style></head><body>
<h1>I4 calibration: {}</h1><p><code>{}</code></p>"#,
        escape(&input.dataset),
        escape(&input.dataset),
        escape(&input.command_line)
    );
    if input.failed_gates.is_empty() {
        page.push_str(r#"<p class="ok">All quality gates passed.</p>"#);
    } else {
        page.push_str(r#"<p class="bad">Quality gates failed:</p><ul>"#);
        for g in &input.failed_gates {
            let _ = write!(page, r#"<li class="bad">{}</li>"#, escape(g));
        }
        page.push_str("</ul>");
    }
}

/// The seven parameters (m, errors and deviations in mm) and the nuisance unknowns.
fn write_parameters(page: &mut String, input: &ReportInput) {
    let with_truth = input.params.iter().all(|r| r.truth.is_some());
    page.push_str("<h2>Parameters</h2><p>Values in m; standard deviations, Cramér–Rao bounds (edge points of 0.1 px) and errors in mm. The bound is given three ways: with the bars' apparent widths left free (one edge offset per bar and photo, as the refinement treats them unless told otherwise) and the other nuisance unknowns (intrinsics) estimated; with the widths modelled instead (one effective radius and one edge bias estimated): the two are nearly equal because the widths carry almost no information; and with every nuisance unknown held. A refined error many times the bound is information left unused, or a systematic error.</p><table><tr><th>param</th><th>a priori</th><th>four steps</th><th>refined</th><th>std</th><th>CRB, widths free</th><th>CRB, widths modelled</th><th>CRB, nuisance held</th>");
    if with_truth {
        page.push_str("<th>truth</th><th>a-priori error</th><th>four-step error</th><th>refined error</th><th>refined error / std</th>");
    }
    page.push_str("</tr>");
    for r in &input.params {
        let _ = write!(
            page,
            "<tr><td>{}</td><td>{:.5}</td><td>{:.5}</td><td>{:.6}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td>",
            r.name,
            r.prior,
            r.four_step,
            r.refined,
            r.std * 1e3,
            r.crb_widths_free * 1e3,
            r.crb_widths_modelled * 1e3,
            r.crb_nuisance_held * 1e3
        );
        if let Some(t) = r.truth {
            let _ = write!(
                page,
                "<td>{t:.5}</td><td>{:.3}</td><td>{:.3}</td><td>{:.4}</td><td>{:.2}</td>",
                (r.prior - t) * 1e3,
                (r.four_step - t) * 1e3,
                (r.refined - t) * 1e3,
                (r.refined - t) / r.std
            );
        }
        page.push_str("</tr>");
    }
    page.push_str(
        "</table><h3>Nuisance unknowns</h3><table><tr><th>unknown</th><th>estimate ± std</th></tr>",
    );
    for (name, value) in &input.nuisance {
        let _ = write!(
            page,
            "<tr><td>{}</td><td>{}</td></tr>",
            escape(name),
            escape(value)
        );
    }
    let _ = write!(
        page,
        "</table><p>Limb residuals are {:.2}× the size their covariances predict (variance factor {:.3}); the bars' centre lines spread {:.3} px beyond their noise, each bar's points together. The standard deviations above include both: the factor, and each bar's centre off by that spread.</p>",
        input.variance_factor.sqrt(),
        input.variance_factor,
        input.centre_spread_px
    );
}

/// The camera's intrinsics and the refinement under each treatment of them.
fn write_camera(page: &mut String, input: &ReportInput) {
    let _ = write!(
        page,
        "<h2>The camera</h2><table>{}</table>",
        input
            .camera
            .iter()
            .map(|(k, v)| format!("<tr><td>{}</td><td>{}</td></tr>", escape(k), escape(v)))
            .collect::<String>()
    );
    write_section(page, &input.camera_section);
    let _ = write!(
        page,
        "<h3>Treatments of the intrinsics in the refinement</h3><p>Chosen: <b>{}</b>. The board calibration gives the focal length to ±{:.2e} (relative).</p><table><tr><th>intrinsics</th><th>focal scale ± std</th>",
        escape(&input.chosen_mode),
        input.focal_prior_std
    );
    for name in PARAM_NAMES {
        let _ = write!(page, "<th>{name} ± std (mm)</th>");
    }
    page.push_str("</tr>");
    let mut free_focal_std = None;
    for row in &input.intrinsics_modes {
        let _ = write!(page, "<tr><td>{}</td>", escape(&row.mode));
        match &row.result {
            None => page.push_str(r#"<td colspan="8">did not converge</td>"#),
            Some(r) => {
                match r.focal_scale {
                    Some((v, s)) => {
                        let _ = write!(page, "<td>{v:+.2e} ± {s:.2e}</td>");
                        if row.mode == "free" {
                            free_focal_std = Some(s);
                        }
                    }
                    None => page.push_str("<td>held</td>"),
                }
                for i in 0..7 {
                    let _ = write!(page, "<td>{:.5} ± {:.4}</td>", r.params[i], r.std[i] * 1e3);
                }
            }
        }
        page.push_str("</tr>");
    }
    page.push_str("</table>");
    if let Some(s) = free_focal_std {
        let verdict = if s < input.focal_prior_std / 2.0 {
            "so refining the intrinsics jointly with the kinematics helps: the leg photos pin the focal length down better than the board photos did"
        } else if s < input.focal_prior_std * 2.0 {
            "about as well as the board photos: refining them jointly adds little"
        } else {
            "less well than the board photos: the board calibration carries the focal length, refining it jointly does not help"
        };
        let _ = write!(
            page,
            "<p>From the leg photos alone the focal scale is determined to ±{s:.2e}, against ±{:.2e} from the boards: {verdict}.</p>",
            input.focal_prior_std
        );
    }
}

/// The limb residuals' histogram (px), the photos worst first, down-weighted and excluded ones.
fn write_residuals(page: &mut String, input: &ReportInput) {
    let _ = write!(
        page,
        "<h2>Limb residuals</h2><p>Signed distance of each measured limb end from the refined model's limb line (px), {} values.</p>{}<h3>Photos, worst first (RMS px; red: a limb down-weighted)</h3>{}",
        input.limb_residuals_px.len(),
        histogram_svg(&input.limb_residuals_px, "px"),
        photo_bars_svg(&input.photos)
    );
    page.push_str("<table><tr><th>photo</th><th>limbs</th><th>RMS px</th><th>worst px</th><th>worst bar</th><th>down-weighted</th><th>overlay</th></tr>");
    for p in &input.photos {
        let link = p.overlay.as_ref().map_or(String::new(), |o| {
            format!(r#"<a href="{}">overlay</a>"#, escape(o))
        });
        let worst = p.worst_bar.as_ref().map_or(String::new(), |w| {
            format!("{}, limb {}", escape(&w.bar), w.limb)
        });
        let _ = write!(
            page,
            "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.3}</td><td>{worst}</td><td>{}</td><td>{link}</td></tr>",
            escape(&p.image),
            p.limbs,
            p.rms_px,
            p.worst_px,
            p.downweighted
        );
    }
    page.push_str("</table>");
    write_worst_bars(page, &input.photos);
    if !input.downweighted.is_empty() {
        page.push_str("<h3>Limb lines down-weighted as outliers</h3><ul>");
        for d in &input.downweighted {
            let _ = write!(page, "<li>{}</li>", escape(d));
        }
        page.push_str("</ul>");
    }
    if !input.excluded.is_empty() {
        let _ = write!(
            page,
            "<p>Photos excluded (no bar found): {}</p>",
            escape(&input.excluded.join(", "))
        );
    }
}

/// The zoomed crops of each photo's worst bar, worst photo first.
fn write_worst_bars(page: &mut String, photos: &[PhotoRow]) {
    let crops: Vec<(&PhotoRow, &WorstBarRow, &String)> = photos
        .iter()
        .filter_map(|p| {
            let w = p.worst_bar.as_ref()?;
            Some((p, w, w.crop.as_ref()?))
        })
        .collect();
    if crops.is_empty() {
        if photos.iter().any(|p| p.worst_bar.is_some()) {
            page.push_str("<p>No crops of the worst bars: the overlays were not written (<code>--no-overlays</code>).</p>");
        }
        return;
    }
    page.push_str(r#"<h3>Each photo's worst bar, zoomed</h3><p>Around the limb end farthest from the refined model's limb line, 41 × 41 photo pixels shown 4× (grey levels stretched): green, the measured limbs (the lines fitted to the edge points); magenta, the limbs the refinement measured them against (the refined parameters, camera pose, bar radius and intrinsics, and with the widths free the bar's edge offset in that photo). The distance of that end, px (positive: towards the bar), under each crop; worst photo first.</p><div style="display:flex;flex-wrap:wrap;gap:8px">"#);
    for (p, w, crop) in crops {
        let _ = write!(
            page,
            r#"<figure style="margin:0;width:164px;font-size:11px"><img src="{}" width="164" height="164" alt="{} in {}"><figcaption>{}<br>{}, limb {}: <span class="worst-residual">{:+.3}</span> px{}</figcaption></figure>"#,
            escape(crop),
            escape(&w.bar),
            escape(&p.image),
            escape(&p.image),
            escape(&w.bar),
            w.limb,
            w.residual_px,
            if w.downweighted {
                " (down-weighted)"
            } else {
                ""
            }
        );
    }
    page.push_str("</div>");
}

/// Table 3: the plate displacements between photos (mm), measured against each model's.
fn write_displacements(page: &mut String, table: &DisplacementTable, plate_sightings: usize) {
    let _ = write!(
        page,
        "<h3>Plate displacements</h3><p>The board on the plate, found in {} photos: the displacement of its origin between consecutive photos as measured, against the direct model's displacement of C<sub>a</sub>. Gap = model − measured (mm). The board measurement's own noise (from its corner residuals) explains an RMS gap of {:.4} mm: no parameters can do better than that.</p><table><tr><th>parameters</th><th>RMS gap</th><th>largest gap</th></tr>",
        plate_sightings,
        table.noise_rms_m * 1e3
    );
    model_rows(page, &table.models, &table.rms_m, &table.worst_m);
    for model in ["a priori", "four steps", "refined"] {
        if let Some((rms, worst)) = table.between(model, "truth") {
            let _ = write!(
                page,
                "<p>{model}: displacements differ from the true parameters' by {:.4} mm RMS (largest {:.4} mm), the board's noise left out.</p>",
                rms * 1e3,
                worst * 1e3
            );
        }
    }
    page.push_str("<details><summary>every displacement</summary><table><tr><th>from</th><th>to</th><th>measured mm</th><th>± mm</th>");
    for name in &table.models {
        let _ = write!(page, "<th>{} gap</th>", escape(name));
    }
    page.push_str("</tr>");
    for row in &table.rows {
        let _ = write!(
            page,
            "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.4}</td>",
            escape(&row.from),
            escape(&row.to),
            row.measured_m * 1e3,
            row.measured_std_m * 1e3
        );
        for g in &row.gaps_m {
            let _ = write!(page, "<td>{:.4}</td>", g * 1e3);
        }
        page.push_str("</tr>");
    }
    page.push_str("</table></details>");
}

/// The plate displacements' part across the line of sight (mm), where the board measures well.
fn write_lateral(page: &mut String, lateral: &LateralTable) {
    let _ = write!(
        page,
        "<h3>Plate displacements across the line of sight</h3><p>The board's depth is its weakest coordinate; across the line of sight it is measured far better. Each model's displacement, turned into the camera frame with its own camera pose, against the measured one; the gap is the part of the difference perpendicular to the viewing ray ({} displacements; the board's own noise explains {:.4} mm RMS).</p><table><tr><th>parameters</th><th>RMS gap mm</th><th>largest mm</th></tr>",
        lateral.displacements,
        lateral.noise_rms_m * 1e3
    );
    model_rows(page, &lateral.models, &lateral.rms_m, &lateral.worst_m);
}

/// Table 4: the straightness of `straightness.csv`'s line through each model (µm).
fn write_straightness(page: &mut String, straightness: &[Option<Straightness>]) {
    if straightness.is_empty() {
        page.push_str("<p>No straightness check: the dataset has no straightness.csv.</p>");
    } else {
        page.push_str("<h3>Straightness of straightness.csv through the direct model</h3><table><tr><th>parameters</th><th>points</th><th>length mm</th><th>RMS deviation µm</th><th>largest µm</th></tr>");
        for s in straightness.iter().flatten() {
            let _ = write!(
                page,
                "<tr><td>{}</td><td>{}</td><td>{:.1}</td><td>{:.3}</td><td>{:.3}</td></tr>",
                escape(&s.model),
                s.points,
                s.length_m * 1e3,
                s.rms_m * 1e6,
                s.worst_m * 1e6
            );
        }
        page.push_str("</table>");
    }
}

/// The stages' timings (s) and the warnings.
fn write_stages_and_warnings(page: &mut String, input: &ReportInput) {
    page.push_str("<h2>Stages</h2><table><tr><th>stage</th><th>s</th></tr>");
    for (name, s) in &input.stages {
        let _ = write!(page, "<tr><td>{}</td><td>{s:.1}</td></tr>", escape(name));
    }
    page.push_str("</table>");
    if !input.warnings.is_empty() {
        let _ = write!(page, "<h2>Warnings ({})</h2><ul>", input.warnings.len());
        for w in &input.warnings {
            let _ = write!(page, "<li>{}</li>", escape(w));
        }
        page.push_str("</ul>");
    }
}

/// A table's rows of each model's RMS and largest gap (m, shown in mm), and its end.
fn model_rows(page: &mut String, models: &[String], rms_m: &[f64], worst_m: &[f64]) {
    for (m, name) in models.iter().enumerate() {
        let _ = write!(
            page,
            "<tr><td>{}</td><td>{:.4}</td><td>{:.4}</td></tr>",
            escape(name),
            rms_m[m] * 1e3,
            worst_m[m] * 1e3
        );
    }
    page.push_str("</table>");
}
