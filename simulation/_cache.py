"""On-disk cache of compiled CasADi functions, keyed by model structure and options.

Compiling the step function takes seconds to minutes; loading a cached one milliseconds. The
cache folder is ``$SEATTUNE_CACHE`` or ``~/.cache/seattune``. An entry is a shared library that
this package compiled from CasADi's generated C (the same code and gcc commands as CasADi's own
``jit``) and an index ``<name>-<key>.json`` recording the library's file name and SHA-256.

Trust model: loading a library runs its code, so a library is loaded only from the cache folder,
only after its SHA-256 matches the index, and the folder must be a folder owned by this user that
neither group nor others can write (created 0700; the default one is tightened to 0700, and
emptied if it was writable by others). A changed or corrupt library is recompiled with a one-line
warning, never loaded. Nothing is loaded from, or left in, the system temp folder: the C source
and object files are written in a private ``.build-*`` folder inside the cache folder and removed.
An unusable ``$SEATTUNE_CACHE`` (empty, a file, not creatable, not writable, shared) falls back to
the default folder, and an unusable default to a private temporary folder removed at exit, each
with a one-line warning. What this does not defend against: someone who can already write as
this user (or root) can replace a library and its index together.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import json
import logging
import os
import platform
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from seattune import _io

log = logging.getLogger(__name__)

CACHE_ENV = "SEATTUNE_CACHE"

JIT_FLAGS = ("-O2", "-march=native")
"""Measured on the 2-core CI machine (one semiactive pulse, best of 60): -O1 14.6 ms, -O2 14.4,
-O3 17.3, -O2 -march=native 13.0. Native code is tied to the CPU, so the CPU's signature is part
of every cache key (a cache folder shared by different machines stays correct)."""

FALLBACK_FLAGS = ("-O2",)
"""Used where the compiler rejects ``-march=native``."""

_ENTRY_FILES = ("*.so", "*.json", "*.casadi")
"""What a cache folder holds (``*.casadi``: entries of earlier versions, no longer read)."""


def default_cache_dir() -> Path:
    return Path.home() / ".cache" / "seattune"


def cache_dir() -> Path:
    """The cache folder: ``$SEATTUNE_CACHE`` where usable, else the default, else a private
    temporary folder (module docstring); resolved, and any warning given, once per process."""
    return _resolve_cache_dir(os.environ.get(CACHE_ENV), str(default_cache_dir()))


@functools.lru_cache(maxsize=None)
def _resolve_cache_dir(env_value: str | None, default: str) -> Path:
    if env_value is not None:
        folder = Path(env_value).expanduser().absolute()
        problem = "is empty" if env_value == "" else _unusable(folder)
        if problem is None:
            return folder
        log.warning("%s=%r %s (expected a folder this user owns and can write, not writable by "
                    "group or others): using %s", CACHE_ENV, env_value, problem, default)
    problem = _unusable(Path(default), tighten=True)
    if problem is None:
        return Path(default)
    private = Path(tempfile.mkdtemp(prefix="seattune-cache-"))
    atexit.register(shutil.rmtree, private, ignore_errors=True)
    log.warning("cache folder %s %s: compiling into %s, removed at exit (set %s to a folder of "
                "yours to keep the compiled code)", default, problem, private, CACHE_ENV)
    return private


def _unusable(folder: Path, tighten: bool = False) -> str | None:
    """Why ``folder`` cannot hold the cache (created 0700 where missing), or None.
    ``tighten``: make an own folder 0700, emptying it first if others could write it."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except FileExistsError:
        return "is a file, not a folder"
    except NotADirectoryError:
        return "has a file, not a folder, in its path"
    except OSError as exc:
        return f"cannot be created ({exc.strerror})"
    st = folder.stat()
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    euid = os.geteuid() if hasattr(os, "geteuid") else st.st_uid  # no user ids on Windows
    if st.st_uid != euid:
        return f"is owned by user id {st.st_uid}, not by this user ({euid})"
    if st.st_mode & 0o022 and not tighten:
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    if st.st_mode & 0o077 and tighten:
        if st.st_mode & 0o022:
            log.warning("cache folder %s was writable by group or others (mode %o): emptied and "
                        "made private (0700)", folder, stat.S_IMODE(st.st_mode))
            for pattern in _ENTRY_FILES:
                for entry in folder.glob(pattern):
                    entry.unlink(missing_ok=True)
        try:
            os.chmod(folder, 0o700)
        except OSError as exc:
            return f"cannot be made private ({exc.strerror})"
    try:  # the real test of writability (root writes through a read-only mode)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"is not writable ({exc.strerror})"
    return None


def compiler_available() -> bool:
    return _compiler() is not None


def _compiler() -> str | None:
    return shutil.which("gcc") or shutil.which("cc")


def compiled(key: str, fn: ca.Function, *, reverse: bool = False) -> ca.Function:
    """``fn`` compiled to native code; loaded from the cache when a verified entry for ``key``
    and its graph exists, else compiled and cached. ``reverse``: the library also holds the
    reverse derivative (``adj1_<name>``, which CasADi's ``external`` finds and uses for every
    adjoint sweep through ``fn``; the gradient path's reverse mode), so a second process loads
    the function and its derivative instead of compiling them again."""
    if not compiler_available():
        log.warning("no C compiler found: running %s in CasADi's virtual machine (slower)", fn.name())
        return fn
    blob = key + fn.serialize() + ca.__version__ + " ".join(JIT_FLAGS) + cpu_signature() + ("+adj1" if reverse else "")
    folder = cache_dir()
    stem = f"{fn.name()}-{hashlib.sha256(blob.encode()).hexdigest()[:20]}"
    index = folder / f"{stem}.json"
    loaded = _load(index, fn.name())
    if loaded is not None:
        return loaded
    log.info("compiling %s (%d instructions); cached in %s", fn.name(), fn.n_instructions(), index)
    library = _build(fn, folder, stem, reverse)
    return ca.external(fn.name(), str(library))


def _load(index: Path, name: str) -> ca.Function | None:
    """The function of the entry ``index`` if its library's SHA-256 is the recorded one; None
    (with a warning, the bad library deleted) where the entry is missing, unreadable or altered."""
    try:
        text = index.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        entry = json.loads(text)
        library_name, recorded = str(entry["library"]), str(entry["sha256"])
        if Path(library_name).name != library_name or not library_name.endswith(".so"):
            raise ValueError(f"library {library_name!r} is not a file name in the cache folder")
        library = index.parent / library_name
        data = library.read_bytes()
    except (OSError, ValueError, KeyError, TypeError) as exc:
        log.warning("cache entry %s unreadable (%s): recompiling", index, exc)
        return None
    if hashlib.sha256(data).hexdigest() != recorded:
        log.warning("cache entry %s: the library %s does not match the SHA-256 recorded when it "
                    "was written (corrupt or altered): not loaded, recompiling", index, library.name)
        library.unlink(missing_ok=True)
        return None
    try:
        return ca.external(name, str(library))
    except RuntimeError as exc:
        log.warning("cache entry %s failed to load (%s): recompiling", index, str(exc).splitlines()[0][:200])
        return None


def _build(fn: ca.Function, folder: Path, stem: str, reverse: bool = False) -> Path:
    """Compile ``fn`` (CSE on its SX graph, CasADi's generated C, the gcc commands of CasADi's
    shell compiler) into ``folder``: the library under a name holding its SHA-256, written
    atomically, then its index. ``reverse``: with the reverse derivative beside it."""
    sx_in = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    sx_fn = ca.Function(fn.name(), sx_in, fn.call(sx_in), fn.name_in(), fn.name_out(), {"cse": True})
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)  # removed since it was checked
    with tempfile.TemporaryDirectory(prefix=".build-", dir=folder) as scratch:
        gen = ca.CodeGenerator(f"seattune_{fn.name()}", {"prefix": "jit"})
        gen.add(sx_fn)
        if reverse:
            gen.add(sx_fn.reverse(1))
        source = gen.generate(scratch + os.sep)
        flags = JIT_FLAGS
        try:
            built = _gcc(source, Path(scratch), flags)
        except RuntimeError as exc:
            log.warning("compiling with %s failed (%s): retrying with %s", " ".join(JIT_FLAGS),
                        str(exc).splitlines()[0][:200], " ".join(FALLBACK_FLAGS))
            flags = FALLBACK_FLAGS
            built = _gcc(source, Path(scratch), flags)
        with open(built, "rb") as fh:
            digest = hashlib.sha256(fh.read()).hexdigest()
            os.fsync(fh.fileno())
        library = folder / f"{stem}-{digest[:16]}.so"
        os.replace(built, library)
        _io.fsync_dir(folder)
    _io.write_text(folder / f"{stem}.json", json.dumps(
        {"library": library.name, "sha256": digest, "flags": list(flags), "casadi": ca.__version__}) + "\n")
    return library


def _gcc(source: str, scratch: Path, flags) -> Path:
    """``source`` compiled and linked into ``scratch``/lib.so, as CasADi's shell compiler does."""
    cc = _compiler()
    obj, lib = scratch / "lib.o", scratch / "lib.so"
    for cmd in ([cc, *flags, "-fPIC", "-c", source, "-o", str(obj)], [cc, str(obj), "-o", str(lib), "-shared"]):
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {(done.stderr or done.stdout).strip()[:400]}")
    return lib


@functools.lru_cache(maxsize=1)
def jit_directory() -> str:
    """A private folder in the cache folder for CasADi's own ``jit`` (the gradient path), removed
    at exit; with a trailing separator, as CasADi's ``directory`` option wants it."""
    scratch = tempfile.mkdtemp(prefix=".build-", dir=cache_dir())
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    return scratch + os.sep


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
