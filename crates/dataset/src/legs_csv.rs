//! `legs.csv`: header `image,q1,q2,q3,q4,set`, one row per leg photo, encoder values in metres;
//! `set` is `lock1` … `lock4` (actuator j held still) or `free`.

use std::collections::HashSet;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{read_text, DatasetError};

/// Which pose set a photo belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PoseSet {
    /// Actuator `index + 1` held still (0-based index): the step-1 sets `lock1` … `lock4`.
    Lock(usize),
    /// `free`: no actuator held.
    Free,
}

impl PoseSet {
    /// Parses `lock1` … `lock4` or `free` (case and surrounding blanks ignored).
    pub fn parse(text: &str) -> Option<PoseSet> {
        let text = text.trim().to_ascii_lowercase();
        match text.as_str() {
            "free" => Some(PoseSet::Free),
            "lock1" => Some(PoseSet::Lock(0)),
            "lock2" => Some(PoseSet::Lock(1)),
            "lock3" => Some(PoseSet::Lock(2)),
            "lock4" => Some(PoseSet::Lock(3)),
            _ => None,
        }
    }
}

impl fmt::Display for PoseSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PoseSet::Lock(j) => write!(f, "lock{}", j + 1),
            PoseSet::Free => write!(f, "free"),
        }
    }
}

impl Serialize for PoseSet {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for PoseSet {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        PoseSet::parse(&text).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "set {text:?} is not one of lock1, lock2, lock3, lock4, free"
            ))
        })
    }
}

/// One row of `legs.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct LegRow {
    /// Path of the photo relative to the dataset folder, as written (e.g. `legs/0001.png`).
    pub image: String,
    /// Encoder readings `q1` … `q4` when the photo was taken, m.
    pub q: [f64; 4],
    /// The pose set the photo belongs to.
    pub set: PoseSet,
}

const COLUMNS: [&str; 6] = ["image", "q1", "q2", "q3", "q4", "set"];

/// Reads and checks `legs.csv`: the columns, every value finite, every set known, no image
/// twice.
pub fn load(path: &Path) -> Result<Vec<LegRow>, DatasetError> {
    let text = read_text(path)?;
    parse(&text, path)
}

/// A CSV reader over `text` (a leading byte-order mark dropped, fields trimmed, `#` comments)
/// and the position of each of `names` in its header (case ignored); errors name `path` and
/// list the expected header.
pub(crate) fn reader_with_columns<'t, const N: usize>(
    text: &'t str,
    path: &Path,
    names: &[&str; N],
) -> Result<(csv::Reader<&'t [u8]>, [usize; N]), DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| invalid(format!("cannot read the header: {e}")))?
        .clone();
    let mut column = [0usize; N];
    for (slot, name) in column.iter_mut().zip(names) {
        *slot = headers
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name))
            .ok_or_else(|| {
                invalid(format!(
                    "the header has no column {name:?}; expected {}, got {}",
                    names.join(","),
                    headers.iter().collect::<Vec<_>>().join(",")
                ))
            })?;
    }
    Ok((reader, column))
}

/// [`load`] on text already read; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Vec<LegRow>, DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let (mut reader, column) = reader_with_columns(text, path, &COLUMNS)?;
    let mut rows = Vec::new();
    let mut seen = HashSet::new();
    for record in reader.records() {
        let record = record.map_err(|e| invalid(e.to_string()))?;
        let line = record.position().map(|p| p.line()).unwrap_or(0);
        let field = |i: usize| record.get(column[i]).unwrap_or("");
        let image = field(0).to_string();
        if image.is_empty() {
            return Err(invalid(format!("line {line}: empty image name")));
        }
        let mut q = [0.0; 4];
        for (j, value) in q.iter_mut().enumerate() {
            let text = field(j + 1);
            *value = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    invalid(format!(
                        "line {line} ({image}): q{} = {text:?} is not a finite number of metres",
                        j + 1
                    ))
                })?;
        }
        let set = PoseSet::parse(field(5)).ok_or_else(|| {
            invalid(format!(
                "line {line} ({image}): set {:?} is not one of lock1, lock2, lock3, lock4, free",
                field(5)
            ))
        })?;
        if !seen.insert(image.clone()) {
            return Err(invalid(format!(
                "line {line}: image {image} is listed twice; each photo needs exactly one row"
            )));
        }
        rows.push(LegRow { image, q, set });
    }
    if rows.is_empty() {
        return Err(invalid(
            "no rows: expected one row per leg photo".to_string(),
        ));
    }
    Ok(rows)
}

/// The CSV text of `rows`, with the dataset's header. Values are written with enough digits to
/// read back exactly.
pub fn to_csv(rows: &[LegRow]) -> String {
    let mut text = COLUMNS.join(",");
    text.push('\n');
    for row in rows {
        let [q1, q2, q3, q4] = row.q;
        text.push_str(&format!(
            "{},{q1:?},{q2:?},{q3:?},{q4:?},{}\n",
            row.image, row.set
        ));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(text: &str) -> Result<Vec<LegRow>, DatasetError> {
        parse(text, Path::new("data/legs.csv"))
    }

    #[test]
    fn reads_rows_and_round_trips() {
        let text = "image,q1,q2,q3,q4,set\nlegs/0001.png,-0.7,-0.8,-1.9,-2.1,lock1\nlegs/0002.png, -0.7 ,-0.85,-1.95,-2.05,FREE\n";
        let rows = parse_str(text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].set, PoseSet::Lock(0));
        assert_eq!(rows[1].set, PoseSet::Free);
        assert_eq!(parse_str(&to_csv(&rows)).unwrap(), rows);
    }

    #[test]
    fn errors_name_the_line_and_photo() {
        let cases = [
            ("image,q1,q2,q3,set\na.png,0,0,0,free\n", "no column \"q4\""),
            (
                "image,q1,q2,q3,q4,set\na.png,0,nan,0,0,free\n",
                "a.png): q2",
            ),
            ("image,q1,q2,q3,q4,set\na.png,0,0,0,0,lock5\n", "lock5"),
            (
                "image,q1,q2,q3,q4,set\na.png,0,0,0,0,free\na.png,0,0,0,0,free\n",
                "listed twice",
            ),
            ("image,q1,q2,q3,q4,set\n", "no rows"),
            ("image,q1,q2,q3,q4,set\na.png,0,0,0\n", "legs.csv"),
        ];
        for (text, expected) in cases {
            let message = parse_str(text).unwrap_err().to_string();
            assert!(
                message.contains(expected) && message.contains("legs.csv"),
                "{message:?} should mention {expected:?}"
            );
        }
    }
}
