"""On-disk cache of compiled (jitted) CasADi functions, keyed by model structure and options.

Compiling the step function takes seconds to minutes; loading a cached one milliseconds. The
cache folder is ``$SEATTUNE_CACHE`` or ``~/.cache/seattune``. Entries are CasADi's own
serialization of functions this package built (``jit_serialize = "embed"`` keeps the binary),
never user input. A corrupt or stale entry is rebuilt.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import platform
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from seattune import _io

log = logging.getLogger(__name__)

JIT_FLAGS = ("-O2", "-march=native")
"""Measured on the 2-core CI machine (one semiactive pulse, best of 60): -O1 14.6 ms, -O2 14.4,
-O3 17.3, -O2 -march=native 13.0. Native code is tied to the CPU, so the CPU's signature is part
of every cache key (a cache folder shared by different machines stays correct)."""

FALLBACK_FLAGS = ("-O2",)
"""Used where the compiler rejects ``-march=native``."""


def cache_dir() -> Path:
    return Path(os.environ.get("SEATTUNE_CACHE", Path.home() / ".cache" / "seattune"))


def compiler_available() -> bool:
    return shutil.which("gcc") is not None or shutil.which("cc") is not None


def compiled(key: str, fn: ca.Function) -> ca.Function:
    """``fn`` jitted; loaded from the cache when an entry for ``key`` and its graph exists."""
    if not compiler_available():
        log.warning("no C compiler found: running %s in CasADi's virtual machine (slower)", fn.name())
        return fn
    blob = key + fn.serialize() + ca.__version__ + " ".join(JIT_FLAGS) + cpu_signature()
    path = cache_dir() / f"{fn.name()}-{hashlib.sha256(blob.encode()).hexdigest()[:20]}.casadi"
    if path.exists():
        try:
            return ca.Function.deserialize(path.read_text())
        except Exception as exc:  # noqa: BLE001 - any failure means: rebuild
            log.warning("cache entry %s unreadable (%s): rebuilding", path, exc)
    log.info("compiling %s (%d instructions); cached in %s", fn.name(), fn.n_instructions(), path)
    try:
        jitted = _jit(fn, JIT_FLAGS)
    except RuntimeError as exc:
        log.warning("compiling with %s failed (%s): retrying with %s", " ".join(JIT_FLAGS),
                    str(exc).splitlines()[0][:200], " ".join(FALLBACK_FLAGS))
        jitted = _jit(fn, FALLBACK_FLAGS)
    _io.write_text(path, jitted.serialize())
    return jitted


def _jit(fn: ca.Function, flags) -> ca.Function:
    sx_in = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function(fn.name(), sx_in, fn.call(sx_in), fn.name_in(), fn.name_out(),
                       {"jit": True, "compiler": "shell", "jit_serialize": "embed", "cse": True,
                        "jit_name": f"seattune_{fn.name()}",
                        "jit_options": {"flags": list(flags), "verbose": False,
                                        "directory": tempfile.mkdtemp(prefix="seattune-jit-") + os.sep}})


@functools.lru_cache(maxsize=1)
def cpu_signature() -> str:
    """The machine architecture and the CPU's model and feature flags (what -march=native
    compiles for)."""
    parts = [platform.machine()]
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    parts.append(line.strip())
                if line.strip() == "":
                    break  # the first processor is enough
    except OSError:
        parts.append(platform.processor())
    return "\n".join(parts)


def call_numpy(fn: ca.Function, *args) -> list[np.ndarray]:
    """``fn`` on dense numpy arguments, through CasADi's buffer interface.

    The ordinary call converts every argument and result to a ``DM`` element by element, which
    for a simulation's 46 x 3000 states costs more than the simulation itself. Here the
    arrays are handed over as column-major buffers; each call has its own buffers (thread-safe).
    """
    buf, trigger = fn.buffer()
    keep = []
    for i, a in enumerate(args):
        sp = fn.sparsity_in(i)
        flat = np.ascontiguousarray(np.asarray(a, dtype=float).reshape(sp.size1(), sp.size2()).ravel(order="F"))
        keep.append(flat)
        buf.set_arg(i, memoryview(flat))
    outs = []
    for i in range(fn.n_out()):
        out = np.empty(fn.sparsity_out(i).nnz())
        outs.append(out)
        buf.set_res(i, memoryview(out))
    trigger()
    if buf.ret() != 0:
        raise RuntimeError(f"evaluating {fn.name()} failed (status {buf.ret()})")
    return [o.reshape(fn.size1_out(i), fn.size2_out(i), order="F") for i, o in enumerate(outs)]
