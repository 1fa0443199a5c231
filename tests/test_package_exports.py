"""Each sub-package's public names: ``__all__`` resolves, and matches the docstring's listing.

Every sub-package docstring ends with one ``Exports (``__all__``): ``a``, ``b``.`` paragraph
(the one format); these tests read that paragraph and compare it with ``__all__`` both ways,
and import every name, so a name added to one and not the other, or a lazy export that points
at the wrong module, fails here.
"""

from __future__ import annotations

import importlib
import inspect
import re
import subprocess
import sys

import pytest

PACKAGES = ("pulses", "model", "simulation", "criteria", "scoring", "optimize")


def docstring_exports(doc: str) -> list[str]:
    """The names of the docstring's ``Exports (``__all__``):`` paragraph (up to a blank line)."""
    start = doc.index("Exports (``__all__``):")
    paragraph = doc[start:].split("\n\n")[0]
    return re.findall(r"``(\w+)``", paragraph.removeprefix("Exports (``__all__``):"))


@pytest.mark.parametrize("name", PACKAGES)
def test_the_docstring_lists_exactly_the_names_of_all(name):
    pkg = importlib.import_module(f"seattune.{name}")
    listed = docstring_exports(pkg.__doc__)
    assert len(listed) == len(set(listed)), f"{name}: a name listed twice"
    assert set(listed) == set(pkg.__all__), (
        f"seattune.{name}: docstring only {sorted(set(listed) - set(pkg.__all__))}, "
        f"__all__ only {sorted(set(pkg.__all__) - set(listed))}")


@pytest.mark.parametrize("name", PACKAGES)
def test_every_name_of_all_resolves_to_an_object_of_seattune(name):
    pkg = importlib.import_module(f"seattune.{name}")
    for export in pkg.__all__:
        obj = getattr(pkg, export)
        if inspect.isclass(obj) or inspect.isfunction(obj) or inspect.ismodule(obj):
            where = obj.__name__ if inspect.ismodule(obj) else obj.__module__
            assert where.startswith("seattune."), f"seattune.{name}.{export} comes from {where}"
        else:  # a constant: defined by one of the package's own modules
            owners = [m for m in list(sys.modules) if m.startswith("seattune.")
                      and getattr(sys.modules[m], export, None) is obj]
            assert owners, f"seattune.{name}.{export}: no seattune module defines it"


def test_the_format_reader_reads_a_listing_and_stops_at_the_paragraph_end():
    doc = "Title.\n\nExports (``__all__``): ``a``, ``B_c``,\n``d``.\n\nNot ``e``.\n"
    assert docstring_exports(doc) == ["a", "B_c", "d"]


def test_simulation_simulator_is_the_module_and_cached_simulator_the_function():
    """In a fresh interpreter (the import order that used to decide it): ``simulator`` is the
    module the docstring lists, ``cached_simulator`` the process-wide simulator."""
    code = ("import inspect\n"
            "from seattune.simulation import simulator\n"
            "from seattune.simulation import cached_simulator\n"
            "from seattune.simulation.batch import simulator as old_name\n"
            "print(inspect.ismodule(simulator), simulator.__name__, cached_simulator.__name__,"
            " old_name is cached_simulator)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "seattune.simulation.simulator", "cached_simulator", "True"]
