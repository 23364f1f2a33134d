"""The folders the editor may touch: it reads and writes only inside the folders it was started on.

``read`` roots: DATASET, RECON and the work folder (``--files``, default the current folder);
``write`` root: the work folder only, so that saving or exporting never changes the inputs. A
path from the page is taken relative to the work folder (or absolute), resolved with every
symbolic link and ``..`` followed, and refused unless it lies inside an allowed root.
"""

from __future__ import annotations

from pathlib import Path

from facedetail.errors import InputError


class Folders:
    """read_roots : folders whose files may be read; work : the one folder written into."""

    def __init__(self, read_roots, work):
        self.work = Path(work).resolve()
        self.read_roots = [Path(r).resolve() for r in read_roots] + [self.work]

    def _resolve(self, path, roots, what: str) -> Path:
        if not isinstance(path, str) or not path.strip() or "\0" in path:
            raise InputError(None, "path", f"expected a file name to {what}, got {path!r}")
        p = Path(path).expanduser()
        p = (p if p.is_absolute() else self.work / p).resolve()
        if not any(p == r or p.is_relative_to(r) for r in roots):
            allowed = ", ".join(str(r) for r in roots)
            raise InputError(path, None, f"outside the folders the editor was started on "
                                         f"({allowed}); refused")
        return p

    def readable(self, path) -> Path:
        """A path the page may read (load an edit or a sequence)."""
        return self._resolve(path, self.read_roots, "read")

    def writable(self, path, *, folder: bool = False) -> Path:
        """A path the page may write: a file (save) or, with ``folder``, an export folder, which
        must lie strictly inside the work folder and, if it exists, be empty or an earlier export
        (it is replaced whole)."""
        p = self._resolve(path, [self.work], "write")
        if p == self.work:
            raise InputError(path, None, "is the work folder itself; name a folder inside it")
        if folder and p.exists():
            if not p.is_dir():
                raise InputError(path, None, "exists and is not a folder")
            if any(p.iterdir()) and not (p / "synthesis.json").is_file():
                raise InputError(path, None, "is a folder with other files than an earlier "
                                             "export; choose a new or empty folder")
        if not folder and p.is_dir():
            raise InputError(path, None, "is a folder; expected a file name")
        return p
