"""The project's contracts with its users and with CI."""

import re
import subprocess
import sys
from pathlib import Path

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
    assert "topology" in names
    for s in summary["stages"]:
        assert {"name", "ok", "seconds"} <= set(s) and (s["ok"] or s["error"])
    assert (tmp_path / "summary.json").exists()


def test_every_package_directory_is_listed_for_the_wheel():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {str(p.parent.relative_to(ROOT)).replace("/", ".")
             for top in ("fem", "models", "optimizer", "sim_env", "puzzlebot")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found == listed
