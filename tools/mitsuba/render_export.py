#!/usr/bin/env python3
"""Render a `sylva-export/1` folder (docs/export.md) with Mitsuba 3 on the CPU.

Purpose: an independent renderer for cross-checking `sylva reference` (issue 4). The export's
scene is rebuilt as the equivalent Mitsuba 3 scene:

- camera: `perspective`, the same eye / target / up, vertical field of view and resolution, a box
  pixel filter (sylva jitters each sample uniformly inside its pixel);
- meshes: the exported world-space OBJ files as they are;
  - leaves: a two-sided diffuse reflector *and* diffuse transmitter (`sylva_leaf`, a small
    Python BSDF registered below; Mitsuba 3 has no diffuse-transmission plugin), flat (face)
    normals as sylva shades leaves with the leaf's flat normal; alpha-cut leaves are wrapped in
    a `mask` BSDF whose opacity is the leaf alpha texture thresholded at 0.5 (0 or 1 per texel,
    nearest-texel lookup), so the cut is the binary one sylva uses, not a stochastic blend;
  - bark and ground: `twosided` `diffuse` with the exported albedo (Mitsuba's smooth vertex
    normals, recomputed from the OBJ's shared vertices, on bark);
- sun: `directional` with the exported irradiance, travelling along −direction;
- sky: `envmap` of the exported equirect image (the equirect mapping of docs/lighting.md "Sky" is Mitsuba's: checked by
  `tools/mitsuba/selftest.py`); a uniform sky becomes an envmap that is the radiance above the
  horizon and zero below it (sylva's sky is zero below the horizon; a `constant` emitter is not);
- integrator: `volpath` (with no media it is a path tracer; unlike `path` it lets shadow rays
  pass through the mask's cut-away texels — `path` treats masked surfaces as opaque for shadow
  rays), max depth = sylva's `--max-depth` surface vertices (+1: Mitsuba counts the camera
  segment), Russian roulette from the fourth vertex as in sylva.

The output EXR is linear radiance in the export's units (the same as `sylva reference --out X.exr`).
With `--json` one JSON object is printed: load and render seconds, spp, and samples per second
(Mitsuba does not count rays; a "sample" is one camera path, the same unit on both sides:
width × height × spp).

Usage:
  python3 tools/mitsuba/render_export.py EXPORT_DIR --out mitsuba.exr [--spp 64] [--seed 0]
      [--max-depth 64] [--variant llvm_ad_rgb] [--warmup] [--json]

Needs the `mitsuba` and `numpy` PyPI packages (tools/mitsuba/setup makes a venv). The LLVM
variants need a libLLVM that Dr.Jit can use (LLVM 15 fails on Mitsuba 3.9 kernels with
"Cannot select ... fminimum"; tools/mitsuba/setup installs libllvm19): set DRJIT_LIBLLVM_PATH, or
the newest /usr/lib/x86_64-linux-gnu/libLLVM-*.so is picked.
"""

import argparse
import glob
import json
import math
import os
import re
import sys
import time


def _pick_libllvm():
    """Point Dr.Jit at the newest system libLLVM unless DRJIT_LIBLLVM_PATH is set."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return
    found = []
    for p in glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM-*.so*") + glob.glob(
        "/usr/lib/llvm-*/lib/libLLVM*.so*"
    ):
        m = re.search(r"(?:libLLVM-|llvm-)(\d+)", p)
        if m:
            found.append((int(m.group(1)), p))
    if found:
        os.environ["DRJIT_LIBLLVM_PATH"] = max(found)[1]


# ---------------------------------------------------------------------------------------------
# The leaf BSDF: two-sided Lambertian reflection ρ_r (back to the side the light came from) and
# Lambertian transmission ρ_t (to the other side), as sylva's (docs/lighting.md, src/reference).
# ---------------------------------------------------------------------------------------------


def register_leaf_bsdf(mi, dr):
    def luminance(c):
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    class SylvaLeaf(mi.BSDF):
        """`sylva_leaf`: properties `reflectance` and `transmittance` (RGB lists as strings
        "r,g,b"). Samples reflection or transmission with probability proportional to the lobes'
        luminance, then a cosine-weighted direction on the chosen side."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            r = [float(x) for x in props["reflectance"].split(",")]
            t = [float(x) for x in props["transmittance"].split(",")]
            lr, lt = max(luminance(r), 0.0), max(luminance(t), 0.0)
            self.p_r = lr / (lr + lt) if lr + lt > 0 else 1.0
            self.r = mi.Color3f(*r)
            self.t = mi.Color3f(*t)
            self.r_list, self.t_list = r, t
            both = mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            fr = mi.BSDFFlags.DiffuseReflection | both
            ft = mi.BSDFFlags.DiffuseTransmission | both
            self.m_components = [fr, ft]
            self.m_flags = fr | ft

        def sample(self, ctx, si, sample1, sample2, active=True):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            side = dr.select(cos_i >= 0, 1.0, -1.0)
            reflect = sample1 < self.p_r
            local = mi.warp.square_to_cosine_hemisphere(sample2)
            z = dr.select(reflect, local.z * side, -local.z * side)
            wo = mi.Vector3f(local.x, local.y, z)
            p_lobe = dr.select(reflect, self.p_r, 1.0 - self.p_r)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(local) * p_lobe
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.pdf = pdf
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(
                dr.select(
                    reflect,
                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
                    mi.UInt32(+mi.BSDFFlags.DiffuseTransmission),
                )
            )
            bs.sampled_component = dr.select(reflect, mi.UInt32(0), mi.UInt32(1))
            ok = active & (cos_i != 0) & (pdf > 0) & (p_lobe > 0)
            weight = dr.select(reflect, self.r / max(self.p_r, 1e-12), self.t / max(1.0 - self.p_r, 1e-12))
            return (bs, dr.select(ok, weight, 0.0))

        def _eval(self, si, wo):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            same = (cos_i * cos_o) > 0
            f = dr.select(same, self.r, self.t) * (dr.inv_pi * dr.abs(cos_o))
            valid = (cos_i != 0) & (cos_o != 0)
            p_lobe = dr.select(same, self.p_r, 1.0 - self.p_r)
            pdf = p_lobe * dr.abs(cos_o) * dr.inv_pi
            return dr.select(valid, f, 0.0), dr.select(valid, pdf, 0.0)

        def eval(self, ctx, si, wo, active=True):
            return self._eval(si, wo)[0]

        def pdf(self, ctx, si, wo, active=True):
            return self._eval(si, wo)[1]

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._eval(si, wo)

        def traverse(self, callback):
            pass

        def parameters_changed(self, keys):
            pass

        def to_string(self):
            return f"SylvaLeaf[reflectance={self.r_list}, transmittance={self.t_list}]"

    mi.register_bsdf("sylva_leaf", lambda props: SylvaLeaf(props))


# ---------------------------------------------------------------------------------------------
# Scene conversion
# ---------------------------------------------------------------------------------------------


def _rgb(v):
    return {"type": "rgb", "value": [float(x) for x in v]}


# Rows per row of the exported sky image in the envmap given to Mitsuba (see `sky_envmap`).
SKY_REFINE = 16


def sky_envmap(np, img, refine=SKY_REFINE):
    """The equirect image (H × W × 3, equirect mapping of docs/lighting.md "Sky": row j at θ = jπ/(H − 1)) that Mitsuba's
    `envmap` should see so that its bilinear lookup gives sylva's sky: sylva's
    `SkyRadiance::radiance` is the bilinear lookup above the horizon and exactly 0 at and below it
    (`d.y <= 0`); an envmap has no horizon cut and blends the last row above the horizon with the
    rows below it.

    The rows are refined `refine`× in θ by linear interpolation (exact: Mitsuba's bilinear lookup
    on the refined grid equals the original's above the horizon), then everything at and below
    the horizon is set to 0 except the horizon row itself, which gets half the sky's limit from
    above. When the image's own horizon row is 0 (a baked analytic sky: sylva evaluates the
    horizon row at θ = π/2, where its sky is already cut off), that limit is extrapolated linearly
    from the two rows above and used for the last cell above the horizon too. What remains are two
    thin bands of δ = 180°/((H − 1)·refine) (0.04° for the exported 257-row sky): the sky fades
    from L to L/2 in the last δ above the horizon and from L/2 to 0 in the first δ below it
    (equal and opposite errors, instead of a one-sided leak below the horizon)."""
    img = np.asarray(img, np.float64)[..., :3]
    h = img.shape[0]
    if h < 3:
        img = np.repeat(img, 3, axis=0)[:3]
        h = 3
    hn = (h - 1) * refine + 1
    x = np.arange(hn) / refine
    j0 = np.minimum(np.floor(x).astype(int), h - 2)
    f = (x - j0)[:, None, None]
    src = img.copy()
    theta = np.arange(h) * math.pi / (h - 1)
    hz = (h - 1) // 2 if (h - 1) % 2 == 0 else None  # the original row exactly at the horizon
    if hz is not None and hz >= 2 and not src[hz].any() and src[hz - 1].any():
        src[hz] = np.maximum(2 * src[hz - 1] - src[hz - 2], 0.0)
    out = src[j0] * (1 - f) + src[j0 + 1] * f
    tn = np.arange(hn) * math.pi / (hn - 1)
    at = np.abs(tn - math.pi / 2) < 1e-9
    out[tn >= math.pi / 2 - 1e-9] = 0.0
    if at.any():
        if hz is not None:
            out[at] = 0.5 * src[hz]
        else:  # the horizon between two rows: the limit from above by interpolation
            k = int(np.floor((math.pi / 2) / (math.pi / (h - 1))))
            t = (math.pi / 2 - theta[k]) / (theta[k + 1] - theta[k])
            out[at] = 0.5 * (src[k] * (1 - t) + src[k + 1] * t)
    return out.astype(np.float32)


def uniform_sky(np, radiance, width=4, height=257):
    """Equirect image of a uniform sky: `radiance` above the horizon, 0 at and below it."""
    theta = np.arange(height) * math.pi / (height - 1)
    img = np.zeros((height, width, 3), np.float32)
    img[theta < math.pi / 2 - 1e-9] = np.asarray(radiance, np.float32)
    return img


def leaf_opacity_bitmap(mi, np, path):
    """The leaf alpha PNG thresholded as sylva does (alpha ≥ 128 opaque): a float 0/1 bitmap."""
    bmp = mi.Bitmap(path)
    a = np.array(bmp, copy=False)
    if a.ndim == 3:
        a = a[..., -1] if a.shape[2] in (2, 4) else a[..., 0]
    a = np.asarray(a)
    if a.dtype == np.uint8:
        opaque = a >= 128
    else:  # already converted to float in [0, 1]
        opaque = a >= 128.0 / 255.0 - 1e-6
    return mi.Bitmap(opaque.astype(np.float32)[..., None])


def build_scene_dict(mi, np, export_dir, spp=64, max_depth=64, integrator="volpath", lights=("sun", "sky"),
                     horizon_repair=True, sampler="independent"):
    """The Mitsuba scene dictionary of a `sylva-export/1` folder."""
    with open(os.path.join(export_dir, "scene.json")) as f:
        doc = json.load(f)
    if doc.get("format") != "sylva-export/1":
        raise SystemExit(f"{export_dir}/scene.json: format is {doc.get('format')!r}, expected 'sylva-export/1'")
    cam = doc["camera"]
    if cam.get("projection", "perspective") != "perspective":
        raise SystemExit(f"{export_dir}/scene.json: an {cam['projection']} camera; this script renders perspective exports only")
    T = mi.ScalarTransform4f
    scene = {
        "type": "scene",
        "integrator": {
            "type": integrator,
            # Mitsuba counts the camera segment as depth 1: sylva's N surface vertices are N + 1.
            "max_depth": int(max_depth) + 1,
            # sylva: Russian roulette from the fourth surface vertex on (same survival rule:
            # the throughput's largest channel, at most 0.95).
            "rr_depth": 4,
        },
        "sensor": {
            "type": "perspective",
            "fov_axis": "y",
            "fov": float(cam["vfov_deg"]),
            "near_clip": 1e-3,
            "far_clip": 1e5,
            "to_world": T().look_at(origin=cam["eye"], target=cam["target"], up=cam["up"]),
            "film": {
                "type": "hdrfilm",
                "width": int(cam["width"]),
                "height": int(cam["height"]),
                "pixel_format": "rgb",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": sampler, "sample_count": int(spp)},
        },
    }
    sun = doc.get("sun")
    if sun and "sun" in lights:
        d = [-float(x) for x in sun["direction"]]
        scene["sun"] = {"type": "directional", "direction": d, "irradiance": _rgb(sun["irradiance"])}
    sky = doc.get("sky")
    if sky and "sky" in lights:
        if sky["kind"] == "uniform":
            img = uniform_sky(np, sky["radiance"])
            scale = 1.0
        elif sky["kind"] == "equirect":
            img = np.array(mi.Bitmap(os.path.join(export_dir, sky["file"])), dtype=np.float32)
            scale = float(sky.get("scale", 1.0))
        else:
            raise SystemExit(f"unknown sky kind {sky['kind']!r}")
        env = sky_envmap(np, img) if horizon_repair else np.asarray(img, np.float32)[..., :3]
        scene["sky"] = {"type": "envmap", "bitmap": mi.Bitmap(env), "scale": scale}
    materials = doc["materials"]
    opacity_cache = {}
    for i, mesh in enumerate(doc["meshes"]):
        m = materials[mesh["material"]]
        shape = {"type": "obj", "filename": os.path.join(export_dir, mesh["file"])}
        if "reflectance" in m:  # leaf
            bsdf = {
                "type": "sylva_leaf",
                "reflectance": ",".join(repr(float(x)) for x in m["reflectance"]),
                "transmittance": ",".join(repr(float(x)) for x in m["transmittance"]),
            }
            shape["face_normals"] = True
            if mesh.get("opacity"):
                p = os.path.join(export_dir, mesh["opacity"])
                if p not in opacity_cache:
                    opacity_cache[p] = leaf_opacity_bitmap(mi, np, p)
                bsdf = {
                    "type": "mask",
                    "opacity": {
                        "type": "bitmap",
                        "bitmap": opacity_cache[p],
                        "filter_type": "nearest",
                        "wrap_mode": "clamp",
                        "raw": True,
                    },
                    "material": bsdf,
                }
        else:  # bark, ground
            bsdf = {"type": "twosided", "material": {"type": "diffuse", "reflectance": _rgb(m["albedo"])}}
        shape["bsdf"] = bsdf
        scene[f"mesh_{i:03d}_{mesh['material']}"] = shape
    return scene, doc


def setup_mitsuba(variant):
    _pick_libllvm()
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    import mitsuba as mi
    import drjit as dr

    mi.set_variant(variant)
    register_leaf_bsdf(mi, dr)
    return mi, dr


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("export_dir")
    ap.add_argument("--out", required=True, help="output EXR (linear radiance)")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-depth", type=int, default=64, help="surface vertices, as sylva reference's")
    ap.add_argument("--variant", default="llvm_ad_rgb", help="a CPU variant: llvm_ad_rgb or scalar_rgb")
    ap.add_argument("--integrator", default="volpath", help="volpath (default) or path (see the header)")
    ap.add_argument(
        "--lights",
        default="sun,sky",
        help="emitters to keep (comma list of sun, sky): with --max-depth 1, `sun` is sylva's "
        "`--component sun` and `sky` its `--component sky`",
    )
    ap.add_argument(
        "--raw-sky",
        action="store_true",
        help="give Mitsuba the exported sky image as it is (no horizon cut / repair: see sky_envmap)",
    )
    ap.add_argument(
        "--sampler",
        default="independent",
        help="Mitsuba's sampler: independent (default), stratified, multijitter, orthogonal or ldsampler",
    )
    ap.add_argument("--warmup", action="store_true", help="render 1 spp first so JIT compilation is not timed")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.spp < 1 or a.max_depth < 1:
        raise SystemExit("--spp and --max-depth must be at least 1")
    import numpy as np

    mi, dr = setup_mitsuba(a.variant)
    t0 = time.perf_counter()
    d, doc = build_scene_dict(mi, np, a.export_dir, a.spp, a.max_depth, a.integrator, lights=a.lights.split(","),
                              horizon_repair=not a.raw_sky, sampler=a.sampler)
    scene = mi.load_dict(d)
    load_s = time.perf_counter() - t0
    warm_s = None
    if a.warmup:
        t = time.perf_counter()
        dr.eval(mi.render(scene, spp=1, seed=(a.seed + 0x9E3779B9) % 2**31))
        warm_s = time.perf_counter() - t
    t = time.perf_counter()
    img = mi.render(scene, spp=a.spp, seed=a.seed)
    arr = np.array(img, dtype=np.float32)  # forces evaluation
    render_s = time.perf_counter() - t
    bmp = mi.Bitmap(arr[..., :3])
    bmp.write(a.out)
    w, h = int(doc["camera"]["width"]), int(doc["camera"]["height"])
    samples = w * h * a.spp
    out = {
        "renderer": f"mitsuba {mi.__version__} {a.variant} {a.integrator}",
        "export": a.export_dir,
        "out": a.out,
        "image": {"width": w, "height": h},
        "spp": a.spp,
        "seed": a.seed,
        "sampler": a.sampler,
        "max_depth": a.max_depth,
        "lights": a.lights,
        "sky_horizon_repair": not a.raw_sky,
        "load_seconds": load_s,
        "warmup_seconds": warm_s,
        "seconds": render_s,
        "samples": samples,
        "samples_per_second": samples / render_s if render_s > 0 else 0.0,
        "threads": dr.thread_count() if hasattr(dr, "thread_count") else None,
        "nonfinite_pixels": int((~np.isfinite(arr)).any(axis=-1).sum()),
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{a.out}: {a.spp} spp, {render_s:.2f} s, {out['samples_per_second'] / 1e6:.3f} M samples/s", file=sys.stderr)


if __name__ == "__main__":
    main()
