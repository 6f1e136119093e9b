"""The project's contracts with its users and with CI."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.heavy(seconds=115)

ROOT = Path(__file__).resolve().parents[1]


def _quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```\n(.*?)\n```", section, flags=re.S)


def test_readme_has_exactly_two_setup_commands_each_self_contained():
    commands = _quick_start_commands()
    assert len(commands) == 2, commands
    for cmd in commands:
        assert "\n" not in cmd.strip()
        assert "python3 -m venv --clear .venv" in cmd, "each command makes its own fresh environment"
        assert "pip install" in cmd
    assert "puzzlebot demo" in commands[0]
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_test_command_verbatim():
    test_cmd = _quick_start_commands()[1].strip()
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_cmd in ci.splitlines()


def test_cli_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "puzzlebot", "--help"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    assert "bench" in out


def test_demo_quick_reports_every_stage(tmp_path):
    import json

    proc = subprocess.run([sys.executable, "-m", "puzzlebot", "demo", "--quick", "--json", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True)
    summary = json.loads(proc.stdout)
    assert proc.returncode == (0 if summary["ok"] else 1)
    names = [s["name"] for s in summary["stages"]]
    assert names == ["topology", "docking", "optimize", "calibrate", "gait"]
    for s in summary["stages"]:
        assert {"name", "ok", "seconds"} <= set(s)
        assert s["ok"], s.get("error")
    assert summary["ok"] and proc.returncode == 0
    # Every row of the paper's table has this run's number, and the gait rows name all four positions.
    for row in summary["paper_table"]:
        assert {"quantity", "paper", "this_run"} <= set(row) and row["this_run"] is not None, row
    for row in summary["paper_table"][-2:]:
        assert all(name in row["this_run"] for name in ("outer_1", "inner_2", "inner_3", "outer_4"))
    # The best designs come with how much of their objective the mesh decides.
    best = next(s for s in summary["stages"] if s["name"] == "optimize")["result"]["positions"]
    assert all(0 <= best[p]["mesh_spread"] < 1 for p in ("upper", "lower")), best
    assert all(0 <= best[p]["mesh_spread_marker_mm"] < 1 for p in ("upper", "lower")), best  # mm
    assert "mesh spread of the best: upper" in summary["paper_table"][3]["this_run"]
    assert "mm at the markers" in summary["paper_table"][3]["this_run"]
    assert all(sorted(i for g in best[p]["mesh_spread_states"] for i in g) == [0, 1, 2] for p in ("upper", "lower"))
    # ... and their objective and X0's on a mesh of half the element size, solved there, not copied
    for p in ("upper", "lower"):
        assert best[p]["half_mesh_best"] > 0 and best[p]["half_mesh_x0"] > 0, best[p]
        assert best[p]["half_mesh_best"] != best[p]["best_value"]
    assert "at half the element size, best / X0: upper" in summary["paper_table"][3]["this_run"]
    assert json.loads((tmp_path / "summary.json").read_text())["paper_table"] == summary["paper_table"]
    # ... and which machine and libraries made it, as the interpreter that ran it reports them
    import numpy
    import warp

    assert summary["software"]["packages"]["numpy"] == numpy.__version__
    assert summary["software"]["packages"]["warp-lang"] == warp.__version__
    report = (tmp_path / "report.md").read_text()
    figures = [line.split("(")[1].rstrip(")") for line in report.splitlines() if line.startswith("![")]
    assert any("gait_collective" in f for f in figures) and any("mechanism_upper" in f for f in figures)
    assert all((tmp_path / f).exists() for f in figures)


def test_the_software_record_names_the_installed_versions_and_none_for_a_missing_package(monkeypatch):
    import platform

    import scipy

    import puzzlebot
    from puzzlebot import io

    monkeypatch.setattr(io, "SOFTWARE_PACKAGES", ("puzzlebot", "scipy", "no-such-package-for-puzzlebot"))
    record = io.software_record()
    assert record["packages"] == {"puzzlebot": puzzlebot.__version__, "scipy": scipy.__version__,
                                  "no-such-package-for-puzzlebot": None}
    assert record["python"] == platform.python_version() and record["cpu_count"] >= 1 and record["cpu"]


def test_the_software_record_names_the_blas_kernels_and_numpy_simd_the_environment_forced(older_cpu_environment,
                                                                                         python_output):
    """OpenBLAS picks its kernels per CPU and numpy its ufuncs' SIMD code, and past a snap-through they
    decided a solve (docs/docking.md): forced to an older CPU's, the record must say so."""
    import json

    forced, disabled = older_cpu_environment["OPENBLAS_CORETYPE"], older_cpu_environment["NPY_DISABLE_CPU_FEATURES"]
    code = "import json, numpy; from puzzlebot.io import software_record; print(json.dumps(software_record()))"
    record = json.loads(python_output(code, older_cpu_environment))
    assert record["openblas_coretype"] == forced
    assert [lib["kernels"] for lib in record["blas"] if lib["api"] == "openblas"][0] == forced, record["blas"]
    assert record["npy_disable_cpu_features"] == disabled
    assert record["numpy_simd"] == [], (disabled, record["numpy_simd"])


def test_every_package_directory_is_listed_for_the_wheel():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {str(p.parent.relative_to(ROOT)).replace("/", ".")
             for top in ("fem", "models", "optimizer", "sim_env", "puzzlebot")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found == listed


def test_the_full_demo_calls_calibrate_with_every_option_its_cli_has(tmp_path, monkeypatch):
    # The full demo's diagnose once failed on a Namespace built by hand that lacked the newer --workers;
    # --quick (what the suite runs end to end) does not diagnose. The calls are recorded, not run.
    import argparse

    from puzzlebot.cli import build_parser
    from puzzlebot.commands import calibrate, demo

    calls = []

    def record(ns, action):
        calls.append((action, ns))
        if action == "synthesize":  # the file the next calls read (checked at parse time)
            Path(ns.out).write_text("{}")
        return {"files": []}

    for action in ("synthesize", "compare", "diagnose"):
        monkeypatch.setattr(calibrate, f"_{action}", lambda ns, action=action: record(ns, action))
    demo._calibrate(argparse.Namespace(quick=False), tmp_path, {})
    assert [a for a, _ in calls] == ["synthesize", "compare", "diagnose"]
    data = str(tmp_path / "specimen.json")
    required = {"synthesize": ["--out", "x.json"], "compare": ["--data", data], "diagnose": ["--data", data]}
    for action, ns in calls:
        cli = build_parser().parse_args(["calibrate", action, *required[action]])
        missing = set(vars(cli)) - set(vars(ns)) - {"command", "verbose", "_run"}  # the top-level parser's
        assert not missing, (action, missing)


def test_result_files_get_the_mode_the_umask_gives_every_file(tmp_path):
    # mkstemp's 0600 had made every JSON result unreadable to colleagues beside readable PNGs and VTUs.
    import os

    from puzzlebot.io import write_json_atomic

    previous = os.umask(0o022)
    try:
        for umask, mode in ((0o022, 0o644), (0o077, 0o600)):
            os.umask(umask)
            path = write_json_atomic(tmp_path / f"r{umask:o}.json", {"objective": 1.0})
            assert path.stat().st_mode & 0o777 == mode and (tmp_path / "x.png").touch() is None
            assert (tmp_path / "x.png").stat().st_mode & 0o777 == mode
            (tmp_path / "x.png").unlink()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["r22.json", "r77.json"]  # no temporary left
    finally:
        os.umask(previous)


@pytest.mark.parametrize("action", [["synthesize"], ["import", "--csv", "m.csv"]])
def test_a_measurement_file_out_that_is_a_directory_is_refused_before_any_work(tmp_path, capsys, monkeypatch, action):
    # It had failed with an IsADirectoryError traceback once the file was written, after the solves.
    from puzzlebot.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.csv").write_text("")
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", *action, "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert f"--out {tmp_path} is a directory; valid: a file path, e.g. m.json" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["topology"], ["simulate"], ["demo", "--quick"], ["optimize"]])
def test_an_output_directory_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, command):
    from puzzlebot.cli import main

    (tmp_path / "taken").write_text("")
    with pytest.raises(SystemExit) as exit_:
        main([*command, "--out", str(tmp_path / "taken")])
    assert exit_.value.code == 2
    assert f"--out {tmp_path / 'taken'} is a file; valid: a directory" in capsys.readouterr().err


def test_an_input_error_is_one_line_and_with_v_its_traceback_too(capsys):
    from puzzlebot.cli import main

    assert main(["simulate", "--design", "9,3,3:5,5,5,5,5"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["puzzlebot simulate: error: design violates 'bounds of heights': "
                                        "h1 = 9 mm is outside [3.5, 8] mm"]
    assert main(["-v", "simulate", "--design", "9,3,3:5,5,5,5,5"]) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and 'models/lattice.py", line' in err
    assert err.strip().splitlines()[-1].startswith("puzzlebot simulate: error: design violates")


def test_an_error_after_parsing_names_the_subcommand_as_argparse_does(tmp_path, capsys):
    from puzzlebot.cli import main

    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["calibrate", "compare", "--data", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"puzzlebot calibrate compare: error: measurement field '(file)': {bad} is not valid JSON: "
        "Expecting property name enclosed in double quotes: line 1 column 2 (char 1)"]


@pytest.mark.parametrize("argv, option", [
    (["compare", "--data", "{missing}"], "--data"),
    (["diagnose", "--data", "{tmp}/m.json", "--config", "{missing}"], "--config"),
    (["import", "--csv", "{missing}", "--out", "{tmp}/m.json"], "--csv"),
])
def test_an_input_file_that_does_not_exist_is_refused_at_parse_time(tmp_path, capsys, argv, option):
    # It had been a FileNotFoundError traceback, exit 1.
    from puzzlebot.cli import main

    (tmp_path / "m.json").write_text("{}")
    missing = tmp_path / "none"
    argv = [a.format(missing=missing, tmp=tmp_path) for a in argv]
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", *argv])
    assert exit_.value.code == 2
    assert f"error: argument {option}: {option} {missing}: no such file" in capsys.readouterr().err
