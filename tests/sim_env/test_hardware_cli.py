"""`puzzlebot hardware`: play on the simulated board (JSON contract), dry run, bad input, replay;
the package and the simulated board without pyserial."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from puzzlebot.cli import main
from sim_env.hardware import Bridge, PortError, read_log

ROOT = Path(__file__).resolve().parents[2]


def test_play_on_the_simulated_board_json(tmp_path, capsys):
    log = tmp_path / "s.jsonl"
    code = main(["hardware", "play", "--port", "sim", "--cycles", "2", "--log", str(log), "--out", str(tmp_path),
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["ok"] and out["final_all_off"] is True
    assert out["frames_sent"] == out["replies"] > 8 and out["clamped"] == out["refused"] == out["forced_off"] == 0
    assert out["sim_seconds"] == 8.0 and out["virtual_time"] and out["board"]["version"] == [1, 0]
    entries = read_log(log)
    assert sum(e.get("type") == "SET" and e["dir"] == "tx" for e in entries) == 8
    assert entries[-2]["event"] == "stop_all" and entries[-2]["confirmed"]


def test_limits_from_the_command_line_are_reported(tmp_path, capsys):
    code = main(["hardware", "play", "--port", "loop://", "--cycles", "1", "--current", "0.8", "--max-current",
                 "0.6", "--max-on-time", "0.5", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["clamped"] == 6 and out["forced_off"] == 6, "6 limb switch-ons per rotation cycle"


def test_dry_run_prints_the_channel_sequence_without_a_port(tmp_path, capsys):
    code = main(["hardware", "play", "--dry-run", "--cycles", "2", "--log", str(tmp_path / "d.jsonl"),
                 "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "t=0.000 s  ch4=0.500 A\nt=1.000 s  ch1=0.500 A\nt=2.000 s  ch2=0.500 A  ch6=0.500 A\n" in out
    assert not any(e["dir"] == "rx" for e in read_log(tmp_path / "d.jsonl"))


@pytest.mark.parametrize("argv, message", [
    (["--port", "/dev/puzzlebot-no-such-port"], "cannot open port '/dev/puzzlebot-no-such-port'"),
    ([], "--port is required"),
    (["--port", "sim", "--cycles", "-1"], "--cycles = -1 is invalid"),
    (["--port", "sim", "--max-duty", "1.5"], "--max-duty = 1.5 is invalid; valid range: (0, 1]"),
    (["--port", "/dev/ttyUSB0", "--time-scale", "10"], "--time-scale = 10.0 is invalid on a real port"),
    (["--port", "sim", "--docked", "0"], "--docked = '0' is invalid"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    code = main(["hardware", "play", *argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("puzzlebot hardware play: error: ") and message in err[-1]


@pytest.mark.parametrize("argv, message", [
    (["--dry-run", "--current", "70", "--max-current", "100"],
     "--current = 70.0 is invalid; valid range: [0, 65.535] A"),
    (["--dry-run", "--max-current", "100"], "--max-current = 100.0 is invalid; valid range: [0, 65.535] A"),
    (["--port", "sim", "--current", "65.536"], "--current = 65.536 is invalid; valid range: [0, 65.535] A"),
    (["--port", "sim", "--current", "nan"], "--current = nan is invalid"),
    (["--port", "sim", "--period", "0"], "--period = 0.0 is invalid; valid range: (0, inf) s"),
    (["--port", "sim", "--max-on-time", "-1"], "--max-on-time = -1.0 is invalid; valid range: (0, inf) s"),
    (["--port", "sim", "--modules", "0"], "--modules = 0 is invalid; valid range: [1, inf)"),
    (["--port", "sim", "--baud", "0"], "--baud = 0 is invalid; valid range: [1, inf) bit/s"),
])
def test_bad_numbers_are_refused_before_anything_is_opened(tmp_path, capsys, argv, message):
    log = tmp_path / "s.jsonl"
    code = main(["hardware", "play", *argv, "--log", str(log), "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("puzzlebot hardware play: error: ") and message in err[-1]
    assert not log.exists(), "Bridge.open opens the log first: no log, no port, no HELLO"


def test_the_protocols_largest_current_is_sent_whole(tmp_path, capsys):
    log = tmp_path / "s.jsonl"
    code = main(["hardware", "play", "--dry-run", "--cycles", "1", "--current", "65.535", "--max-current", "65.535",
                 "--log", str(log), "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    sent = [ma for e in read_log(log) if e.get("type") == "SET" for ma in e["fields"]["current_ma"].values()]
    assert code == 0 and out["clamped"] == 0 and max(sent) == 65535, "u16 mA: 0xFFFF"


def test_a_board_failure_is_exit_1_with_the_summary(tmp_path, capsys, monkeypatch):
    from sim_env.hardware import board

    real = board.SimulatedBoard.__init__

    def silent_after_hello(self, *a, **kw):
        real(self, *a, **kw)
        self.inject("silent", after=3)

    monkeypatch.setattr(board.SimulatedBoard, "__init__", silent_after_hello)
    code = main(["hardware", "play", "--port", "sim", "--cycles", "1", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and not out["ok"] and out["error"].startswith("NoReply: no reply from 'sim'")


def test_sigterm_during_play_sends_stop_all_and_exits_130(tmp_path, capsys, monkeypatch):
    import os
    import signal

    from sim_env.hardware import VirtualClock, clock

    class Killed(VirtualClock):
        """A SIGTERM to this process 2.5 s into the session."""

        def sleep(self, seconds):
            super().sleep(seconds)
            if self.t >= 2.5 and not getattr(self, "sent", False):
                self.sent = True
                os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(clock, "clock_for", lambda scale: Killed())
    before = signal.getsignal(signal.SIGTERM)
    log = tmp_path / "s.jsonl"
    code = main(["hardware", "play", "--port", "sim", "--cycles", "5", "--log", str(log), "--out", str(tmp_path),
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 130 and out["error"] == "KeyboardInterrupt" and out["sim_seconds"] < 3
    stop = [e for e in read_log(log) if e.get("event") == "stop_all"][-1]
    assert stop["confirmed"] and stop["reason"] == "end of play"
    assert signal.getsignal(signal.SIGTERM) is before, "the handler is put back"


def test_replay_writes_the_series(tmp_path, capsys):
    log = tmp_path / "s.jsonl"
    main(["hardware", "play", "--port", "sim", "--cycles", "2", "--log", str(log), "--out", str(tmp_path), "--json"])
    capsys.readouterr()
    assert main(["hardware", "replay", "--log", str(log), "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["drive_effects"] == {"current": 0.5, "period": 4.0, "cycles": 2}
    assert out["commands"] == 8 + 2, "sets and stop-alls"
    lines = (tmp_path / "replay_currents.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,ch0_a,") and len(lines) == out["samples"] + 1


def test_without_pyserial_the_package_imports_and_a_real_port_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "serial", None)  # `import serial` raises ImportError
    with pytest.raises(PortError, match=r"pip install puzzlebot\[hardware\]"):
        Bridge.open("/dev/ttyUSB0", tmp_path / "s.jsonl")
    with Bridge.open("sim", tmp_path / "t.jsonl") as bridge:
        assert bridge.play(cycles=1)["final_all_off"]
    # A fresh interpreter: nothing imports pyserial at import time, and the command line works without it.
    code = ("import sys; sys.modules['serial'] = None\n"
            "import sim_env, sim_env.hardware, puzzlebot.cli\n"
            f"sys.exit(puzzlebot.cli.main(['hardware', 'play', '--port', 'sim', '--cycles', '1', '--out', "
            f"{str(tmp_path)!r}, '--json']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["final_all_off"] is True


def test_python_m_puzzlebot_hardware_bad_port_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "puzzlebot", "hardware", "play", "--port", "/dev/puzzlebot-nope",
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if "error" in line]
    assert errors == ["puzzlebot hardware play: error: cannot open port '/dev/puzzlebot-nope': [Errno 2] could not "
                      "open port /dev/puzzlebot-nope: [Errno 2] No such file or directory: '/dev/puzzlebot-nope'"]
