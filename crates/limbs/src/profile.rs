//! The intensity profile across a shaded cylinder, blurred, and its fit.
//!
//! Across the silhouette, at `ξ = (x − c)/w ∈ [−1, 1]` (`c` the centre, `w` the half-width in
//! px), a Lambert cylinder's surface normal is `(ξ, √(1 − ξ²))` in (lateral, towards the
//! camera) coordinates, so its radiance is linear in `1, ξ, √(1 − ξ²)`. Outside, the
//! background is a constant on each side. The photo is that profile convolved with the PSF and
//! the pixel (a Gaussian of standard deviation `σ` stands for both), so
//!
//! ```text
//! I(x) = bL·ΦL + bR·ΦR + A·B1 + B·Bξ + C·Bs
//! ```
//!
//! with the blurred basis functions below: `ΦL, ΦR, B1, Bξ` in closed form (normal CDF and
//! density), `Bs` from a table of `T(t, s) = ∫ √(1 − ξ²) φ((t − ξ)/s)/s dξ` over `ξ ∈ [−1, 1]`.
//! The five amplitudes are linear and solved in closed form for each `(c, w, σ)` (variable
//! projection); `(c, w)` (and `σ` when asked) by Gauss–Newton. The limbs are `c ± w`: where the
//! silhouette ends, not where the gradient peaks (on a shaded bar the gradient peaks inside).

use std::sync::OnceLock;

use nalgebra::{Cholesky, SMatrix, SVector, U4};

/// The standard normal density (the tests' reference).
#[cfg(test)]
fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The normal distribution at one point: `z`, `Φ(z)` and `φ(z)`.
#[derive(Clone, Copy, Debug)]
struct Normal {
    z: f64,
    cdf: f64,
    pdf: f64,
}

impl Normal {
    /// `Φ` and `φ` from one exponential: `Φ(−|z|) = ½ erfc(|z|/√2)` by Abramowitz & Stegun
    /// 7.1.26, `e^{−x²}` times a polynomial in `1/(1 + p x)` (absolute error below 7.5e-8 in
    /// `Φ`: enough for a profile model).
    fn at(z: f64) -> Normal {
        // Beyond 6.5: Φ is 0 or 1 to 4e-11 and φ 0 to 2e-10 (a grey level's 1e-8 at the
        // amplitudes of a photo; most samples are that far from one of the limbs, 5 px at
        // 0.75 px of blur).
        if z.abs() > 6.5 {
            return Normal {
                z,
                cdf: if z < 0.0 { 0.0 } else { 1.0 },
                pdf: 0.0,
            };
        }
        let gauss = (-0.5 * z * z).exp();
        let t = 1.0 / (1.0 + 0.327_591_1 * z.abs() * std::f64::consts::FRAC_1_SQRT_2);
        let tail = 0.5
            * t
            * (0.254_829_592
                + t * (-0.284_496_736
                    + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))))
            * gauss;
        Normal {
            z,
            cdf: if z < 0.0 { tail } else { 1.0 - tail },
            pdf: gauss / (2.0 * std::f64::consts::PI).sqrt(),
        }
    }

    /// At `−z`.
    fn mirrored(&self) -> Normal {
        Normal {
            z: -self.z,
            cdf: 1.0 - self.cdf,
            pdf: self.pdf,
        }
    }
}

/// The table of `T(t, s)`: `t` from −T_MAX to T_MAX, `ln s` from ln S_MIN to ln S_MAX; each
/// column (one `s`) built the first time a profile needs it (the profiles of a photo need a
/// few of the 97; all of them took 0.65 G instructions before the first profile).
struct SqrtTable {
    columns: Vec<OnceLock<Vec<f64>>>,
}

const T_MAX: f64 = 5.0;
const T_STEPS: usize = 2000;
const S_MIN: f64 = 0.005;
const S_MAX: f64 = 2.0;
const S_STEPS: usize = 96;

fn sqrt_table() -> &'static SqrtTable {
    static TABLE: OnceLock<SqrtTable> = OnceLock::new();
    TABLE.get_or_init(|| SqrtTable {
        columns: (0..=S_STEPS).map(|_| OnceLock::new()).collect(),
    })
}

impl SqrtTable {
    /// Column `k`: `T(t, s_k)` at the `T_STEPS + 1` values of `t`.
    fn column(&self, k: usize) -> &[f64] {
        self.columns[k].get_or_init(|| {
            let s = column_s(k);
            // Each node's kernel over the values of `t` within 7.5 kernel widths of it (the
            // rest add 3e-14 in all), added node after node (each value sums its nodes in
            // their order). Along `t` the kernel is a Gaussian on an even grid: from one value
            // to the next it takes a factor that itself changes by the constant
            // `e^{−Δt²/s²}`, so two multiplications a value instead of an exponential,
            // restarted from the exponential every 64 values
            // (the products' rounding then stays below 1e-14 of the kernel's peak).
            let dt = 2.0 * T_MAX / T_STEPS as f64;
            let turn = (-(dt * dt) / (s * s)).exp();
            let mut column = vec![0.0; T_STEPS + 1];
            for (xi, w) in chebyshev_nodes(s) {
                let weight = w / (s * (2.0 * std::f64::consts::PI).sqrt());
                let nearest = ((xi + T_MAX) / dt).round().clamp(0.0, T_STEPS as f64) as i64;
                for direction in [1i64, -1] {
                    let mut i = if direction == 1 { nearest } else { nearest - 1 };
                    let (mut kernel, mut factor) = (0.0, 0.0);
                    let mut since = 0;
                    while (0..=T_STEPS as i64).contains(&i) {
                        let t = table_t(i as usize);
                        if (t - xi).abs() > 7.5 * s {
                            break;
                        }
                        if since % 64 == 0 {
                            let z = (t - xi) / s;
                            kernel = (-0.5 * z * z).exp();
                            factor = (-(2.0 * direction as f64 * dt * (t - xi) + dt * dt)
                                / (2.0 * s * s))
                                .exp();
                        }
                        column[i as usize] += weight * kernel;
                        kernel *= factor;
                        factor *= turn;
                        since += 1;
                        i += direction;
                    }
                }
            }
            column
        })
    }
}

/// The table's `i`-th value of `t`.
fn table_t(i: usize) -> f64 {
    -T_MAX + 2.0 * T_MAX * i as f64 / T_STEPS as f64
}

/// The `s` of the table's column `k` (`ln s` evenly from ln S_MIN to ln S_MAX).
fn column_s(k: usize) -> f64 {
    (S_MIN.ln() + (S_MAX.ln() - S_MIN.ln()) * k as f64 / S_STEPS as f64).exp()
}

/// Gauss–Chebyshev nodes of the second kind, which integrate `√(1 − ξ²) f(ξ)` with the weight
/// exactly, for a kernel of width `s`: 2 per kernel width in the middle, where they are
/// sparsest (`π/(n + 1)` apart), from 32 to 1300 (at the table's narrowest kernel, 0.005);
/// the table then holds `T` to 1e-12 (the test's bound; 4 per width built it at twice the
/// cost). In increasing ξ.
fn chebyshev_nodes(s: f64) -> Vec<(f64, f64)> {
    let nodes = ((2.0 * std::f64::consts::PI / s).ceil() as usize).clamp(32, 1300);
    (1..=nodes)
        .rev()
        .map(|i| {
            let angle = i as f64 * std::f64::consts::PI / (nodes as f64 + 1.0);
            (
                angle.cos(),
                std::f64::consts::PI / (nodes as f64 + 1.0) * angle.sin().powi(2),
            )
        })
        .collect()
}

/// The place of one `s` between the table's columns (one per profile and parameter point,
/// shared by its samples).
#[derive(Clone, Copy, Debug)]
struct Column {
    /// The lower column and the next, and the fraction towards the next.
    low: &'static [f64],
    high: &'static [f64],
    a: f64,
    /// `∂(column fraction)/∂s`, zero where `s` is clamped to the table.
    d_fraction: f64,
}

impl Column {
    fn at(s: f64) -> Column {
        let inside_s = (S_MIN..=S_MAX).contains(&s);
        let s = s.clamp(S_MIN, S_MAX);
        let span = S_MAX.ln() - S_MIN.ln();
        let fs = (s.ln() - S_MIN.ln()) / span * S_STEPS as f64;
        let k = (fs.floor() as usize).min(S_STEPS - 1);
        let table = sqrt_table();
        Column {
            low: table.column(k),
            high: table.column(k + 1),
            a: fs - k as f64,
            d_fraction: if inside_s {
                S_STEPS as f64 / (span * s)
            } else {
                0.0
            },
        }
    }
}

/// `T(t, s)` and its slopes `∂T/∂t`, `∂T/∂s` (those of the bilinear interpolant), `s` given
/// by its column.
fn table_value(t: f64, column: &Column) -> [f64; 3] {
    if t.abs() >= T_MAX {
        return [0.0; 3];
    }
    let ft = (t + T_MAX) / (2.0 * T_MAX) * T_STEPS as f64;
    let kt = (ft as usize).min(T_STEPS - 1);
    let (a, b) = (column.a, ft - kt as f64);
    let (v00, v01, v10, v11) = (
        column.low[kt],
        column.low[kt + 1],
        column.high[kt],
        column.high[kt + 1],
    );
    let (low, high) = ((1.0 - b) * v00 + b * v01, (1.0 - b) * v10 + b * v11);
    let value = (1.0 - a) * low + a * high;
    let d_t = ((1.0 - a) * (v01 - v00) + a * (v11 - v10)) * T_STEPS as f64 / (2.0 * T_MAX);
    [value, d_t, (high - low) * column.d_fraction]
}

/// 12-point Gauss–Legendre nodes and weights on [−1, 1].
const GL12: [(f64, f64); 6] = [
    (0.125_233_408_511_469, 0.249_147_045_813_403),
    (0.367_831_498_998_180, 0.233_492_536_538_355),
    (0.587_317_954_286_617, 0.203_167_426_723_066),
    (0.769_902_674_194_305, 0.160_078_328_543_346),
    (0.904_117_256_370_475, 0.106_939_325_995_318),
    (0.981_560_634_246_719, 0.047_175_336_386_512),
];

/// 6-point Gauss–Legendre nodes and weights on [−1, 1].
const GL6: [(f64, f64); 3] = [
    (0.238_619_186_083_197, 0.467_913_934_572_691),
    (0.661_209_386_466_265, 0.360_761_573_048_139),
    (0.932_469_514_203_152, 0.171_324_492_379_170),
];

/// 4-point Gauss–Legendre nodes and weights on [−1, 1].
const GL4: [(f64, f64); 2] = [
    (0.339_981_043_584_856, 0.652_145_154_862_546),
    (0.861_136_311_594_053, 0.347_854_845_137_454),
];

/// The Gauss–Legendre rule (positive halves) for the sliver `[−1, ξa]` under a kernel of
/// width `s`: 4 points while the sliver is narrower than half a kernel width, 6 while it is
/// narrower than 1.5, else 12 (each the 12-point rule's result to 1e-6 where it is used,
/// over θ 0.1–1.5 and s 0.05–1).
fn sliver_rule(xi_a: f64, s: f64) -> &'static [(f64, f64)] {
    if 1.0 + xi_a < 0.5 * s {
        &GL4
    } else if 1.0 + xi_a < 1.5 * s {
        &GL6
    } else {
        &GL12
    }
}

/// The quadrature of the sliver `[−1, ξa]` under a kernel of width `s`, for every sample of a
/// parameter point: with `ξ = −1 + v²` (smooth in `v`), the Gauss–Legendre `rule` in `v`; its
/// nodes `ξ_j` and weights, the integrand's `√(1 − ξ²)`, the change of variable and the
/// normal density's `1/(s√2π)` folded in.
#[derive(Clone, Copy, Debug)]
struct Sliver {
    xi_a: f64,
    s: f64,
    inv_s: f64,
    len: usize,
    xi: [f64; 24],
    weight: [f64; 24],
}

impl Sliver {
    fn new(s: f64, xi_a: f64) -> Sliver {
        let rule = sliver_rule(xi_a, s);
        let top = (1.0 + xi_a).max(0.0).sqrt();
        let half = top / 2.0;
        let mut sliver = Sliver {
            xi_a,
            s,
            inv_s: 1.0 / s,
            len: 0,
            xi: [0.0; 24],
            weight: [0.0; 24],
        };
        if top <= 0.0 {
            return sliver;
        }
        for &(node, weight) in rule {
            for v in [half * (1.0 - node), half * (1.0 + node)] {
                sliver.xi[sliver.len] = -1.0 + v * v;
                sliver.weight[sliver.len] =
                    half * weight * 2.0 * v * v * (2.0 - v * v).max(0.0).sqrt()
                        / (s * (2.0 * std::f64::consts::PI).sqrt());
                sliver.len += 1;
            }
        }
        sliver
    }

    /// `∫_{−1}^{ξa} √(1 − ξ²) φ((t − ξ)/s)/s dξ` and its slopes in `t` and `s` (the kernel's:
    /// `∂K/∂t = −z K / s`, `∂K/∂s = (z² − 1) K / s` with `z = (t − ξ)/s`).
    fn at(&self, t: f64) -> [f64; 3] {
        // Nothing to integrate, or the kernel is more than 6.5 widths from the sliver.
        if self.len == 0 || t > self.xi_a + 6.5 * self.s || t < -1.0 - 6.5 * self.s {
            return [0.0; 3];
        }
        let mut sum = [0.0; 3];
        for j in 0..self.len {
            let z = (t - self.xi[j]) * self.inv_s;
            // A node more than 6.5 kernel widths away adds its weight's 7e-10 or less.
            if z.abs() > 6.5 {
                continue;
            }
            let kernel = self.weight[j] * (-0.5 * z * z).exp();
            sum[0] += kernel;
            sum[1] -= kernel * z;
            sum[2] += kernel * (z * z - 1.0);
        }
        [sum[0], sum[1] * self.inv_s, sum[2] * self.inv_s]
    }
}

/// `∫_{a}^{b} ξ φ((t − ξ)/s)/s dξ` and its slopes in `t` and `s`, given the normal at
/// `(a − t)/s` and `(b − t)/s` (and `1/s`).
fn blurred_linear(t: f64, s: f64, inv_s: f64, [a, b]: [f64; 2], [na, nb]: [Normal; 2]) -> [f64; 3] {
    let (za, zb) = (na.z, nb.z);
    let (pa, pb) = (na.pdf, nb.pdf);
    let mass = nb.cdf - na.cdf;
    [
        t * mass + s * (pa - pb),
        mass + (a * pa - b * pb) * inv_s,
        pa * (1.0 + za * a * inv_s) - pb * (1.0 + zb * b * inv_s),
    ]
}

/// Most panels of [`Hidden`]'s rule (a kernel of width 0.005, the table's narrowest, over the
/// whole half of the disc).
const HIDDEN_PANELS: usize = 400;

/// `S(y) = ∫_{−1}^{y} √(1 − ξ²) φ((t − ξ)/s)/s dξ` at one `(s, y)` for every sample: the
/// part of a half-disc up to a cut anywhere across it (where a bar in front hides the rest).
/// For `y ≤ 0`, a composite 6-point Gauss–Legendre rule in `v` (`ξ = −1 + v²`, smooth in `v`)
/// on panels at most a kernel width wide in `ξ` (the sliver's single rule is meant for the
/// thin slivers a light angle cuts); for `y > 0`, `T(t, s)` less the mirror image, `S(−y)` at
/// `−t`.
struct Hidden {
    mirrored: bool,
    inv_s: f64,
    /// The nodes' highest `ξ` (the cut, or its mirror image), for samples the kernel does not
    /// reach.
    reach: f64,
    s: f64,
    xi: Vec<f64>,
    weight: Vec<f64>,
}

impl Hidden {
    fn new(s: f64, y: f64) -> Hidden {
        let mirrored = y > 0.0;
        let y = if mirrored { -y } else { y }.max(-1.0);
        let top = (1.0 + y).sqrt();
        let panels = ((2.0 * top * top / s).ceil() as usize).clamp(2, HIDDEN_PANELS);
        let h = top / panels as f64;
        let scale = 1.0 / (s * (2.0 * std::f64::consts::PI).sqrt());
        let mut hidden = Hidden {
            mirrored,
            inv_s: 1.0 / s,
            reach: y,
            s,
            xi: Vec::with_capacity(6 * panels),
            weight: Vec::with_capacity(6 * panels),
        };
        if top <= 0.0 {
            return hidden;
        }
        for panel in 0..panels {
            let middle = (panel as f64 + 0.5) * h;
            for &(node, weight) in &GL6 {
                for v in [middle - 0.5 * h * node, middle + 0.5 * h * node] {
                    // dξ = 2v dv and √(1 − ξ²) = v √(2 − v²).
                    hidden.xi.push(-1.0 + v * v);
                    hidden.weight.push(
                        0.5 * h * weight * 2.0 * v * v * (2.0 - v * v).max(0.0).sqrt() * scale,
                    );
                }
            }
        }
        hidden
    }

    /// The integral over the nodes at `t` and its slopes in `t` and `s` (as the sliver's).
    fn nodes_at(&self, t: f64) -> [f64; 3] {
        if self.xi.is_empty() || t > self.reach + 6.5 * self.s || t < -1.0 - 6.5 * self.s {
            return [0.0; 3];
        }
        let mut sum = [0.0; 3];
        for (xi, weight) in self.xi.iter().zip(&self.weight) {
            let z = (t - xi) * self.inv_s;
            if z.abs() > 6.5 {
                continue;
            }
            let kernel = weight * (-0.5 * z * z).exp();
            sum[0] += kernel;
            sum[1] -= kernel * z;
            sum[2] += kernel * (z * z - 1.0);
        }
        [sum[0], sum[1] * self.inv_s, sum[2] * self.inv_s]
    }

    /// `S(y)` at `t` and its slopes in `t` and `s`; `column` is the table's at `s`.
    fn at(&self, t: f64, column: &Column) -> [f64; 3] {
        if !self.mirrored {
            return self.nodes_at(t);
        }
        let (table, beyond) = (table_value(t, column), self.nodes_at(-t));
        [
            table[0] - beyond[0],
            table[1] + beyond[1],
            table[2] - beyond[2],
        ]
    }
}

/// What the basis functions of one parameter point `p = (c, w, σ, θ)` share across the
/// samples: `s = σ/w`, the reciprocals of `w`, `σ` and `s` (a division in the samples' loop
/// costs as much as a dozen multiplications), the light's sine and cosine, the table column and
/// the sliver's quadrature.
struct Shape {
    c: f64,
    s: f64,
    inv_w: f64,
    inv_sigma: f64,
    inv_s: f64,
    sin: f64,
    cos: f64,
    theta: f64,
    column: Column,
    sliver: Sliver,
}

impl Shape {
    fn new(p: &SVector<f64, 4>) -> Shape {
        let (c, w, sigma, theta) = (p[0], p[1], p[2], p[3]);
        let s = sigma / w;
        let (sin, cos) = theta.sin_cos();
        Shape {
            c,
            s,
            inv_w: 1.0 / w,
            inv_sigma: 1.0 / sigma,
            inv_s: 1.0 / s,
            sin,
            cos,
            theta,
            column: Column::at(s),
            sliver: Sliver::new(s, -cos),
        }
    }

    /// The four blurred basis functions at `x`: background left, background right, a uniform
    /// (ambient) silhouette, and the Lambert term `max(0, sin θ·ξ + cos θ·√(1 − ξ²))` of a
    /// light at angle `θ` from the viewing direction in the bar's cross-section (clamped
    /// where the surface turns away from the light); and their derivatives,
    /// `d[k][j] = ∂ basis_j / ∂ p_k` for `p = (c, w, σ, θ)`.
    fn basis(&self, x: f64) -> ([f64; 4], [[f64; 4]; 4]) {
        let Shape {
            s,
            inv_w,
            inv_sigma,
            inv_s,
            sin,
            cos,
            ..
        } = *self;
        let t = (x - self.c) * inv_w;
        // The limbs at ξ = ∓1: z = (−1 − t)/s = (c − w − x)/σ on the left, (t − 1)/s on the
        // right.
        let (n_left, n_right) = (
            Normal::at((-1.0 - t) * inv_s),
            Normal::at((t - 1.0) * inv_s),
        );
        let (left, right) = (n_left.cdf, n_right.cdf);
        let inside = 1.0 - left - right;
        let (p_left, p_right) = (n_left.pdf * inv_sigma, n_right.pdf * inv_sigma);
        let d_left = [p_left, -p_left, -p_left * n_left.z, 0.0];
        let d_right = [-p_right, -p_right, -p_right * n_right.z, 0.0];
        let table = table_value(t, &self.column);
        // The lit part of the half-disc: `linear` is ∫ ξ K, `root` ∫ √(1 − ξ²) K over it, each
        // with its slopes in (t, s).
        let (linear, root) = if self.theta >= 0.0 {
            // Lit over [−cos θ, 1].
            let cut = self.sliver.at(t);
            let ends = [Normal::at((-cos - t) * inv_s), n_right.mirrored()];
            (
                blurred_linear(t, s, inv_s, [-cos, 1.0], ends),
                [0, 1, 2].map(|k| table[k] - cut[k]),
            )
        } else {
            // Lit over [−1, cos θ]: the mirror image.
            let cut = self.sliver.at(-t);
            let ends = [n_left, Normal::at((cos - t) * inv_s)];
            (
                blurred_linear(t, s, inv_s, [-1.0, cos], ends),
                [table[0] - cut[0], table[1] + cut[1], table[2] - cut[2]],
            )
        };
        let lambert = sin * linear[0] + cos * root[0];
        let (l_t, l_s) = (
            sin * linear[1] + cos * root[1],
            sin * linear[2] + cos * root[2],
        );
        // The lit limit moves with θ where the integrand is zero: only the integrand's
        // derivative.
        let l_theta = cos * linear[0] - sin * root[0];
        let d_lambert = [
            -l_t * inv_w,
            -(t * l_t + s * l_s) * inv_w,
            l_s * inv_w,
            l_theta,
        ];
        let d =
            std::array::from_fn(|k| [d_left[k], d_right[k], -d_left[k] - d_right[k], d_lambert[k]]);
        ([left, right, inside, lambert], d)
    }
}

/// The basis at `x` with the other bar of the parallelogram, where it lies within the
/// samples, added: its inside and Lambert terms to the bar's (the same surface under the same
/// light), and its silhouette taken out of the background on its side (which is then the floor
/// between the two). Its place and width are held: it moves with none of `(c, w)`, and its
/// terms with `(σ, θ)` as the bar's do.
fn basis_beside(bar: &Shape, other: Option<&Shape>, x: f64) -> ([f64; 4], [[f64; 4]; 4]) {
    let (mut row, mut d) = bar.basis(x);
    if let Some(other) = other {
        let (o, od) = other.basis(x);
        // The background on the other's side ends where the other's silhouette begins: beyond
        // it, the other's own background on the far side has no pixels.
        let (side, beyond) = if other.c > bar.c { (1, 0) } else { (0, 1) };
        row[side] += o[beyond] - 1.0;
        row[2] += o[2];
        row[3] += o[3];
        for k in 2..4 {
            d[k][side] += od[k][beyond];
            d[k][2] += od[k][2];
            d[k][3] += od[k][3];
        }
    }
    (row, d)
}

/// What of a bar behind the fitted one shows beside it, where the fitted bar hides the rest
/// (the two overlap in the photo, the leg seen nearly edge-on): in a frame where the bar
/// behind lies to the right of the fitted one (the left case is mirrored). It shows from
/// `g`, the fitted bar's right limb `e = c + w` (or its own left limb, where a sliver of floor
/// shows between the two), to its far limb `f`; `lit` is the part of its lit half-disc that
/// shows (`[a, b]` in its `ξ`), if any; `cut` is `S(a)` where `a` is the cut, with the
/// bar's Lambert integrand there (zero where the cut does not move with `e`), else `a` is the
/// lit limit and `S(a)` the bar's sliver.
struct Hiding {
    back: Shape,
    g: f64,
    f: f64,
    /// `g` is the fitted bar's limb `e`: it moves with `c` and `w`.
    g_moves: bool,
    lit: Option<[f64; 2]>,
    cut: Option<(Hidden, f64)>,
}

impl Hiding {
    /// The bar `back` behind `front` (both in the frame where `back` lies to the right).
    fn new(front: &Shape, back: Shape) -> Hiding {
        let w_back = 1.0 / back.inv_w;
        let e = front.c + 1.0 / front.inv_w;
        let f = back.c + w_back;
        if e >= f {
            // Hidden whole.
            return Hiding {
                back,
                g: f,
                f,
                g_moves: false,
                lit: None,
                cut: None,
            };
        }
        let g_moves = e >= back.c - w_back;
        let g = if g_moves { e } else { back.c - w_back };
        let xi_g = ((g - back.c) * back.inv_w).clamp(-1.0, 1.0);
        // Lit over [−cos θ, 1] for θ ≥ 0, [−1, cos θ] below; of that, what lies beyond the cut.
        let (lit, cut_bounds) = if back.theta >= 0.0 {
            (Some([xi_g.max(-back.cos), 1.0]), xi_g > -back.cos)
        } else {
            ((xi_g < back.cos).then_some([xi_g, back.cos]), true)
        };
        let cut = (cut_bounds && lit.is_some()).then(|| {
            let integrand = back.sin * xi_g + back.cos * (1.0 - xi_g * xi_g).max(0.0).sqrt();
            (
                Hidden::new(back.s, xi_g),
                if g_moves { integrand.max(0.0) } else { 0.0 },
            )
        });
        Hiding {
            back,
            g,
            f,
            g_moves,
            lit,
            cut,
        }
    }
}

/// The basis at `x` of the fitted bar in front of the bar `hiding` describes (to its right):
/// the fitted bar's own, with the bar behind's ambient and Lambert terms over the part of it
/// that shows added to the bar's (the same surface under the same light), and the floor on
/// that side only where no part of it shows. The bar behind is held; the part that shows
/// moves with the fitted limb `e = c + w` (the cut's slope: the integrand at the cut).
fn basis_hiding(front: &Shape, hiding: &Hiding, x: f64) -> ([f64; 4], [[f64; 4]; 4]) {
    let (mut row, mut d) = front.basis(x);
    let back = &hiding.back;
    let inv_sigma = front.inv_sigma;
    let (ng, nf) = (
        Normal::at((x - hiding.g) * inv_sigma),
        Normal::at((x - hiding.f) * inv_sigma),
    );
    let (pg, pf) = (ng.pdf * inv_sigma, nf.pdf * inv_sigma);
    let shows = ng.cdf - nf.cdf;
    row[1] -= shows;
    row[2] += shows;
    // ∂Φ((x − a)/σ)/∂σ = −φ((x − a)/σ)·z/σ; ∂Φ((x − e)/σ)/∂e = −φ/σ.
    let shows_sigma = -pg * ng.z + pf * nf.z;
    d[2][1] -= shows_sigma;
    d[2][2] += shows_sigma;
    if hiding.g_moves {
        for slope in &mut d[..2] {
            slope[1] += pg;
            slope[2] -= pg;
        }
    }
    if let Some([a, b]) = hiding.lit {
        let t = (x - back.c) * back.inv_w;
        let (s, inv_s) = (back.s, back.inv_s);
        let linear = blurred_linear(
            t,
            s,
            inv_s,
            [a, b],
            [Normal::at((a - t) * inv_s), Normal::at((b - t) * inv_s)],
        );
        // `S(b) − S(a)`: the half-disc up to its lit limit (or whole), less that up to `a`.
        let table = table_value(t, &back.column);
        let upper = if back.theta >= 0.0 {
            table
        } else {
            let beyond = back.sliver.at(-t);
            [
                table[0] - beyond[0],
                table[1] + beyond[1],
                table[2] - beyond[2],
            ]
        };
        let lower = match &hiding.cut {
            Some((hidden, _)) => hidden.at(t, &back.column),
            None => back.sliver.at(t),
        };
        let root = [0, 1, 2].map(|k| upper[k] - lower[k]);
        let (sin, cos) = (back.sin, back.cos);
        row[3] += sin * linear[0] + cos * root[0];
        d[2][3] += (sin * linear[2] + cos * root[2]) * back.inv_w;
        d[3][3] += cos * linear[0] - sin * root[0];
        if let Some((_, integrand)) = hiding.cut {
            for slope in &mut d[..2] {
                slope[3] -= integrand * pg;
            }
        }
    }
    (row, d)
}

/// The other bar of a profile, shaped at one parameter point: beside the fitted bar, or
/// behind it and partly hidden by it (then in the frame where it lies to the right: mirrored
/// where it lies to the left, the fitted bar with it).
enum Neighbour {
    Beside(Shape),
    Behind {
        mirrored: bool,
        front: Shape,
        hiding: Box<Hiding>,
    },
}

impl Neighbour {
    fn new(other: &OtherBar, p: &SVector<f64, 4>) -> Neighbour {
        let shape =
            |c: f64, w: f64, theta: f64| Shape::new(&SVector::<f64, 4>::new(c, w, p[2], theta));
        let theta = p[3] + other.ray_turn;
        if !other.behind {
            return Neighbour::Beside(shape(other.centre, other.half_width, theta));
        }
        let mirrored = other.centre < p[0];
        let sign = if mirrored { -1.0 } else { 1.0 };
        let front = shape(sign * p[0], p[1], sign * p[3]);
        let hiding = Box::new(Hiding::new(
            &front,
            shape(sign * other.centre, other.half_width, sign * theta),
        ));
        Neighbour::Behind {
            mirrored,
            front,
            hiding,
        }
    }
}

/// The basis at `x` of the bar `bar`, with the other bar where there is one.
fn basis_with(bar: &Shape, neighbour: Option<&Neighbour>, x: f64) -> ([f64; 4], [[f64; 4]; 4]) {
    match neighbour {
        None => bar.basis(x),
        Some(Neighbour::Beside(other)) => basis_beside(bar, Some(other), x),
        Some(Neighbour::Behind {
            mirrored: false,
            front,
            hiding,
        }) => basis_hiding(front, hiding, x),
        Some(Neighbour::Behind {
            mirrored: true,
            front,
            hiding,
        }) => {
            // Mirrored: the backgrounds trade sides, and `c` and `θ` change sign.
            let (mut row, mut d) = basis_hiding(front, hiding, -x);
            row.swap(0, 1);
            for (k, slope) in d.iter_mut().enumerate() {
                slope.swap(0, 1);
                if k == 0 || k == 3 {
                    *slope = slope.map(|v| -v);
                }
            }
            (row, d)
        }
    }
}

/// The basis at `x` for `p = (c, w, σ, θ)` with `other` behind or beside (the tests' entry).
#[cfg(test)]
fn basis_behind(x: f64, p: [f64; 4], other: &OtherBar) -> ([f64; 4], [[f64; 4]; 4]) {
    let p = SVector::<f64, 4>::from(p);
    basis_with(&Shape::new(&p), Some(&Neighbour::new(other, &p)), x)
}

/// The basis at `x` for `(c, w, σ, θ)` (the tests' entry).
#[cfg(test)]
fn basis(x: f64, c: f64, w: f64, sigma: f64, theta: f64) -> ([f64; 4], [[f64; 4]; 4]) {
    Shape::new(&SVector::<f64, 4>::new(c, w, sigma, theta)).basis(x)
}

/// One profile's samples: the pixels' signed positions across the bar (px) and grey levels,
/// gathered in bins (see [`Samples::binned`]); and the other bar of the parallelogram where
/// it lies within them.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    /// Per bin: the mean position and grey level of its pixels, the square root of their
    /// count (the bin's weight in the least squares) and the variance of their positions.
    /// (The grey levels' scatter within a bin is left out: most of it is the profile's own
    /// slope across the bin. The fit's noise level is the bins' weighted residuals over
    /// their degrees of freedom.)
    x: Vec<f64>,
    value: Vec<f64>,
    root_count: Vec<f64>,
    spread: Vec<f64>,
    /// The other bar beside the fitted one, held, where it lies within the samples.
    pub other: Option<OtherBar>,
}

impl Samples {
    /// The pixels `(position across the bar, grey level)` in bins `bin_px` wide across the
    /// bar (each pixel its own sample for `bin_px ≤ 0`).
    ///
    /// A station's pixels lie a few px along the bar at many positions across it, so that
    /// 0.25-px bins hold 30 % fewer samples than pixels. The mean of a blurred profile `f`
    /// over a bin is `f(x̄) + ½ v f''(x̄)` to second order (`v` the variance of the
    /// positions in it), and for a Gaussian blur `½ f'' = ∂f/∂(σ²)`: the bin sees the profile
    /// blurred by `σ² + v`, and its basis row is corrected by `(v / 2σ) ∂/∂σ` (without it a
    /// bin's extra blur goes into the fitted σ, unevenly over the bins).
    pub fn binned(pixels: &[(f64, f64)], bin_px: f64) -> Samples {
        let mut samples = Samples::default();
        if bin_px <= 0.0 {
            for &(x, value) in pixels {
                samples.push(x, value, 1.0, 0.0);
            }
            return samples;
        }
        let low = pixels.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let high = pixels.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        if !(high >= low) {
            return samples; // no pixels, or a position not a number
        }
        let bins = ((high - low) / bin_px) as usize + 1;
        // Count, Σx, Σx², Σy per bin.
        let mut sums = vec![[0.0; 4]; bins];
        for &(x, y) in pixels {
            let sum = &mut sums[(((x - low) / bin_px) as usize).min(bins - 1)];
            for (total, term) in sum.iter_mut().zip([1.0, x, x * x, y]) {
                *total += term;
            }
        }
        for [n, sx, sxx, sy] in sums {
            if n > 0.0 {
                let x = sx / n;
                samples.push(x, sy / n, n.sqrt(), (sxx / n - x * x).max(0.0));
            }
        }
        samples
    }

    fn push(&mut self, x: f64, value: f64, root_count: f64, spread: f64) {
        self.x.push(x);
        self.value.push(value);
        self.root_count.push(root_count);
        self.spread.push(spread);
    }

    /// With the other bar beside it.
    pub fn beside(self, other: Option<OtherBar>) -> Samples {
        Samples { other, ..self }
    }
}

/// Another bar beside the fitted one, held: its centre (signed, px, on the samples' axis),
/// half-width, and the angle its viewing ray turns from the bar's towards it (rad): the light
/// meets it at `θ` plus that angle (at 13 px and f = 780 px, 0.017 rad: two grey levels at
/// its limb); and whether it lies behind the fitted bar, which hides the part of it the two
/// share in the photo (else the two are apart, the floor between them).
#[derive(Clone, Copy, Debug)]
pub struct OtherBar {
    /// Its centre on the samples' axis (signed), px.
    pub centre: f64,
    /// Its half-width, px.
    pub half_width: f64,
    /// The angle its viewing ray turns from the bar's towards it, rad.
    pub ray_turn: f64,
    /// It lies behind the fitted bar.
    pub behind: bool,
}

/// A fitted profile.
#[derive(Clone, Copy, Debug)]
pub struct ProfileFit {
    /// The bar's centre on the samples' axis (signed, from the station's centre), px.
    pub centre: f64,
    /// The bar's half-width: its limbs at `centre ∓ half_width`, px.
    pub half_width: f64,
    /// The blur (Gaussian σ of the PSF and pixel), px.
    pub sigma: f64,
    /// Light angle in the bar's cross-section, rad.
    pub theta: f64,
    /// Standard deviations of the two limbs `c − w`, `c + w` (px), from the fit's covariance.
    pub limb_std: [f64; 2],
    /// RMS of the residuals, grey levels.
    pub rms: f64,
    /// Contrast between the bar's inside and the backgrounds (grey levels), for rejecting
    /// fits that found no bar.
    pub contrast: f64,
    /// Contrast of each limb: the bar's level just inside it against the background beside
    /// it (grey levels). A limb with none is not seen, whatever the fit says.
    pub limb_contrast: [f64; 2],
}

/// The variable-projection problem at one point `(c, w, σ, θ)`: residuals and the linear
/// amplitudes, and what the residuals' Jacobian is formed from (the basis rows, their slopes
/// and the factor of `N = AᵀA`); the Jacobian itself only for a point the descent keeps.
struct Projection {
    /// Per bin, weighted by the root of its count.
    residual: Vec<f64>,
    amplitudes: SVector<f64, 4>,
    rows: Vec<SVector<f64, 4>>,
    slopes: Vec<[[f64; 4]; 4]>,
    solver: Cholesky<f64, U4>,
}

impl Projection {
    fn cost(&self) -> f64 {
        self.residual.iter().map(|r| r * r).sum()
    }

    /// The residuals' exact Jacobian in the first `free` of `(c, w, σ, θ)` (`[i][k] =
    /// ∂r_i/∂p_k`, the held columns zero), Golub–Pereyra: `∂r/∂p_k = −A_k a − A N⁻¹ (A_kᵀ r −
    /// Aᵀ A_k a)` with `A_k = ∂A/∂p_k`.
    fn jacobian(&self, free: usize) -> Vec<[f64; 4]> {
        // d_k = A_k a per sample; g_k = N⁻¹ (A_kᵀ r − Aᵀ d_k).
        let mut g = [SVector::<f64, 4>::zeros(); 4];
        let moved: Vec<[f64; 4]> = self
            .slopes
            .iter()
            .zip(&self.rows)
            .zip(&self.residual)
            .map(|((slopes, row), r)| {
                std::array::from_fn(|k| {
                    if k >= free {
                        return 0.0;
                    }
                    let slope = SVector::<f64, 4>::from(slopes[k]);
                    let d = slope.dot(&self.amplitudes);
                    g[k] += slope * *r - row * d;
                    d
                })
            })
            .collect();
        let g = g.map(|v| self.solver.solve(&v));
        moved
            .iter()
            .zip(&self.rows)
            .map(|(d, row)| {
                std::array::from_fn(|k| {
                    if k < free {
                        -d[k] - row.dot(&g[k])
                    } else {
                        0.0
                    }
                })
            })
            .collect()
    }
}

fn project(samples: &Samples, p: &SVector<f64, 4>) -> Option<Projection> {
    let n = samples.x.len();
    let mut rows = Vec::with_capacity(n);
    let mut slopes = Vec::with_capacity(n);
    let mut normal = SMatrix::<f64, 4, 4>::zeros();
    let mut rhs = SVector::<f64, 4>::zeros();
    let shape = Shape::new(p);
    let neighbour = samples.other.as_ref().map(|o| Neighbour::new(o, p));
    // Each bin's row weighted by the root of its count, its extra blur (its positions'
    // spread) added to first order; the slopes of that small term (second derivatives of the
    // basis) left out of the Jacobian.
    for i in 0..n {
        let (mut row, d) = basis_with(&shape, neighbour.as_ref(), samples.x[i]);
        let extra = 0.5 * samples.spread[i] * shape.inv_sigma;
        let weight = samples.root_count[i];
        for (value, slope) in row.iter_mut().zip(d[2]) {
            *value = (*value + extra * slope) * weight;
        }
        let v = SVector::<f64, 4>::from(row);
        normal += v * v.transpose();
        rhs += v * (samples.value[i] * weight);
        rows.push(v);
        slopes.push(d.map(|slope| slope.map(|e| e * weight)));
    }
    // Small ridge: keeps the amplitudes defined when a basis function is nearly absent.
    for k in 0..4 {
        normal[(k, k)] += 1e-9 * (1.0 + normal[(k, k)]);
    }
    let solver = normal.cholesky()?;
    let amplitudes = solver.solve(&rhs);
    let residual: Vec<f64> = rows
        .iter()
        .zip(samples.value.iter().zip(&samples.root_count))
        .map(|(v, (y, weight))| y * weight - v.dot(&amplitudes))
        .collect();
    Some(Projection {
        residual,
        amplitudes,
        rows,
        slopes,
        solver,
    })
}

/// Lower and upper bounds of `(c, w, σ, θ)` in the fit: a bar at least 1.2 px wide, a blur
/// between 0.2 and 5 px, a light short of grazing.
const LOWER: [f64; 4] = [f64::NEG_INFINITY, 0.6, 0.2, -1.5];
const UPPER: [f64; 4] = [f64::INFINITY, f64::INFINITY, 5.0, 1.5];

/// The length of a step in `(c, w, σ, θ)` (px and rad) below which the descent has converged:
/// the limbs then move by a tenth of their noise at a station (~0.01 px) or less.
const FINISHED_STEP: f64 = 1e-3;

/// Levenberg–Marquardt over the first `free` of `(c, w, σ, θ)` from `p`, within the bounds,
/// at most 20 steps; the point reached and its projection (each accepted trial's, kept with
/// its Jacobian, not recomputed). A parameter at a bound that the descent pushes outwards is
/// held for that step (else the clamped steps crawl along the bound for all 20 steps: a
/// quarter of the free fits did, at θ = ±1.5).
fn descend(
    samples: &Samples,
    mut p: SVector<f64, 4>,
    free: usize,
) -> Option<(SVector<f64, 4>, Projection, Vec<[f64; 4]>)> {
    let clamp = |q: &mut SVector<f64, 4>| {
        for k in 0..4 {
            q[k] = q[k].clamp(LOWER[k], UPPER[k]);
        }
    };
    let mut at_p = project(samples, &p)?;
    let mut jacobian = at_p.jacobian(free);
    let mut current = at_p.cost();
    let mut lambda = 1e-3;
    for _ in 0..20 {
        // Normal equations of the free parameters; the held ones get a unit diagonal and no
        // gradient, so their step is zero.
        let mut jtr = SVector::<f64, 4>::zeros();
        for k in 0..free {
            jtr[k] = jacobian
                .iter()
                .zip(&at_p.residual)
                .map(|(j, r)| j[k] * r)
                .sum();
        }
        // The descent direction is −jtr.
        let moving: Vec<usize> = (0..free)
            .filter(|&k| !(p[k] <= LOWER[k] && jtr[k] > 0.0 || p[k] >= UPPER[k] && jtr[k] < 0.0))
            .collect();
        let mut jtj = SMatrix::<f64, 4, 4>::identity();
        for &k in &moving {
            for &l in &moving {
                jtj[(k, l)] = jacobian.iter().map(|j| j[k] * j[l]).sum();
            }
        }
        for k in 0..4 {
            if !moving.contains(&k) {
                jtr[k] = 0.0;
            }
        }
        let mut improved = false;
        let mut small = false;
        for _ in 0..8 {
            let mut damped = jtj;
            for &k in &moving {
                damped[(k, k)] *= 1.0 + lambda;
                damped[(k, k)] += 1e-12;
            }
            let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let mut q = p + step;
            clamp(&mut q);
            // A Gauss–Newton step this short ends the descent where it lands, without a
            // projection there (projections are the descent's cost); the projection kept is
            // the one it started from, within `FINISHED_STEP` of it. Not beside a partner:
            // there the floor between the two and its grey level trade against each other,
            // the valley is flat, and a short step is not yet the end.
            if samples.other.is_none() && lambda <= 1e-2 && step.norm() < FINISHED_STEP {
                return Some((q, at_p, jacobian));
            }
            if let Some(trial) = project(samples, &q) {
                let c = trial.cost();
                if c < current {
                    small = step.norm() < FINISHED_STEP || (current - c) < 1e-7 * current;
                    p = q;
                    current = c;
                    jacobian = trial.jacobian(free);
                    at_p = trial;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved || small || lambda > 1e8 {
            break;
        }
    }
    Some((p, at_p, jacobian))
}

/// Fits the profile from a start `(c, w)`; the blur `sigma` and light angle `theta` are fitted
/// too when `fit_shape` is true, else held.
pub fn fit(
    samples: &Samples,
    c0: f64,
    w0: f64,
    sigma0: f64,
    theta0: f64,
    fit_shape: bool,
) -> Option<ProfileFit> {
    let n = samples.x.len();
    if n < 12 || w0 <= 0.5 {
        return None;
    }
    let start = SVector::<f64, 4>::new(c0, w0, sigma0, theta0);
    let free = if fit_shape { 4 } else { 2 };
    let (p, at_p, jacobian) = descend(samples, start, free)?;
    let current = at_p.cost();
    let amplitudes: [f64; 4] = at_p.amplitudes.into();
    let dof = (n as f64 - (4 + free) as f64).max(1.0);
    let variance = current / dof;
    // Covariance of (c, w) from the Gauss–Newton Hessian of the projected problem.
    let mut info = SMatrix::<f64, 2, 2>::zeros();
    for j in &jacobian {
        for k in 0..2 {
            for l in 0..2 {
                info[(k, l)] += j[k] * j[l];
            }
        }
    }
    let cov = info.try_inverse()? * variance;
    // Var(c ∓ w) = Var c + Var w ∓ 2 Cov(c, w).
    let limb_std = [
        (cov[(0, 0)] + cov[(1, 1)] - 2.0 * cov[(0, 1)])
            .max(0.0)
            .sqrt(),
        (cov[(0, 0)] + cov[(1, 1)] + 2.0 * cov[(0, 1)])
            .max(0.0)
            .sqrt(),
    ];
    let [left, right, inside, lambert] = amplitudes;
    // The bar's level at its middle against the backgrounds.
    let bar_level = inside + lambert * p[3].cos();
    let contrast = (bar_level - (left + right) / 2.0).abs();
    let sin = p[3].sin();
    // At ξ = ∓1 the Lambert term is max(0, ∓sin θ) (the √ term vanishes).
    let mut limb_contrast = [
        (inside + lambert * (-sin).max(0.0) - left).abs(),
        (inside + lambert * sin.max(0.0) - right).abs(),
    ];
    // Beside a bar behind, where that bar shows beyond the limb: its level there, not the
    // floor's.
    if let Some(o) = samples.other.filter(|o| o.behind) {
        let (k, sign) = if o.centre > p[0] { (1, 1.0) } else { (0, -1.0) };
        let limb = p[0] + sign * p[1];
        let xi = (limb - o.centre) / o.half_width;
        if xi.abs() < 1.0 {
            let (sin_b, cos_b) = (p[3] + o.ray_turn).sin_cos();
            let shown = inside + lambert * (sin_b * xi + cos_b * (1.0 - xi * xi).sqrt()).max(0.0);
            limb_contrast[k] = (inside + lambert * (sign * sin).max(0.0) - shown).abs();
        }
    }
    Some(ProfileFit {
        limb_contrast,
        centre: p[0],
        half_width: p[1],
        sigma: p[2],
        theta: p[3],
        limb_std,
        rms: variance.sqrt(),
        contrast,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A profile rendered by brute force: the shaded half-disc and backgrounds, box-integrated
    /// over each 1-px sample and blurred by a Gaussian (fine numerical convolution).
    fn brute_force(c: f64, w: f64, psf: f64, theta: f64, xs: &[f64]) -> Vec<f64> {
        let (bl, br, a, k) = (40.0, 60.0, 50.0, 150.0);
        let radiance = |y: f64| {
            let xi = (y - c) / w;
            if xi < -1.0 {
                bl
            } else if xi > 1.0 {
                br
            } else {
                a + k * lambert(theta, xi)
            }
        };
        rendered(radiance, psf, xs)
    }

    /// The Lambert term of a light at `theta` at `ξ` across a bar.
    pub(super) fn lambert(theta: f64, xi: f64) -> f64 {
        (theta.sin() * xi + theta.cos() * (1.0 - xi * xi).sqrt()).max(0.0)
    }

    /// A radiance across the bar, box-integrated over each 1-px sample at `xs` and blurred by a
    /// Gaussian of `psf` (fine numerical convolution).
    pub(super) fn rendered(radiance: impl Fn(f64) -> f64, psf: f64, xs: &[f64]) -> Vec<f64> {
        xs.iter()
            .map(|&x| {
                let mut sum = 0.0;
                let mut weight = 0.0;
                let steps = 4000;
                for k in 0..steps {
                    // Pixel box [x − ½, x + ½] convolved with the PSF: integrate both.
                    let u = -0.5 + (k as f64 + 0.5) / steps as f64;
                    for m in -24..=24 {
                        let z = m as f64 / 6.0;
                        let g = normal_pdf(z);
                        sum += g * radiance(x + u + z * psf);
                        weight += g;
                    }
                }
                sum / weight
            })
            .collect()
    }

    #[test]
    fn binned_pixels_fit_as_the_pixels_do() {
        // The pixels of a bar slanted 0.3 rad over a station 5 px long.
        let (c, w, psf, theta) = (0.23, 4.6, 0.6, 0.4);
        let normal = (0.3f64.cos(), 0.3f64.sin());
        let mut pixels = Vec::new();
        for y in -8..=8 {
            for x in -12..=12 {
                let (x, y) = (x as f64 + 0.1, y as f64 - 0.2);
                let (across, along) = (x * normal.0 + y * normal.1, y * normal.0 - x * normal.1);
                if along.abs() <= 2.5 && across.abs() <= 10.0 {
                    pixels.push((across, brute_force(c, w, psf, theta, &[across])[0]));
                }
            }
        }
        let fitted = |bin_px: f64| {
            let samples = Samples::binned(&pixels, bin_px);
            let f = fit(&samples, c + 0.4, w * 0.9, 1.0, theta, true).unwrap();
            (samples.x.len(), f)
        };
        let (n, exact) = fitted(0.0);
        // Without the bins' extra blur: limbs 0.0027 and 0.022 px off, σ 0.08 % and 2 % high.
        for (bin_px, limb_px) in [(0.25, 0.001), (0.5, 0.003)] {
            let (bins, f) = fitted(bin_px);
            assert!(bins < n, "{bins} bins of {n} pixels");
            for sign in [-1.0, 1.0] {
                let moved =
                    (f.centre + sign * f.half_width) - (exact.centre + sign * exact.half_width);
                assert!(
                    moved.abs() < limb_px,
                    "{bin_px}-px bins: a limb {moved:.4} px off"
                );
            }
            assert!(
                (f.sigma / exact.sigma - 1.0).abs() < 2e-4,
                "{bin_px}-px bins: σ {} against {}",
                f.sigma,
                exact.sigma
            );
            // The residuals' level is the pixels' (the brute-force rendering against the model).
            assert!(
                f.rms < 2.0 * exact.rms,
                "rms {} against {}",
                f.rms,
                exact.rms
            );
        }
    }

    #[test]
    fn the_fit_finds_the_silhouette_not_the_gradient_peak() {
        for (c, w, psf, theta) in [
            (0.3, 4.0, 0.7, 0.0),
            (-0.27, 6.2, 1.0, 0.5),
            (0.11, 3.1, 0.5, -0.4),
        ] {
            let xs: Vec<f64> = (-12..=12).map(|k| k as f64).collect();
            let mut pixels = Vec::new();
            // Several phases, as pixels of a slanted bar give.
            for phase in [0.0, 0.25, 0.5, 0.75] {
                let shifted: Vec<f64> = xs.iter().map(|x| x + phase).collect();
                let values = brute_force(c, w, psf, theta, &shifted);
                pixels.extend(shifted.into_iter().zip(values));
            }
            let samples = Samples::binned(&pixels, 0.0);
            // From a start off in centre and width and with the light angle unknown: the
            // three light angles `limb_pair` starts from, the lowest residual kept. (One start
            // near the truth's angle is not enough: the dark limb of case 3, 10 grey levels
            // of contrast, trades against the angle, and a start at 0.7 θ can end in a
            // minimum with that limb 0.5 px inside.)
            let fit = [-0.5, 0.0, 0.5]
                .into_iter()
                .filter_map(|start| fit(&samples, c + 0.8, w * 0.85, 1.0, start, true))
                .min_by(|a, b| a.rms.total_cmp(&b.rms))
                .unwrap();
            let (left, right) = (fit.centre - fit.half_width, fit.centre + fit.half_width);
            assert!((left - (c - w)).abs() < 0.02, "left {left} vs {}", c - w);
            assert!((right - (c + w)).abs() < 0.02, "right {right} vs {}", c + w);
        }
    }
}

#[cfg(test)]
mod behind_tests {
    use super::tests::{lambert, rendered};
    use super::*;

    #[test]
    fn a_bar_in_front_of_another_is_fitted_with_the_part_of_it_that_shows() {
        // The front bar, and behind it the other bar of its leg, 3.2 px of it hidden: on the
        // right, then on the left; the light on either side. (Measured: limbs within 0.0007 px;
        // fitted alone, 0.9–8 px off.)
        for (side, theta) in [(1.0, 0.3), (-1.0, 0.3), (1.0, -0.4)] {
            let (c, w, psf) = (0.2, 6.3, 0.7);
            let (w_back, turn) = (6.1, 0.01);
            let c_back = c + side * (w + w_back - 3.2);
            let radiance = |y: f64| {
                let (xi, xi_back) = ((y - c) / w, (y - c_back) / w_back);
                if xi.abs() <= 1.0 {
                    50.0 + 150.0 * lambert(theta, xi)
                } else if xi_back.abs() <= 1.0 {
                    50.0 + 150.0 * lambert(theta + turn, xi_back)
                } else {
                    45.0
                }
            };
            let xs: Vec<f64> = (-26..=26).map(|k| k as f64).collect();
            let mut pixels = Vec::new();
            for phase in [0.0, 0.25, 0.5, 0.75] {
                let shifted: Vec<f64> = xs.iter().map(|x| x + phase).collect();
                let values = rendered(radiance, psf, &shifted);
                pixels.extend(shifted.into_iter().zip(values));
            }
            // Out to 3 px beyond the bar behind on its side, 4 px on the other.
            let (low, high) = if side > 0.0 {
                (c - w - 4.0, c_back + w_back + 3.0)
            } else {
                (c_back - w_back - 3.0, c + w + 4.0)
            };
            pixels.retain(|p| (low..=high).contains(&p.0));
            let samples = Samples::binned(&pixels, 0.0);
            let behind = OtherBar {
                centre: c_back,
                half_width: w_back,
                ray_turn: turn,
                behind: true,
            };
            let limbs_off = |samples: &Samples| {
                let f = [-0.5, 0.0, 0.5]
                    .into_iter()
                    .filter_map(|start| fit(samples, c + 0.5, w * 0.9, 1.0, start, true))
                    .min_by(|a, b| a.rms.total_cmp(&b.rms))
                    .unwrap();
                [
                    f.centre - f.half_width - (c - w),
                    f.centre + f.half_width - (c + w),
                ]
            };
            let with = limbs_off(&samples.clone().beside(Some(behind)));
            for off in with {
                assert!(
                    off.abs() < 0.005,
                    "side {side} θ {theta}: a limb {off:.4} px off"
                );
            }
            // Alone (the bar behind taken for a constant floor), the limb against it is well
            // off: the case is one the model must carry.
            let alone = limbs_off(&samples);
            let k = usize::from(side > 0.0);
            assert!(
                alone[k].abs() > 0.1,
                "side {side} θ {theta}: alone, the limb beside the bar behind {:.4} px off",
                alone[k]
            );
        }
    }
}

#[cfg(test)]
mod basis_tests {
    use super::*;

    /// `∫ f` from `a` to `b` by Simpson's rule on `steps` (even) intervals.
    fn simpson(a: f64, b: f64, steps: usize, f: impl Fn(f64) -> f64) -> f64 {
        let h = (b - a) / steps as f64;
        let inner: f64 = (1..steps)
            .map(|m| f(a + m as f64 * h) * if m % 2 == 1 { 4.0 } else { 2.0 })
            .sum();
        (f(a) + f(b) + inner) * h / 3.0
    }

    #[test]
    fn the_table_holds_the_blurred_half_disc() {
        let table = sqrt_table();
        // Every 7th column at every 37th `t`, and the narrowest columns at every `t` across
        // the limbs (their kernels span a few of the table's steps).
        let sparse = (0..=S_STEPS)
            .step_by(7)
            .chain([S_STEPS])
            .flat_map(|k| (0..=T_STEPS).step_by(37).map(move |i| (k, i)));
        let limbs = [0, 1, 3].into_iter().flat_map(|k| {
            let ends =
                [-1.0, 1.0].map(|t: f64| ((t + T_MAX) / (2.0 * T_MAX) * T_STEPS as f64) as usize);
            ends.into_iter()
                .flat_map(move |i| (i - 8..=i + 8).map(move |i| (k, i)))
        });
        for (k, i) in sparse.chain(limbs) {
            let (s, t) = (column_s(k), table_t(i));
            // ξ = sin φ: ∫ cos²φ K(t − sin φ) dφ over (−π/2, π/2), midpoints.
            let steps = 40_000;
            let h = std::f64::consts::PI / steps as f64;
            let expected: f64 = (0..steps)
                .map(|m| {
                    let phi = -std::f64::consts::FRAC_PI_2 + (m as f64 + 0.5) * h;
                    phi.cos().powi(2) * normal_pdf((t - phi.sin()) / s) / s * h
                })
                .sum();
            let got = table.column(k)[i];
            assert!(
                (got - expected).abs() < 1e-12,
                "t {t} s {s}: {got} vs {expected}"
            );
        }
    }

    #[test]
    fn the_hidden_part_is_the_half_disc_up_to_the_cut() {
        // At the table's own `t` and `s` within it (no interpolation), cuts on both halves, kernels
        // from the table's narrowest-but-one to wide.
        for k in [2, 40, 70, 96] {
            let s = column_s(k);
            let column = Column::at(s);
            for y in [-0.93, -0.5, -0.05, 0.0, 0.2, 0.8] {
                let hidden = Hidden::new(s, y);
                for i in (1..T_STEPS).step_by(29) {
                    let t = table_t(i);
                    let got = hidden.at(t, &column)[0];
                    // ξ = sin φ from −π/2 to asin y (smooth in φ): Simpson's rule.
                    let expected = simpson(-std::f64::consts::FRAC_PI_2, y.asin(), 40_000, |phi| {
                        phi.cos().powi(2) * normal_pdf((t - phi.sin()) / s) / s
                    });
                    assert!(
                        (got - expected).abs() < 1e-9,
                        "s {s} cut {y} t {t}: {got} vs {expected}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_basis_behind_is_the_blurred_occluded_profile() {
        // A bar 4.2 px wide at 0.3, the other behind it: overlapping it on the right or the
        // left, a sliver of floor between the two, hidden whole; lights on both sides.
        let (c, w) = (0.3, 4.2);
        for (centre, half_width) in [(7.0, 4.0), (-6.0, 3.8), (8.7, 4.0), (1.0, 2.0)] {
            for theta in [-0.5, 0.0, 0.4] {
                let (sigma, turn) = (0.8, 0.02);
                let other = OtherBar {
                    centre,
                    half_width,
                    ray_turn: turn,
                    behind: true,
                };
                let radiance = |y: f64| -> [f64; 4] {
                    let (xi, xi_back) = ((y - c) / w, (y - centre) / half_width);
                    if xi.abs() <= 1.0 {
                        [0.0, 0.0, 1.0, tests::lambert(theta, xi)]
                    } else if xi_back.abs() <= 1.0 {
                        [0.0, 0.0, 1.0, tests::lambert(theta + turn, xi_back)]
                    } else if y < c {
                        [1.0, 0.0, 0.0, 0.0]
                    } else {
                        [0.0, 1.0, 0.0, 0.0]
                    }
                };
                let mut breaks = [c - w, c + w, centre - half_width, centre + half_width];
                breaks.sort_by(f64::total_cmp);
                for x in [-9.0, -5.0, -4.0, -1.0, 3.0, 4.4, 5.0, 7.5, 11.0, 13.0] {
                    let (row, _) = basis_behind(x, [c, w, sigma, theta], &other);
                    // The radiance blurred over ±9 σ, by Simpson's rule between the limbs.
                    let mut ends = vec![x - 9.0 * sigma];
                    ends.extend(breaks.iter().filter(|b| (**b - x).abs() < 9.0 * sigma));
                    ends.push(x + 9.0 * sigma);
                    let expected: [f64; 4] = std::array::from_fn(|j| {
                        ends.windows(2)
                            .map(|ab| {
                                // The ends' radiance from inside the piece.
                                let middle = (ab[0] + ab[1]) / 2.0;
                                simpson(ab[0], ab[1], 4000, |y| {
                                    let inside = y + (middle - y) * 1e-9;
                                    normal_pdf((x - y) / sigma) / sigma * radiance(inside)[j]
                                })
                            })
                            .sum()
                    });
                    for j in 0..4 {
                        // The table's interpolation, as in the Lambert test.
                        let tolerance = if j == 3 { 2e-3 } else { 1e-6 };
                        assert!(
                            (row[j] - expected[j]).abs() < tolerance,
                            "other at {centre} θ {theta} x {x}: b{j} {} vs {}",
                            row[j],
                            expected[j]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_lambert_basis_is_the_blurred_clamped_lambert_profile() {
        for theta in [-0.7f64, -0.3, 0.0, 0.25, 0.6] {
            for (t, s) in [
                (-1.1, 0.15),
                (-0.95, 0.1),
                (0.0, 0.2),
                (0.9, 0.15),
                (1.05, 0.3),
            ] {
                let (c, w) = (0.0, 1.0);
                let got = basis(t, c, w, s, theta).0[3];
                let steps = 200_000;
                let mut expected = 0.0;
                for k in 0..steps {
                    let xi = -1.0 + 2.0 * (k as f64 + 0.5) / steps as f64;
                    let f = (theta.sin() * xi + theta.cos() * (1.0 - xi * xi).sqrt()).max(0.0);
                    expected += f * normal_pdf((t - xi) / s) / s * 2.0 / steps as f64;
                }
                assert!(
                    (got - expected).abs() < 2e-3,
                    "θ {theta} t {t} s {s}: {got} vs {expected}"
                );
            }
        }
    }
}

#[cfg(test)]
mod derivative_tests {
    use super::*;

    /// The slopes `basis` gives at `p = (c, w, σ, θ)` against central differences of its rows.
    fn assert_slopes(p: [f64; 4], at: &str, basis: impl Fn([f64; 4]) -> ([f64; 4], [[f64; 4]; 4])) {
        let (_, d) = basis(p);
        for k in 0..4 {
            let h = 1e-6;
            let (mut up, mut down) = (p, p);
            up[k] += h;
            down[k] -= h;
            let (a, b) = (basis(up).0, basis(down).0);
            for j in 0..4 {
                let numeric = (a[j] - b[j]) / (2.0 * h);
                // The table's slopes are its interpolant's: a cell's chord, not the tangent
                // (cells of 0.005 in t, 0.062 in ln s).
                let tolerance = if j == 3 { 2e-3 } else { 1e-6 };
                assert!(
                    (d[k][j] - numeric).abs() < tolerance * (1.0 + numeric.abs()),
                    "{at} σ {} θ {}: ∂b{j}/∂p{k} {} vs {numeric}",
                    p[2],
                    p[3],
                    d[k][j]
                );
            }
        }
    }

    /// The analytic derivatives against central differences, on both light branches, near and
    /// away from the limbs.
    #[test]
    fn the_basis_derivatives_are_the_basis_slopes() {
        let (c, w) = (0.3, 4.2);
        for (sigma, theta) in [(0.9, 0.4), (1.3, -0.6), (0.7, 0.0)] {
            for x in [-6.0, -4.1, -3.7, -1.0, 0.2, 3.9, 4.6, 7.0] {
                let p = [c, w, sigma, theta];
                assert_slopes(p, &format!("x {x}"), |p| basis(x, p[0], p[1], p[2], p[3]));
            }
        }
    }

    /// Behind another bar: on either side, overlapping it or a sliver of floor between, the
    /// light on either side; away from where the part that shows changes its form (the cut
    /// meeting the lit limit or the other's limb).
    #[test]
    fn the_basis_behind_has_its_slopes() {
        let (c, w) = (0.3, 4.2);
        for (centre, half_width) in [(7.0, 4.0), (-6.0, 3.8), (8.7, 4.0)] {
            for (sigma, theta) in [(0.9, 0.4), (1.3, -0.6), (0.7, 0.05)] {
                let other = OtherBar {
                    centre,
                    half_width,
                    ray_turn: 0.02,
                    behind: true,
                };
                for x in [-6.0, -4.1, -3.7, -1.0, 0.2, 3.9, 4.6, 7.0, 9.5, 12.0] {
                    let p = [c, w, sigma, theta];
                    assert_slopes(p, &format!("other at {centre}, x {x}"), |p| {
                        basis_behind(x, p, &other)
                    });
                }
            }
        }
    }

    /// Alone, beside another bar (its terms move with σ and θ), and in front of one on either
    /// side.
    #[test]
    fn the_projection_jacobian_is_the_residuals_slope() {
        for other in [
            None,
            Some(OtherBar {
                centre: -10.5,
                half_width: 4.2,
                ray_turn: -0.013,
                behind: false,
            }),
            Some(OtherBar {
                centre: 7.1,
                half_width: 3.9,
                ray_turn: 0.011,
                behind: true,
            }),
            Some(OtherBar {
                centre: -6.4,
                half_width: 4.1,
                ray_turn: -0.012,
                behind: true,
            }),
        ] {
            jacobian_matches_slope(other);
        }
    }

    fn jacobian_matches_slope(other: Option<OtherBar>) {
        let xs: Vec<f64> = (0..60).map(|i| -9.0 + i as f64 * 0.3).collect();
        let truth = SVector::<f64, 4>::new(0.2, 4.0, 0.9, 0.3);
        let mut pixels = Vec::new();
        for (i, &x) in xs.iter().enumerate() {
            let (row, _) = basis(x, truth[0], truth[1], truth[2], truth[3]);
            // Backgrounds 40 and 60, ambient 50, Lambert 150, and a deterministic ripple so
            // the residual is not zero (the Jacobian's second term needs one).
            let value = 40.0 * row[0]
                + 60.0 * row[1]
                + 50.0 * row[2]
                + 150.0 * row[3]
                + 3.0 * (i as f64 * 1.7).sin();
            pixels.push((x, value));
        }
        let samples = Samples::binned(&pixels, 0.0).beside(other);
        let p = SVector::<f64, 4>::new(0.3517, 3.8123, 1.05, 0.2);
        let at = project(&samples, &p).unwrap().jacobian(4);
        for k in 0..4 {
            let h = 1e-6;
            let (mut up, mut down) = (p, p);
            up[k] += h;
            down[k] -= h;
            let (a, b) = (
                project(&samples, &up).unwrap(),
                project(&samples, &down).unwrap(),
            );
            for (i, row) in at.iter().enumerate() {
                let numeric = (a.residual[i] - b.residual[i]) / (2.0 * h);
                let analytic = row[k];
                assert!(
                    (analytic - numeric).abs() < 2e-2 * (1.0 + numeric.abs()),
                    "sample {i}, p{k}: {analytic} vs {numeric}"
                );
            }
        }
    }
}
