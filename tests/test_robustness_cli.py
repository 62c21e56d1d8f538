"""Odd outputs and odd logs through the CLI (issue 12), and a real signal inside a scripted run."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from cli_helpers import assert_one_error, run_cli
from cosim.logging.reader import read_messages, read_topics_arrays
from cosim.logging.writer import McapLog


_main, _one_error = run_cli, assert_one_error


@pytest.fixture(scope="module")
def run_log(tmp_path_factory, fmus):
    path = tmp_path_factory.mktemp("robust") / "x.mcap"
    assert _main("run", "x-move", "--duration", "0.35", "--out", path, "--quiet")[0] == 0
    return path


def test_report_figures_into_a_file_or_an_impossible_folder(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    _one_error(*_main("report-figures", "--out", a_file, "--only", "4.4.1"), "not a folder")
    _one_error(*_main("report-figures", "--out", a_file / "sub", "--only", "4.4.1"), "cannot write into")
    _one_error(*_main("report-figures", "--out", "/proc/no-such-dir/figs", "--only", "4.4.1"), "cannot write into")


def test_plot_into_a_folder_or_an_impossible_path(run_log, tmp_path):
    _one_error(*_main("plot", run_log, "--out", tmp_path), "is a folder")
    assert not (tmp_path.parent / f"{tmp_path.name}.png").exists()
    _one_error(*_main("plot", run_log, "--out", "/proc/no-such-dir/x.png"), "cannot write")


def test_plot_onto_a_full_device_is_an_error(run_log):
    """/dev/full takes the open and refuses the write: matplotlib writing there itself lost it."""
    _one_error(*_main("plot", run_log, "--out", "/dev/full"), "--out: cannot write /dev/full: No space left")


@pytest.mark.parametrize("mode, fragments", [
    ("short", ("/plant/wheels", "slip", "log: ")),
    ("ragged", ("/plant/wheels", "slip", "log: ")),
    ("strings", ("/planner", "ax", "log: ")),
])
def test_plot_and_compare_on_logs_whose_arrays_have_other_lengths(run_log, tmp_path, mode, fragments):
    bad = tmp_path / f"{mode}.mcap"
    with McapLog(bad, {}) as log:   # no validation: a log another version (or a bug) could write
        for topic, t, payload in read_messages(run_log):
            if topic in ("/events", "/tf", "/scene"):   # Foxglove's own topics: not needed here
                continue
            if topic == "/plant/wheels" and (mode == "short" or (mode == "ragged" and t % 3_000_000 == 0)):
                payload["slip"] = payload["slip"][:2]
            if topic == "/planner" and mode == "strings":
                payload["ax"] = "fast"
            log.write(topic, t, payload)
    _one_error(*_main("plot", bad, "--out", tmp_path / "p.png"), *fragments)
    if mode != "strings":
        _one_error(*_main("compare", bad), *fragments)


def test_event_at_1e300_and_after_the_end_through_the_cli(tmp_path):
    for t, fragment in (("1e300", "events[0].t: must be in"), ("2.0", "after the run's last tick")):
        p = tmp_path / "ev.toml"
        p.write_text(f"duration = 1.0\n[[events]]\nt = {t}\nforce = {{ Fx = 1.0 }}\n")
        _one_error(*_main("run", p, "--out", tmp_path / "never.mcap"), fragment)
    assert not (tmp_path / "never.mcap").exists()


def test_a_real_sigint_in_a_scripted_run_stops_it_between_ticks(tmp_path, fmus):
    # A script's run (no CLI): the signal only sets a flag; the loop stops before the next tick, the
    # log keeps ticks 0..100, and Interrupted (a KeyboardInterrupt with the summary) is raised; the
    # caller's handler is back afterwards.
    from cosim.config import scenario
    from cosim.master import Simulation
    from cosim.run.signals import Interrupted

    before = signal.getsignal(signal.SIGINT)
    path = tmp_path / "scripted.mcap"
    sim = Simulation(scenario.apply_overrides(scenario.load("x-move"), ["duration=1.0"]), path, fmu_paths=fmus)

    def on_tick(s):
        if s.k == 100:
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(Interrupted) as e:
        sim.run(on_tick=on_tick)
    assert isinstance(e.value, KeyboardInterrupt) and e.value.exit_code == 130
    assert e.value.summary.sim_time_s == pytest.approx(0.101) and not e.value.summary.completed
    truth = read_topics_arrays(path, ["/plant/truth"])["/plant/truth"]
    assert np.array_equal(truth["t_ns"], np.arange(101) * 1_000_000)
    assert signal.getsignal(signal.SIGINT) is before


def test_a_scenario_file_name_that_is_not_utf8(tmp_path, fmus):
    # found by hand after the fuzz: the name (from the file name) went into the log's metadata as a
    # lone surrogate and the MCAP writer's UTF-8 encoding raised a traceback
    import os

    from cosim.logging.reader import log_summary

    p = os.fsdecode(os.fsencode(str(tmp_path)) + b"/n\xff.toml")
    with open(p, "w") as f:
        f.write("duration = 0.01\n")
    out = tmp_path / "u.mcap"
    rc, err = _main("run", p, "--out", out, "--quiet")
    assert rc == 0 and "Traceback" not in err, err
    assert log_summary(out).metadata["scenario"]["name"] == "n\ufffd"


def test_a_bug_is_one_line_and_cosim_debug_shows_it(monkeypatch):
    # any command that raises an exception no one expected (here: a TypeError)
    import argparse

    def boom(args):
        raise TypeError("unsupported operand")

    real = argparse.ArgumentParser.parse_args

    def parse(self, argv=None, namespace=None):
        ns = real(self, argv, namespace)
        ns.func = boom
        return ns

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse)
    _one_error(*_main("scenarios"), "internal error", "TypeError: unsupported operand", code=1,
               internal=True)
    monkeypatch.setenv("COSIM_DEBUG", "1")
    with pytest.raises(TypeError):
        _main("scenarios")


def test_empty_paths_are_errors_not_the_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # the default logs/x-move.mcap would land here
    _one_error(*_main("run", "x-move", "--out", "", "--duration", "0.01"), "--out: an empty path")
    _one_error(*_main("recover", ""), "log: an empty path")
    assert not (tmp_path / "logs").exists()


def test_a_scenario_with_a_byte_order_mark_runs(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes("\ufeffduration = 0.01\n[planner]\na_max = 2.0\n".encode("utf-8"))
    rc, err = _main("run", p, "--out", tmp_path / "bom.mcap", "--quiet")
    assert rc == 0 and err == "", err
    assert (tmp_path / "bom.mcap").exists()


def test_a_scenario_path_too_long_is_bad_input(tmp_path):
    rc, err = _main("run", "a" * 100_000 + ".toml", "--out", tmp_path / "x.mcap")
    _one_error(rc, err, "File name too long", "(100005 characters)")
    assert len(err) < 300


def test_a_fifo_is_refused_before_it_is_opened(tmp_path, run_log):
    # issue 21: open() of a FIFO with no reader blocks, deaf to signals; both commands refuse it
    # at once (a hang here would stop the test suite, not pass it)
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    _one_error(*_main("run", "x-move", "--duration", "0.01", "--out", str(fifo)), "pipe (FIFO)")
    _one_error(*_main("recover", str(fifo)), "pipe (FIFO)")


def test_recover_of_a_directory_or_an_unreadable_file_is_bad_input(tmp_path, run_log):
    _one_error(*_main("recover", str(tmp_path)), "directory")
    locked = tmp_path / "locked.mcap"
    locked.write_bytes(b"\x89MCAP0\r\n")
    locked.chmod(0)
    try:
        if not os.access(locked, os.R_OK):
            _one_error(*_main("recover", str(locked)), "cannot read")
            return
        # root reads anything: a `cosim` process without the capabilities that let it
        # (util-linux setpriv drops them from its bounding set) is refused the file as a user is
        import shutil
        import subprocess
        import sys

        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root without setpriv: every file is readable")
        drop = "-dac_override,-dac_read_search"
        r = subprocess.run([setpriv, f"--inh-caps={drop}", f"--bounding-set={drop}", sys.executable, "-m",
                            "cosim.cli", "recover", str(locked)], capture_output=True, text=True, timeout=120,
                           env={**os.environ, "PYTHONPATH": os.path.dirname(os.path.dirname(os.path.abspath(__file__)))})
        if "Operation not permitted" in r.stderr and "setpriv" in r.stderr:
            pytest.skip(f"setpriv cannot drop capabilities here: {r.stderr.strip()}")
        _one_error(r.returncode, r.stderr, "cannot read", "Permission denied")
    finally:
        locked.chmod(0o644)


def test_a_symlinked_lock_file_is_refused_and_its_target_untouched(tmp_path, fmus):
    # issue 21: OUT.lock as a link to a user's file must not truncate that file
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me\n")
    out = tmp_path / "run.mcap"
    (tmp_path / "run.mcap.lock").symlink_to(precious)
    _one_error(*_main("run", "x-move", "--duration", "0.01", "--out", str(out)), "symbolic link")
    assert precious.read_text() == "keep me\n"
    assert not out.exists()


@pytest.mark.parametrize("argv", [["run", "\0"], ["info", "\0"], ["recover", "\0"], ["compare", "a\0b"],
                                  ["run", "x-move", "--out", "x\0.mcap"], ["sweep", "\0"]])
def test_a_nul_character_in_an_argument_is_one_line_exit_2(argv, tmp_path, monkeypatch):
    """A script calling cosim.cli.main can pass what no shell can (the fuzz found ValueError:
    embedded null byte as an internal error in info, recover and the scenario loader)."""
    monkeypatch.chdir(tmp_path)
    _one_error(*_main(*argv), "holds a NUL character")
    assert list(tmp_path.iterdir()) == []
