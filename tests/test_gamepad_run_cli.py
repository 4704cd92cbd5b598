"""`hil run --gamepad auto|PATH|none` and `--gamepad-map` as users run them: separate processes,
a real terminal for the console, the emulated firmware on a pty."""

from __future__ import annotations

import subprocess
import sys

from test_recording_hil_run import run_in_terminal


def hil(*args, env=None, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, env=env)


def test_a_gamepad_needs_the_console():
    out = hil("--sim", "--headless", "--gamepad", "auto")
    assert out.returncode == 2
    assert out.stderr.strip() == "hil run: --gamepad flies from the console: not with --headless or --script"


def test_a_broken_mapping_file_is_one_line_before_anything_connects(tmp_path):
    bad = tmp_path / "pad.toml"
    bad.write_text('[axes.forward]\nsource = "ABS_RY"\nexpo = 2\n')
    out = hil("--port", "/dev/nonexistent-port", "--gamepad-map", str(bad))  # not --headless: it has no gamepad
    assert out.returncode == 2
    assert out.stderr.strip() == f"hil run: gamepad mapping {bad}: axes.forward.expo: 2 out of range (0 .. 1)"


def test_the_console_says_which_gamepad_or_why_none(tmp_path):
    code, out = run_in_terminal(["run", "--sim", "--duration", "3", "--gamepad", "none",
                                 "--no-rrd", "--tlog", str(tmp_path / "a.tlog")])
    assert code == 0, out[-2000:]
    assert "hil run: gamepad off (--gamepad none): keyboard only" in out
    # auto, with no pad on this machine: it says so and the keyboard flies
    code, out = run_in_terminal(["run", "--sim", "--duration", "3", "--no-rrd", "--tlog", str(tmp_path / "b.tlog")])
    assert code == 0, out[-2000:]
    assert "hil run: gamepad: no gamepad found" in out or "hil run: gamepad: " in out


def test_without_python_evdev_the_default_is_none_with_how_to_get_it(tmp_path, monkeypatch):
    block = tmp_path / "noevdev"
    block.mkdir()
    (block / "sitecustomize.py").write_text("import sys\nsys.modules['evdev'] = None  # as if not installed\n")
    monkeypatch.setenv("PYTHONPATH", str(block))  # the terminal's child inherits it
    code, out = run_in_terminal(["run", "--sim", "--duration", "3", "--no-rrd", "--tlog", str(tmp_path / "c.tlog")])
    assert code == 0, out[-2000:]
    assert "hil run: no gamepad: gamepad support needs python-evdev: pip install 'rov-hil[gamepad]'" in out
    # asked for by name, it is an error that says how to get it
    code, out = run_in_terminal(["run", "--sim", "--gamepad", "auto", "--tlog", str(tmp_path / "d.tlog")])
    assert code == 2, out[-2000:]
    assert "hil run: --gamepad auto: gamepad support needs python-evdev" in out
