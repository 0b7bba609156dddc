"""Edge-model study on a rendered set with limb truth: fits, at stations along each bar, profile
models to the pixels across the bar and reports the limb errors against the true limbs.

    edge_study.py SET CAMERA.json [PHOTOS]        (DUMP=stations.json: write the stations only)

Its models are sampled on a lattice fixed in the image: a limb moves in 0.02-px jumps and the
finite-difference slope can be zero, so a fit may not move from its start (docs/benchmarks.md,
"Two more edge models"); fresnel_study.py and local_study.py fit at its dumped stations on
lattices that move with the limb."""
import json, sys, math
import numpy as np, cv2
from scipy.optimize import least_squares

set_dir, cam_file = sys.argv[1], sys.argv[2]
max_photos = int(sys.argv[3]) if len(sys.argv) > 3 else 5
cam = json.load(open(cam_file))
K = np.array([[cam['fx'], 0, cam['cx']], [0, cam['fy'], cam['cy']], [0, 0, 1.0]])
dist = np.array(cam['dist'], dtype=float)
truth = json.load(open(f'{set_dir}/truth-limbs.json'))

def proj(P):
    P = np.asarray(P, dtype=float).reshape(-1, 1, 3)
    p, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, dist)
    return p.reshape(-1, 2)

def limb_point(l, t):
    s, e = np.array(l['start']), np.array(l['end'])
    return s + t * (e - s)

GRID = 0.02
def basis_fns(kind, xi):
    r = np.sqrt(np.clip(1 - xi * xi, 0, None))
    inside = (np.abs(xi) <= 1).astype(float)
    fs = [inside, xi * inside, r]
    if kind >= 1:
        fs += [xi * xi * inside, xi * r]
    if kind >= 3:
        fs += [xi**3 * inside, xi * xi * r]
    return fs

def design(s, c, w, sig, kind, theta=0.0):
    lo, hi = s.min() - 6 * sig - 1, s.max() + 6 * sig + 1
    x = np.arange(lo, hi, GRID)
    xi = (x - c) / w
    fs = [(xi < -1).astype(float), (xi > 1).astype(float)]
    if kind >= 2:  # background slopes
        fs += [(xi < -1) * (x - (c - w)), (xi > 1) * (x - (c + w))]
    if kind == 4:
        inside = (np.abs(xi) <= 1).astype(float)
        r = np.sqrt(np.clip(1 - xi * xi, 0, None))
        fs += [inside, np.maximum(0, math.sin(theta) * xi + math.cos(theta) * r) * inside]
    else:
        fs += basis_fns(kind if kind != 2 else 0, xi) if kind != 2 else basis_fns(1, xi)
    k = np.arange(-int(6 * sig / GRID), int(6 * sig / GRID) + 1) * GRID
    g = np.exp(-0.5 * (k / sig) ** 2); g /= g.sum()
    cols = [np.interp(s, x, np.convolve(f, g, mode='same')) for f in fs]
    return np.stack(cols, axis=1)

def fit(s, I, c0, w0, kind, sig0=0.8, fit_sig=True):
    def res(p):
        c, w = p[0], p[1]
        sig = p[2] if fit_sig else sig0
        th = p[3] if kind == 4 else 0.0
        A = design(s, c, w, max(sig, 0.2), kind, th)
        a, *_ = np.linalg.lstsq(A, I, rcond=None)
        return A @ a - I
    p0 = [c0, w0, sig0] if fit_sig else [c0, w0]
    if kind == 4:
        best = None
        for th0 in (-0.5, 0.0, 0.5):
            r = least_squares(res, p0 + [th0], diff_step=1e-3, x_scale=[0.3, 0.3, 0.1, 0.2])
            if best is None or r.cost < best.cost:
                best = r
        return best.x[:3], np.sqrt(np.mean(best.fun**2))
    r = least_squares(res, p0, diff_step=1e-3, x_scale=[0.3, 0.3, 0.1][:len(p0)])
    return r.x, np.sqrt(np.mean(r.fun**2))

import os
MARGIN = float(os.environ.get('MARGIN', '6'))
kinds = {int(k): k for k in os.environ.get('KINDS', '0,1,2,3').split(',')}
results = {k: [] for k in kinds}
dump = []
for photo in truth['photos'][:max_photos]:
    img = cv2.imread(f"{set_dir}/{photo['image']}", cv2.IMREAD_UNCHANGED)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    img = img.astype(float)
    H, W = img.shape
    # other bars' limb polylines (for clearance)
    polys = []
    for b in photo['bars']:
        pts = np.concatenate([proj([limb_point(l, t) for t in np.linspace(0, 1, 200)]) for l in b['limbs']])
        polys.append(pts)
    for bi, b in enumerate(photo['bars']):
        l1, l2 = b['limbs']
        if not l1['visible'] or not l2['visible']:
            continue
        others = np.concatenate([p for j, p in enumerate(polys) if j != bi]) if len(polys) > 1 else np.zeros((0, 2))
        for (a1, b1) in l1['visible']:
            for (a2, b2) in l2['visible']:
                lo, hi = max(a1, a2), min(b1, b2)
                if hi - lo < 0.05:
                    continue
                for t in np.arange(lo + 0.01, hi - 0.01, 0.03):
                    p1, p1b = proj([limb_point(l1, t), limb_point(l1, t + 1e-3)])
                    tang = (p1b - p1) / np.linalg.norm(p1b - p1)
                    n = np.array([-tang[1], tang[0]])
                    p2 = proj([limb_point(l2, t)])[0]
                    # p2 on the line through p1 along n: move along limb 2's tangent
                    p2b = proj([limb_point(l2, t + 1e-3)])[0]
                    t2 = (p2b - p2) / np.linalg.norm(p2b - p2)
                    # solve p2 + a t2 = p1 + d n
                    M = np.array([n, -t2]).T
                    d, a = np.linalg.solve(M, p2 - p1)
                    if d < 0:
                        n, d = -n, -d
                    if d < 4:
                        continue
                    ctr = p1 + 0.5 * d * n
                    if ctr[0] < 20 or ctr[1] < 20 or ctr[0] > W - 20 or ctr[1] > H - 20:
                        continue
                    # clearance from other bars
                    if len(others):
                        dd = np.linalg.norm(others - ctr, axis=1)
                        if dd.min() < 0.5 * d + 9:
                            continue
                    # pixels of the strip
                    r = int(d / 2 + 9)
                    xs, ys = np.meshgrid(np.arange(int(ctr[0]) - r, int(ctr[0]) + r + 1), np.arange(int(ctr[1]) - r, int(ctr[1]) + r + 1))
                    q = np.stack([xs.ravel(), ys.ravel()], 1).astype(float)
                    rel = q - p1
                    s = rel @ n; along = rel @ tang
                    m = (np.abs(along) <= 1.5) & (s > -MARGIN) & (s < d + MARGIN)
                    if m.sum() < 30:
                        continue
                    s_, I_ = s[m], img[q[m][:, 1].astype(int), q[m][:, 0].astype(int)]
                    if I_.max() >= 250 and img.dtype == np.uint8:
                        pass
                    if os.environ.get('DUMP'):
                        dump.append(dict(image=photo['image'], bar=bi, t=t, p1=p1.tolist(), normal=n.tolist(), d=float(d)))
                        continue
                    for k in kinds:
                        (c, w, *sg), rms = fit(s_, I_, d / 2, d / 2, k)
                        e1 = -((c - w) - 0.0)   # outward positive at limb 1
                        e2 = (c + w) - d
                        results[k].append((photo['image'], bi, t, e1, e2, c - d / 2, w - d / 2, sg[0] if sg else 0, rms, d))
if os.environ.get('DUMP'):
    json.dump(dump, open(os.environ['DUMP'], 'w')); print(len(dump), 'stations'); sys.exit(0)
for k, name in kinds.items():
    r = np.array([x[3:] for x in results[k]], dtype=float)
    if not len(r):
        continue
    e1, e2, ce, we, sg, rms, d = r.T
    print(f"{name:24s} n={len(r)} limb out mean {np.mean(np.r_[e1,e2]):+.3f} RMS {np.sqrt(np.mean(np.r_[e1,e2]**2)):.3f}  "
          f"centre mean |{np.mean(np.abs(ce)):.3f}| RMS {np.sqrt(np.mean(ce**2)):.3f}  sigma {np.median(sg):.2f} fit rms {np.median(rms):.2f}")
    # per bar mean centre error (systematic part)
    keys = {}
    for x in results[k]:
        keys.setdefault((x[0], x[1]), []).append(x[5])
    per_bar = np.array([np.mean(v) for v in keys.values()])
    print(f"{'':24s} per-bar mean centre error RMS {np.sqrt(np.mean(per_bar**2)):.3f} px over {len(per_bar)} bars")
