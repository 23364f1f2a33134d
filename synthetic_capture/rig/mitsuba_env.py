"""The one place that imports Mitsuba for the rig: selects the variant and checks its LLVM.

Dr.Jit's LLVM backend on LLVM 15 (Debian 12's default) aborts the whole process while compiling
common kernels (principled BSDF, constant and area emitters, Mitsuba's own vertex-normal
recomputation: "LLVM ERROR: Cannot select: fmaximum"). LLVM 19 (Debian package ``libllvm19``)
compiles them; Dr.Jit picks the newest libLLVM it finds, or the one DRJIT_LIBLLVM_PATH names.
We refuse a known-bad LLVM with a clear error instead of letting the process abort.
"""

from __future__ import annotations

from facedetail.errors import FaceDetailError

VARIANT = "llvm_ad_rgb"
MIN_LLVM = (16, 0, 0)


def mitsuba():
    """Return the ``mitsuba`` module with the rig's variant set (llvm_ad_rgb)."""
    import drjit as dr
    import mitsuba as mi

    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    version = tuple(dr.detail.llvm_version())
    if version < MIN_LLVM:
        raise FaceDetailError(
            f"Mitsuba's LLVM backend found LLVM {'.'.join(map(str, version))}, which aborts on "
            "the rig's kernels; install a newer one (Debian: apt-get install libllvm19) or point "
            "DRJIT_LIBLLVM_PATH at libLLVM >= 16")
    return mi


def release_memory() -> None:
    """Hand Dr.Jit's cached allocations back to the system (after a capture, so that the
    stages after it in the same process do not carry the renderer's memory)."""
    import sys
    if "drjit" in sys.modules:
        import drjit as dr
        dr.sync_thread()
        dr.flush_malloc_cache()
