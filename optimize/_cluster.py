"""The Dask backend of ``seattune tune``: connect to a running dask.distributed scheduler.

Design: the study's trial loop stays in the client process (the sampler sees every finished
trial, so a run with a fixed seed proposes exactly what the serial run proposes) and each
trial's pulses go to the cluster, one task per worker thread
(:func:`seattune.simulation.batch.evaluate_pulses` with ``client``). A Dask worker is a
long-lived process, so it compiles or loads the model once (the per-process simulator cache)
and keeps it for every later trial; a worker lost mid-trial has its task re-run by Dask on
another. Several trials in flight (``--n-jobs K``: K trial loops in the client) keep a large
cluster busy. The scheduler, the workers and their placement are Dask's.
"""

from __future__ import annotations

import re

from seattune.errors import InputError

CONNECT_TIMEOUT_S = 10.0
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9._-]*):(\d{1,5})")


def check_address(address: str) -> str:
    """``address`` if it reads ``tcp://HOST:PORT`` (or ``tls://``), else an InputError."""
    m = _ADDRESS.fullmatch(address.strip())
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise InputError("--scheduler", f"{address!r}: expected a Dask scheduler address like tcp://HOST:8786")
    return address.strip()


def connect(address: str, timeout_s: float | None = None):
    """A ``distributed.Client`` on the scheduler at ``address``, with at least one worker."""
    address = check_address(address)
    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--backend", "dask: dask.distributed is not installed "
                                      "(pip install 'seattune[distributed]')") from None
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError("--scheduler", f"{address}: no Dask scheduler answered within {timeout_s:g} s "
                                        f"({type(exc).__name__}: {exc}); start one with `dask scheduler`") from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (OSError, TimeoutError):
        client.close()
        raise InputError("--scheduler", f"{address}: the scheduler has no workers after {timeout_s:g} s; "
                                        f"start some with `dask worker {address}`") from None
    return client
