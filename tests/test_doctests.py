"""Every docstring example in the package runs and prints what it shows (``doctest``), on the
installed modules (``seattune.*``), so a renamed field or a changed result breaks a test.
Examples marked ``# doctest: +SKIP`` are sketches that need data or minutes; the rest run."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

import seattune

SKIP_MODULES = {"seattune.cli.__main__"}  # runs the command line on import


PACKAGES = ("seattune", "seattune.pulses", "seattune.model", "seattune.simulation", "seattune.criteria",
            "seattune.scoring", "seattune.optimize", "seattune.benchmarks")  # pyproject.toml's package-dir


def _modules() -> list[str]:
    names = set(PACKAGES)
    for pkg in PACKAGES:
        path = importlib.import_module(pkg).__path__
        names |= {info.name for info in pkgutil.walk_packages(path, pkg + ".")}
    return sorted(names - SKIP_MODULES)


def _examples(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    return [t for t in doctest.DocTestFinder(exclude_empty=True).find(module, name)
            if any(not ex.options.get(doctest.SKIP) for ex in t.examples)]


MODULES = _modules()
WITH_EXAMPLES = [n for n in MODULES if _examples(n)]


def test_the_run_layer_has_examples_that_run():
    assert {"seattune.optimize.api", "seattune.optimize.front_comparison"} <= set(WITH_EXAMPLES)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(Path(seattune.__path__[0]).parent)  # the repository root (results/ examples)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in _examples(name):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed (output above)"
