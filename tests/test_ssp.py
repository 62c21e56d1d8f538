"""`cosim export-ssp`: the FMU system as SSP 1.0, read back and simulated by fmpy.ssp (with its
schema validation), against our own Gauss-Seidel stepping through the master's connection table."""

from __future__ import annotations

import math
import zipfile

import pytest

from cosim import cli
from cosim.fmu import FmuInstance
from cosim.system.fmu_blocks import CONNECTIONS, INSTANCES, MOTOR_INPUTS

VOLTS = {"U_cmd[1]": -4.0, "U_cmd[2]": 8.0, "U_cmd[3]": -3.0}  # a curve: x, y and phi all move


def our_open_loop(fmus, params: dict[str, dict[str, float]], seconds: float) -> dict[str, float]:
    """Step the four FMUs like the master (motors first, then the plant), inputs from CONNECTIONS."""
    inst = {name: FmuInstance(fmus["TurtlePlant" if name == "plant" else "DCMotor"], name, params[name])
            for name in INSTANCES}
    try:
        for f in inst.values():
            f.initialize()
        outputs = {name: {} for name in INSTANCES}
        for (src, out), _ in CONNECTIONS:
            outputs[src][out] = inst[src].read([out])[out]
        for k in range(round(seconds * 1000)):
            t = k * 1e-3
            for name in ("motor1", "motor2", "motor3", "plant"):
                inputs = {inp: outputs[src][out] for (src, out), (dst, inp) in CONNECTIONS if dst == name}
                if name != "plant":
                    inputs["U_cmd"] = VOLTS[f"U_cmd[{name[-1]}]"]
                    assert set(inputs) == set(MOTOR_INPUTS)
                inst[name].write(inputs)
                inst[name].do_step(t, 1e-3)
                for (src, out), _ in CONNECTIONS:
                    if src == name:
                        outputs[src][out] = inst[name].read([out])[out]
        return inst["plant"].read(["x", "y", "phi"])
    finally:
        for f in inst.values():
            f.free()


def test_export_ssp_reads_in_fmpy_and_matches_our_loop(tmp_path, fmus, capsys):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    out = tmp_path / "turtle.ssp"
    assert cli.main(["export-ssp", str(out), "--scenario", "keeper", "--set", "plant.m=32",
                     "--set", "robot.x0=1.5", "--set", "robot.phi0=0.3"]) == 0
    assert "wrote" in capsys.readouterr().out
    with zipfile.ZipFile(out) as z:
        assert {"SystemStructure.ssd", "resources/parameters.ssv", "resources/DCMotor.fmu",
                "resources/TurtlePlant.fmu"} <= set(z.namelist())
    ssd = read_ssd(str(out), validate=True)  # against the SSP 1.0 schemas fmpy ships
    assert ssd.version == "1.0"
    components = {c.name: c for c in ssd.system.elements}
    assert set(components) == set(INSTANCES)
    assert components["plant"].source == "resources/TurtlePlant.fmu"
    # the connections are the master's table, plus the system's voltage inputs and pose outputs
    pairs = {((c.startElement, c.startConnector), (c.endElement, c.endConnector)) for c in ssd.system.connections}
    assert set(CONNECTIONS) <= pairs
    assert len(pairs) == len(CONNECTIONS) + 3 + 3
    # the scenario's parameters, named instance.parameter
    ps = ssd.system.parameterBindings[0].parameterValues[0]
    values = {p.name: float(p.value) for p in ps.parameters}
    assert values["plant.m"] == 32.0 and values["motor2.gear_ratio"] == 12.0
    assert (values["plant.x0"], values["plant.phi0"]) == (1.5, 0.3)  # the scenario's initial pose

    result = simulate_ssp(str(out), stop_time=1.0, step_size=1e-3, parameter_set=ps,
                          input={k: (lambda t, v=v: v) for k, v in VOLTS.items()})
    theirs = {k: float(result[k][-1]) for k in ("x", "y", "phi")}  # the last row: state at 1 s
    params = {name: {} for name in INSTANCES}
    for p in ps.parameters:
        name, var = p.name.split(".", 1)
        params[name][var] = float(p.value)
    ours = our_open_loop(fmus, params, 1.0)
    moved = math.hypot(ours["x"] - values["plant.x0"], ours["y"] - values["plant.y0"])
    assert moved > 0.5 and abs(ours["phi"] - values["plant.phi0"]) > 0.1
    # fmpy steps Jacobi-style (all components, then the connections), we step Gauss-Seidel: 1 %
    assert math.hypot(theirs["x"] - ours["x"], theirs["y"] - ours["y"]) <= 0.01 * moved
    assert theirs["phi"] - values["plant.phi0"] == pytest.approx(ours["phi"] - values["plant.phi0"], rel=0.01)


def test_export_ssp_bad_input(tmp_path, capsys):
    assert cli.main(["export-ssp", str(tmp_path / "x.zip")]) == 2
    assert cli.main(["export-ssp", str(tmp_path / "x.ssp"), "--set", "plant.bogus=1"]) == 2
    assert "plant.bogus" in capsys.readouterr().err
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("setting", ["plant.m=nan", "plant.m=1e9", "plant.mu.c1=-5", "motor.R=0",
                                     "planner.a_max=-1"])
def test_export_ssp_validates_set_exactly_as_run(tmp_path, capsys, fmus, setting):
    """One validation for every command: the same one-line error, exit 2, nothing written."""
    capsys.readouterr()
    assert cli.main(["run", "x-move", "--out", str(tmp_path / "x.mcap"), "--set", setting]) == 2
    run_err = capsys.readouterr().err
    assert cli.main(["export-ssp", str(tmp_path / "x.ssp"), "--set", setting]) == 2
    assert capsys.readouterr().err == run_err and run_err.startswith("cosim: error: ")
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "x.mcap").exists()
    # --allow-unphysical: the blocks' own checks remain (a zero resistance, a negative a_max), the same
    run_rc = cli.main(["run", "x-move", "--out", str(tmp_path / "x.mcap"), "--duration", "0.01", "--quiet",
                       "--set", setting, "--allow-unphysical"])
    run_err = capsys.readouterr().err
    ssp_rc = cli.main(["export-ssp", str(tmp_path / "x.ssp"), "--set", setting, "--allow-unphysical"])
    assert (ssp_rc, capsys.readouterr().err) == (run_rc, run_err)
    assert (tmp_path / "x.ssp").exists() == (run_rc == 0) == (setting == "plant.m=1e9")
