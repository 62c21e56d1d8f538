"""cosim.fmu.FmuInstance with the real FMUs: errors that say what and where, independent instances,
exact state restore, reset."""

import math

import pytest

from cosim.errors import CosimError
from cosim.fmu import FmuError, FmuInstance

PLANT_IN = ["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"]
PLANT_OUT = ["x", "y", "phi", "vx", "vy", "phidot", "wheel[1].w", "wheel[2].w", "wheel[3].w", "acc.f[2]"]


def _torques(k):
    return [0.8 * math.sin(0.01 * k), -0.5 + 0.001 * k, 1.2 * math.cos(0.013 * k)]


def _run(plant, k0, k1):
    vin, vout = plant.vrs(PLANT_IN), plant.vrs(PLANT_OUT)
    rows = []
    for k in range(k0, k1):
        plant.set(vin, _torques(k))
        plant.do_step(k * 1e-3, 1e-3)
        rows.append(plant.get(vout))
    return rows


def test_unknown_names_and_bad_parameters_are_cosim_errors(fmus):
    with pytest.raises(CosimError, match=r"no parameter 'mm'.*close matches: m\b"):
        FmuInstance(fmus["TurtlePlant"], "p", {"mm": 30.0})
    with pytest.raises(CosimError, match=r"p\.m: expected a finite number, got nan"):
        FmuInstance(fmus["TurtlePlant"], "p", {"m": float("nan")})
    with pytest.raises(CosimError, match="'x' is an output of TurtlePlant, not a parameter"):
        FmuInstance(fmus["TurtlePlant"], "p", {"x": 1.0})
    with FmuInstance(fmus["TurtlePlant"], "p") as p:
        with pytest.raises(CosimError, match=r"no variable 'wheel\[1\]\.tu'.*close matches: wheel\[1\]\.tau"):
            p.vrs(["wheel[1].tu"])
        with pytest.raises(CosimError, match="needs 3 numbers"):
            p.set(p.vrs(PLANT_IN), [1.0, 2.0])


@pytest.mark.parametrize("name, value", [("m", 0.0), ("m", -30.0), ("r_wheel", 0.0), ("r_wheel", -0.05),
                                         ("J_z", -1.0), ("v_eps", 0.0)])
def test_invalid_plant_parameter_is_an_fmu_error_with_the_fmus_message(fmus, name, value):
    with pytest.raises(FmuError) as err:
        FmuInstance(fmus["TurtlePlant"], "plant7", {name: value})
    msg = str(err.value)
    assert "plant7" in msg and "fmi2SetReal" in msg  # instance and call
    assert f"{name} = {value:g} is out of range: it must be > 0" in msg  # the FMU's own log
    with FmuInstance(fmus["TurtlePlant"], "after") as p:  # the process lives on
        p.initialize()
        p.do_step(0.0, 1e-3)


def test_parameters_above_their_maximum_are_refused_at_the_set_call(fmus):
    with pytest.raises(FmuError, match=r"fmi2SetReal\(gear_efficiency\).*gear_efficiency = 1\.5 is out of "
                                       r"range: it must be <= 1"):
        FmuInstance(fmus["DCMotor"], "m1", {"gear_efficiency": 1.5})
    with pytest.raises(FmuError, match=r"n_substeps = 20000 is out of range: it must be <= 10000"):
        FmuInstance(fmus["TurtlePlant"], "p1", {"n_substeps": 20000})


def test_non_finite_values_rejected_by_the_fmu_itself(fmus):
    with FmuInstance(fmus["TurtlePlant"], "p") as p:
        p.enter_initialization()
        with pytest.raises(FmuError, match=r"p \(TurtlePlant\): fmi2SetReal\(m\).*m = nan is not a finite"):
            p.set(p.vrs(["m"]), [math.nan])  # bypasses the Python-side check: the FMU refuses
        p.exit_initialization()
        with pytest.raises(FmuError, match=r"wheel\[2\]\.tau = inf is not a finite number"):
            p.set(p.vrs(PLANT_IN), [0.0, math.inf, 0.0])
        with pytest.raises(FmuError, match=r"wheel\[1\]\.mu_scale = -0\.5 is out of range"):
            p.set(p.vrs(["wheel[1].mu_scale"]), [-0.5])
        p.do_step(0.0, 1e-3)  # rejected values were not applied
        assert p.read(["vx"])["vx"] == 0.0
    with FmuInstance(fmus["DCMotor"], "m") as m:
        m.initialize()
        with pytest.raises(FmuError, match="U_cmd = nan is not a finite number"):
            m.set(m.vrs(["U_cmd"]), [math.nan])


def test_step_errors_leave_the_instance_in_error_until_reset(fmus):
    with FmuInstance(fmus["DCMotor"], "motor2") as m:
        m.initialize()
        m.do_step(0.0, 1e-3)
        with pytest.raises(FmuError, match=r"motor2 \(DCMotor\): fmi2DoStep\(t=0\.5.*currentCommunicationPoint"):
            m.do_step(0.5, 1e-3)  # a skipped step
        with pytest.raises(FmuError, match="error state.*fmi2Reset"):
            m.do_step(1e-3, 1e-3)
        m.reset()
        m.initialize()
        m.do_step(0.0, 1e-3)


def test_three_motor_instances_are_independent(fmus):
    cases = [(6.0, 10.0), (12.0, -20.0), (24.0, 40.0)]
    solo = []
    for U, w in cases:
        with FmuInstance(fmus["DCMotor"], "solo") as m:
            m.initialize({"U_cmd": U, "w_wheel": w})
            out = m.vrs(["tau_wheel", "i", "P_elec"])
            rows = []
            for k in range(50):
                m.do_step(k * 1e-3, 1e-3)
                rows.append(m.get(out))
            solo.append(rows)
    motors = [FmuInstance(fmus["DCMotor"], f"motor{i}") for i in (1, 2, 3)]
    try:
        for m, (U, w) in zip(motors, cases):
            m.initialize({"U_cmd": U, "w_wheel": w})
        outs = [m.vrs(["tau_wheel", "i", "P_elec"]) for m in motors]
        together = [[], [], []]
        for k in range(50):  # interleaved, as the master steps them
            for j, m in enumerate(motors):
                m.do_step(k * 1e-3, 1e-3)
                together[j].append(m.get(outs[j]))
    finally:
        for m in motors:
            m.free()
    assert together == solo
    assert solo[0] != solo[1] != solo[2]


def test_get_set_state_continues_bit_for_bit(fmus):
    with FmuInstance(fmus["TurtlePlant"], "plant") as p:
        p.initialize()
        _run(p, 0, 200)
        state = p.get_state()
        first = _run(p, 200, 400)
        p.set_state(state)
        again = _run(p, 200, 400)
        assert again == first
        blob = p.serialize_state(state)
        p.free_state(state)
    with FmuInstance(fmus["TurtlePlant"], "other") as q:  # a fresh instance continues the same run
        q.initialize()
        q.set_state(q.deserialize_state(blob))
        assert _run(q, 200, 400) == first
        with pytest.raises(FmuError, match="bytes given"):
            q.deserialize_state(blob[:-8])


def test_reset_reproduces_the_run(fmus):
    with FmuInstance(fmus["TurtlePlant"], "plant", {"x0": 1.0, "phi0": 0.3}) as p:
        p.initialize()
        first = _run(p, 0, 300)
        p.reset()
        p.initialize()
        assert _run(p, 0, 300) == first
        assert first[0][0] != 0.0  # the parameters were applied again after the reset


def test_value_refs_slice_and_free_is_idempotent(fmus):
    p = FmuInstance(fmus["TurtlePlant"], "plant")
    p.initialize({"wheel[2].tau": 0.5})
    refs = p.vrs(PLANT_OUT)
    p.do_step(0.0, 1e-3)
    assert p.get(refs[6:9]) == p.get(refs)[6:9]
    assert list(refs[:2]) == [p.variables["x"].valueReference, p.variables["y"].valueReference]
    p.free()
    p.free()
    with pytest.raises(CosimError, match="freed"):
        p.get_state()
