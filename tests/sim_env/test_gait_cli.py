"""`puzzlebot gait`: the JSON contract on a one-cycle run, files written, --video's clear refusal."""

import json

import pytest

from puzzlebot.cli import main
from sim_env.video import video_support


def test_gait_json_contract(tmp_path, capsys):
    code = main(["gait", "--scenario", "single", "--cycles", "1", "--period", "1", "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 1
    assert [p["name"] for p in out["positions"]] == ["outer_1", "inner_2", "inner_3", "outer_4"]
    for p in out["positions"]:
        assert set(p) >= {"name", "slip_mm", "slip_fraction", "disconnected_at_cycle"}
    assert out["sim_seconds"] > 0 and out["wall_seconds"] > 0
    assert out["realtime_factor"] == pytest.approx(out["sim_seconds"] / out["wall_seconds"])
    for name in ("gait_single.csv", "gait_single.png", "gait_single.json"):
        assert (tmp_path / name).stat().st_size > 0


def test_video_says_why_it_cannot_render(tmp_path, capsys):
    reason = video_support()
    if reason is None:
        pytest.skip("this machine can render video")
    code = main(["gait", "--cycles", "1", "--out", str(tmp_path), "--video", str(tmp_path / "a.mp4"), "--json"])
    assert code == 2
    assert "cannot render" in capsys.readouterr().err
