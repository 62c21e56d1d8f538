"""What a container FMU's coupling would change (issue 18): fmpy's container FMU (fmpy 0.3.32,
native/container-fmu/src/lib.rs, `doFixedStep`) steps all its components from the inputs it holds,
then copies every connection's output to its input: Jacobi. This loop steps the motors first and
hands their new torques to the plant in the same tick: Gauss-Seidel (cosim/system/fmu_blocks.py).

This script runs every built-in scenario both ways (Jacobi emulated in the master: the plant is
stepped with the motors' torques from before their step, i.e. what the container's connection
would hold) with the same seed, and prints per scenario the largest difference of the true pose
(/plant/truth x, y, phi) over the run and the change of the summary figures, beside the sensors'
noise (vision 1 sigma: 10 mm, 0.5 deg; one encoder count at the rim: 2 pi r / 24000 = 13 um).

    .venv/bin/python benchmarks/bench_coupling.py [--only NAME ...] [--jobs 2]
"""

from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _run(name: str, jacobi: bool):
    from cosim.api import Simulation, load_scenario
    from cosim.system import fmu_blocks as fb

    sim = Simulation(load_scenario(name), None)
    if jacobi:
        motors, plant = sim.blocks["motors"], sim.blocks["plant"]
        net = sim.context.network
        net.use_compiled = False   # the emulation swaps the Python exchange's torques (FmuInstance.step_with)
        step_motors, step_plant = motors.step, plant.step

        def motors_step(t_ns, U):
            net._held = list(net.motor_out)   # what the container's connections hold: the torques at t_k
            step_motors(t_ns, U)

        def plant_step(t_ns, mu_scale, force):
            new, net.motor_out = net.motor_out, net._held
            try:
                step_plant(t_ns, mu_scale, force)
            finally:
                net.motor_out = new

        env = sim.system._env
        env["S_motors"], env["S_plant"] = motors_step, plant_step
        assert fb.CONNECTIONS   # the exchange is still the table's
    pose = []
    summary = sim.run(on_tick=lambda s: pose.append((s.plant["x"], s.plant["y"], s.plant["phi"])))
    return summary, pose


def compare(name: str) -> str:
    (s_gs, p_gs), (s_j, p_j) = _run(name, False), _run(name, True)
    dxy = max(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(p_gs, p_j))
    dphi = max(abs(a[2] - b[2]) for a, b in zip(p_gs, p_j))

    def t(s):
        return "-" if s.time_to_target_s is None else f"{s.time_to_target_s:.3f}"

    return (f"  {name:<16} pose: max |dxy| {dxy * 1e3:8.3f} mm ({dxy / 0.010:6.2f} vision sigma, "
            f"{dxy / 13.09e-6:8.0f} encoder counts)  max |dphi| {math.degrees(dphi):7.4f} deg   "
            f"time to target {t(s_gs)} -> {t(s_j)} s, final error {s_gs.final_error_m * 1e3:.2f} -> "
            f"{s_j.final_error_m * 1e3:.2f} mm, peak slip {s_gs.peak_wheel_slip:.4f} -> {s_j.peak_wheel_slip:.4f}"
            + ("" if s_j.completed else f"  JACOBI RUN FAILED: {s_j.error}"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    from cosim.config.scenario import builtin_names

    names = args.only or list(builtin_names())
    print("Gauss-Seidel (this loop) -> Jacobi (a container FMU's coupling), same seed:")
    with ProcessPoolExecutor(args.jobs) as ex:
        for line in ex.map(compare, names):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
