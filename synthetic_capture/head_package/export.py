"""Write a procedural head as a head package (OBJ files and a head.toml).

``export_package(out, seed, preset)``: the neutral and each expression of a head preset as full
meshes (wrinkle-free: the harness adds its wrinkles back), in the harness's UV layout
(``uv_layout = "harness"``), already in the harness frame (``align = "none"``), with the
markers and landmarks at the procedural head's marker vertices and ``drives`` giving each
expression its controls: imported again, it renders the procedural head's truth.

``blendshapes=True`` writes one blendshape per control instead (the control alone at full
strength) and each expression as weights: a FACS-like rig whose linear combinations differ
from the procedural head's own. ``user_style=True`` makes the package look like a user's
scan-fitted template: the meshes get a smooth random change of shape (``perturb_mm``), are
written in centimetres in another frame (rotated, moved) so the import must align them by the
landmarks, and the harness's layers are placed through the landmarks (``uv_layout = "own"``),
markers transferred from them. Positions are written with 17 significant digits (exact).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import write_text

from ..head import PRESETS, anatomy, coords, expressions, make_head
from ..head.head import marker_uv
from ..head.identity import sample_identity
from ..head.layout import RESOLUTIONS, build_layout
from ..head.markers import MARKER_IDS, nearest_vertices
from .align import rotation_xyz
from .meshfile import write_obj
from .spec import HEAD_TOML

USER_FRAME = ((4.0, 12.0, -3.0), (20.0, -35.0, 60.0))     # rotation (deg), translation (mm)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def toml_text(doc: dict, comment: str = "") -> str:
    """TOML of a dict of scalars and one level of tables (what head.toml needs)."""
    lines = [f"# {c}" for c in comment.splitlines()]
    tables = {k: v for k, v in doc.items() if isinstance(v, dict)}
    for k, v in doc.items():
        if k not in tables:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, t in tables.items():
        lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in t.items()]
    return "\n".join(lines) + "\n"


def _perturbation(P: np.ndarray, n: np.ndarray, amount_mm: float, seed: int) -> np.ndarray:
    """(V, 3) a smooth change of shape: a few broad bumps along the neutral's normals n (V, 3)
    at its points P (V, 3) mm."""
    rng = np.random.default_rng(seed)
    d = np.zeros(len(P))
    for _ in range(12):
        c = P[rng.integers(len(P))]
        s = rng.uniform(25.0, 60.0)
        d += rng.uniform(-1.0, 1.0) * np.exp(-0.5 * np.sum((P - c) ** 2, 1) / (s * s))
    d *= amount_mm / max(np.abs(d).max(), 1e-12)
    return d[:, None] * n


def _subject(seed: int, resolution: str, density: str) -> SimpleNamespace:
    """What a package is written from, for either density: faces (F, 3), uv (V, 2), weld (V,),
    neutral (V, 3) mm, normals (V, 3) (the neutral's), marker_vertices (M,), texture_size,
    smooth(controls) -> (V, 3) mm (the wrinkle-free expression).

    "render": the mesh the rig renders (the procedural Head). "template": the same subject (its
    identity, its size) sampled on the method's coarse 'generic' layout, ~5.5 mm edges over
    the face: what a scan-fitted template delivers (no Head is built: at default that would
    evaluate the 686k-vertex surface for nothing)."""
    if density == "render":
        head = make_head(seed, resolution)
        return SimpleNamespace(faces=head.faces, uv=head.uv, weld=head._mesh.weld,
                               neutral=head.neutral_vertices, normals=head._neutral_normals,
                               marker_vertices=head.marker_vertices,
                               texture_size=head.texture_size,
                               smooth=lambda controls: head.geometry(controls).smooth)
    mesh = build_layout("generic")
    ident = sample_identity(seed)
    scale = anatomy.world_scale(ident)
    rest = expressions.Rest.build(coords.u_to_x(mesh.uv[:, 0]), coords.v_to_y(mesh.uv[:, 1]),
                                  ident)
    neutral = rest.neutral * scale
    return SimpleNamespace(faces=mesh.faces, uv=mesh.uv, weld=mesh.weld, neutral=neutral,
                           normals=mesh.vertex_normals(neutral),
                           marker_vertices=nearest_vertices(mesh.uv, marker_uv()),
                           texture_size=RESOLUTIONS[resolution].texture_size,
                           smooth=lambda controls: expressions.positions(rest, controls, ident)
                           * scale)


DENSITIES = ("render", "template")


def export_package(out, seed: int = 0, preset: str = "tiny", *, blendshapes: bool = False,
                   user_style: bool = False, perturb_mm: float = 2.0,
                   density: str = "render") -> Path:
    """Write the package into the folder ``out`` (created; refused if it holds anything).
    Returns head.toml's path. See the module docstring. density: "render" writes the meshes the
    rig renders (scan density over the face); "template" the subject sampled on the method's
    coarse generic layout (a scan-fitted template's density, ~5.5 mm edges over the face; the
    import subdivides it), so the package's generic head has the procedural generic's size."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(str(out), None, "exists and is not an empty folder")
    if preset not in PRESETS:
        raise InputError(None, "--preset", f"expected one of {', '.join(PRESETS)}, got {preset!r}")
    if density not in DENSITIES:
        raise InputError(None, "density", f"expected one of {', '.join(DENSITIES)}, got {density!r}")
    hp = PRESETS[preset]
    src = _subject(seed, hp.resolution, density)
    reps, group = np.unique(src.weld, return_inverse=True)   # one OBJ position per welded point
    group = group.ravel()
    faces_v, faces_vt = group[src.faces], src.faces
    offset = _perturbation(src.neutral, src.normals, perturb_mm, seed + 7) if user_style else 0.0
    R, t = rotation_xyz(USER_FRAME[0]), np.array(USER_FRAME[1])
    scale = 0.1 if user_style else 1.0                        # cm

    def write(rel: str, P: np.ndarray, what: str) -> str:
        P = P + offset
        if user_style:
            P = (P @ R.T + t) * scale
        write_obj(out / rel, P[reps], src.uv, faces_v, faces_vt,
                  f"{what}: procedural head seed {seed}, "
                  + (f"resolution {hp.resolution}" if density == "render"
                     else "sampled on the generic layout (a template's density)"))
        return rel

    doc: dict = {"format": 1, "name": f"procedural-{seed}-{preset}" + ("-user" if user_style else ""),
                 "units": "cm" if user_style else "mm",
                 "neutral": write("neutral.obj", src.neutral, "neutral")}
    if user_style:
        doc["align"] = "landmarks"
        doc["uv_layout"] = "own"
    else:
        doc["align"] = "none"
        doc["uv_layout"] = "harness"
        doc["identity_seed"] = int(seed)
    doc["texture_size"] = int(src.texture_size)
    named = {e: c for e, c in list(hp.expressions.items()) + list(hp.held_out.items())
             if e != hp.neutral}
    held = set(hp.held_out)
    if blendshapes:
        used = sorted({c for ctr in named.values() for c in ctr})
        doc["blendshapes"] = {c: write(f"blendshapes/{c}.obj", src.smooth({c: 1.0}), c)
                              for c in used}
        doc["expressions"] = {e: dict(c) for e, c in named.items() if e not in held}
        doc["held_out"] = {e: dict(c) for e, c in named.items() if e in held}
    else:
        doc["expressions"] = {e: write(f"expressions/{e}.obj", src.smooth(c), e)
                              for e, c in named.items() if e not in held}
        doc["held_out"] = {e: write(f"expressions/{e}.obj", src.smooth(c), e)
                           for e, c in named.items() if e in held}
        doc["drives"] = {e: dict(c) for e, c in named.items() if c}
    mv = group[src.marker_vertices]
    doc["landmarks"] = {m: int(v) for m, v in zip(MARKER_IDS, mv)}
    if not user_style:
        doc["markers"] = {m: int(v) for m, v in zip(MARKER_IDS, mv)}
    path = out / HEAD_TOML
    write_text(path, toml_text(doc, "A head package written by facedetail head --export-package "
                                    "(see the README, 'Bringing your own head')."))
    return path
