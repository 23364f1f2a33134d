"""Head packages: bring your own head (a scan-fitted template, blendshapes) to the rig.

    pkg = load_package("my_head/")            # reads and checks head.toml and every file
    head = pkg.make_head(0, "tiny")           # the procedural Head's interface
    run_capture(out, preset="tiny", heads=pkg)

Modules, one topic each: spec (head.toml), meshfile (OBJ/PLY), load (files and checks),
align (the harness frame), mapping (where the harness's layers go: landmarks), subdivide (scan
density), texels (UV lookups), painting (albedo, labels), detail (wrinkles), generic (the
method's generic head), imported (ImportedHead), package (HeadPackage), export (the procedural
head as a package), help (the format for --help; also in the README).

The names below load on first use, so ``from synthetic_capture.head_package.help import
HEAD_TOML_HELP`` (the CLI's --help) imports nothing else.
"""

_EXPORTS = {"load_package": "package", "HeadPackage": "package", "ImportedHead": "imported",
            "ImportedGeometry": "imported", "export_package": "export", "HEAD_TOML": "spec",
            "HEAD_TOML_HELP": "help"}
__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
