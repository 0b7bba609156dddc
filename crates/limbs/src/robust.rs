//! Robust statistics the limb stage shares: the median and a straight line that outliers do
//! not tilt.

/// The median of `values` (the upper one of an even count); 0 for none.
pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

/// A straight line `y = a + b x`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Line {
    a: f64,
    b: f64,
}

impl Line {
    /// The line's value at `x`.
    pub(crate) fn at(&self, x: f64) -> f64 {
        self.a + self.b * x
    }
}

/// A straight line through points: Siegel's repeated-median line (for each point the median
/// of its slopes to the others, the slope the median of those, then the median intercept: up
/// to half the points may be outliers, at an end of the stretch too), then least squares on
/// the points within 3 robust σ of the line, repeated while that set changes; the median when
/// there are fewer than 4 points.
pub(crate) fn robust_line(points: &[(f64, f64)]) -> Line {
    let (mut a, mut b) = (median(points.iter().map(|p| p.1).collect()), 0.0);
    if points.len() >= 4 {
        b = median(
            points
                .iter()
                .map(|p| {
                    median(
                        points
                            .iter()
                            .filter(|q| q.0 != p.0)
                            .map(|q| (q.1 - p.1) / (q.0 - p.0))
                            .collect(),
                    )
                })
                .collect(),
        );
        a = median(points.iter().map(|p| p.1 - b * p.0).collect());
        let mut keep: Vec<bool> = Vec::new();
        for _ in 0..4 {
            let residuals: Vec<f64> = points.iter().map(|p| (p.1 - a - b * p.0).abs()).collect();
            let limit = (3.0 * 1.4826 * median(residuals.clone())).max(0.02);
            let next: Vec<bool> = residuals.iter().map(|r| *r <= limit).collect();
            let used: Vec<&(f64, f64)> = points
                .iter()
                .zip(&next)
                .filter(|(_, k)| **k)
                .map(|(p, _)| p)
                .collect();
            if next == keep || used.len() < 4 {
                break;
            }
            let n = used.len() as f64;
            let mx = used.iter().map(|p| p.0).sum::<f64>() / n;
            let my = used.iter().map(|p| p.1).sum::<f64>() / n;
            let sxx = used.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
            let sxy = used.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>();
            b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            a = my - b * mx;
            keep = next;
        }
    }
    Line { a, b }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outlier_at_the_end_does_not_tilt_the_robust_line() {
        // The sample's legs/0010.png leg 4 −1: light angles along the bar with
        // one at the clamp (1.5 rad) at its first station and one off at its last.
        let points = [
            (5.0, 1.5),
            (10.0, -0.422),
            (15.0, -0.428),
            (20.0, -0.471),
            (25.0, -0.485),
            (30.0, -0.393),
            (35.0, -0.459),
            (40.0, -0.468),
            (45.0, -0.722),
        ];
        let line = robust_line(&points);
        for x in [5.0, 25.0, 45.0] {
            assert!((line.at(x) + 0.45).abs() < 0.05, "at {x}: {}", line.at(x));
        }
    }
}
