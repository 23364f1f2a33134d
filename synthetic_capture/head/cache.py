"""A small on-disk cache for results that depend only on this package's code (mesh layouts).

The key is a hash of the source files the result depends on (by default every module of the
package), the numpy and scipy versions and the caller's own key, so a changed generator never
reads a stale entry. Entries are written
atomically. The cache lives in $FACEDETAIL_CACHE, else $XDG_CACHE_HOME/facedetail, else
~/.cache/facedetail; FACEDETAIL_CACHE=off disables it. Any trouble (read-only home, a broken
file) just means computing again. Writing an entry removes the same key's entries of older code.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

import numpy as np


@lru_cache(maxsize=None)
def code_hash(modules: tuple = ()) -> str:
    """Hash of the named modules' source files (all of the package's if empty)."""
    h = hashlib.sha256()
    here = Path(__file__).parent
    files = sorted(here.glob("*.py")) if not modules else [here / f"{m}.py" for m in sorted(modules)]
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    import scipy
    h.update(np.__version__.encode())
    h.update(scipy.__version__.encode())
    return h.hexdigest()[:20]


def cache_dir() -> Path | None:
    env = os.environ.get("FACEDETAIL_CACHE")
    if env is not None and env.strip().lower() in ("", "off", "0", "none", "no"):
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "facedetail"


def load_or_build(key: str, build, modules: tuple = ()) -> dict:
    """The arrays (name -> ndarray) cached under key, or build() them and cache them. modules:
    the package modules whose code the result depends on (all if empty)."""
    d = cache_dir()
    path = None if d is None else d / f"head-{key}-{code_hash(tuple(modules))}.npz"
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except Exception:
            pass
    arrays = build()
    if path is not None:
        try:
            from facedetail.formats.atomic import write_with
            write_with(path, lambda tmp: np.savez(tmp, **arrays))
            for old in d.glob(f"head-{key}-*.npz"):      # entries of older code versions
                if old != path:
                    old.unlink(missing_ok=True)
        except OSError:
            pass
    return arrays
