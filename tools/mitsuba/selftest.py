#!/usr/bin/env python3
"""Checks of the sylva-export/1 → Mitsuba 3 conversion in tools/mitsuba/render_export.py.

1. Sky orientation: Mitsuba's `envmap` lookup against the equirect mapping of docs/lighting.md "Sky" (u =
   atan2(d.x, −d.z)/2π, column i centred at (i + 0.5)/W, row j at θ = jπ/(H − 1)), with an image
   whose red channel is the column index and green the row index (bilinear interpolation of a
   linear ramp is exact, so the lookup must return the fractional (column, row) of the direction);
   and the horizon handling of `sky_envmap` (sylva's sky is 0 at and below the horizon).
2. Leaf BSDF and alpha cut, closed form: a synthetic export with one horizontal 2 m × 2 m leaf
   quad whose 2 × 2 alpha texture is opaque only in its top-left texel (PNG row 0 = top), under a
   uniform sky L (upper hemisphere) and a sun of irradiance E at elevation 60°, direct light only.
   Seen from above (image right = +x, image up = −z; the quad's vt put the PNG upright) the
   top-left quadrant must be ρ_r (L + E sin 60°/π) and the rest 0 (nothing below the horizon);
   seen from below, the opaque quadrant is ρ_t (L + E sin 60°/π) and the rest the sky L. With
   max depth 64 it must not change (nothing to bounce off).
3. Leaf texture coordinates of a real export (optional EXPORT_DIR argument): Mitsuba's surface
   `uv` at random points of random leaf triangles must be (u, 1 − v_obj) of the OBJ's `vt`, and
   the mask's opacity there must be sylva's rule (`LeafTexture::opaque`: nearest texel
   floor(u·S), floor(v·S) of the alpha PNG, alpha ≥ 128).

Usage: python3 tools/mitsuba/selftest.py [EXPORT_DIR]   (exit status 1 when a check fails)
"""

import json
import math
import os
import sys
import tempfile

sys.dont_write_bytecode = True  # no __pycache__ in the repository
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import render_export as rx  # noqa: E402

failures = []


def check(name, ok, detail=""):
    print(f"{'ok  ' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}")
    if not ok:
        failures.append(name)


def design_direction(u, theta):
    phi = 2 * math.pi * u
    return [math.sin(theta) * math.sin(phi), math.cos(theta), -math.sin(theta) * math.cos(phi)]


def envmap_eval(mi, dr, emitter, dirs):
    si = dr.zeros(mi.SurfaceInteraction3f, len(dirs))
    d = mi.Vector3f([x[0] for x in dirs], [x[1] for x in dirs], [x[2] for x in dirs])
    si.wi = -d
    v = emitter.eval(si)
    return [list(map(float, (v.x[i], v.y[i], v.z[i]))) for i in range(len(dirs))]


def sky_checks(mi, dr, np):
    w, h = 16, 9
    img = np.zeros((h, w, 3), np.float32)
    img[..., 0] = np.arange(w)[None, :]
    img[..., 1] = np.arange(h)[:, None]
    img[..., 2] = 1.0
    em = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})
    rng = np.random.default_rng(1)
    pts = [(rng.uniform(0.5, w - 1.5), rng.uniform(0.2, h - 1.2)) for _ in range(50)]
    dirs = [design_direction((x + 0.5) / w, y * math.pi / (h - 1)) for x, y in pts]
    got = envmap_eval(mi, dr, em, dirs)
    err = max(max(abs(g[0] - x), abs(g[1] - y)) for g, (x, y) in zip(got, pts))
    check("envmap follows the equirect mapping (column centre (i+0.5)/W, row j at jπ/(H−1))", err < 1e-3, f"max error {err:.2e} texels")
    # A known direction: the texel at (u = 0.25 → +x, θ = π/2 − ...) is east of the viewer.
    d = design_direction(0.25, math.pi / 4)
    check("u = 0.25 is +x", d[0] > 0.7 and abs(d[2]) < 1e-9)

    # sky_envmap: identical above the horizon, 0 below it, horizon row repaired when baked as 0.
    h = 257
    theta = np.arange(h) * math.pi / (h - 1)
    sky = np.zeros((h, 8, 3), np.float32)
    sky[theta < math.pi / 2 - 1e-9] = (np.cos(theta[theta < math.pi / 2 - 1e-9]) * 0.5 + 1.0)[:, None, None]
    env = rx.sky_envmap(np, sky)
    em_raw = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(sky)})
    em = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(env)})
    ths = [0.1, 0.7, 1.2, 1.5, math.pi / 2 - 0.006, math.pi / 2 + 0.01, 2.0, 3.0]
    dirs = [design_direction(0.3, t) for t in ths]
    a = envmap_eval(mi, dr, em, dirs)
    b = envmap_eval(mi, dr, em_raw, dirs)
    want = [(math.cos(t) * 0.5 + 1.0) if t < math.pi / 2 else 0.0 for t in ths]
    err_above = max(abs(x[0] - y[0]) for x, y, t in zip(a, b, ths) if t < math.pi / 2 - 0.0123)
    check("sky_envmap keeps the sky above the horizon", err_above < 1e-5, f"{err_above:.1e}")
    near = a[4][0]
    check(
        "sky_envmap: 0.34° above the horizon the sky is there (the raw export fades it)",
        abs(near - want[4]) < 2e-3,
        f"repaired {near:.4f}, raw {b[4][0]:.4f}, sylva {want[4]:.4f}",
    )
    check("sky_envmap: 0 below the horizon", all(abs(x[0]) < 1e-7 for x, t in zip(a, ths) if t > math.pi / 2))


def write_leaf_export(d, np, mi):
    """One horizontal 2 m leaf quad at y = 0, PNG alpha 2 × 2 with only the top-left texel opaque."""
    os.makedirs(d, exist_ok=True)
    # x ∈ [−1, 1], z ∈ [−1, 1]; u = (x + 1)/2, v_obj = (1 − z)/2 (image up = −z = v_obj up).
    with open(os.path.join(d, "leaf.obj"), "w") as f:
        f.write("v -1 0 1\nvt 0 0\nv 1 0 1\nvt 1 0\nv 1 0 -1\nvt 1 1\nv -1 0 -1\nvt 0 1\n")
        f.write("f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    a = np.array([[255, 0], [0, 0]], np.uint8)
    mi.Bitmap(a[..., None], mi.Bitmap.PixelFormat.Y).write(os.path.join(d, "alpha.png"))
    el = math.radians(60.0)
    doc = {
        "format": "sylva-export/1",
        "units": "m",
        "up": [0, 1, 0],
        "camera": {"eye": [0, 3, 0], "target": [0, 0, 0], "up": [0, 0, -1], "vfov_deg": 30.0, "width": 32, "height": 32},
        "sun": {"direction": [math.cos(el), math.sin(el), 0.0], "irradiance": [2.0, 2.0, 2.0]},
        "sky": {"kind": "uniform", "radiance": [1.0, 1.0, 1.0]},
        "materials": {"leaf": {"reflectance": [0.3, 0.2, 0.1], "transmittance": [0.1, 0.2, 0.3]}},
        "meshes": [{"file": "leaf.obj", "material": "leaf", "opacity": "alpha.png"}],
    }
    with open(os.path.join(d, "scene.json"), "w") as f:
        json.dump(doc, f)
    return doc


def leaf_checks(mi, dr, np):
    with tempfile.TemporaryDirectory() as d:
        write_leaf_export(d, np, mi)
        k = 1.0 + 2.0 * math.sin(math.radians(60.0)) / math.pi
        rho_r, rho_t = np.array([0.3, 0.2, 0.1]) * k, np.array([0.1, 0.2, 0.3]) * k
        for view, eye, up in (("above", [0, 3, 0], [0, 0, -1]), ("below", [0, -3, 0], [0, 0, -1])):
            with open(os.path.join(d, "scene.json")) as f:
                doc = json.load(f)
            doc["camera"]["eye"], doc["camera"]["up"] = eye, up
            with open(os.path.join(d, "scene.json"), "w") as f:
                json.dump(doc, f)
            for depth in (1, 64):
                sd, _ = rx.build_scene_dict(mi, np, d, spp=256, max_depth=depth)
                img = np.array(mi.render(mi.load_dict(sd), seed=3), np.float64)
                # Quadrants of the image (the quad fills the view: 2 m at 3 m, 30° fov → ±0.80 m).
                tl, tr = img[:14, :14].mean((0, 1)), img[:14, 18:].mean((0, 1))
                bl, br = img[18:, :14].mean((0, 1)), img[18:, 18:].mean((0, 1))
                if view == "above":
                    # Looking down with image up = −z and right = +x: top-left = (−x, −z) = PNG
                    # top-left (u < 0.5, v_obj > 0.5).
                    want_tl, want_rest = rho_r, np.zeros(3)
                else:
                    # Looking up with image up = −z: right = −x, so the opaque quadrant (−x, −z)
                    # is top-right; the rest shows the sky.
                    want_tl, want_rest = rho_t, np.ones(3)
                    tl, tr = tr, tl
                err = max(np.abs(tl - want_tl).max(), *(np.abs(q - want_rest).max() for q in (tr, bl, br)))
                check(
                    f"leaf seen from {view}, max depth {depth}: opaque quadrant ρ·(L + E sin60°/π), rest {'sky' if view == 'below' else '0'}",
                    err < 0.01,
                    f"opaque {tl.round(4)} want {want_tl.round(4)}; max error {err:.4f}",
                )


def uv_checks(mi, dr, np, export_dir):
    with open(os.path.join(export_dir, "scene.json")) as f:
        doc = json.load(f)
    mesh = next((m for m in doc["meshes"] if m.get("opacity")), None)
    if mesh is None:
        print("skip leaf uv check: no alpha-tested leaves in", export_dir)
        return
    v, vt, faces = [], [], []
    with open(os.path.join(export_dir, mesh["file"])) as f:
        for line in f:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("vt "):
                vt.append([float(x) for x in line.split()[1:3]])
            elif line.startswith("f "):
                faces.append([[int(i) - 1 for i in c.split("/")] for c in line.split()[1:4]])
    v, vt = np.array(v), np.array(vt)
    alpha = np.array(mi.Bitmap(os.path.join(export_dir, mesh["opacity"])))
    alpha = alpha.reshape(alpha.shape[0], alpha.shape[1], -1)[..., 0]
    if alpha.dtype != np.uint8:
        alpha = np.round(alpha * 255).astype(np.uint8)
    size = alpha.shape[0]
    opq = rx.leaf_opacity_bitmap(mi, np, os.path.join(export_dir, mesh["opacity"]))
    shape = mi.load_dict(
        {
            "type": "obj",
            "filename": os.path.join(export_dir, mesh["file"]),
            "face_normals": True,
            "bsdf": {
                "type": "mask",
                "opacity": {"type": "bitmap", "bitmap": opq, "filter_type": "nearest", "wrap_mode": "clamp", "raw": True},
                "material": {"type": "diffuse"},
            },
        }
    )
    scene = mi.load_dict({"type": "scene", "leaves": shape})
    rng = np.random.default_rng(5)
    n = 4000
    idx = rng.integers(0, len(faces), n)
    b = rng.uniform(0, 1, (n, 2))
    flip = b.sum(1) > 1
    b[flip] = 1 - b[flip]
    pts, uvs, normals = [], [], []
    for k, fi in enumerate(idx):
        (a0, t0), (a1, t1), (a2, t2) = [(c[0], c[1]) for c in faces[fi]]
        w = [1 - b[k, 0] - b[k, 1], b[k, 0], b[k, 1]]
        p = w[0] * v[a0] + w[1] * v[a1] + w[2] * v[a2]
        uv = w[0] * vt[t0] + w[1] * vt[t1] + w[2] * vt[t2]
        nrm = np.cross(v[a1] - v[a0], v[a2] - v[a0])
        nrm /= max(np.linalg.norm(nrm), 1e-30)
        pts.append(p)
        uvs.append(uv)
        normals.append(nrm)
    pts, uvs, normals = np.array(pts), np.array(uvs), np.array(normals)
    o = pts + normals * 1e-4
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*(-normals).T.astype(np.float32)))
    si = scene.ray_intersect(ray)
    hit_prim = np.array(si.prim_index)
    valid = np.array(si.is_valid()) & (hit_prim == idx)
    mi_uv = np.stack([np.array(si.uv.x), np.array(si.uv.y)], 1)
    want_uv = np.stack([uvs[:, 0], 1 - uvs[:, 1]], 1)
    du = np.abs(mi_uv - want_uv)[valid].max() if valid.any() else float("nan")
    check("Mitsuba's uv = (u, 1 − v_obj) of the export's vt", valid.sum() > n // 2 and du < 1e-4, f"{valid.sum()} of {n} rays hit their triangle; max |Δuv| {du:.1e}")
    # sylva's rule at the same points, against the mask's opacity (1 − null transmission).
    tx = np.clip((np.clip(want_uv[:, 0], 0, 1) * size).astype(int), 0, size - 1)
    ty = np.clip((np.clip(want_uv[:, 1], 0, 1) * size).astype(int), 0, size - 1)
    sylva_opaque = alpha[ty, tx] >= 128
    bsdf = si.bsdf()
    trans = np.array(bsdf.eval_null_transmission(si).x)
    mi_opaque = trans < 0.5
    # Points within 1e-4 texel of a texel edge may round either way: leave them out.
    edge = (np.abs(want_uv * size - np.round(want_uv * size)) < 1e-3).any(1)
    sel = valid & ~edge
    agree = (mi_opaque[sel] == sylva_opaque[sel]).mean()
    check(
        "mask opacity = sylva's alpha test (nearest texel, alpha ≥ 128)",
        agree == 1.0,
        f"{sel.sum()} points, {sylva_opaque[sel].mean() * 100:.1f}% opaque, agreement {agree * 100:.2f}%",
    )


def main():
    import numpy as np

    mi, dr = rx.setup_mitsuba(os.environ.get("MI_VARIANT", "llvm_ad_rgb"))
    sky_checks(mi, dr, np)
    leaf_checks(mi, dr, np)
    if len(sys.argv) > 1:
        uv_checks(mi, dr, np, sys.argv[1])
    print("all checks passed" if not failures else f"{len(failures)} check(s) failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
