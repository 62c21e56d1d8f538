"""Fuzzing the scenario schema and the CLI's arguments with hypothesis (issue 12).

Every input must end with exit code 0, 1 or 2, no traceback (an exception out of `cosim.cli.main` is
one), one `cosim: error: ...` line for 1 and 2, and a readable, finalized log whenever a run was asked
for one and got as far as running (exit 0 or 1). `cosim.cli.main` runs in-process (a subprocess per
example would cost ~2 s); the runs are a few ms of simulated time.

`make test`: a few hundred examples, derandomized. `make fuzz` (COSIM_FUZZ=N): N x 1000 examples per
test, random, and the counts per category printed (tried, clean errors, runs, tracebacks, lost logs).
"""

from __future__ import annotations

import collections
import contextlib
import io
import math
import os
import re
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import cli
from cosim.config import scenario
from cosim.logging.reader import log_summary, read_messages

FUZZ = int(os.environ.get("COSIM_FUZZ", "0") or 0)
N_SCENARIO = 1000 * FUZZ if FUZZ else 120
N_CLI = 1000 * FUZZ if FUZZ else 120
SETTINGS = dict(deadline=None, database=None, derandomize=not FUZZ,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
COUNTS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)

PLANT = ["m", "J_z", "r_wheel", "R[1]", "R[2]", "R[3]", "J_wheel", "h_cog", "mu.c1", "mu.c2", "mu.c3",
         "mu_roller", "v_eps", "g", "acc.r[1]", "acc.r[2]", "acc.rpy[1]", "x0", "y0", "phi0", "n_substeps"]
MOTOR = ["R", "L", "k_t", "J_rotor", "gear_ratio", "gear_efficiency", "U_max", "I_max", "b_visc",
         "tau_coul", "w_coul"]
SENSORS = ["vision.rate_hz", "vision.latency_s", "vision.sigma_xy", "vision.sigma_phi",
           "vision.drop_probability", "accelerometer.noise_std", "accelerometer.bias_std", "vision.bogus"]
PLANNER = ["mode", "a_max", "v_max", "dribbling", "clamp_accel", "hysteresis", "hysteresis_band",
           "eps_position", "eps_velocity2", "parking_gain", "rescale_after_snap", "bogus"]
TRACTION = ["enabled", "slip_source", "filter_s", "one_sided", "eps_slip", "sf_min", "hold", "hold_ticks"]
CONTROL = ["natural_frequency_hz", "zeta", "drift_deadband_m", "drift_tau_s", "offset_tau_s", "accel_limit",
           "drift_limited_deadband_m", "drift_brake_from_estimate"]
ROBOT = ["robot_id", "x0", "y0", "phi0"]

# ---------------------------------------------------------------------------------------------------
# values: the interesting floats first (NaN, inf, huge, tiny, negative, zero), then anything

special_floats = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 1e-9, -1e-9, 1e9, -1e9, 1e300, -1e300,
                                  1e-300, math.inf, -math.inf, math.nan, 3.0, 30.0, 0.05, 0.2])
numbers = st.one_of(special_floats, st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-10, 10), st.integers(-10**20, 10**20), st.integers(-3, 10))
scalars = st.one_of(numbers, st.booleans(), st.sampled_from(["report", "fixed", "observer", "odometry",
                                                             "", "x", "1", "nan", "true"]),
                    st.text(max_size=8))
values = st.one_of(scalars, scalars, st.lists(scalars, max_size=4),
                   st.dictionaries(st.text(max_size=4), scalars, max_size=3))


def section(keys):
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=6)), values, max_size=4)


events = st.lists(st.one_of(
    st.fixed_dictionaries({"t": numbers, "target": st.dictionaries(
        st.sampled_from(["x", "y", "phi", "vx", "vy", "z"]), numbers, max_size=4)}),
    st.fixed_dictionaries({"t": numbers, "surface": st.fixed_dictionaries(
        {"wheels": st.one_of(st.lists(st.integers(0, 4), max_size=4), scalars), "mu_scale": numbers})}),
    st.fixed_dictionaries({"t": numbers, "force": st.dictionaries(
        st.sampled_from(["Fx", "Fy", "M"]), numbers, max_size=3)}),
    st.fixed_dictionaries({"t": numbers, "accel_error": st.dictionaries(
        st.sampled_from(["x", "y"]), numbers, max_size=2)}),
    st.dictionaries(st.text(max_size=5), values, max_size=3),
), max_size=4)

scenarios = st.fixed_dictionaries({}, optional={
    "name": st.one_of(st.text(max_size=10), scalars),
    "description": st.one_of(st.text(max_size=20), scalars),
    "duration": st.one_of(st.sampled_from([0.001, 0.005, 0.02, 0.0005, 1e9]), numbers),
    "seed": st.one_of(st.integers(-5, 2**70), scalars),
    "robot": section(ROBOT), "planner": section(PLANNER), "traction": section(TRACTION),
    "estimator": section(["kind"]), "control": section(CONTROL), "plant": section(PLANT),
    "motor": section(MOTOR), "sensors": section(SENSORS), "events": events,
    "bogus": values,
})


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F or 0xD800 <= ord(ch) <= 0xDFFF:
            out.append(f"\\u{ord(ch):04x}" if not 0xD800 <= ord(ch) <= 0xDFFF else "?")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(k: str) -> str:
    return _toml_string(k)


def to_toml(d: dict) -> str:
    lines = []
    for k, v in d.items():
        if k != "events":
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for ev in d.get("events", []):
        lines.append("[[events]]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in ev.items())
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------


def run_cli(argv: list[str], category: str) -> tuple[int, str]:
    """cosim.cli.main in-process; any exception out of it is a traceback for the user."""
    out, err = io.StringIO(), io.StringIO()
    COUNTS[category]["tried"] += 1
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = cli.main(argv)
    except BaseException as exc:  # noqa: BLE001
        COUNTS[category]["tracebacks"] += 1
        raise AssertionError(f"{argv!r}: {type(exc).__name__}: {exc} escaped cosim.cli.main") from exc
    text = err.getvalue()
    if "Traceback" in text or "internal error" in text:   # the CLI's last line of defence counts too
        COUNTS[category]["tracebacks"] += 1
    assert "Traceback" not in text and "internal error" not in text, (argv, text)
    assert rc in (0, 1, 2), (argv, rc, text)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if rc:
        errors = [ln for ln in lines if re.match(r"cosim( [a-z-]+)?: error: ", ln)]   # argparse: "cosim run: error:"
        # one line of ours; argparse adds its usage lines before its own "cosim: error:" line
        assert len(errors) == 1 and (len(lines) == 1 or lines[0].startswith("usage:")), (argv, text)
        COUNTS[category]["clean errors"] += 1
    else:
        COUNTS[category]["ok"] += 1
    return rc, text


def check_log(path: Path, rc: int, category: str) -> None:
    """A run that ran (exit 0, or 1 after starting) must leave a finalized, fully readable log."""
    if rc == 2 or not path.exists():
        if rc == 0:
            COUNTS[category]["lost logs"] += 1
            raise AssertionError(f"exit 0 but no log at {path}")
        return
    try:
        log_summary(path)
        n = sum(1 for _ in read_messages(path))
    except Exception as exc:  # noqa: BLE001
        COUNTS[category]["lost logs"] += 1
        raise AssertionError(f"{path}: unreadable log after exit {rc}: {exc}") from None
    COUNTS[category]["logs read back"] += 1
    assert n > 0


@pytest.fixture(scope="module")
def workdir():
    # also the working directory: a run without --out writes logs/NAME.mcap there, not in the checkout
    with tempfile.TemporaryDirectory(prefix="cosim-fuzz-") as d:
        cwd = os.getcwd()
        os.chdir(d)
        try:
            yield Path(d)
        finally:
            os.chdir(cwd)


@settings(max_examples=N_SCENARIO, **SETTINGS)
@given(d=scenarios, duration=st.sampled_from(["0.002", "0.01", None, "0.0001", "nan", "-1", "1e400"]),
       allow=st.booleans())
def test_fuzz_scenario_files(workdir, fmus, d, duration, allow):
    path = workdir / "fuzz.toml"
    path.write_text(to_toml(d), encoding="utf-8")
    out = workdir / "fuzz.mcap"
    out.unlink(missing_ok=True)
    if duration is None and not (isinstance(d.get("duration"), (int, float)) and d["duration"] <= 0.05):
        duration = "0.005"   # keep every run short
    argv = ["run", str(path), "--out", str(out), "--quiet"] + (["--duration", duration] if duration else [])
    argv += ["--allow-unphysical"] if allow else []
    rc, _ = run_cli(argv, "scenario files")
    check_log(out, rc, "scenario files")


@settings(max_examples=N_SCENARIO // 2, **SETTINGS)
@given(data=st.binary(max_size=300), base=st.sampled_from(scenario.builtin_names()),
       cut=st.integers(0, 2000), flip=st.integers(0, 2000), byte=st.integers(0, 255))
def test_fuzz_mutated_builtin_scenarios(workdir, fmus, data, base, cut, flip, byte):
    text = bytearray((scenario.BUILTIN_DIR / f"{base}.toml").read_bytes())
    if text:
        text[flip % len(text)] = byte
    text = text[:cut] + data + text[cut:]
    path = workdir / "mutated.toml"
    path.write_bytes(bytes(text))
    out = workdir / "mutated.mcap"
    out.unlink(missing_ok=True)
    rc, _ = run_cli(["run", str(path), "--duration", "0.003", "--out", str(out), "--quiet"], "mutated TOML")
    check_log(out, rc, "mutated TOML")


def _set_items():
    keys = st.one_of(
        st.sampled_from(["duration", "seed", "name", "description", "bogus", ""]),
        st.builds(lambda s, k: f"{s}.{k}", st.sampled_from(list(scenario.SECTIONS) + ["bogus"]),
                  st.sampled_from(PLANT + MOTOR + SENSORS + PLANNER + TRACTION + CONTROL + ROBOT + ["kind", "x"])),
        st.text(max_size=10))
    vals = st.one_of(st.builds(_toml_value, scalars), st.text(max_size=10),
                     st.sampled_from(["[1,2]", "{a=1}", "[" * 50, "1e400", "nan", '"fixed"', "inf"]))
    return st.one_of(st.builds(lambda k, v: f"{k}={v}", keys, vals), st.text(max_size=12))


def _cli_args(workdir: Path, good_log: Path):
    paths = st.sampled_from([str(good_log), str(workdir), str(workdir / "nope.mcap"), "/dev/null",
                             "/dev/full", str(workdir / "sub" / "new.mcap"), str(workdir / "fuzz.toml"),
                             "/proc/nope/x.png", "", "-", str(workdir / "out.png")])
    run = st.builds(lambda sc, opts: ["run", sc, *opts],
                    st.one_of(st.sampled_from(scenario.builtin_names()), st.text(max_size=8), paths),
                    st.lists(st.one_of(
                        st.builds(lambda v: ["--duration", v], st.sampled_from(
                            ["0.002", "0.01", "0", "-1", "nan", "inf", "1e300", "abc", "0.0015", "0.0001"])),
                        st.builds(lambda v: ["--seed", v], st.one_of(st.sampled_from(
                            ["1", "-1", "x", "1.5", "99999999999999999999999"]), st.text(max_size=4)))
                        .map(lambda a: a),
                        st.builds(lambda v: ["--set", v], _set_items()),
                        st.builds(lambda p: ["--out", p], paths),
                        st.just(["--quiet"]), st.just(["--allow-unphysical"]), st.just(["--bogus"])),
                        max_size=4).map(lambda groups: [a for g in groups for a in g]))
    info = st.builds(lambda p: ["info", p], paths)
    plot = st.builds(lambda p, o: ["plot", p, "--out", o], paths,
                     st.sampled_from(["/proc/nope/x.png", str(workdir), "/dev/null/x.png"]))
    compare = st.builds(lambda p: ["compare", p], paths)
    figures = st.builds(lambda o, only: ["report-figures", "--out", o, "--only", only],
                        st.sampled_from(["/proc/nope", str(workdir / "fuzz.toml"), "/dev/null/x"]),
                        st.sampled_from(["4.4.1", "9.9", "", ",", "7.4.2,x"]))
    misc = st.one_of(st.just(["scenarios"]), st.just(["build-fmus"]), st.just(["--version"]),
                     st.lists(st.text(max_size=6), max_size=3))
    # "--duration" is forced short on every run: added unless given, so a run costs a few ms
    run = run.map(lambda a: a if "--duration" in a else a + ["--duration", "0.002"])
    return st.sampled_from(["run", "info", "plot", "compare", "report-figures", "misc"]).flatmap(
        lambda kind: {"run": run, "info": info, "plot": plot, "compare": compare, "report-figures": figures,
                      "misc": misc}[kind])


@pytest.fixture(scope="module")
def good_log(workdir, fmus):
    path = workdir / "good.mcap"
    rc, _ = run_cli(["run", "x-move", "--duration", "0.05", "--out", str(path), "--quiet"], "setup")
    assert rc == 0
    return path


def test_fuzz_cli_arguments(workdir, good_log, fmus):
    @settings(max_examples=N_CLI, **SETTINGS)
    @given(argv=_cli_args(workdir, good_log))
    def inner(argv):
        if argv[:1] == ["run"] and "--out" not in argv:
            argv = argv + ["--out", str(workdir / "default.mcap")]
        outs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--out"]
        out = Path(outs[-1]) if argv[:1] == ["run"] and outs and outs[-1] else None
        fresh = out is not None and out.suffix == ".mcap" and out.parent == workdir / "sub" or \
            (out is not None and out.name == "default.mcap")
        if fresh:
            out.unlink(missing_ok=True)
        category = f"CLI {argv[0] if argv and argv[0] in ('run', 'info', 'plot', 'compare', 'report-figures') else 'other'}"
        rc, _ = run_cli(argv, category)
        if fresh:
            check_log(out, rc, category)
        assert good_log.exists() and log_summary(good_log)   # nothing a command does may damage it

    inner()


def test_zz_print_fuzz_counts():
    """The counts per category, for the issue's figures (`make fuzz` shows them)."""
    if not COUNTS:
        pytest.skip("no fuzz runs in this session")
    keys = ["tried", "ok", "clean errors", "tracebacks", "logs read back", "lost logs"]
    print("\nfuzz counts: " + ", ".join(keys))
    for cat, c in COUNTS.items():
        print(f"  {cat:16s} " + "  ".join(f"{k} {c.get(k, 0)}" for k in keys))
