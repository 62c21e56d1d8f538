"""Open-loop run of the physical half: three DCMotor FMUs and the TurtlePlant FMU at 1 kHz, no motion
software. Full voltage on motors 1 and 3 in opposite senses drives the robot along its local y axis
for 1 s, then 0 V (the shorted motors brake it by back-EMF) for 1 s. Prints a few figures.

    .venv/bin/python examples/open_loop.py
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.fmu.build import ensure_fmus  # noqa: E402
from cosim.fmu import FmuInstance  # noqa: E402

H_NS = 1_000_000  # 1 ms macro step, integer time
PLANT_OUT = ["x", "y", "phi", "vx", "vy", "ay", "wheel[1].w", "wheel[2].w", "wheel[3].w",
             "wheel[1].slip", "wheel[3].slip", "wheel[1].N", "wheel[2].N"]


def main() -> int:
    paths = ensure_fmus()
    plant = FmuInstance(paths["TurtlePlant"], "plant")
    motors = [FmuInstance(paths["DCMotor"], f"motor{i}") for i in (1, 2, 3)]
    try:
        for f in (plant, *motors):
            f.initialize()
        p_tau, p_out = plant.vrs(["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"]), plant.vrs(PLANT_OUT)
        m_in = [m.vrs(["U_cmd", "w_wheel"]) for m in motors]
        m_out = [m.vrs(["tau_wheel", "i", "P_elec"]) for m in motors]
        out = plant.get(p_out)
        peak = dict(v=0.0, a_drive=0.0, a_brake=0.0, slip_drive=0.0, slip_brake=0.0, i=0.0, dN=0.0)
        energy = 0.0
        n = 2000
        wall0 = time.perf_counter()
        for k in range(n):
            t = k * H_NS * 1e-9
            U = (-24.0, 0.0, 24.0) if k < 1000 else (0.0, 0.0, 0.0)
            tau = []
            for j, m in enumerate(motors):  # Gauss-Seidel: motors with w(t), then the plant
                m.set(m_in[j], [U[j], out[6 + j]])
                m.do_step(t, H_NS * 1e-9)
                tw, i, P = m.get(m_out[j])
                tau.append(tw)
                energy += P * H_NS * 1e-9
                peak["i"] = max(peak["i"], abs(i))
            plant.set(p_tau, tau)
            plant.do_step(t, H_NS * 1e-9)
            out = plant.get(p_out)
            peak["v"] = max(peak["v"], math.hypot(out[3], out[4]))
            phase = "drive" if k < 1000 else "brake"
            peak[f"a_{phase}"] = max(peak[f"a_{phase}"], abs(out[5]))
            peak[f"slip_{phase}"] = max(peak[f"slip_{phase}"], abs(out[9]), abs(out[10]))
            peak["dN"] = max(peak["dN"], abs(out[12] - out[11]))
        wall = time.perf_counter() - wall0
    finally:
        for f in (plant, *motors):
            f.free()
    x, y, phi = out[0], out[1], out[2]
    # friction limit along y with load transfer: (sqrt3 mu g / 3) / (1 -+ sqrt3 mu h / (3 R))
    lim, lt = math.sqrt(3) * 0.8 * 9.81 / 3, math.sqrt(3) * 0.8 * 0.12 / (3 * 0.20)
    print("open loop: motors 1, 3 at -24 / +24 V for 1 s, then 0 V for 1 s (3 DCMotor + TurtlePlant FMUs)")
    print(f"  final pose            x = {x:+.3f} m, y = {y:+.3f} m, phi = {math.degrees(phi):+.2f} deg")
    print(f"  peak speed            {peak['v']:.3f} m/s")
    print(f"  peak acceleration     {peak['a_drive']:.3f} m/s^2 driving (tyre limit with load transfer "
          f"{lim / (1 + lt):.2f}), {peak['a_brake']:.3f} m/s^2 braking (tyre limit {lim / (1 - lt):.2f}, plus roller drag)")
    print(f"  peak slip             {peak['slip_drive']:.3f} driving, {peak['slip_brake']:.3f} braking "
          "(curve peak at 0.170: open loop, full voltage spins the wheels out)")
    print(f"  peak motor current    {peak['i']:.2f} A (amplifier limit 15 A)")
    print(f"  load transfer         up to {peak['dN']:.1f} N between wheels 2 and 1 (static load 98.1 N each)")
    print(f"  electrical energy     {energy:.1f} J")
    print(f"  simulated 2.000 s in {wall:.3f} s wall time: {2.0 / wall:.0f} x real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
