"""The package's public names."""

from __future__ import annotations

import subprocess
import sys

import sonarlab as sl

LATER = ("sonarlab.sim", "sonarlab.report", "sonarlab.labels", "sonarlab.plot")


def test_evaluate_is_the_function_even_after_its_module_loads() -> None:
    import sonarlab.evaluate  # noqa: F401 - the import that would rebind the name

    assert callable(sl.evaluate)
    assert sl.evaluate.__module__ == "sonarlab.evaluate"


def test_later_layers_load_on_first_use() -> None:
    code = f"import sys, sonarlab; print(sorted(m for m in {LATER!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert sl.sim.simulate is not None
    assert sl.LabelStore.__name__ == "LabelStore"
    assert callable(sl.plot.scan)
    assert callable(sl.report.build)


def test_every_public_name_resolves() -> None:
    for name in sl.__all__:
        assert getattr(sl, name) is not None, name
