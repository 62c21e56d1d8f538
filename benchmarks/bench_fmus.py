"""Cost of one 1 ms macro step of each FMU through cosim.fmu (fmpy + ctypes), beside the Floor FMU
(y = u: the cost of the FMI calls alone), and of the four instances the master steps per tick.

    .venv/bin/python benchmarks/bench_fmus.py [--steps 5000] [--repeat 5]

Each figure is the median over `repeat` runs of `steps` ticks (the machine may be shared). A tick of
an FMU is: one batched set of its inputs, fmi2DoStep, one batched get of its outputs, as the master
does it. Real-time factor = 1 ms / cost.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.fmu.build import ensure_fmus  # noqa: E402
from cosim.fmu import FmuInstance  # noqa: E402

H = 1e-3
PLANT_IN = [f"wheel[{i}].tau" for i in (1, 2, 3)] + [f"wheel[{i}].mu_scale" for i in (1, 2, 3)] + [
    "F_ext[1]", "F_ext[2]", "M_ext"]
PLANT_OUT = (["x", "y", "phi", "vx", "vy", "phidot", "ax", "ay", "phiddot"]
             + [f"wheel[{i}].{v}" for v in ("angle", "w", "slip", "F", "N") for i in (1, 2, 3)]
             + ["acc.f[1]", "acc.f[2]", "acc.f[3]"])
MOTOR_IN, MOTOR_OUT = ["U_cmd", "w_wheel"], ["tau_wheel", "i", "w_motor", "P_elec"]


def _median_us(fn, steps: int, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(steps)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(times)


def bench_single(path, inputs, outputs, values, params=None, steps=5000, repeat=5) -> float:
    inst = FmuInstance(path, "bench", params)
    inst.initialize()
    vin, vout = inst.vrs(inputs), inst.vrs(outputs)
    k = [0]

    def run(n):
        for _ in range(n):
            inst.set(vin, values)
            inst.do_step(k[0] * H, H)
            inst.get(vout)
            k[0] += 1

    us = _median_us(run, steps, repeat)
    inst.free()
    return us


def bench_fmpy_floor(path, steps=5000, repeat=5) -> float:
    """The same Floor tick through fmpy's own FMU2Slave methods (per-call ctypes arrays, checks)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="Floor",
                      instanceName="fmpy")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    k = [0]

    def run(n):
        for _ in range(n):
            slave.setReal([0], [1.0])
            slave.doStep(k[0] * H, H)
            slave.getReal([1])
            k[0] += 1

    us = _median_us(run, steps, repeat)
    slave.terminate()
    slave.freeInstance()
    return us


def bench_four(paths, steps=5000, repeat=5) -> float:
    """3 DCMotor + TurtlePlant, Gauss-Seidel as cosim.master steps them (motors, then the plant)."""
    plant = FmuInstance(paths["TurtlePlant"], "plant")
    motors = [FmuInstance(paths["DCMotor"], f"motor{i}") for i in (1, 2, 3)]
    for f in (plant, *motors):
        f.initialize()
    p_in, p_out = plant.vrs(PLANT_IN), plant.vrs(PLANT_OUT)
    m_in = [m.vrs(MOTOR_IN) for m in motors]
    m_out = [m.vrs(MOTOR_OUT) for m in motors]
    U = (-12.0, 0.0, 12.0)
    k = [0]
    out = plant.get(p_out)

    def run(n):
        nonlocal out
        for _ in range(n):
            t = k[0] * H
            tau = []
            for j, m in enumerate(motors):
                m.set(m_in[j], [U[j], out[12 + j]])
                m.do_step(t, H)
                tau.append(m.get(m_out[j])[0])
            plant.set(p_in, tau + [1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
            plant.do_step(t, H)
            out = plant.get(p_out)
            k[0] += 1

    us = _median_us(run, steps, repeat)
    for f in (plant, *motors):
        f.free()
    return us


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    paths = ensure_fmus()
    kw = dict(steps=args.steps, repeat=args.repeat)
    rows = [
        ("Floor (y = u), cosim.fmu", bench_single(paths["Floor"], ["u"], ["y"], [1.0], **kw)),
        ("Floor, fmpy FMU2Slave methods", bench_fmpy_floor(paths["Floor"], **kw)),
        ("DCMotor", bench_single(paths["DCMotor"], MOTOR_IN, MOTOR_OUT, [12.0, 30.0], **kw)),
    ]
    tau = [-2.0, 0.5, 2.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    for n_sub in (5, 10, 20):
        name = f"TurtlePlant, n_substeps={n_sub}" + (" (default)" if n_sub == 10 else "")
        rows.append((name, bench_single(paths["TurtlePlant"], PLANT_IN, PLANT_OUT, tau,
                                        params={"n_substeps": n_sub}, **kw)))
    rows.append(("3 x DCMotor + TurtlePlant (one master tick)", bench_four(paths, **kw)))
    floor = rows[0][1]
    print(f"cost per 1 ms macro step (set inputs + doStep + get outputs), median of {args.repeat} x "
          f"{args.steps} steps")
    print(f"{'':46s} {'us/step':>9s} {'above floor':>12s} {'x real time':>12s}")
    for name, us in rows:
        print(f"{name:46s} {us:9.2f} {us - floor:12.2f} {1000.0 / us:12.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
