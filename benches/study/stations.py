"""The pixels of a station dumped by edge_study.py (DUMP=...): a 3-px piece of bar across its
true limbs, limb 1 at s = 0 and limb 2 at s = d along the station's normal."""
import cv2
import numpy as np

_images = {}


def strip(set_dir, station):
    """(s, along, grey) of every pixel in the square about the station's centre: `s` across
    from limb 1 along the normal, `along` along the bar (px); and the true width `d`."""
    name = station['image']
    if name not in _images:
        img = cv2.imread(f"{set_dir}/{name}", cv2.IMREAD_UNCHANGED)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        _images[name] = img.astype(float)
    img = _images[name]
    p1, nrm, d = np.array(station['p1']), np.array(station['normal']), station['d']
    tang = np.array([nrm[1], -nrm[0]])
    ctr = p1 + 0.5 * d * nrm
    r = int(d / 2 + 9)
    xs, ys = np.meshgrid(np.arange(int(ctr[0]) - r, int(ctr[0]) + r + 1),
                         np.arange(int(ctr[1]) - r, int(ctr[1]) + r + 1))
    q = np.stack([xs.ravel(), ys.ravel()], 1).astype(float)
    rel = q - p1
    return rel @ nrm, rel @ tang, img[q[:, 1].astype(int), q[:, 0].astype(int)], d
