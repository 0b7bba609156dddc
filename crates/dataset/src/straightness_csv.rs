//! `straightness.csv`: encoder readings recorded while the plate followed a straight ruler
//! (header `q1,q2,q3,q4`, metres; the paper's Table 4 check). No photos.

use std::path::Path;

use legcal_model::Joints;

use crate::legs_csv::reader_with_columns;
use crate::{read_text, DatasetError};

const COLUMNS: [&str; 4] = ["q1", "q2", "q3", "q4"];

/// Reads the file: the encoder readings of each row (m), at least 3 rows; errors name the file
/// and line.
pub fn load(path: &Path) -> Result<Vec<Joints>, DatasetError> {
    parse(&read_text(path)?, path)
}

/// [`load`] on text already read; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Vec<Joints>, DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let (mut reader, column) = reader_with_columns(text, path, &COLUMNS)?;
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| invalid(e.to_string()))?;
        let line = record.position().map(|p| p.line()).unwrap_or(0);
        let mut q = [0.0; 4];
        for (j, value) in q.iter_mut().enumerate() {
            let text = record.get(column[j]).unwrap_or("");
            *value = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    invalid(format!(
                        "line {line}: q{} = {text:?} is not a finite number of metres",
                        j + 1
                    ))
                })?;
        }
        rows.push(q);
    }
    if rows.len() < 3 {
        return Err(invalid(format!(
            "{} rows: a straightness check needs at least 3 points along the line",
            rows.len()
        )));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn reads_rows_and_names_bad_lines() {
        let good = "q1,q2,q3,q4\n-0.9,-1.1,-2.1,-2.3\n-0.8,-1.0,-2.0,-2.2\n-0.7,-0.9,-1.9,-2.1\n";
        let rows = parse(good, Path::new("s.csv")).unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[1], [-0.8, -1.0, -2.0, -2.2]);
        let bad = good.replace("-1.0,", "x,");
        let message = parse(&bad, Path::new("s.csv")).unwrap_err().to_string();
        assert!(
            message.contains("s.csv") && message.contains("line 3") && message.contains("q2"),
            "{message}"
        );
        let short = "q1,q2,q3,q4\n-0.9,-1.1,-2.1,-2.3\n";
        let message = parse(short, Path::new("s.csv")).unwrap_err().to_string();
        assert!(message.contains("at least 3"), "{message}");
    }
}
