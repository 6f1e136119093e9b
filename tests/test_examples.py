"""Every example is a test: each script in examples/ runs at its --smoke size."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_there_are_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_at_smoke_size(script, tmp_path):
    text = script.read_text()
    assert text.lstrip().startswith('"""'), "a banner docstring with the problem and its reference"
    proc = subprocess.run([sys.executable, str(script), "--smoke", "--out", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert any(tmp_path.iterdir()), "the example wrote its outputs under --out"


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_optimize_docking_reruns_into_its_folder_only_with_resume(tmp_path):
    first = _run("optimize_docking.py", "--smoke", "--out", str(tmp_path))
    assert first.returncode == 0, first.stderr[-2000:]
    log = (tmp_path / "search.jsonl").read_text()
    again = _run("optimize_docking.py", "--smoke", "--out", str(tmp_path))
    assert again.returncode == 2 and "--resume" in again.stderr and "Traceback" not in again.stderr, again.stderr
    resumed = _run("optimize_docking.py", "--smoke", "--out", str(tmp_path), "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert (tmp_path / "search.jsonl").read_text() == log, "a finished run resumed evaluates nothing again"
    assert resumed.stdout == first.stdout


def test_the_sma_lattice_example_fails_when_the_wires_do_not_contract_the_tab(tmp_path):
    run = _run("fem_sma_lattice.py", "--smoke", "--force", "0", "--out", str(tmp_path))
    assert run.returncode == 1 and "a wire did not contract the tab" in run.stderr, run.stderr[-2000:]
