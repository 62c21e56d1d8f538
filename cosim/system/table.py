"""The system table: the blocks of a run in the order they run in a tick, and their connections.

Each row is (block name, implementation, connections into it as {input: "block.output"}). A source
written "prev:block.output" is that output's value of the last tick (z^-1): it comes from a block that
runs later in the tick (the feedback paths), or from an FMU, whose outputs at t_k are what its step of
the last tick left. The implementation is a name in cosim/system/build.py's `FACTORIES`; where the
scenario picks one (estimator.kind, traction.method), the row says which.

    tick k:  manipulators (scenario events act on `inputs`)
             plant outputs at t_k
             software blocks, in table order           (sensors ... controller)
             observers (MCAP log, summary, callback)   every block's outputs at t_k
             FMU blocks step t_k -> t_k+1              (motors, then plant: Gauss-Seidel)

Between the FMUs, the exchange follows `cosim.system.fmu_blocks.CONNECTIONS` (motor torques into the
plant, wheel speeds into the motors), the table that `cosim export-ssp` writes.

To add a block: a class (cosim/system/*_blocks.py), its factory in build.py, and one row here.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Row:
    name: str
    implementation: str
    connections: dict = field(default_factory=dict)
    fmu: bool = False   # stepped in the communication phase, after the observers


def system_table(method: str, kind: str, logged: bool) -> list[Row]:
    """The rows of a run with traction.method `method`, estimator.kind `kind`; `logged`: a log is
    written (blocks whose outputs only the log shows run only then)."""
    wheel = method == "wheel"
    truth = kind == "truth"
    # The estimate that drives drift control and the controller: the fused observer with the wheel
    # method, else the estimator. Ground truth (the oracle) drives either.
    control_est = "estimator" if (truth or not wheel) else "fused"
    # What the wheel method measures per wheel: the fused observer's, or the plant's own (oracle).
    wheels = "estimator" if truth else "fused"
    estimator_needed = logged or not wheel or truth
    estimator = {"observer": "kalman", "odometry": "odometry", "truth": "truth"}[kind]
    est_in = {"out": "prev:plant.out"} if truth else {"counts": "encoders.counts", "frames": "vision.frames"}

    rows = [
        Row("inputs", "inputs"),
        Row("encoders", "encoders", {"angle": "prev:plant.angle"}),
        Row("vision", "vision", {"x": "prev:plant.x", "y": "prev:plant.y", "phi": "prev:plant.phi"}),
        Row("accelerometer", "accelerometer", {"acc_f": "prev:plant.acc_f"}),
        *([Row("estimator", estimator, est_in)] if estimator_needed else []),
        Row("fused", "fused", {"counts": "encoders.counts", "frames": "vision.frames", "f": "accelerometer.f",
                               "mu_used": "prev:wheel_traction.mu_used" if wheel else "prev:controller.mu_used",
                               "current": "prev:motors.i"}),
        *([Row("wheel_traction", "wheel_traction", {
            "slip": f"{wheels}.slip", "a_local": f"{wheels}.a_local", "force": f"{wheels}.force",
            "target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
            "a_ref": "prev:drift.a_ref", "estimate": f"{control_est}.estimate"})] if wheel else []),
        *([Row("slip_test", "slip_test", {"estimate": "estimator.estimate", "f": "accelerometer.f",
                                          "accel_error": "inputs.accel_error", "a_in": "prev:drift.a_in"})]
          if (logged or not wheel) else []),
        Row("preprocessor", "preprocessor"),
        Row("planner", "planner", {"target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
                                   "limits": "preprocessor.limits",
                                   **({"a_limit": "wheel_traction.a_floor"} if wheel else {"slip": "slip_test.slip"})}),
        Row("parking_brake", "parking_brake", {"plan": "planner.out",
                                               **({"a_limit": "wheel_traction.a_floor"} if wheel else {})}),
        Row("phimaker", "phimaker", {"target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
                                     "limits": "preprocessor.limits"}),
        Row("drift", "drift", {"estimate": f"{control_est}.estimate", "ax": "parking_brake.ax", "ay": "parking_brake.ay",
                               "phi_plan": "phimaker.out"}),
        Row("controller", "controller", {"ref_p": "drift.ref_p", "ref_v": "drift.ref_v", "a_in": "drift.a_in",
                                         "est_p": "drift.est_p", "est_v": "drift.est_v",
                                         **({"w_meas": f"{wheels}.rim"} if wheel else {})}),
        Row("motors", "motors", {"U": "controller.U"}, fmu=True),
        Row("plant", "plant", {"mu_scale": "inputs.mu_scale", "force": "inputs.force"}, fmu=True),
    ]
    return rows
