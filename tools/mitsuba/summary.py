#!/usr/bin/env python3
"""Markdown summary of a tools/mitsuba/compare.sh run (reads the run's folder).

Usage: python3 tools/mitsuba/summary.py RUN_DIR SPP HI_SPP THROUGHPUT_SPP REPS

RUN_DIR holds, for N in {SPP, HI_SPP} and seeds s: `ref_N_s.exr/.json` (`sylva reference
--json`), `mi_N_s.exr/.json` (render_export.py --json), `cmp_A__B.json` (`sylva compare A B
--json`), the component renders `ref_sun|sky_SPP_s.exr`, `mi_sun|sky_SPP_s.exr`,
`mi_raw_SPP_1.exr` (Mitsuba with the exported sky as it is), the direct-only renders
`ref_direct_HI_s`, `mi_direct_HI_s` and the closed-form ground scene
`ground/` (`gref.exr`, `gmi.exr`, `export/scene.json`), and the throughput renders
`thr_ref_k.json`, `thr_mi_k.json` (k = 1 … REPS).

Besides the project's metrics (RMSE / SSIM / relative RMSE of `sylva compare`), it prints mean
radiance ratios Mitsuba / sylva over the image and over its thirds (top: mostly sky; middle:
crowns, trunks, horizon; bottom: ground), with a 1σ error from the seed-to-seed differences: a
bias shows there long before it shows in an RMSE.
"""

import json
import math
import os
import sys

import numpy as np

os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
import mitsuba as mi  # noqa: E402  (only for its EXR reader)

mi.set_variant("scalar_rgb")

run, spp, hi, tspp, reps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])


def p(name):
    return os.path.join(run, name)


def exr(name):
    return np.array(mi.Bitmap(p(name + ".exr")), dtype=np.float64)[..., :3]


def js(name):
    with open(p(name + ".json")) as f:
        return json.load(f)


def lum(x):
    return 0.2126 * x[..., 0] + 0.7152 * x[..., 1] + 0.0722 * x[..., 2]


def cmp(a, b):
    return js(f"cmp_{a}__{b}")


print(f"## Mitsuba 3 vs `sylva reference` — default forest, {exr(f'ref_{spp}_1').shape[1]}×{exr(f'ref_{spp}_1').shape[0]}\n")

# --- Throughput -------------------------------------------------------------------------------
print(f"### Throughput ({reps} alternating pairs, back to back, {tspp} spp)\n")
print("| renderer | seconds (min / median) | samples/s (at min) | rays/s (at min) | rays per sample | threads |")
print("|---|---|---|---|---|---|")
tr_ = [js(f"thr_ref_{k}") for k in range(1, reps + 1)]
tm_ = [js(f"thr_mi_{k}") for k in range(1, reps + 1)]
ts = sorted(r["stats"]["seconds"] for r in tr_)
tmi = sorted(m["seconds"] for m in tm_)
r0 = min(tr_, key=lambda r: r["stats"]["seconds"])
samples = r0["image"]["width"] * r0["image"]["height"] * tspp
print(f"| sylva reference | {ts[0]:.2f} / {ts[len(ts) // 2]:.2f} | {samples / ts[0]:,.0f} | {r0['stats']['rays_per_second']:,.0f} | {r0['stats']['rays'] / samples:.2f} | {os.cpu_count()} (rayon) |")
m0 = tm_[0]
print(f"| {m0['renderer']} | {tmi[0]:.2f} / {tmi[len(tmi) // 2]:.2f} | {samples / tmi[0]:,.0f} | – | – | {m0['threads']} |")
print(
    f"\nMitsuba / sylva samples per second: {ts[0] / tmi[0]:.2f} × (min times), "
    f"{ts[len(ts) // 2] / tmi[len(tmi) // 2]:.2f} × (medians). seconds: sylva's tracing time (BVH "
    "build excluded); Mitsuba's `mi.render` time after a 1-spp warm-up render (JIT compilation and "
    "scene loading / BVH build excluded). A sample is one camera path. sylva counts camera, bounce "
    "and shadow rays (sun and sky, every vertex); Mitsuba does not count rays.\n"
)

# --- Noise floors and agreement -------------------------------------------------------------
print("### Agreement (metrics of `sylva compare A B`, B the reference)\n")
print("| A | B | RMSE | SSIM | relative RMSE | RMSE expected from noise alone |")
print("|---|---|---|---|---|---|")
nr = cmp(f"ref_{spp}_2", f"ref_{spp}_1")
nm = cmp(f"mi_{spp}_2", f"mi_{spp}_1")
var_r = nr["rmse"] ** 2 / 2  # per-image noise variance (display values) of one render at spp
var_m = nm["rmse"] ** 2 / 2


def row(a, b, expect=None):
    c = cmp(a, b)
    e = f"{expect:.4f}" if expect is not None else "–"
    print(f"| `{a}` | `{b}` | {c['rmse']:.4f} | {c['ssim']:.4f} | {c['relative_rmse']:.4f} | {e} |")


row(f"ref_{spp}_2", f"ref_{spp}_1", math.sqrt(2 * var_r))
row(f"mi_{spp}_2", f"mi_{spp}_1", math.sqrt(2 * var_m))
row(f"mi_{spp}_1", f"ref_{spp}_1", math.sqrt(var_r + var_m))
row(f"mi_{spp}_2", f"ref_{spp}_2", math.sqrt(var_r + var_m))
row(f"ref_{spp}_1", f"mi_{spp}_1", math.sqrt(var_r + var_m))
k = spp / hi
row(f"ref_{hi}_2", f"ref_{hi}_1", math.sqrt(2 * var_r * k))
row(f"mi_{hi}_2", f"mi_{hi}_1", math.sqrt(2 * var_m * k))
row(f"mi_{hi}_1", f"ref_{hi}_1", math.sqrt((var_r + var_m) * k))
row(f"mi_{hi}_2", f"ref_{hi}_2", math.sqrt((var_r + var_m) * k))
if os.path.exists(p(f"cmp_mi_{hi}_1__ref_{hi}_2.json")):
    row(f"mi_{hi}_1", f"ref_{hi}_2", math.sqrt((var_r + var_m) * k))
if os.path.exists(p(f"cmp_mi_raw_{spp}_1__ref_{spp}_1.json")):
    row(f"mi_raw_{spp}_1", f"ref_{spp}_1", math.sqrt(var_r + var_m))
print(
    f"\nExpected from noise alone: the seed-to-seed RMSE at {spp} spp gives each renderer's noise "
    f"variance (RMSE²/2); variances add, and scale as 1/spp for the {hi}-spp pair (an estimate: "
    "the display transform clamps and is not linear). An RMSE well above it is a bias.\n"
)

# --- Efficiency ------------------------------------------------------------------------------
# Time per image at `spp`, from the throughput medians (the noise renders themselves may have
# shared the machine with other work).
tr = ts[len(ts) // 2] * spp / tspp
tm = tmi[len(tmi) // 2] * spp / tspp
rel_r = cmp(f"ref_{spp}_2", f"ref_{spp}_1")["relative_rmse"] ** 2 / 2
rel_m = cmp(f"mi_{spp}_2", f"mi_{spp}_1")["relative_rmse"] ** 2 / 2
print("### Noise per unit time\n")
print("| renderer | noise variance at equal spp (display RMSE², relative RMSE²) | time at equal spp | time to equal noise (relative to sylva) |")
print("|---|---|---|---|")
print(f"| sylva reference | 1 ×, 1 × | 1 × ({tr:.2f} s) | 1 × |")
print(
    f"| Mitsuba 3 | {var_m / var_r:.2f} ×, {rel_m / rel_r:.2f} × | {tm / tr:.2f} × ({tm:.2f} s) | "
    f"{var_m * tm / (var_r * tr):.2f} × (display), {rel_m * tm / (rel_r * tr):.2f} × (linear) |"
)
print(
    f"\nTime at equal spp from the throughput medians (scaled to {spp} spp). Time to equal noise = "
    "variance × time per image (variance ∝ 1/spp): how much longer Mitsuba needs than sylva for the "
    "same noise.\n"
)

# --- Mean radiance ratios --------------------------------------------------------------------
print(f"### Mean radiance, Mitsuba / sylva (luminance; ±1σ from the seed pairs at {spp} spp)\n")
a1, a2, b1, b2 = exr(f"mi_{spp}_1"), exr(f"mi_{spp}_2"), exr(f"ref_{spp}_1"), exr(f"ref_{spp}_2")
h = a1.shape[0]
rr = np.arange(h)[:, None] * np.ones(a1.shape[:2])
regions = {
    "whole image": np.ones(a1.shape[:2], bool),
    "top third": rr < h / 3,
    "middle third": (rr >= h / 3) & (rr < 2 * h / 3),
    "bottom third": rr >= 2 * h / 3,
}


def ratio(a1, a2, b1, b2, m):
    """Mean-luminance ratio of (a1 + a2)/2 to (b1 + b2)/2 over mask m, and its 1σ (from the
    seed differences; either pair may be a single image given twice, then it adds no error)."""
    la, lb = lum((a1 + a2) / 2)[m].mean(), lum((b1 + b2) / 2)[m].mean()
    n = m.sum()
    sa = np.std(lum(a1)[m] - lum(a2)[m]) / 2 / math.sqrt(n)
    sb = np.std(lum(b1)[m] - lum(b2)[m]) / 2 / math.sqrt(n)
    return la / lb, math.hypot(sa / lb, sb * la / lb**2)


print("| region | total | total, raw exported sky | direct sun | direct sky | indirect |")
print("|---|---|---|---|---|---|")
raw = exr(f"mi_raw_{spp}_1") if os.path.exists(p(f"mi_raw_{spp}_1.exr")) else None
comp = all(
    os.path.exists(p(f"{x}.exr"))
    for s in (1, 2)
    for x in (f"ref_sun_{spp}_{s}", f"ref_sky_{spp}_{s}", f"mi_sun_{spp}_{s}", f"mi_sky_{spp}_{s}",
              f"ref_direct_{hi}_{s}", f"mi_direct_{hi}_{s}", f"ref_{hi}_{s}", f"mi_{hi}_{s}")
)
if comp:
    rs = [exr(f"ref_sun_{spp}_{s}") for s in (1, 2)]
    rk = [exr(f"ref_sky_{spp}_{s}") for s in (1, 2)]
    ms = [exr(f"mi_sun_{spp}_{s}") for s in (1, 2)]
    mk = [exr(f"mi_sky_{spp}_{s}") for s in (1, 2)]
    # Indirect: total − direct at HI spp (independent renders of the same seed).
    ri = [exr(f"ref_{hi}_{s}") - exr(f"ref_direct_{hi}_{s}") for s in (1, 2)]
    mind = [exr(f"mi_{hi}_{s}") - exr(f"mi_direct_{hi}_{s}") for s in (1, 2)]
for name, m in regions.items():
    t, te = ratio(a1, a2, b1, b2, m)
    cells = [f"{t:.4f} ± {te:.4f}"]
    if raw is not None:
        r, _ = ratio(raw, raw, b1, b2, m)
        cells.append(f"{r:.4f}")
    else:
        cells.append("–")
    if comp:
        for a, b in ((ms, rs), (mk, rk), (mind, ri)):
            r, re = ratio(a[0], a[1], b[0], b[1], m)
            cells.append(f"{r:.4f} ± {re:.4f}")
    else:
        cells += ["–"] * 3
    print(f"| {name} | " + " | ".join(cells) + " |")
print(
    f"\nTotal: {spp} spp. Components: seeds 1 and 2 of each; direct sun / sky at {spp} spp: "
    "sylva's `--component sun|sky --max-depth 1`, Mitsuba's `--lights sun|sky --max-depth 1`; "
    f"indirect at {hi} spp: total − direct (`--max-depth 1`) on each side. 'raw exported sky': "
    "Mitsuba given the export's sky image as it is (`--raw-sky`), one render.\n"
)

# --- Closed form -----------------------------------------------------------------------------
gdir = p("ground")
if os.path.exists(os.path.join(gdir, "gref.exr")):
    with open(os.path.join(gdir, "export", "scene.json")) as f:
        g = json.load(f)
    alb = np.array(g["materials"]["ground"]["albedo"])
    e = np.array(g["sun"]["irradiance"])
    sin_el = g["sun"]["direction"][1]
    L = np.array(g["sky"]["radiance"])
    want = alb * (L + e * sin_el / math.pi)
    print("### Closed form: bare ground (no trees), uniform sky L, sun E\n")
    print(f"Ground radiance a·(L + E·sin(elevation)/π) = {want.round(5).tolist()} (bottom quarter of the image, all ground).\n")
    print("| renderer | mean RGB | ratio to closed form (G) |")
    print("|---|---|---|")
    for label, f in (("sylva reference", "gref"), ("Mitsuba 3", "gmi")):
        img = np.array(mi.Bitmap(os.path.join(gdir, f + ".exr")), dtype=np.float64)[..., :3]
        q = img[int(img.shape[0] * 0.75):].reshape(-1, 3).mean(0)
        print(f"| {label} | {q.round(5).tolist()} | {q[1] / want[1]:.4f} |")
    print()
