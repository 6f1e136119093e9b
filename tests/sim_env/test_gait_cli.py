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
    assert out["sim_seconds"] == pytest.approx(0.5 + 1.0)  # the settle, then one cycle of the period asked for
    assert out["wall_seconds"] > 0
    assert out["realtime_factor"] == pytest.approx(out["sim_seconds"] / out["wall_seconds"])
    for name in ("gait_single.csv", "gait_single.png", "gait_single.json"):
        assert (tmp_path / name).stat().st_size > 0


def test_video_without_an_encoder_is_refused_with_the_reason(tmp_path, capsys, monkeypatch):
    import sim_env.video

    monkeypatch.setattr(sim_env.video, "_ffmpeg", lambda: None)
    code = main(["gait", "--cycles", "1", "--out", str(tmp_path), "--video", str(tmp_path / "a.mp4"), "--json"])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot render" in err and "ffmpeg" in err
    assert not (tmp_path / "a.mp4").exists()


def test_video_renders_one_frame_per_tenth_of_a_simulated_second(tmp_path, capsys):
    # The test extra brings imageio-ffmpeg; offscreen GL (EGL) is what this machine and CI have.
    # Where GL is missing the command must say so instead.
    video = tmp_path / "gait.mp4"
    code = main(["gait", "--cycles", "1", "--period", "2", "--out", str(tmp_path), "--video", str(video), "--json"])
    reason = video_support()
    if reason is not None:
        assert code == 2 and "cannot render" in capsys.readouterr().err
        return
    assert code == 0
    import imageio_ffmpeg

    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    # The run the JSON reports, frame by frame: the 0.5 s settle and 4 states held 0.5 s each, at 10
    # frames per simulated second.
    out = json.loads(capsys.readouterr().out)
    assert frames == 25 == round(out["sim_seconds"] * 10) and str(video) in out["files"]
    assert not list(tmp_path.glob(".*"))  # ffmpeg wrote a temporary, renamed onto gait.mp4


@pytest.mark.parametrize("argv, message", [
    (["--design", "{missing}"], "--design {missing}: no such file"),
    (["--design", "{nokey}"], "--design {nokey}: JSON without a 'design' key"),
    (["--seed", "-1"], "--seed = -1 is invalid; valid range: [0, inf)"),
    (["--design", "{nokey}", "--tab-stiffness", "0.5"], "--tab-stiffness 0.5: give one"),
    (["--period", "0.01"], "period = 0.01 is invalid; valid range: [4 x timestep = 0.08, inf) s"),
])
def test_bad_input_exits_2_naming_it(tmp_path, capsys, argv, message):
    files = {"missing": tmp_path / "none.txt", "nokey": tmp_path / "run.json"}
    files["nokey"].write_text('{"objective": 1.0}')
    argv = [a.format(**files) for a in argv]
    assert main(["gait", "--cycles", "1", *argv, "--out", str(tmp_path / "out"), "--json"]) == 2
    assert message.format(**files) in capsys.readouterr().err
