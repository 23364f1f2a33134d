"""The reconstruction folder (docs/design.md §4): written whole or not at all.

RECON/
  reconstruction.json     method, parameters, dataset (path and hash), per-expression markers,
                          statuses, residuals, degradations, timings, and the files below
  <expression>/center.exr   layers normal (H, W, 3) world, valid (H, W), ndm, ndm_valid
                            (the NDM in the neutral's center image, after Beier-Neely alignment)
  <expression>/uv.exr       layers normal, valid, ndm, ndm_valid, texture (T, T, 3) linear RGB
  <expression>/coarse.ply   the generic head deformed to the expression's markers (RBF, 4.3)
  COMPLETE                  written last

The folder is built under a temporary name beside RECON and renamed onto it at the end, so a
crash or a bad input leaves any earlier RECON as it was.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import folder_lock, write_json
from facedetail.formats.exr import read_exr
from facedetail.formats.mesh_io import read_ply

RECON_FILE = "reconstruction.json"
COMPLETE_FILE = "COMPLETE"
SCHEMA_VERSION = 1


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes, as bare hex (read in 1 MiB chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_hash(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes, as 'sha256:<hex>'."""
    return "sha256:" + file_sha256(path)


@contextlib.contextmanager
def staged_folder(out: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty staging folder; on success it replaces ``out`` whole.

    Holds a lock on the parent so that two writers of the same ``out`` are refused.
    """
    out = Path(out).absolute()
    out.parent.mkdir(parents=True, exist_ok=True)
    with folder_lock(out.parent / f".{out.name}.lockdir"):
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
        try:
            yield stage
            old = None
            if out.exists():
                old = out.parent / f".{out.name}.old-{os.getpid()}"
                os.replace(out, old)
            os.replace(stage, out)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise


def write_reconstruction_json(folder: Path, doc: dict) -> None:
    write_json(folder / RECON_FILE, {"schema_version": SCHEMA_VERSION, **doc})
    write_json(folder / COMPLETE_FILE, {"complete": True})


class Reconstruction:
    """Read access to a RECON folder (checked: complete, schema, expressions present)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        f = self.root / RECON_FILE
        if not f.is_file():
            raise InputError(str(f), None, "file not found (expected a reconstruction)")
        if not (self.root / COMPLETE_FILE).is_file():
            raise InputError(str(self.root), None, "incomplete reconstruction: COMPLETE is missing")
        try:
            self.doc = json.loads(f.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(str(f), None, f"not valid JSON ({exc})") from None
        if self.doc.get("schema_version") != SCHEMA_VERSION:
            raise InputError(str(f), "schema_version",
                             f"expected {SCHEMA_VERSION}, got {self.doc.get('schema_version')!r}")
        for key in ("method", "expressions", "neutral", "marker_ids"):
            if key not in self.doc:
                raise InputError(str(f), key, "required field is missing")

    @property
    def expressions(self) -> list[str]:
        """In reconstruction order: the neutral first, then prototypes, then held-out ones."""
        return list(self.doc.get("expression_order", self.doc["expressions"]))

    @property
    def marker_ids(self) -> list[str]:
        return list(self.doc["marker_ids"])

    def markers(self, expression: str) -> tuple[np.ndarray, np.ndarray]:
        """(positions (M, 3) mm, found (M,) bool) of an expression's triangulated markers."""
        e = self.doc["expressions"][expression]["markers"]
        pos = np.array([e["positions_mm"][m] or [0.0, 0.0, 0.0] for m in self.marker_ids])
        found = np.array([e["positions_mm"][m] is not None for m in self.marker_ids])
        return pos, found

    def layers(self, expression: str, space: str) -> dict[str, np.ndarray]:
        """The EXR layers of ``space`` "center" or "uv" (valid masks as bool)."""
        layers = read_exr(self.root / expression / f"{space}.exr")
        return {k: (v > 0.5) if k.endswith("valid") else v for k, v in layers.items()}

    def coarse_mesh(self, expression: str):
        return read_ply(self.root / expression / "coarse.ply")


def check_recon_matches(recon: Reconstruction | str | os.PathLike,
                        dataset_dir: str | os.PathLike) -> None:
    """Raise InputError unless ``recon`` was made from the dataset at ``dataset_dir``: the
    capture_hash recorded in RECON/reconstruction.json (``dataset.capture_hash``, written by
    facedetail.acquisition.reconstruct.recon_doc) must be the hash of dataset_dir/capture.json.
    The message says which dataset the reconstruction was made from (its recorded path) and which
    was given.
    ``recon``: a Reconstruction or its folder."""
    if not isinstance(recon, Reconstruction):
        recon = Reconstruction(recon)
    file, field = str(recon.root / RECON_FILE), "dataset.capture_hash"
    ds = recon.doc.get("dataset")
    recorded = ds.get("capture_hash") if isinstance(ds, dict) else None
    made_from = ds.get("path") if isinstance(ds, dict) else None
    if not isinstance(recorded, str) or not recorded:
        raise InputError(file, field, "required field is missing (it tells which dataset the "
                                      "reconstruction was made from); reconstruct the dataset "
                                      "again with facedetail reconstruct")
    capture_file = Path(dataset_dir) / "capture.json"
    if not Path(dataset_dir).is_dir():
        raise InputError(str(dataset_dir), None, "dataset folder not found")
    if not capture_file.is_file():
        raise InputError(str(capture_file), None, "file not found (expected the capture "
                                                  "description of a dataset)")
    actual = file_hash(capture_file)
    if actual == recorded:
        return
    given = str(Path(dataset_dir).absolute())
    if made_from is not None and Path(str(made_from)).resolve() == Path(given).resolve():
        raise InputError(file, field, f"the reconstruction was made from the dataset at "
                                      f"{made_from}, but its capture.json has changed since "
                                      f"(recorded {recorded[:19]}..., now {actual[:19]}...); "
                                      "reconstruct it again")
    raise InputError(file, field, f"the reconstruction was made from another dataset: "
                                  f"{made_from or 'path not recorded'} (capture.json "
                                  f"{recorded[:19]}...), not {given} (capture.json "
                                  f"{actual[:19]}...); pass the dataset it was made from, or "
                                  "reconstruct this one")
