#!/usr/bin/python3
"""How much of the bars' centre-line bias a shading set by the bar's direction explains.

    LEGCAL_ROWS=1 target/release/examples/limbs_eval SET --axes AXES.json > ROWS.txt
    /usr/bin/python3 benches/study/centre_regression.py SET ROWS.txt

Each `ROW` line of `limbs_eval` holds a bar's two mean limb offsets against `truth-limbs.json`
(px, inwards, the truth's limb order); the centre bias is half their difference. It is fitted
by least squares on features of the true bar in the camera frame (the lights are fixed to the
camera's base): `e2 = (u × p)/|u × p|`, the direction across the bar, and the products
`e1_i e2_j` with `e1` the direction from the axis towards the camera (a radiance of the surface
normal to second order, in the spirit of spherical harmonics), and, for comparison, a constant
per bar of the mechanism. Prints the residual RMS and R² of each model.
"""
import json
import re
import sys

import numpy as np


def main():
    dataset, rows_path = sys.argv[1], sys.argv[2]
    truth = json.load(open(f"{dataset}/truth-limbs.json"))
    bars = {}
    for photo in truth["photos"]:
        for bar in photo["bars"]:
            bars[(photo["image"], bar["leg"], bar["side"])] = bar
    features, centre, keys = [], [], []
    for line in open(rows_path):
        if not line.startswith("ROW "):
            continue
        words = line.split()
        image, a, b = words[1], float(words[-2]), float(words[-1])
        leg, side = (int(n) for n in re.findall(r"[-+]?\d+", " ".join(words[2:-2])))
        bar = bars[(image, leg, side)]
        u, p = np.array(bar["u"]), np.array(bar["point"])
        e2 = np.cross(u, p)
        e2 /= np.linalg.norm(e2)
        e1 = u * np.dot(u, p) - p
        e1 /= np.linalg.norm(e1)
        features.append(np.concatenate([e2, np.outer(e1, e2).ravel()[:8]]))
        centre.append((a - b) / 2.0)
        keys.append((leg, side))
    x, y = np.array(features), np.array(centre)
    print(f"{len(y)} bars, centre bias RMS {np.sqrt(np.mean(y**2)):.4f} px")
    ids = sorted(set(keys))
    per_bar = np.array([[1.0 if k == i else 0.0 for i in ids] for k in keys])
    models = [
        ("e2 (3 terms)", x[:, :3]),
        ("e2 and e1_i e2_j (11 terms)", x),
        ("a constant per bar (8)", per_bar),
        ("per bar and e2 (11)", np.c_[per_bar, x[:, :3]]),
        ("per bar, e2 and e1_i e2_j (19)", np.c_[per_bar, x]),
    ]
    for name, a in models:
        coefficients, *_ = np.linalg.lstsq(a, y, rcond=None)
        r = y - a @ coefficients
        print(
            f"{name:32s} residual RMS {np.sqrt(np.mean(r**2)):.4f} px, "
            f"R² {1 - np.sum(r**2) / np.sum(y**2):.3f}"
        )


if __name__ == "__main__":
    main()
