"""numba for the onboard law and the plant's batch loops, or plain Python where it is missing.

Two decorators, both the function itself when numba is not installed (everything then runs
as Python, the same source, only slower):

- `kernel`: a function Python calls on arrays (an entry point): numba.njit, kept in an
  on-disk cache so a new process loads it in tenths of a second instead of compiling it.
- `jitable`: a helper called from Python and from compiled code alike. Python callers get
  the plain function (no dispatch cost, any argument types); compiled callers compile it in
  (numba's register_jitable, done when the first kernel is made, so that a module of
  helpers imports without numba: the console and the link never load it).

The cache lives in a folder named by a hash of every source a compiled function may call
(rov_hil/core, rov_hil/law, rov_hil/model) and of numba's version. numba checks only the file
of the function it caches, not the files of the helpers it compiled into it: without the
hash, an edited law would keep running its old compiled copy. numba reads its cache folder
from numba.config.CACHE_DIR when a function is decorated, so `kernel` sets it for its own
functions and puts the previous value back (an application's own numba code keeps its
folder).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import tempfile
from pathlib import Path


def _have_numba() -> bool:
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # ValueError: sys.modules["numba"] is None (import blocked)
        return False


HAVE_NUMBA = _have_numba()
WITHOUT_NUMBA = "numba is not installed (pip install numba): the law and the batch run as plain Python, slowly"

_PACKAGE = Path(__file__).resolve().parents[1]
_HASHED = ("core", "law", "model")
# error_model="numpy": a division is IEEE (no zero check per divide): faster, the same numbers.
# No fastmath: reassociation would move the relays' ties and so the tracks.
_OPTIONS = dict(fastmath=False, error_model="numpy")


def _cache_dir() -> str | None:
    """The cache folder for these sources, or None when nothing writable is at hand (the
    kernels then compile in each process: slower to start, the same numbers)."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    for room in _HASHED:
        for path in sorted((_PACKAGE / room).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    base = os.environ.get("ROV_HIL_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "rov-hil")
    folder = os.path.join(base, f"numba-{digest.hexdigest()[:16]}")
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return None
    return folder


CACHE_DIR = _cache_dir() if HAVE_NUMBA else None


_UNREGISTERED: list = []  # jitable helpers not yet known to numba
_LLVM_SET = False


def _vectorise_wide_loops() -> None:
    """A batch's RK4 loop across vehicles reads some fifty rows of arrays and writes thirteen:
    LLVM vectorises it only behind a runtime check that no row written overlaps one read,
    and by default gives up beyond 128 such checks, when the loop runs five times slower.
    The limits are LLVM's, for the whole process (other numba code may vectorise more)."""
    global _LLVM_SET
    if not _LLVM_SET:
        import llvmlite.binding as llvm

        llvm.set_option("rov-hil", "-vectorize-memory-check-threshold=4096")
        llvm.set_option("rov-hil", "-runtime-memory-check-threshold=4096")
        _LLVM_SET = True


def kernel(fn=None, **options):
    """numba.njit(fn) with the on-disk cache (or fn itself without numba); options are
    njit's (e.g. inline="always")."""
    if fn is None:
        return lambda f: kernel(f, **options)
    if not HAVE_NUMBA:
        return _with_records(fn)
    import numba
    from numba.extending import register_jitable

    _vectorise_wide_loops()
    # A kernel's helpers are imported (so marked) before the kernel is defined.
    while _UNREGISTERED:
        helper, inline = _UNREGISTERED.pop()
        register_jitable(**_OPTIONS, inline="always" if inline else "never")(helper)

    before = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = CACHE_DIR or before
    try:
        return numba.njit(cache=CACHE_DIR is not None, **{**_OPTIONS, **options})(fn)
    finally:
        numba.config.CACHE_DIR = before


def inlined(fn):
    """fn compiled into the body of each compiled caller (numba's inline="always"), for the
    hot loops across vehicles, which vectorise only when nothing in them is a call. Only
    compiled code calls the result (fn itself without numba)."""
    if not HAVE_NUMBA:
        return fn
    import numba

    return numba.njit(inline="always", **_OPTIONS)(fn)


def _with_records(fn):
    """fn for plain Python: arrays of records (structured dtypes) become np.recarray views, so
    the law reads `b.level` in Python as numba reads it compiled."""
    import functools

    import numpy as np

    @functools.wraps(fn)
    def run(*args):
        return fn(*(a.view(np.recarray) if isinstance(a, np.ndarray) and a.dtype.names else a for a in args))

    return run


def jitable(fn):
    """fn for Python callers, compiled for the kernels that call it (or fn without numba).
    A compiled caller calls it; inlined(fn) is a copy compiled into each caller's body."""
    if HAVE_NUMBA:
        _UNREGISTERED.append((fn, False))
    return fn


def straight_jitable(fn):
    """jitable, and compiled into the body of each compiled caller, for a helper of straight-line
    arithmetic (one return, no branch) that a vectorised loop calls: numba's inliner of such
    helpers mishandles branches, so this is for the straight-line ones only."""
    if HAVE_NUMBA:
        _UNREGISTERED.append((fn, True))
    return fn


__all__ = ["CACHE_DIR", "HAVE_NUMBA", "WITHOUT_NUMBA", "inlined", "jitable", "kernel", "straight_jitable"]
