"""Smoke test of examples/fem_sma_lattice.py: the wires contract the tab, patches and shell stay rigid."""

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "fem_sma_lattice.py"


def test_example_runs_and_contracts_the_tab(tmp_path):
    spec = importlib.util.spec_from_file_location("fem_sma_lattice", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    summary = module.main(["--smoke", "--out", str(tmp_path)])
    assert summary["converged"], summary["reason"]
    assert summary["row1_contraction_mm"] > 0.1
    assert summary["shell_rigid"]
    assert all(Path(f).exists() for f in summary["files"])
