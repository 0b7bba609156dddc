"""Per-limb local edge model at stations placed on the true limbs (stations JSON from
edge_study.py DUMP=...). Each limb: background B0 + B1*x outside, R0 + R1*sqrt(d) + R2*d inside,
blurred by a Gaussian of fitted sigma; position e fitted. Compares with the whole-bar Lambert."""
import json, sys, os, math
import numpy as np, cv2
from scipy.optimize import least_squares

from stations import strip

set_dir, stations_file = sys.argv[1], sys.argv[2]
nmax = int(sys.argv[3]) if len(sys.argv) > 3 else 800
shift = float(os.environ.get('SHIFT', '0'))
WIN_OUT = float(os.environ.get('WOUT', '5'))
WIN_IN = float(os.environ.get('WIN', '5'))
TERMS = os.environ.get('TERMS', 'sqrt,lin')
GRID = 0.02
st = json.load(open(stations_file))
rng = np.random.default_rng(1)
idx = rng.permutation(len(st))[:nmax]


def design_limb(s, e, sig, terms):
    """Columns at s (inward positive from the limb's true place 0): outside const, outside slope,
    inside const, inside terms; a limb at e."""
    # A lattice fixed relative to the limb: the columns then move smoothly with e.
    lo = math.floor((s.min() - e - 6 * sig - 1) / GRID) * GRID
    hi = s.max() - e + 6 * sig + 1
    d = np.arange(lo, hi, GRID) + 0.5 * GRID
    x = e + d
    out = (d < 0).astype(float)
    ins = 1 - out
    dd = np.clip(d, 0, None)
    fs = [out, out * d, ins]
    if 'sqrt' in terms:
        fs.append(ins * np.sqrt(dd))
    if 'lin' in terms:
        fs.append(ins * dd)
    if 'quad' in terms:
        fs.append(ins * dd * dd)
    k = np.arange(-int(6 * sig / GRID), int(6 * sig / GRID) + 1) * GRID
    g = np.exp(-0.5 * (k / sig) ** 2)
    g /= g.sum()
    cols = [np.interp(s, x, np.convolve(f, g, mode='same')) for f in fs]
    return np.stack(cols, axis=1)


def fit_limb(s, I, e0, terms, sig0=0.8):
    def res(p):
        A = design_limb(s, p[0], max(p[1], 0.2), terms)
        a, *_ = np.linalg.lstsq(A, I, rcond=None)
        return A @ a - I
    r = least_squares(res, [e0, sig0], diff_step=1e-3, x_scale=[0.3, 0.1])
    A = design_limb(s, r.x[0], max(r.x[1], 0.2), terms)
    a, *_ = np.linalg.lstsq(A, I, rcond=None)
    return r.x, np.sqrt(np.mean(r.fun ** 2)), (a[0], a[2])


rows = []
for n, i in enumerate(idx):
    s0 = st[i]
    s, along, vals, d = strip(set_dir, s0)
    nrm = np.array(s0['normal'])
    win_in = min(WIN_IN, 0.5 * d)
    # limb 1 at s = 0, inside towards +s
    m1 = (np.abs(along) <= 1.5) & (s > -WIN_OUT) & (s < win_in)
    # limb 2 at s = d, inside towards -s: mirror
    m2 = (np.abs(along) <= 1.5) & (s < d + WIN_OUT) & (s > d - win_in)
    if m1.sum() < 15 or m2.sum() < 15:
        continue
    (e1, g1), r1, a1 = fit_limb(s[m1], vals[m1], shift, TERMS)
    (e2, g2), r2, a2 = fit_limb(d - s[m2], vals[m2], -shift, TERMS)
    # e1: limb 1 inward error (positive = inside); e2 likewise (measured from s = d inward)
    centre = 0.5 * (e1 - e2)  # along +s
    rows.append((s0['image'], s0['bar'], e1, e2, centre, g1, g2, r1, r2, nrm, d, a1, a2))
    if n % 200 == 0:
        print(n, file=sys.stderr)

e1 = np.array([r[2] for r in rows]); e2 = np.array([r[3] for r in rows])
c = np.array([r[4] for r in rows])
print(f"terms {TERMS} shift {shift} n={len(rows)} limb inward mean {np.mean(np.r_[e1, e2]):+.3f} "
      f"median {np.median(np.r_[e1, e2]):+.3f} centre RMS {np.sqrt(np.mean(c ** 2)):.3f} "
      f"sigma median {np.median([r[5] for r in rows]):.2f}")
keys = {}
for r in rows:
    keys.setdefault((r[0], r[1]), []).append(r[4])
per_bar = np.array([np.median(v) for v in keys.values()])
per_bar_mean = np.array([np.mean(v) for v in keys.values()])
print(f"per-bar centre error: median-based RMS {np.sqrt(np.mean(per_bar ** 2)):.3f}, "
      f"mean-based RMS {np.sqrt(np.mean(per_bar_mean ** 2)):.3f} px over {len(per_bar)} bars")
if os.environ.get('SAVE'):
    import pickle
    pickle.dump(rows, open(os.environ['SAVE'], 'wb'))
N = np.array([r[9] for r in rows])
delta, *_ = np.linalg.lstsq(N, c, rcond=None)
print(f"coherent shift fit: delta = ({delta[0]:+.3f}, {delta[1]:+.3f}) px, residual RMS "
      f"{np.sqrt(np.mean((c - N @ delta) ** 2)):.3f}")
if os.environ.get('BARS'):
    for k, v in keys.items():
        rr = [r for r in rows if (r[0], r[1]) == k]
        print(k, len(v), f"c {np.mean(v):+.2f} e1 {np.mean([r[2] for r in rr]):+.2f} e2 {np.mean([r[3] for r in rr]):+.2f} "
              f"n ({rr[0][9][0]:+.2f},{rr[0][9][1]:+.2f}) d {rr[0][10]:.1f} L1 bg/in {np.mean([r[11][0] for r in rr]):.0f}/{np.mean([r[11][1] for r in rr]):.0f} L2 {np.mean([r[12][0] for r in rr]):.0f}/{np.mean([r[12][1] for r in rr]):.0f}")
