//! `plan.html`: the predicted std of each parameter, how it falls with the number of photos
//! (an inline SVG), why the weak ones are weak, and the photos.

use std::fmt::Write;

use legcal_dataset::LegRow;
use legcal_model::PARAM_NAMES;

use crate::{Prediction, ToleranceRange};

/// What the page shows besides the prediction.
pub struct Page<'a> {
    /// Title line (what was planned or checked).
    pub title: &'a str,
    /// The command line that made it, and the tool version.
    pub made_by: &'a str,
    /// The prediction.
    pub prediction: &'a Prediction,
    /// Another set's std to compare with (e.g. the dataset's own layout), with its name.
    pub compare: Option<(&'a str, [f64; 7])>,
    /// The photos (plan.csv's rows), if any.
    pub rows: &'a [LegRow],
    /// Notes (rejections, unusable rows, photos that add least), one per line.
    pub notes: &'a [String],
    /// Edge-point noise of the prediction, px.
    pub edge_noise_px: f64,
    /// The std's range over mechanisms within `[plan] prior_tolerance`, when it is given.
    pub tolerance: Option<&'a ToleranceRange>,
}

const COLOURS: [&str; 7] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#17becf",
];

/// The page.
pub fn page(page: &Page) -> String {
    let p = page.prediction;
    let d = &p.diagnostics;
    let mut html = String::new();
    let _ = write!(
        html,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>legcal plan</title>\
         <style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}\
         table{{border-collapse:collapse}}td,th{{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}}\
         th:first-child,td:first-child{{text-align:left}}</style></head><body>\
         <h1>{}</h1><p>{}</p>\
         <p>Cramér–Rao bound of the refinement for edge points of {:.3} px, the bars' widths free, \
         the camera pose and the intrinsics (with their prior) estimated; worst weighted std \
         {:.4} mm.</p>",
        escape(page.title),
        escape(page.made_by),
        page.edge_noise_px,
        p.criterion * 1e3
    );
    html.push_str(
        "<h2>Predicted standard deviations (mm)</h2><table><tr><th>param</th><th>std</th>",
    );
    if let Some((name, _)) = page.compare {
        let _ = write!(html, "<th>{}</th><th>ratio</th>", escape(name));
    }
    if page.tolerance.is_some() {
        html.push_str("<th>within prior_tolerance</th>");
    }
    html.push_str("<th>the six others known</th><th>intrinsics held</th></tr>");
    for i in 0..7 {
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{:.4}</td>",
            PARAM_NAMES[i],
            d.std[i] * 1e3
        );
        if let Some((_, other)) = page.compare {
            let _ = write!(
                html,
                "<td>{:.4}</td><td>{:.2}</td>",
                other[i] * 1e3,
                d.std[i] / other[i]
            );
        }
        if let Some(range) = page.tolerance {
            let _ = write!(
                html,
                "<td>{:.4}–{:.4}</td>",
                range.min[i] * 1e3,
                range.max[i] * 1e3
            );
        }
        let _ = write!(
            html,
            "<td>{:.4}</td><td>{:.4}</td></tr>",
            d.std_others_known[i] * 1e3,
            d.std_intrinsics_held[i] * 1e3
        );
    }
    html.push_str("</table>");
    match page.tolerance {
        Some(range) => {
            let _ = write!(
                html,
                "<p>The std is predicted at the prior. The same photos (the same encoder readings) \
                 of a mechanism whose parameters are elsewhere within <code>prior_tolerance</code> \
                 ({}) show the plate elsewhere: the column gives the smallest and largest std over \
                 {} mechanisms, the corners of that box and the prior{}.</p>",
                tolerance_in_words(&range.tolerance),
                range.evaluated,
                range.left_out()
            );
        }
        None => html.push_str(
            "<p>The std is predicted at the prior; <code>[plan] prior_tolerance</code> gives no \
             parameter a tolerance, so nothing says how much it changes on the robot.</p>",
        ),
    }
    html.push_str("<h2>Standard deviation against the number of photos</h2>");
    html.push_str(&curve_svg(&p.curve));
    html.push_str("<h2>Which parameters are weak, and why</h2>");
    let _ = write!(
        html,
        "<p>Singular values of the scaled Jacobian of the seven parameters (camera pose, \
         intrinsics and widths marginalised; 1 = independent): {}. The weakest combination: \
         {}.</p><p>The ratio of a parameter's std to its std with the six others known is what \
         their correlation costs.</p><table><tr><th>pair</th><th>correlation</th></tr>",
        d.singular_values
            .iter()
            .map(|s| format!("{s:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
        escape(&d.weakest_in_words())
    );
    for (a, b, rho) in &d.correlations {
        let _ = write!(
            html,
            "<tr><td>{}–{}</td><td>{rho:+.3}</td></tr>",
            PARAM_NAMES[*a], PARAM_NAMES[*b]
        );
    }
    html.push_str("</table>");
    if !page.notes.is_empty() {
        html.push_str("<h2>Notes</h2><ul>");
        for note in page.notes {
            let _ = write!(html, "<li>{}</li>", escape(note));
        }
        html.push_str("</ul>");
    }
    if !page.rows.is_empty() {
        html.push_str("<h2>The photos</h2><table><tr><th>image</th><th>q1 m</th><th>q2 m</th><th>q3 m</th><th>q4 m</th><th>set</th></tr>");
        for row in page.rows {
            let _ = write!(
                html,
                "<tr><td>{}</td><td>{:.6}</td><td>{:.6}</td><td>{:.6}</td><td>{:.6}</td><td>{}</td></tr>",
                escape(&row.image),
                row.q[0],
                row.q[1],
                row.q[2],
                row.q[3],
                row.set
            );
        }
        html.push_str("</table>");
    }
    html.push_str("</body></html>\n");
    html
}

/// `H ± 5 mm, L ± 30 mm`: the parameters with a tolerance.
fn tolerance_in_words(tolerance: &[f64; 7]) -> String {
    let named: Vec<String> = (0..7)
        .filter(|&i| tolerance[i] > 0.0)
        .map(|i| format!("{} ± {:.1} mm", PARAM_NAMES[i], tolerance[i] * 1e3))
        .collect();
    named.join(", ")
}

/// Log-scale std (mm) against photos, one line per parameter.
fn curve_svg(curve: &[(usize, [f64; 7])]) -> String {
    let finite: Vec<&(usize, [f64; 7])> = curve
        .iter()
        .filter(|(_, s)| s.iter().all(|v| v.is_finite() && *v > 0.0))
        .collect();
    if finite.len() < 2 {
        return "<p>(too few points to plot)</p>".to_string();
    }
    let (w, h, left, bottom) = (640.0, 320.0, 60.0, 40.0);
    let n_min = finite.iter().map(|c| c.0).min().unwrap_or(0) as f64;
    let n_max = finite.iter().map(|c| c.0).max().unwrap_or(1) as f64;
    let values = finite.iter().flat_map(|c| c.1.iter().map(|v| v.log10()));
    let (lo, hi) = values.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = ((lo + 3.0).floor() - 3.0, (hi + 3.0).ceil() - 3.0);
    let x = |n: f64| left + (n - n_min) / (n_max - n_min).max(1.0) * (w - left - 20.0);
    let y = |v: f64| 10.0 + (hi - v.log10()) / (hi - lo).max(1e-9) * (h - bottom - 10.0);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-size=\"11\">\
         <rect x=\"{left}\" y=\"10\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#888\"/>",
        w - left - 20.0,
        h - bottom - 10.0
    );
    let mut decade = lo;
    while decade <= hi + 1e-9 {
        let v = 10f64.powf(decade);
        let _ = write!(
            svg,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>",
            left - 4.0,
            y(v) + 4.0,
            format_mm(v * 1e3)
        );
        decade += 1.0;
    }
    let _ = write!(
        svg,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">photos ({}–{})</text>\
         <text x=\"12\" y=\"{}\" transform=\"rotate(-90 12 {})\" text-anchor=\"middle\">std (mm, log)</text>",
        (left + w) / 2.0,
        h - 8.0,
        n_min,
        n_max,
        h / 2.0,
        h / 2.0
    );
    for i in 0..7 {
        let points: Vec<String> = finite
            .iter()
            .map(|(n, s)| format!("{:.1},{:.1}", x(*n as f64), y(s[i])))
            .collect();
        let _ = write!(
            svg,
            "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>\
             <text x=\"{}\" y=\"{}\" fill=\"{}\">{}</text>",
            COLOURS[i],
            points.join(" "),
            w - 60.0 + (i as f64 % 2.0) * 25.0,
            22.0 + 12.0 * i as f64,
            COLOURS[i],
            PARAM_NAMES[i]
        );
    }
    svg.push_str("</svg>");
    svg
}

fn format_mm(v: f64) -> String {
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
