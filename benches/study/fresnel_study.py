"""Whole-bar profile models at stations on the true limbs, integrated over the bar's
cross-section angle (ξ = sin φ on fixed Gauss–Legendre nodes in φ: smooth in c, w, σ).
MODEL=lambert: inside 1 and max(0, sin θ ξ + cos θ μ) (μ = cos φ);
MODEL=fresnel: both times the dielectric's transmission 1 − F(μ) (Schlick, F0 from ETA);
MODEL=fresnelk: 1 − F with F0 free per station (nonlinear);
MODEL=knownbg: Lambert, the background not constant per side but a known image (BACKGROUND=
a .npy of the floor, e.g. the median of the set's photos), `g B(x) (1 − α(x))`, α the blurred
silhouette, `g` one amplitude (SIDES=1: and a constant per side; GAINS=1: instead, a gain
of the known floor per side, `g_l B(x) Φ_l + g_r B(x) Φ_r`);
MODEL=fresnelbg: as fresnel, plus F(μ) times the background beside each limb on its half of the
bar (a glossy rim at grazing reflects what lies just behind it: no new unknown, each side's
background amplitude also lights its half's rim)."""
import json, sys, os, math
import numpy as np, cv2
from scipy.optimize import least_squares

from stations import strip

set_dir, stations_file = sys.argv[1], sys.argv[2]
nmax = int(sys.argv[3]) if len(sys.argv) > 3 else 600
shift = float(os.environ.get('SHIFT', '0'))
model = os.environ.get('MODEL', 'lambert')
eta = float(os.environ.get('ETA', '1.5'))
F0 = ((eta - 1) / (eta + 1)) ** 2
MARGIN = float(os.environ.get('MARGIN', '3'))
BACKGROUND = np.load(os.environ['BACKGROUND']).astype(float) if model == 'knownbg' else None
CURRENT_BG = None
nodes, weights = np.polynomial.legendre.leggauss(240)
phi = nodes * math.pi / 2
wphi = weights * math.pi / 2
SIN, COS = np.sin(phi), np.cos(phi)
st = json.load(open(stations_file))
rng = np.random.default_rng(1)
idx = rng.permutation(len(st))[:nmax]


def norm_cdf(z):
    from scipy.special import ndtr
    return ndtr(z)


def design(s, c, w, sig, theta, f0):
    lam = np.maximum(0.0, math.sin(theta) * SIN + math.cos(theta) * COS)
    if model == 'lambert':
        t = np.ones_like(COS)
    else:
        t = 1 - (f0 + (1 - f0) * (1 - COS) ** 5)
    reflected = (1 - t) if model == 'fresnelbg' else np.zeros_like(COS)
    # K[i, j]: blur kernel at sample i from node j, times the node's measure w cos φ dφ
    u = s[:, None] - c - w * SIN[None, :]
    K = np.exp(-0.5 * (u / sig) ** 2) / (sig * math.sqrt(2 * math.pi)) * (w * COS * wphi)[None, :]
    cols = [norm_cdf((c - w - s) / sig) + K @ (reflected * (SIN < 0)),
            norm_cdf((s - c - w) / sig) + K @ (reflected * (SIN > 0)), K @ t, K @ (lam * t)]
    if model == 'knownbg':
        alpha = K @ np.ones_like(COS)
        if os.environ.get('GAINS'):
            cols = [CURRENT_BG * cols[0], CURRENT_BG * cols[1], cols[2], cols[3]]
        else:
            cols = [CURRENT_BG * (1 - alpha), cols[2], cols[3]] + (cols[:2] if os.environ.get('SIDES') else [])
    return np.stack(cols, axis=1)


def fit(s, I, c0, w0):
    best = None
    for th0 in (-0.6, 0.0, 0.6):
        def res(p):
            f0 = p[4] if model == 'fresnelk' else F0
            A = design(s, p[0], p[1], max(p[2], 0.2), p[3], min(max(f0, 0.0), 0.95))
            a, *_ = np.linalg.lstsq(A, I, rcond=None)
            return A @ a - I
        p0 = [c0, w0, 0.8, th0] + ([F0] if model == 'fresnelk' else [])
        r = least_squares(res, p0, diff_step=1e-4, x_scale=[0.3, 0.3, 0.1, 0.2, 0.05][:len(p0)])
        if best is None or r.cost < best.cost:
            best = r
    return best.x, math.sqrt(np.mean(best.fun ** 2))


rows = []
for n, i in enumerate(idx):
    s0 = st[i]
    s, along, vals, d = strip(set_dir, s0)
    if model == 'knownbg':
        import stations
        saved = stations._images.get(s0['image'])
        stations._images[s0['image']] = BACKGROUND
        _, _, bg, _ = strip(set_dir, s0)
        stations._images[s0['image']] = saved
    nrm = np.array(s0['normal'])
    m = (np.abs(along) <= 1.5) & (s > -MARGIN) & (s < d + MARGIN)
    vals = vals[m]
    CURRENT_BG = bg[m] if model == 'knownbg' else None
    x, rms = fit(s[m], vals, d / 2 + shift, d / 2)
    c, w = x[0], x[1]
    rows.append((s0['image'], s0['bar'], c - d / 2, w - d / 2, x[2], x[3], rms, x[4] if len(x) > 4 else F0))
    if n % 100 == 0:
        print(n, file=sys.stderr)

ce = np.array([r[2] for r in rows]); we = np.array([r[3] for r in rows])
print(f"{model} eta {eta} shift {shift} margin {MARGIN} n={len(rows)}: limb inward (−width err) mean {-np.mean(we):+.3f}, "
      f"centre RMS {np.sqrt(np.mean(ce ** 2)):.3f}, sigma median {np.median([r[4] for r in rows]):.2f}, "
      f"rms median {np.median([r[6] for r in rows]):.2f}, F0 median {np.median([r[7] for r in rows]):.3f}")
keys = {}
for r in rows:
    keys.setdefault((r[0], r[1]), []).append(r[2])
pb = np.array([np.mean(v) for v in keys.values()])
print(f"  per-bar mean centre error RMS {np.sqrt(np.mean(pb ** 2)):.3f} px over {len(pb)} bars")
if os.environ.get('SAVE'):
    import pickle
    pickle.dump(rows, open(os.environ['SAVE'], 'wb'))
