"""Shared fixtures: compiled simulators are built once per test session (and cached on disk)."""

from __future__ import annotations

import pytest

from seattune.pulses.library import get_pulse


@pytest.fixture(scope="session")
def sn16():
    return get_pulse("SN16")


@pytest.fixture(scope="session")
def tr24():
    return get_pulse("TR24")


_STUDY = """
[study]
name = "{name}"
seat = "semiactive"
seed = {seed}

[method]
name = "{method}"
{method_options}

[budget]
n_trials = {n}

[pulses]
set = "{pulses}"

[[objectives]]
kind = "score"
"""

_PARAMETERS = {
    "control.Kv": '[[parameters]]\nname = "control.Kv"\nlower = 100.0\nupper = 400.0\nlog = true\n',
    "control.K_MR": '[[parameters]]\nname = "control.K_MR"\nlower = 0.001\nupper = 0.02\nlog = true\n',
}


def small_study_text(name, n, *, seed=3, method="random", method_options="", pulses="SN16",
                     parameters=("control.Kv",)) -> str:
    """A small semiactive study (score objective, few trials) for the tuning tests."""
    text = _STUDY.format(name=name, seed=seed, method=method, method_options=method_options, n=n, pulses=pulses)
    return text + "".join("\n" + _PARAMETERS[p] for p in parameters)


@pytest.fixture(scope="session")
def postgres():
    """A PostgreSQL server of the tests' own on loopback (Debian's binaries), or a skip saying why."""
    from seattune._postgres import PostgresUnavailable, TemporaryPostgres

    server = TemporaryPostgres()
    try:
        server.start()
    except PostgresUnavailable as exc:
        pytest.skip(f"PostgreSQL server could not be started: {exc}")
    try:
        yield server
    finally:
        server.stop()


def error_line(result) -> str:
    """The one 'Error:' line of a failed command (exit status 2, no traceback)."""
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = [ln for ln in result.output.splitlines() if ln.startswith("Error:")]
    assert len(lines) == 1, result.output
    return lines[0]
