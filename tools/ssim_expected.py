#!/usr/bin/env python3
"""Writes tests/data/metrics/pair.json: a fixed pair of small linear-RGB images and the metrics that
docs/metrics.md defines for them, computed with scikit-image (the SSIM) and numpy (the rest), so that
tests/metrics.rs can check `sylva::metrics::compare` against an independent implementation.

Run once (the output is committed):  python3 -m venv /tmp/v && /tmp/v/bin/pip install scikit-image
then  /tmp/v/bin/python tools/ssim_expected.py
"""
import json
import pathlib

import numpy as np
import skimage
from skimage.metrics import structural_similarity

W, H = 32, 24
rng = np.random.RandomState(20180)

# A: smooth colour gradients plus a bright disc and a few dark stripes (HDR values above 1 included).
y, x = np.mgrid[0:H, 0:W].astype(np.float64)
a = np.stack([0.05 + 0.4 * x / W, 0.1 + 0.3 * y / H, 0.2 + 0.1 * np.sin(x / 3.0) ** 2], axis=-1)
disc = (x - 20.0) ** 2 + (y - 9.0) ** 2 < 30.0
a[disc] *= 6.0
a[:, 5:7] *= 0.1
# B (the reference): A blurred a little, with noise and a shifted disc.
b = a.copy()
b[1:-1, 1:-1] = 0.5 * a[1:-1, 1:-1] + 0.125 * (a[:-2, 1:-1] + a[2:, 1:-1] + a[1:-1, :-2] + a[1:-1, 2:])
b *= 1.0 + 0.15 * rng.standard_normal(b.shape)
b = np.abs(b)
b[(x - 17.0) ** 2 + (y - 12.0) ** 2 < 12.0] += 0.8
a = a.astype(np.float32).astype(np.float64)
b = b.astype(np.float32).astype(np.float64)


def luminance(img):
    return 0.2126 * img[..., 0] + 0.7152 * img[..., 1] + 0.0722 * img[..., 2]


def srgb(c):
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


exposure = 0.18 / luminance(b).mean()
da = srgb(np.clip(a * exposure, 0.0, 1.0))
db = srgb(np.clip(b * exposure, 0.0, 1.0))
rmse = float(np.sqrt(np.mean((da - db) ** 2)))
ssim = float(
    structural_similarity(
        luminance(da),
        luminance(db),
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
        data_range=1.0,
    )
)
relative_rmse = float(np.sqrt(np.sum((a - b) ** 2) / np.sum(b ** 2)))

out = {
    "generator": "tools/ssim_expected.py",
    "scikit_image": skimage.__version__,
    "width": W,
    "height": H,
    "a": [float(v) for v in a.reshape(-1)],
    "b": [float(v) for v in b.reshape(-1)],
    "exposure": float(exposure),
    "rmse": rmse,
    "ssim": ssim,
    "relative_rmse": relative_rmse,
}
path = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data" / "metrics" / "pair.json"
path.parent.mkdir(parents=True, exist_ok=True)
path.write_text(json.dumps(out) + "\n")
print(f"{path}: exposure {exposure:.6f}, rmse {rmse:.6f}, ssim {ssim:.6f}, relative_rmse {relative_rmse:.6f}")
