"""`puzzlebot bench`: options refused at parse time, the record every bench writes, and the cheap cases of
gait, fem and calibration. No timings are asserted: the machine is shared (speed is the benchmarks' job)."""

import json
import sys

import pytest

from puzzlebot.cli import main
from puzzlebot.commands import bench


def _no_work(*args, **kwargs):
    raise AssertionError("the bench started its work before refusing the option")


@pytest.mark.parametrize("target", list(bench.BENCHES))
@pytest.mark.parametrize("value", ["0", "-3", "abc"])
def test_repeats_is_refused_at_parse_time_naming_the_option(target, value, tmp_path, capsys, monkeypatch):
    import importlib

    monkeypatch.setattr(importlib.import_module(bench.BENCHES[target]), "run", _no_work)
    with pytest.raises(SystemExit) as exc:
        main(["bench", target, "--repeats", value, "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"puzzlebot bench {target}: error: argument --repeats: " in err
    assert repr(value) in err if value == "abc" else f"{value} is outside the valid range [1, inf)" in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("argv, option", [
    (["gait", "--cycles", "0"], "--cycles"),
    (["optimizer", "--seeds", "0"], "--seeds"),
    (["optimizer", "--docking-seeds", "0"], "--docking-seeds"),
    (["fem", "--skfem-repeats", "-5"], "--skfem-repeats"),
    (["fem", "--size", "0"], "--size"),
    (["fem", "--cases", "block-5k,bogus"], "--cases"),
    (["calibration", "--workers", "0"], "--workers"),
    (["calibration", "--noise-mm", "-1"], "--noise-mm"),
    (["env", "--steps", "0"], "--steps"),
])
def test_other_options_are_refused_at_parse_time(argv, option, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert f"puzzlebot bench {argv[0]}: error: argument {option}: " in capsys.readouterr().err


def test_a_target_may_set_its_own_repeats_default():
    parser = bench.argparse.ArgumentParser()
    bench.add_arguments(parser)
    assert parser.parse_args(["gait"]).repeats == 1
    assert parser.parse_args(["calibration"]).repeats == 1
    assert parser.parse_args(["topology"]).repeats == bench.DEFAULT_REPEATS


def test_every_bench_result_carries_software_options_load_and_its_file(tmp_path, capsys, monkeypatch):
    import puzzlebot.benchmarks.topology as topology

    monkeypatch.setattr(topology, "run", lambda args: {"value": 1.5, "repeats": args.repeats})
    assert main(["bench", "topology", "--repeats", "2", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    path = tmp_path / "bench_topology.json"
    written = json.loads(path.read_text())
    assert written == out
    assert written["value"] == 1.5 and written["repeats"] == 2
    assert written["options"]["repeats"] == 2 and written["options"]["out"] == str(tmp_path)
    assert written["software"]["python"] and "numpy" in written["software"]["packages"]
    assert len(written["loadavg_before"]) == 3 and len(written["loadavg_after"]) == 3
    assert written["started_at"].startswith("20")
    assert written["files"] == [str(path)]
    # Without --json the path is printed.
    assert main(["bench", "topology", "--repeats", "1", "--out", str(tmp_path)]) == 0
    assert f"wrote {path}" in capsys.readouterr().out


def test_bench_gait_times_its_repeats_against_the_bare_loop(tmp_path, capsys):
    assert main(["bench", "gait", "--cycles", "1", "--repeats", "2", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["repeats"] == 2 and len(out["wall_seconds_all"]) == 2 and len(out["bare_seconds_all"]) == 2
    assert out["steps"] == round(out["sim_seconds"] / out["timestep_s"]) == out["bare_steps"]  # short run: all steps
    per_step = out["wall_seconds"] / out["steps"], out["bare_seconds"] / out["bare_steps"]
    assert out["overhead"] == pytest.approx(per_step[0] / per_step[1])
    assert out["slip_identical"] is True
    assert out["software"]["packages"]["mujoco"] == out["mujoco"]


def test_bench_fem_runs_the_selected_cases_and_notes_a_missing_skfem(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "skfem", None)  # `import skfem` raises ImportError
    argv = ["bench", "fem", "--cases", "cook,skfem", "--repeats", "2", "--no-cold-compile", "--out", str(tmp_path),
            "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert [c["name"] for c in out["cases"]] == ["cook"]
    assert out["cases"][0]["repeats"] == 2 and out["cases"][0]["warmup"] == 1 and len(out["cases"][0]["times"]) == 2
    assert abs(out["cases"][0]["error"]) < 0.05  # Cook's membrane against 23.96
    assert out["skfem_ratio"] is None and out["skfem"] is None
    assert any("scikit-fem not installed" in n for n in out["notes"])
    assert "scikit-fem not installed" in captured.err
    assert "scikit-fem" in out["software"]["packages"]
    assert (tmp_path / "bench_fem.json").exists()


def test_bench_fem_no_docking_leaves_out_the_docking_cases():
    from puzzlebot.benchmarks import fem

    args = bench.argparse.Namespace(cases=None, no_docking=True)
    assert fem._selected(args) == [n for n in fem.CASES if not n.startswith("docking")]
    args = bench.argparse.Namespace(cases=("cook", "docking_upper"), no_docking=True)
    assert fem._selected(args) == ["cook"]


@pytest.mark.parametrize("currents", ["-0.1,0.2", "0.1,-0.2"])
def test_bench_calibration_checks_its_currents_before_the_timed_diagnose(currents, tmp_path, capsys, monkeypatch):
    import models.docking_calibration

    monkeypatch.setattr(models.docking_calibration, "synthesize", _no_work)
    assert main(["bench", "calibration", f"--currents={currents}", "--out", str(tmp_path)]) == 2
    k = 0 if currents.startswith("-") else 1
    assert f"--currents[{k}] = -0.{k + 1}" in capsys.readouterr().err
