//! `axes.json`: the bar axes in the camera frame that the limb stage hands the identification.
//!
//! ```json
//! {"photos": [{"image": "legs/0001.png", "q": [q1, q2, q3, q4], "set": "lock1",
//!   "bars": [{"leg": 1, "side": 1, "u": [..], "point": [..], "cov": [[..6×6..]],
//!             "edge_rms_px": 0.05, "n_points": 350,
//!             "limbs": [{"normal": [..], "cov": [[..3×3..]], "ends": [[x, y], [x, y]],
//!                        "n_points": 170, "rms_px": 0.05}, {..}]}]}]}
//! ```
//!
//! `u` points from the base towards the plate; `point` is the axis point nearest the optical
//! centre; `cov` (optional) is over `(u, point)`. `limbs` (optional, legcal's addition) are the
//! two limb lines the axis came from, the measurements the global refinement weighs: each the
//! unit normal of its plane through the optical centre (camera frame, undistorted normalized
//! coordinates, oriented so that the bar's side is positive), its 3×3 covariance, and the
//! first and last edge points projected on the line (normalized coordinates). Non-finite numbers are a common product of
//! other tools (Python writes `NaN`), so they are read and then reported by photo and bar
//! rather than failing the parse at a line and column.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use legcal_model::{Bar, Line3, Side};
use nalgebra::{Matrix3, Matrix6, Point3, Vector2, Vector3};
use serde::{Deserialize, Deserializer, Serialize};

use crate::legs_csv::{LegRow, PoseSet};
use crate::{read_text, DatasetError, Warning};

/// Encoder readings of `axes.json` and `legs.csv` that differ by less than this agree (m); the
/// encoders resolve 1 µm, and text round trips lose far less.
pub const ENCODER_AGREEMENT_M: f64 = 1e-9;

/// The file as written (unchecked: [`AxesFile::check`] turns it into [`Photo`]s).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AxesFile {
    /// The photos, in the file's order.
    pub photos: Vec<AxesPhotoRecord>,
    /// Which program wrote the file, when it says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<crate::ToolStamp>,
}

/// One photo as written in `axes.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AxesPhotoRecord {
    /// The photo's path relative to the dataset folder, as in `legs.csv`.
    pub image: String,
    /// Encoder readings `q1` … `q4`, m (a non-finite value read as NaN).
    #[serde(deserialize_with = "lenient_array")]
    pub q: [f64; 4],
    /// The pose set.
    pub set: PoseSet,
    /// The bars seen in the photo.
    pub bars: Vec<BarRecord>,
}

/// One bar as written in `axes.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BarRecord {
    /// The leg as written; valid values 1..4.
    pub leg: i64,
    /// The side as written; valid values `+1` and `−1`.
    pub side: i64,
    /// Unit direction of the axis from the base towards the plate, camera frame (normalised on
    /// checking; a length off 1 by more than 1e-3 is a warning).
    #[serde(deserialize_with = "lenient_array")]
    pub u: [f64; 3],
    /// A point of the axis, camera frame, m: the point nearest the optical centre.
    #[serde(deserialize_with = "lenient_array")]
    pub point: [f64; 3],
    /// 6×6 covariance over `(u, point)` (unitless in the `u` block, m in the cross terms, m² in
    /// the `point` block).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "lenient_cov"
    )]
    pub cov: Option<[[f64; 6]; 6]>,
    /// RMS distance of the bar's edge points from their limb lines, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge_rms_px: Option<f64>,
    /// How many edge points the bar's measurement used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_points: Option<u64>,
    /// The bar's two limb lines (legcal's addition; the refinement needs them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limbs: Option<Vec<LimbRecord>>,
}

/// One limb line as written in `axes.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LimbRecord {
    /// Unit normal of the limb's plane through the optical centre, camera frame: in undistorted
    /// normalized coordinates the limb is `normal·(x, y, 1) = 0`, positive on the bar's side.
    #[serde(deserialize_with = "lenient_array")]
    pub normal: [f64; 3],
    /// 3×3 covariance of `normal` (unitless; rank 2, ⊥ `normal`).
    pub cov: [[f64; 3]; 3],
    /// First and last edge point used, projected on the line, undistorted normalized
    /// coordinates.
    pub ends: [[f64; 2]; 2],
    /// How many edge points the line was fitted to.
    pub n_points: u64,
    /// RMS distance of those edge points from the line, px.
    #[serde(deserialize_with = "lenient_number")]
    pub rms_px: f64,
}

/// A checked limb line: the plane through the optical centre tangent to the bar.
#[derive(Clone, Debug, PartialEq)]
pub struct LimbObservation {
    /// Unit normal (camera frame), positive on the bar's side: the limb is `normal·(x, y, 1) = 0`
    /// in undistorted normalized coordinates.
    pub normal: Vector3<f64>,
    /// Covariance of `normal` (unitless; rank 2, ⊥ `normal`).
    pub cov: Matrix3<f64>,
    /// First and last edge point projected on the line, undistorted normalized coordinates.
    pub ends: [Vector2<f64>; 2],
    /// How many edge points the line was fitted to.
    pub n_points: u64,
    /// RMS distance of those edge points from the line, px.
    pub rms_px: f64,
}

/// A checked photo: encoders, set, and the bars seen.
#[derive(Clone, Debug, PartialEq)]
pub struct Photo {
    /// The photo's path relative to the dataset folder (e.g. `legs/0001.png`).
    pub image: String,
    /// Encoder readings `q1` … `q4`, m (from `legs.csv` when it was given to the check).
    pub q: [f64; 4],
    /// The pose set (from `legs.csv` when it was given to the check).
    pub set: PoseSet,
    /// The bars seen, each at most once.
    pub bars: Vec<BarObservation>,
}

/// A checked bar observation in the camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct BarObservation {
    /// Which bar.
    pub bar: Bar,
    /// The bar's axis, camera frame: unit direction from the base towards the plate, and the
    /// file's `point` (meant to be the axis point nearest the optical centre; not checked).
    pub axis_in_cam: Line3,
    /// 6×6 covariance over `(u, point)`: unitless in the `u` block, m in the cross terms, m² in
    /// the `point` block.
    pub cov: Option<Matrix6<f64>>,
    /// RMS distance of the bar's edge points from their limb lines, px.
    pub edge_rms_px: Option<f64>,
    /// How many edge points the bar's measurement used.
    pub n_points: Option<u64>,
    /// The two limb lines, when the file has them.
    pub limbs: Option<[LimbObservation; 2]>,
}

impl Photo {
    /// The observation of leg `leg`'s (0-based) bar on `side`, if it was seen.
    pub fn bar(&self, leg: usize, side: Side) -> Option<&BarObservation> {
        self.bars.iter().find(|b| b.bar == Bar::new(leg, side))
    }
}

/// Numbers that may be `null`, read as NaN: serde_json writes a NaN or an infinity as `null`,
/// so a file that holds one reads back (`#[serde(deserialize_with = "...")]`).
pub fn lenient_number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

fn lenient_array<'de, D: Deserializer<'de>, const N: usize>(
    deserializer: D,
) -> Result<[f64; N], D::Error> {
    #[derive(Deserialize)]
    struct Lenient(#[serde(deserialize_with = "lenient_number")] f64);
    let values = Vec::<Lenient>::deserialize(deserializer)?;
    let count = values.len();
    let values: Vec<f64> = values.into_iter().map(|v| v.0).collect();
    values
        .try_into()
        .map_err(|_| serde::de::Error::custom(format!("expected {N} numbers, got {count}")))
}

fn lenient_cov<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<[[f64; 6]; 6]>, D::Error> {
    #[derive(Deserialize)]
    struct Row(#[serde(deserialize_with = "lenient_array")] [f64; 6]);
    let rows = Option::<Vec<Row>>::deserialize(deserializer)?;
    match rows {
        None => Ok(None),
        Some(rows) => {
            let count = rows.len();
            let rows: Vec<[f64; 6]> = rows.into_iter().map(|r| r.0).collect();
            rows.try_into()
                .map(Some)
                .map_err(|_| serde::de::Error::custom(format!("cov must be 6×6, got {count} rows")))
        }
    }
}

/// Replaces the bare tokens `NaN`, `Infinity` and `-Infinity` outside strings by `null`, so that
/// files written by tools that emit them still parse and the bad values can be named.
fn nulls_for_non_finite(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        let token = ["-Infinity", "Infinity", "NaN", "-NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(token) = token {
            out.push_str("null");
            rest = &rest[token.len()..];
        } else {
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

/// Checks a bar's `limbs`: two of them, finite, unit normals, a positive semi-definite
/// covariance.
fn check_limbs(limbs: &[LimbRecord]) -> Result<[LimbObservation; 2], String> {
    if limbs.len() != 2 {
        return Err(format!("limbs has {} entries, a bar has 2", limbs.len()));
    }
    let one = |l: &LimbRecord| -> Result<LimbObservation, String> {
        let normal = Vector3::from(l.normal);
        let cov = Matrix3::from_fn(|r, k| l.cov[r][k]);
        let finite = normal.iter().chain(cov.iter()).all(|v| v.is_finite())
            && l.ends.iter().flatten().all(|v| v.is_finite())
            && l.rms_px.is_finite();
        if !finite {
            return Err("non-finite value in a limb".to_string());
        }
        if (normal.norm() - 1.0).abs() > 1e-6 {
            return Err(format!(
                "a limb normal has length {:.6}, not 1",
                normal.norm()
            ));
        }
        if cov.symmetric_eigenvalues().min() < -1e-12 * cov.norm().max(1e-30) {
            return Err("a limb covariance is not positive semi-definite".to_string());
        }
        Ok(LimbObservation {
            normal,
            cov,
            ends: l.ends.map(Vector2::from),
            n_points: l.n_points,
            rms_px: l.rms_px,
        })
    };
    Ok([one(&limbs[0])?, one(&limbs[1])?])
}

impl AxesFile {
    /// Reads `axes.json` (without checking its content; see [`AxesFile::check`]).
    pub fn load(path: &Path) -> Result<AxesFile, DatasetError> {
        let text = read_text(path)?;
        serde_json::from_str(&nulls_for_non_finite(&text)).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: format!(
                "{e}; expected {{\"photos\": [{{\"image\", \"q\", \"set\", \"bars\": [...]}}]}}"
            ),
        })
    }

    /// The file's JSON text, pretty-printed (non-finite numbers as `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks every photo and bar and converts them. Errors (naming the photo and bar): an image
    /// listed twice, a leg outside 1..4, a side other than ±1, a bar given twice, a non-finite
    /// value, a zero direction. When `legs` (the rows of `legs.csv`) is given, each photo must
    /// be listed there and its encoders and set are taken from it (a mismatch is a warning);
    /// a listed photo missing from `axes.json` is a warning.
    pub fn check(
        &self,
        path: &Path,
        legs: Option<&[LegRow]>,
    ) -> Result<(Vec<Photo>, Vec<Warning>), DatasetError> {
        let mut warnings = Vec::new();
        let mut seen = HashSet::new();
        let rows: Option<HashMap<&str, &LegRow>> =
            legs.map(|rows| rows.iter().map(|r| (r.image.as_str(), r)).collect());
        let mut photos = Vec::with_capacity(self.photos.len());
        for record in &self.photos {
            let image = record.image.clone();
            let bad = |message: String| DatasetError::InvalidPhoto {
                path: path.to_path_buf(),
                image: image.clone(),
                message,
            };
            if !seen.insert(image.clone()) {
                return Err(bad("listed twice; each photo must appear once".to_string()));
            }
            let (q, set) = match &rows {
                Some(rows) => {
                    let row = rows.get(image.as_str()).ok_or_else(|| {
                        bad(
                            "not listed in legs.csv: unknown image (check the file name)"
                                .to_string(),
                        )
                    })?;
                    let same_q = row
                        .q
                        .iter()
                        .zip(&record.q)
                        .all(|(a, b)| (a - b).abs() <= ENCODER_AGREEMENT_M);
                    if !same_q || row.set != record.set {
                        warnings.push(Warning::photo(
                            &image,
                            format!(
                                "axes.json says q = {:?}, set {}; legs.csv says q = {:?}, set {}; using legs.csv",
                                record.q, record.set, row.q, row.set
                            ),
                        ));
                    }
                    (row.q, row.set)
                }
                None => (record.q, record.set),
            };
            if let Some(j) = q.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!("q{} is not finite", j + 1)));
            }
            let mut bars = Vec::with_capacity(record.bars.len());
            for bar in &record.bars {
                let leg = usize::try_from(bar.leg)
                    .ok()
                    .filter(|l| (1..=4).contains(l))
                    .ok_or_else(|| {
                        bad(format!(
                            "bar with leg {}: legs are numbered 1 to 4",
                            bar.leg
                        ))
                    })?
                    - 1;
                let side = Side::from_sign(bar.side).ok_or_else(|| {
                    bad(format!(
                        "leg {} bar with side {}: side is +1 or -1",
                        bar.leg, bar.side
                    ))
                })?;
                let name = format!("leg {} side {:+}", bar.leg, bar.side);
                if bars
                    .iter()
                    .any(|b: &BarObservation| b.bar == Bar::new(leg, side))
                {
                    return Err(bad(format!("{name} is given twice")));
                }
                let finite = bar.u.iter().chain(&bar.point).all(|v| v.is_finite())
                    && bar
                        .cov
                        .is_none_or(|c| c.iter().flatten().all(|v| v.is_finite()));
                if !finite {
                    return Err(bad(format!(
                        "{name}: non-finite value in u {:?}, point {:?} or cov",
                        bar.u, bar.point
                    )));
                }
                let axis_in_cam = Line3::new(Point3::from(bar.point), Vector3::from(bar.u))
                    .ok_or_else(|| bad(format!("{name}: u is a zero vector")))?;
                if ((Vector3::from(bar.u).norm()) - 1.0).abs() > 1e-3 {
                    warnings.push(Warning::photo(
                        &image,
                        format!(
                            "{name}: u has length {:.6}, normalised",
                            Vector3::from(bar.u).norm()
                        ),
                    ));
                }
                let limbs = match &bar.limbs {
                    None => None,
                    Some(limbs) => {
                        Some(check_limbs(limbs).map_err(|why| bad(format!("{name}: {why}")))?)
                    }
                };
                bars.push(BarObservation {
                    bar: Bar::new(leg, side),
                    axis_in_cam,
                    cov: bar.cov.map(|c| Matrix6::from_fn(|r, k| c[r][k])),
                    edge_rms_px: bar.edge_rms_px,
                    n_points: bar.n_points,
                    limbs,
                });
            }
            photos.push(Photo {
                image,
                q,
                set,
                bars,
            });
        }
        if let Some(legs) = legs {
            for row in legs.iter().filter(|r| !seen.contains(&r.image)) {
                warnings.push(Warning::photo(
                    &row.image,
                    "listed in legs.csv but absent from axes.json (no bar measured); not used",
                ));
            }
        }
        if photos.is_empty() {
            return Err(DatasetError::Invalid {
                path: path.to_path_buf(),
                message: "no photos".to_string(),
            });
        }
        Ok((photos, warnings))
    }

    /// The file content for checked photos, stamped with `tool`.
    pub fn from_photos(photos: &[Photo], tool: Option<crate::ToolStamp>) -> AxesFile {
        AxesFile {
            photos: photos
                .iter()
                .map(|p| AxesPhotoRecord {
                    image: p.image.clone(),
                    q: p.q,
                    set: p.set,
                    bars: p
                        .bars
                        .iter()
                        .map(|b| BarRecord {
                            leg: b.bar.leg_number() as i64,
                            side: i64::from(b.bar.side.signum()),
                            u: b.axis_in_cam.dir.into(),
                            point: b.axis_in_cam.point.coords.into(),
                            cov: b.cov.map(|c| {
                                std::array::from_fn(|r| std::array::from_fn(|k| c[(r, k)]))
                            }),
                            edge_rms_px: b.edge_rms_px,
                            n_points: b.n_points,
                            limbs: b.limbs.as_ref().map(|limbs| {
                                limbs
                                    .iter()
                                    .map(|l| LimbRecord {
                                        normal: l.normal.into(),
                                        cov: std::array::from_fn(|r| {
                                            std::array::from_fn(|k| l.cov[(r, k)])
                                        }),
                                        ends: l.ends.map(|e| e.into()),
                                        n_points: l.n_points,
                                        rms_px: l.rms_px,
                                    })
                                    .collect()
                            }),
                        })
                        .collect(),
                })
                .collect(),
            tool,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE_PHOTO: &str = r#"{"photos": [
      {"image": "legs/0001.png", "q": [-0.7, -0.8, -1.9, -2.1], "set": "lock1",
       "bars": [{"leg": 1, "side": 1, "u": [0, 0.6, 0.8], "point": [0.1, 0.2, 1.3], "edge_rms_px": 0.05, "n_points": 350}]}
    ]}"#;

    fn check_str(
        text: &str,
        legs: Option<&[LegRow]>,
    ) -> Result<(Vec<Photo>, Vec<Warning>), DatasetError> {
        let file: AxesFile = serde_json::from_str(&nulls_for_non_finite(text)).map_err(|e| {
            DatasetError::Syntax {
                path: "axes.json".into(),
                message: e.to_string(),
            }
        })?;
        file.check(Path::new("axes.json"), legs)
    }

    #[test]
    fn reads_the_dataset_example_and_round_trips() {
        let (photos, warnings) = check_str(ONE_PHOTO, None).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(photos[0].bars[0].bar.leg, 0);
        assert_eq!(photos[0].bars[0].bar.side, Side::Plus);
        let again = AxesFile::from_photos(&photos, None).to_json();
        let (back, _) = check_str(&again, None).unwrap();
        assert_eq!(back, photos);
    }

    const LIMBS: &str = r#""limbs": [
        {"normal": [0.6, 0.0, 0.8], "cov": [[1e-8, 0, 0], [0, 1e-8, 0], [0, 0, 1e-8]],
         "ends": [[-0.1, -0.2], [-0.1, 0.3]], "n_points": 170, "rms_px": 0.05},
        {"normal": [0.0, 0.6, 0.8], "cov": [[1e-8, 0, 0], [0, 1e-8, 0], [0, 0, 1e-8]],
         "ends": [[0.1, -0.2], [0.1, 0.3]], "n_points": 160, "rms_px": 0.06}]"#;

    #[test]
    fn limb_lines_round_trip_and_bad_ones_are_named() {
        let text = ONE_PHOTO.replace("\"n_points\": 350", &format!("\"n_points\": 350, {LIMBS}"));
        let (photos, _) = check_str(&text, None).unwrap();
        let limbs = photos[0].bars[0].limbs.as_ref().unwrap();
        assert_eq!(limbs[1].n_points, 160);
        assert_eq!(limbs[0].ends[1], Vector2::new(-0.1, 0.3));
        let (back, _) = check_str(&AxesFile::from_photos(&photos, None).to_json(), None).unwrap();
        assert_eq!(back, photos);

        let cases = [
            (text.replace("[0.6, 0.0, 0.8]", "[0.6, 0.0, 0.9]"), "length"),
            (
                text.replace(
                    "[[1e-8, 0, 0], [0, 1e-8, 0], [0, 0, 1e-8]],\n         \"ends\": [[0.1",
                    "[[-1e-8, 0, 0], [0, 1e-8, 0], [0, 0, 1e-8]],\n         \"ends\": [[0.1",
                ),
                "positive semi-definite",
            ),
            (
                text.replace("\"rms_px\": 0.06", "\"rms_px\": NaN"),
                "non-finite",
            ),
        ];
        for (bad, expected) in cases {
            let message = check_str(&bad, None).unwrap_err().to_string();
            assert!(
                message.contains(expected) && message.contains("leg 1 side +1"),
                "{expected}: {message}"
            );
        }
    }

    #[test]
    fn nan_is_reported_with_photo_and_bar() {
        let text = ONE_PHOTO.replace("[0.1, 0.2, 1.3]", "[0.1, NaN, 1.3]");
        let message = check_str(&text, None).unwrap_err().to_string();
        assert!(
            message.contains("legs/0001.png") && message.contains("leg 1 side +1"),
            "{message}"
        );
    }

    #[test]
    fn strings_containing_nan_are_left_alone() {
        let text = ONE_PHOTO.replace("legs/0001.png", "legs/NaN-Infinity.png");
        let (photos, _) = check_str(&text, None).unwrap();
        assert_eq!(photos[0].image, "legs/NaN-Infinity.png");
    }

    #[test]
    fn bad_photos_are_named() {
        let cases = [
            (ONE_PHOTO.replace("\"leg\": 1", "\"leg\": 5"), "legs are numbered 1 to 4"),
            (ONE_PHOTO.replace("\"side\": 1", "\"side\": 0"), "side is +1 or -1"),
            (ONE_PHOTO.replace("[0, 0.6, 0.8]", "[0, 0, 0]"), "zero vector"),
            (ONE_PHOTO.replace("\"photos\": [", "\"photos\": [{\"image\": \"legs/0001.png\", \"q\": [0,0,0,0], \"set\": \"free\", \"bars\": []},"), "listed twice"),
        ];
        for (text, expected) in cases {
            let message = check_str(&text, None).unwrap_err().to_string();
            assert!(
                message.contains(expected) && message.contains("legs/0001.png"),
                "{message}"
            );
        }
    }

    #[test]
    fn legs_csv_names_unknown_images_and_wins_on_mismatch() {
        let rows = vec![
            LegRow {
                image: "legs/0001.png".into(),
                q: [-0.7, -0.8, -1.9, -2.0],
                set: PoseSet::Lock(0),
            },
            LegRow {
                image: "legs/0002.png".into(),
                q: [-0.7, -0.8, -1.9, -2.0],
                set: PoseSet::Lock(0),
            },
        ];
        let (photos, warnings) = check_str(ONE_PHOTO, Some(&rows)).unwrap();
        assert_eq!(photos[0].q[3], -2.0);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        let unknown = ONE_PHOTO.replace("legs/0001.png", "legs/9999.png");
        let message = check_str(&unknown, Some(&rows)).unwrap_err().to_string();
        assert!(
            message.contains("legs/9999.png") && message.contains("unknown image"),
            "{message}"
        );
    }
}
