"""`cosim compare`: estimates vs ground truth on real closed-loop runs (real FMUs, real MCAP files)."""

import numpy as np
import pytest

from cosim import cli
from cosim.analysis.compare import compare_log


def _run(tmp_path_factory, name, *args):
    out = tmp_path_factory.mktemp("compare") / f"{name}.mcap"
    assert cli.main(["run", name, "--out", str(out), "--quiet", *args]) == 0
    return out


@pytest.fixture(scope="module")
def x_move(fmus, tmp_path_factory):
    return _run(tmp_path_factory, "x-move", "--duration", "2")


def _blas_threads() -> list[int]:
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i.get("user_api") == "blas"]


def test_observer_beats_double_differencing_tenfold_and_figures_are_written(x_move, tmp_path, capsys):
    before = _blas_threads()
    assert cli.main(["compare", str(x_move), "--out", str(tmp_path / "figs")]) == 0
    assert _blas_threads() == before   # compare's one BLAS thread is its own; the caller's setting is back
    out = capsys.readouterr().out
    assert "double diff / observer RMS" in out and "false alarms" in out
    pngs = sorted(p.name for p in (tmp_path / "figs").glob("*.png"))
    assert pngs == ["accel_error_hist.png", "accel_timeseries.png", "position_error.png", "slip.png"]
    assert all((tmp_path / "figs" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)

    c = compare_log(x_move)
    for axis in ("x", "y", "phi"):
        assert c.ratio(axis) >= 10.0, (axis, c.errors)
    # The offline-calibrated accelerometer is as good as the master's (true-mount) compensation.
    assert c.errors["accelerometer (calibrated)"]["x"].rms < 1.5 * c.errors["accelerometer (logged)"]["x"].rms
    assert 0.0 < c.lag_s["x"] < 0.02                     # the observer lags, by a few ms
    # No slip in x-move: no episode, no false alarm; vision keeps the position under its noise.
    assert not c.episodes and not c.false_alarms
    assert c.pos_rms.max() < c.vision_std.min()


def test_streamed_in_any_segment_size_the_figures_are_the_same(fmus, tmp_path_factory):
    """compare streams the log in segments (memory independent of its length); segments of 777
    ticks (each carrying the lag's and the double differencing's ticks over, a slip episode and
    its flag runs cut across segments) give the table of one segment for the whole log."""
    log = _run(tmp_path_factory, "wet-patch", "--duration", "1.5")
    whole = compare_log(log, segment=10**6)
    assert whole.episodes and whole.episodes[0].latency_s is not None
    for size in (777, 301):
        assert compare_log(log, segment=size).table() == whole.table()


def test_slip_on_the_wet_patch_is_detected_within_20_ms(fmus, tmp_path_factory):
    c = compare_log(_run(tmp_path_factory, "wet-patch", "--duration", "1.2"))
    assert c.episodes, "the wet patch should make the wheels leave the stable region"
    first = c.episodes[0]
    assert 0.5 <= first.t_start < 0.9                    # the patch starts at 0.5 s
    assert first.latency_s is not None and first.latency_s <= 0.020


def test_bad_logs_give_clear_errors(fmus, x_move, tmp_path_factory, tmp_path, capsys):
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(x_move.read_bytes()[: x_move.stat().st_size // 2])
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    no_observer = _run(tmp_path_factory, "x-move", "--duration", "0.5", "--set", "estimator.kind=odometry")
    for path, message in ((truncated, "truncated"), (text, "not an MCAP file"),
                          (no_observer, "no messages on /observer"), (tmp_path / "missing.mcap", "no such file")):
        assert cli.main(["compare", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("cosim: error: log: ") and message in err and "Traceback" not in err
        assert err.count("\n") == 1
