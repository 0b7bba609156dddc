#!/usr/bin/env python3
"""An independent, physically based renderer of legcal data sets (Mitsuba 3).

Reads a data set written by `legcal simulate --export-scenes SCENES` and its scenes, and
re-renders every leg photo and board photo with Mitsuba's path tracer: its own materials (rough
plastic, rough aluminium, glossy), two area lights of its own (not legcal's light), its own
backdrops and textures, a pinhole render larger than the sensor warped by the true lens
distortion, then optical blur, vignetting, shot and read noise, 8-bit clipping and optionally
JPEG. Writes a complete data set in legcal's layout (docs/dataset.md) with the legcal set's
truth.json and truth-limbs.json: the geometry is the same, so the limb truth stays valid.

    scripts/mitsuba/render.py --legcal-set SET --scenes SCENES --style dark-plastic --out OUT

How it works and what differs from legcal's renderer: docs/mitsuba.md.
"""

import argparse
import hashlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

import camera_path

CACHE_VERSION = 1  # bump when the scene translation or the camera path changes

# --------------------------------------------------------------------------------------------
# Styles


@dataclass(frozen=True)
class Style:
    """How one data set looks; every field is independent of legcal's renderer."""

    bars: str = "plastic"  # plastic | metal | glossy
    floor: str = "bright"  # dark | bright | textured
    blur_sigma_px: float = 0.7  # Gaussian PSF of the optics, output pixels
    defocus_radius_px: float = 0.0  # uniform disc (defocus) convolved after the Gaussian
    vignetting: float = 0.25  # relative fall-off at the image corner (cos⁴-like, 0: none)
    electrons_per_level: float = 100.0  # shot noise: variance = signal / this, grey levels²
    read_noise: float = 1.0  # grey levels
    jpeg_quality: int = 0  # 0: PNG
    gamma: float = 1.0  # 1: linear sensor response
    # Exposure: the 99.9th percentile of a set's first photo of each kind at this grey level (a
    # 95th percentile at 200 clipped 4 % of a dark-backdrop photo, most of the bars, at 255).
    white_level: float = 230.0
    spp: int = 2  # Mitsuba samples per pinhole pixel (each with emitter_samples shadow rays)
    zoom: float = 1.5  # pinhole pixels per output pixel (along each axis), at the centre
    max_depth: int = 2  # 2: direct light only (emitter_samples shadow rays per sample, little noise);
    # 3 or more: Mitsuba's path tracer with indirect light (the floor lights the bars from below), noisier
    emitter_samples: int = 4  # shadow rays per camera sample of the direct integrator
    # studio: the two panels and the dim room of lights(); overhead: those and a large even
    # panel above the camera that floods the backdrop (a lab lit for a bright floor)
    lighting: str = "studio"
    # > 0: the leg photos' exposure puts their median grey level (the floor, most of the photo)
    # here, instead of their 99.9th percentile at white_level (held down by joints' highlights)
    floor_level: float = 0.0


STYLES = {
    "dark-plastic": Style(bars="plastic", floor="dark"),
    "bright-textured": Style(bars="plastic", floor="textured"),
    "metal-blur1.3-jpeg90": Style(bars="metal", floor="bright", blur_sigma_px=1.3, jpeg_quality=90),
    # The linear renders of bright-textured (same bars and floor), a blurrier, noisier sensor.
    "blur2-noise3-clutter": Style(
        bars="plastic", floor="textured", blur_sigma_px=2.0, electrons_per_level=100.0 / 9.0, read_noise=3.0
    ),
    # bright-textured and blur2-noise3-clutter lit and exposed for their floor: there the floor
    # falls off to the left from one panel and the exposure is set by the highlights, so the
    # floor's median grey is 38 and the bars are as bright as it (docs/mitsuba.md).
    # spp 8: at 2 the overhead panel's sampling left a grain of 12 grey levels RMS on the lit
    # floor (2.6 at 8, the sensor's noise and the texture included).
    "bright-textured-lit": Style(bars="plastic", floor="textured", lighting="overhead", floor_level=110.0, spp=8),
    "blur2-noise3-clutter-lit": Style(
        bars="plastic",
        floor="textured",
        lighting="overhead",
        floor_level=110.0,
        spp=8,
        blur_sigma_px=2.0,
        electrons_per_level=100.0 / 9.0,
        read_noise=3.0,
    ),
    "glossy-bright": Style(bars="glossy", floor="bright"),
    "metal-textured-jpeg90": Style(bars="metal", floor="textured", jpeg_quality=90),
}


def style_of(name, overrides):
    """The named style with `key=value` overrides applied."""
    if name not in STYLES:
        sys.exit(f"render.py: unknown style {name!r}; choose one of {', '.join(STYLES)}")
    style = STYLES[name]
    fields = {}
    for item in overrides:
        key, _, value = item.partition("=")
        if not hasattr(style, key):
            sys.exit(f"render.py: --set {item}: the style has no field {key!r}")
        kind = type(getattr(style, key))
        fields[key] = kind(value)
    return replace(style, **fields)


# --------------------------------------------------------------------------------------------
# Textures of our own (not legcal's value noise)


def board_texture(cols, rows, texels_per_square=32, dark=0.05, light=0.85):
    """The printed board in the rectangle |x| ≤ (cols+3)/2·square, |y| ≤ (rows+3)/2·square:
    squares a ∈ [−1, cols], b ∈ [−1, rows] (docs/dataset.md's parity: ⌊a⌋+⌊b⌋ even is dark),
    a light margin around. Row index grows with the plane's y, column with its x."""
    t = texels_per_square
    a = -2.0 + (np.arange((cols + 3) * t) + 0.5) / t
    b = -2.0 + (np.arange((rows + 3) * t) + 0.5) / t
    fa, fb = np.floor(a)[None, :], np.floor(b)[:, None]
    inside = (fa >= -1) & (fa < cols) & (fb >= -1) & (fb < rows)
    dark_square = ((fa + fb) % 2 == 0) & inside
    return np.where(dark_square, dark, light).astype(np.float32)


def floor_texture(kind, rng, size=2048):
    """A floor albedo map over 10 m × 10 m: `dark` a black lab backdrop with faint mottling,
    `bright` a light sheet with faint mottling, `textured` strong blotches, tiles and streaks."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size * 10.0  # metres
    mottle = np.zeros_like(x)
    for k in range(6):  # random sinusoid sums: smooth, no lattice (unlike value noise)
        freq = rng.uniform(2.0, 12.0)
        angle = rng.uniform(0, math.pi)
        phase = rng.uniform(0, 2 * math.pi)
        mottle += np.sin(freq * (x * math.cos(angle) + y * math.sin(angle)) + phase) / 6.0
    if kind == "dark":
        albedo = 0.05 + 0.015 * mottle
    elif kind == "bright":
        albedo = 0.8 + 0.04 * mottle
    elif kind == "wall":  # behind the board photos' boards
        albedo = 0.35 + 0.03 * mottle
    elif kind == "textured":
        albedo = 0.62 + 0.15 * mottle
        # Blotches: random discs of random albedo, 1–8 cm.
        for _ in range(2500):
            cx, cy = rng.uniform(0, 10, 2)
            radius = rng.uniform(0.01, 0.08)
            i0, i1 = int((cy - radius) / 10 * size), int((cy + radius) / 10 * size) + 1
            j0, j1 = int((cx - radius) / 10 * size), int((cx + radius) / 10 * size) + 1
            i0, j0 = max(i0, 0), max(j0, 0)
            patch = (x[i0:i1, j0:j1] - cx) ** 2 + (y[i0:i1, j0:j1] - cy) ** 2 < radius**2
            albedo[i0:i1, j0:j1][patch] = rng.uniform(0.15, 0.9)
        # Tile joints every 30 cm, 4 mm wide, dark.
        joint = (np.mod(x, 0.3) < 0.004) | (np.mod(y, 0.3) < 0.004)
        albedo[joint] = 0.12
    else:
        raise ValueError(kind)
    return np.clip(albedo, 0.01, 0.95).astype(np.float32)


# --------------------------------------------------------------------------------------------
# The scene in Mitsuba


def matrix(m):
    return mi.ScalarTransform4f(np.array(m, dtype=np.float64).tolist())


def bitmap_texture(array, nearest):
    return {
        "type": "bitmap",
        "bitmap": mi.Bitmap(array[:, :, None]),
        "raw": True,
        "filter_type": "nearest" if nearest else "bilinear",
        "wrap_mode": "clamp",
    }


def material(role, albedo, style, surface=None, textures=None):
    """Mitsuba BSDF of one object."""
    if surface is not None and surface["kind"] == "checker":
        key = (surface["cols"], surface["rows"])
        if key not in textures:
            textures[key] = bitmap_texture(board_texture(*key), nearest=True)
        # Printed paper: a matte diffuse print under a slightly rough coat.
        return {"type": "diffuse", "reflectance": textures[key]}
    if role == "bar":
        if style.bars == "metal":
            return {"type": "roughconductor", "material": "Al", "distribution": "ggx", "alpha": 0.25}
        if style.bars == "glossy":
            return {
                "type": "roughplastic",
                "distribution": "ggx",
                "alpha": 0.05,
                "diffuse_reflectance": {"type": "rgb", "value": [0.55, 0.55, 0.55]},
            }
        return {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": 0.2,
            "diffuse_reflectance": {"type": "rgb", "value": [0.7, 0.68, 0.65]},
        }
    if role == "joint":
        return {"type": "roughconductor", "material": "Cr", "distribution": "ggx", "alpha": 0.3}
    if role == "mechanism":
        return {
            "type": "roughplastic",
            "distribution": "beckmann",
            "alpha": 0.3,
            "diffuse_reflectance": {"type": "rgb", "value": [albedo * 0.8] * 3},
        }
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}}


FLOOR_HALF = 5.0  # m: the floor texture's rectangle


def shape_dict(record, bsdf):
    shape = record["shape"]
    kind = shape["kind"]
    if kind == "cylinder":
        return {"type": "cylinder", "p0": shape["a"], "p1": shape["b"], "radius": shape["radius"], "bsdf": bsdf}
    if kind == "sphere":
        return {
            "type": "sphere",
            "to_world": mi.ScalarTransform4f().translate(shape["centre"]).scale(shape["radius"]),
            "bsdf": bsdf,
        }
    if kind == "cuboid":
        return {"type": "cube", "to_world": matrix(shape["cam_from_box"]) @ mi.ScalarTransform4f().scale(shape["half"]), "bsdf": bsdf}
    if kind == "plane":
        half = shape["half"] or [FLOOR_HALF, FLOOR_HALF]
        return {
            "type": "rectangle",
            "to_world": matrix(shape["cam_from_plane"]) @ mi.ScalarTransform4f().scale([half[0], half[1], 1.0]),
            # Seen from either side (the wall's and some boards' z axes point away from the camera).
            "bsdf": {"type": "twosided", "material": bsdf},
        }
    raise ValueError(kind)


def lights(style):
    """Two area lights of our own, camera frame (x right, y down, z forward), neither in view: a
    softbox (60 cm) up-left of the camera, warm, and a larger cool panel (1 m) low on the right
    that floods the floor and grazes the bars; plus a dim room. With `style.lighting` overhead,
    also a 2 m panel 1.2 m above the camera aimed at the backdrop, which it lights evenly."""
    T = mi.ScalarTransform4f
    extra = {}
    if style.lighting == "overhead":
        extra["overhead"] = {
            "type": "rectangle",
            "to_world": T().look_at(origin=[0.0, -1.2, 0.0], target=[0.0, 0.2, 2.35], up=[0, 0, 1]) @ T().scale(1.0),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [6.0, 6.0, 6.0]}},
        }
    elif style.lighting != "studio":
        raise ValueError(f"lighting {style.lighting!r}: studio or overhead")
    return {
        **extra,
        "key": {
            "type": "rectangle",
            "to_world": T().look_at(origin=[-0.55, -0.35, -0.15], target=[0.0, 0.0, 1.6], up=[0, -1, 0]) @ T().scale(0.3),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [32.0, 30.0, 27.0]}},
        },
        "floor": {
            "type": "rectangle",
            "to_world": T().look_at(origin=[1.9, 0.3, 1.3], target=[0.0, 0.0, 2.35], up=[0, -1, 0]) @ T().scale(0.5),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [16.0, 17.0, 19.0]}},
        },
        "room": {"type": "constant", "radiance": {"type": "rgb", "value": [0.04, 0.04, 0.04]}},
    }


def scene_dict(scene, style, pinhole, spp, seed, floor_bitmap, textures):
    objects = {}
    for k, record in enumerate(scene["objects"]):
        role, surface = record["role"], record["surface"]
        if role in ("floor", "wall"):
            bsdf = {"type": "diffuse", "reflectance": floor_bitmap}
        else:
            albedo = surface.get("albedo", 0.5)
            bsdf = material(role, albedo, style, surface, textures)
        objects[f"o{k:03d}_{role}"] = shape_dict(record, bsdf)
    return {
        "type": "scene",
        "integrator": (
            {"type": "direct", "emitter_samples": style.emitter_samples, "bsdf_samples": 1, "hide_emitters": True}
            if style.max_depth <= 2
            else {"type": "path", "max_depth": style.max_depth, "hide_emitters": True}
        ),
        "sensor": camera_path.mitsuba_sensor(mi, pinhole, spp, seed),
        **lights(style),
        **objects,
    }


# --------------------------------------------------------------------------------------------
# The sensor after the optics


def gaussian_kernel(sigma):
    radius = max(1, int(math.ceil(4 * sigma)))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def blur(image, sigma, defocus_radius):
    import cv2

    if sigma > 0:
        k = gaussian_kernel(sigma)
        image = cv2.sepFilter2D(image, cv2.CV_64F, k, k, borderType=cv2.BORDER_REFLECT)
    if defocus_radius > 0:
        r = int(math.ceil(defocus_radius))
        y, x = np.mgrid[-r : r + 1, -r : r + 1]
        disc = (x**2 + y**2 <= defocus_radius**2).astype(np.float64)
        image = cv2.filter2D(image, cv2.CV_64F, disc / disc.sum(), borderType=cv2.BORDER_REFLECT)
    return image


def sensor(linear, style, camera, gain, rng):
    """Grey levels: exposure, PSF, vignetting, gamma, shot and read noise, 8 bits."""
    h, w = linear.shape
    image = linear * gain
    # The optics' PSF, less the blur the pinhole render and the remap already put in.
    extra = style.blur_sigma_px**2 - camera_path.pipeline_blur_sigma_px(style.zoom) ** 2
    image = blur(image, math.sqrt(max(extra, 0.0)), style.defocus_radius_px)
    if style.vignetting > 0:
        y, x = np.mgrid[0:h, 0:w]
        r2 = ((x - camera["cx"]) ** 2 + (y - camera["cy"]) ** 2) / (camera["cx"] ** 2 + camera["cy"] ** 2)
        image *= 1.0 - style.vignetting * r2
    if style.gamma != 1.0:
        image = 255.0 * np.clip(image / 255.0, 0, None) ** (1.0 / style.gamma)
    variance = np.clip(image, 0, None) / style.electrons_per_level if style.electrons_per_level > 0 else 0
    variance = variance + style.read_noise**2
    image = image + rng.standard_normal(image.shape) * np.sqrt(variance)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# The data set


def write_image(path, pixels, quality):
    import cv2

    if quality:
        ok = cv2.imwrite(path, pixels, [cv2.IMWRITE_JPEG_QUALITY, quality])
    else:
        ok = cv2.imwrite(path, pixels)
    if not ok:
        sys.exit(f"render.py: cannot write {path}")


def numbers_of(text):
    """1-3,6 → [1, 2, 3, 6]."""
    out = []
    for part in filter(None, text.split(",")):
        low, _, high = part.partition("-")
        out.extend(range(int(low), int(high or low) + 1))
    return out


def renamed(image, quality):
    return os.path.splitext(image)[0] + ".jpg" if quality else image


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--legcal-set", required=True, help="data set written by legcal simulate")
    parser.add_argument("--scenes", required=True, help="its --export-scenes folder")
    parser.add_argument("--style", required=True, help=", ".join(STYLES))
    parser.add_argument("--out", required=True, help="output data set folder (replaced)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a style field")
    parser.add_argument("--only", type=int, default=0, help="render only the first N leg and N board photos")
    parser.add_argument("--variant", default="llvm_ad_rgb")
    parser.add_argument("--legs", help="leg photos to render, by row of legs.csv: e.g. 1-3,6-8")
    parser.add_argument("--boards", help="board photos to render, by number: e.g. 1-26, or '' for none")
    parser.add_argument("--true-camera", action="store_true", help="also write camera.json, the true camera with zero std")
    parser.add_argument("--reverse", action="store_true", help="render the photos last first (same output)")
    parser.add_argument("--cache", default="", help="folder of linear renders to reuse (e.g. target/mitsuba-cache)")
    args = parser.parse_args()

    global mi
    import mitsuba as mi

    mi.set_variant(args.variant)
    style = style_of(args.style, args.set)
    # One random stream per purpose, so that a photo's render does not depend on the others'.
    floor_bitmap = bitmap_texture(floor_texture(style.floor, np.random.default_rng([args.seed, 1])), nearest=False)
    wall_bitmap = bitmap_texture(floor_texture("wall", np.random.default_rng([args.seed, 2])), nearest=False)
    textures = {}

    staging = args.out.rstrip("/") + ".partial"
    shutil.rmtree(staging, ignore_errors=True)
    os.makedirs(os.path.join(staging, "legs"))
    os.makedirs(os.path.join(staging, "camera"))

    import csv

    with open(os.path.join(args.legcal_set, "legs.csv")) as f:
        rows = list(csv.DictReader(f))
    leg_images = [r["image"] for r in rows]
    board_images = sorted("camera/" + n for n in os.listdir(os.path.join(args.legcal_set, "camera")))
    if args.only:
        leg_images, board_images = leg_images[: args.only], board_images[: args.only]
        rows = rows[: args.only]
    if args.legs:
        keep = set(numbers_of(args.legs))
        rows = [r for k, r in enumerate(rows, start=1) if k in keep]
        leg_images = [r["image"] for r in rows]
    if args.boards is not None:
        keep = set(numbers_of(args.boards))
        board_images = [b for k, b in enumerate(board_images, start=1) if k in keep]

    timings = []
    gains = {}
    paths = {}
    photos = list(enumerate(leg_images + board_images))
    # The first photo of each kind sets its exposure, so it goes first whatever the order.
    firsts = [p for p in photos[: len(leg_images)][:1] + photos[len(leg_images) :][:1]]
    rest = [p for p in photos if p not in firsts]
    if args.reverse:  # e.g. a second process on the same cache meets the first in the middle
        rest.reverse()
    for index, image in firsts + rest:
        kind = image.split("/")[0]
        with open(os.path.join(args.scenes, os.path.splitext(image)[0] + ".json")) as f:
            scene = json.load(f)
        camera = scene["camera"]
        start = time.time()
        def path_of(camera):  # built on the first cache miss only (a few seconds)
            key = json.dumps(camera, sort_keys=True)
            if key not in paths:
                paths[key] = camera_path.CameraPath(camera, style.zoom)
            return paths[key]

        backdrop = floor_bitmap if kind == "legs" else wall_bitmap
        render_seed = args.seed * 100003 + index
        # What the linear image depends on: photos that agree on it (the board photos of sets
        # that differ in the leg photos' style or the sensor only) are rendered once.
        looks = {"bars": style.bars, "floor": style.floor} if kind == "legs" else {}
        if style.lighting != "studio":  # (the studio's photos keep their cache keys)
            looks["lighting"] = style.lighting
        key = hashlib.sha256(
            json.dumps([scene, looks, style.spp, style.zoom, style.max_depth, style.emitter_samples, render_seed, args.variant, mi.__version__, CACHE_VERSION]).encode()
        ).hexdigest()[:20]
        cached = os.path.join(args.cache, key + ".npy") if args.cache else None
        if cached and os.path.exists(cached):
            linear = np.load(cached)
        else:
            path = path_of(camera)
            mscene = mi.load_dict(scene_dict(scene, style, path.pinhole, style.spp, render_seed, backdrop, textures))
            rgb = np.array(mi.render(mscene, spp=style.spp), dtype=np.float64)
            radiance = rgb @ np.array([0.2126, 0.7152, 0.0722])
            linear = path.distort(radiance)
            if cached:
                os.makedirs(args.cache, exist_ok=True)
                np.save(cached + ".tmp.npy", linear.astype(np.float32))
                os.replace(cached + ".tmp.npy", cached)
            linear = linear.astype(np.float32).astype(np.float64)
        if kind not in gains:  # one exposure per kind of photo, from its first photo
            if kind == "legs" and style.floor_level > 0:
                gains[kind] = style.floor_level / max(np.median(linear), 1e-9)
            else:
                gains[kind] = style.white_level / max(np.percentile(linear, 99.9), 1e-9)
        pixels = sensor(linear, style, camera, gains[kind], np.random.default_rng([args.seed, 3, index]))
        write_image(os.path.join(staging, renamed(image, style.jpeg_quality)), pixels, style.jpeg_quality)
        timings.append(time.time() - start)
        print(f"{image}: {timings[-1]:.1f} s", file=sys.stderr, flush=True)

    # The files of the data set: legcal's, with the image names changed when they are JPEG.
    q = style.jpeg_quality
    with open(os.path.join(staging, "legs.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["image", "q1", "q2", "q3", "q4", "set"])
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, "image": renamed(r["image"], q)})
    with open(os.path.join(args.legcal_set, "truth-limbs.json")) as f:
        limbs = json.load(f)
    limbs["photos"] = [dict(p, image=renamed(p["image"], q)) for p in limbs["photos"] if p["image"] in leg_images]
    with open(os.path.join(staging, "truth-limbs.json"), "w") as f:
        json.dump(limbs, f)
    if args.true_camera:
        with open(os.path.join(args.legcal_set, "truth.json")) as f:
            true_camera = json.load(f)["camera"]
        zero = {"fx": 0.0, "fy": 0.0, "cx": 0.0, "cy": 0.0, "dist": [0.0] * len(true_camera["dist"])}
        with open(os.path.join(staging, "camera.json"), "w") as f:
            json.dump(dict(true_camera, rms_px=0.0, std=zero), f, indent=1)
    for name in ("i4.toml", "truth.json", "straightness.csv"):
        source = os.path.join(args.legcal_set, name)
        if os.path.exists(source):
            shutil.copy(source, os.path.join(staging, name))
    command = " ".join(["scripts/mitsuba/render.py"] + sys.argv[1:])
    with open(os.path.join(staging, "README.md"), "w") as f:
        f.write(
            f"# I4 data set rendered by Mitsuba {mi.__version__} ({args.variant}), style `{args.style}`\n\n"
            f"The geometry, encoders, truth.json and truth-limbs.json are those of the legcal set "
            f"`{args.legcal_set}`; the images are Mitsuba's (docs/mitsuba.md). Style: {style}.\n"
            f"{len(leg_images)} leg photos, {len(board_images)} board photos, "
            f"{np.mean(timings):.1f} s per photo.\n\nMade by:\n\n    {command}\n"
        )
    if not board_images:
        os.rmdir(os.path.join(staging, "camera"))
    shutil.rmtree(args.out, ignore_errors=True)
    os.rename(staging, args.out)
    print(
        f"wrote {len(leg_images)} leg photos and {len(board_images)} board photos to {args.out}: "
        f"{np.mean(timings):.1f} s per photo (spp {style.spp}, zoom {style.zoom})",
        file=sys.stderr,
    )


if __name__ == "__main__":
    main()
