"""C-level fuzz of the three FMUs (issue 12): fmus/fuzz/fmu_fuzz.c, compiled with each model's own
sources under -fsanitize=address,undefined, sets random parameters and inputs (NaN, +-inf, huge,
tiny, negative, any bit pattern) through fmi2SetReal, steps with random sizes and times through
fmi2DoStep, plays with FMU states (also deserializing random bytes). No crash, no sanitizer report,
every fmi2Error with a logged message, no inf/NaN output after fmi2OK.

`make test`: 300 rounds per model; `make fuzz` (COSIM_FUZZ=N): N x 10000 rounds, other seeds."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"
FUZZ = int(os.environ.get("COSIM_FUZZ", "0") or 0)
ROUNDS = 10_000 * FUZZ if FUZZ else 300
SEED = int(os.environ.get("COSIM_FUZZ_SEED", "0") or 0) or (int.from_bytes(os.urandom(4), "little") if FUZZ else 12)
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


MODELS = ("DCMotor", "TurtlePlant", "Floor")


@pytest.fixture(scope="module")
def harnesses(tmp_path_factory):
    """The three harnesses, compiled in parallel."""
    if CC is None:
        pytest.skip("no C compiler")
    out = tmp_path_factory.mktemp("fmu-fuzz")
    procs = {m: subprocess.Popen(_cmd(m, out / f"fuzz_{m}"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True) for m in MODELS}
    exes = {}
    for m, p in procs.items():
        _, err = p.communicate(timeout=600)
        if p.returncode != 0 and "sanitize" in err and "unrecognized" in err:
            pytest.skip(f"{CC} has no -fsanitize=address,undefined")
        assert p.returncode == 0, err
        exes[m] = out / f"fuzz_{m}"
    return exes


def _cmd(model: str, exe: Path) -> list[str]:
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"   # the FMI 2.0 headers, as build-fmus uses them
    return [CC, f"-I{headers}", "-O1", "-g", "-std=c99", "-D_DEFAULT_SOURCE", "-fsanitize=address,undefined",
           "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-Wall", f"-I{FMUS / model}",
           f"-I{FMUS / 'framework'}", str(FMUS / "fuzz" / "fmu_fuzz.c"), str(FMUS / "framework" / "fmu_framework.c"),
           str(FMUS / model / "model.c"), "-lm", "-o", str(exe)]


@pytest.mark.parametrize("model", MODELS)
def test_fmu_survives_random_calls_under_sanitizers(harnesses, model):
    exe = harnesses[model]
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    r = subprocess.run([str(exe), str(SEED), str(ROUNDS), "30"], capture_output=True, text=True,
                       env=env, timeout=3600)
    summary = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    print(f"\n{summary} (seed {SEED})")
    assert r.returncode == 0, (r.returncode, summary, r.stderr[-3000:])
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr[-3000:]
    counts = dict(re.findall(r"(\w+) (\d+)", summary))
    assert int(counts["rejected"]) > 0 and int(counts["ok_steps"]) > 0   # it did reach both sides
    assert counts["silent_errors"] == counts["bad_status"] == counts["nonfinite_outputs"] == "0"


def test_a_step_that_overflows_the_plant_is_refused_with_the_variable_named(fmus):
    # found by the C fuzz: finite but absurd inputs (a torque of 1e300) drove the state to inf and
    # fmi2DoStep returned fmi2OK with inf/NaN outputs; now the step is an fmi2Error naming the value
    from cosim.fmu import FmuError, FmuInstance

    with FmuInstance(fmus["TurtlePlant"], "plant") as p:
        p.initialize()
        taus = p.vrs(["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"])
        p.set(taus, [1e300, -1e300, 1e300])
        with pytest.raises(FmuError, match=r"fmi2DoStep: \S+ = -?(inf|nan) at t = .*out of range"):
            for k in range(1000):
                p.do_step(k * 1e-3, 1e-3)
