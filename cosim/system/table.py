"""The system table: the blocks of a run in the order they run in a tick, and their connections.

Each row is (block name, implementation, connections into it as {input: "block.output"}). A source
written "prev:block.output" is that output's value of the last tick (z^-1): it comes from a block that
runs later in the tick (the feedback paths), or from an FMU, whose outputs at t_k are what its step of
the last tick left. The implementation is a block class (it builds itself from the run's context:
`from_context`); where the scenario picks one (estimator.kind, traction.method), the row says which.

    tick k:  manipulators (scenario events act on `inputs`)
             plant outputs at t_k
             software blocks, in table order           (sensors ... controller)
             observers (MCAP log, summary, callback)   every block's outputs at t_k
             FMU blocks step t_k -> t_k+1              (motors, then plant: Gauss-Seidel)

Between the FMUs, the exchange follows `cosim.system.fmu_blocks.CONNECTIONS` (motor torques into the
plant, wheel speeds into the motors), the table that `cosim export-ssp` writes.

To add a block: a class (cosim/system/*_blocks.py) and one row here (and its topic's fields in the
catalogue, cosim/logging/topics.py, if it logs one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cosim.system import control_blocks as cb, estimator_blocks as eb, fmu_blocks as fb, motion_blocks as mb
from cosim.system import sensor_blocks as sb


@dataclass(frozen=True)
class Row:
    name: str
    implementation: type   # a Block class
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
    estimator = eb.ESTIMATORS[kind]
    est_in = {"out": "prev:plant.out"} if truth else {"counts": "encoders.counts", "frames": "vision.frames"}

    rows = [
        Row("inputs", mb.Inputs),
        Row("encoders", sb.Encoders, {"angle": "prev:plant.angle"}),
        Row("vision", sb.Vision, {"x": "prev:plant.x", "y": "prev:plant.y", "phi": "prev:plant.phi"}),
        Row("accelerometer", sb.Accelerometer, {"acc_f": "prev:plant.acc_f"}),
        *([Row("estimator", estimator, est_in)] if estimator_needed else []),
        Row("fused", eb.Fused, {"counts": "encoders.counts", "frames": "vision.frames", "f": "accelerometer.f",
                               "mu_used": "prev:wheel_traction.mu_used" if wheel else "prev:controller.mu_used",
                               "current": "prev:motors.i"}),
        *([Row("wheel_traction", cb.WheelTractionBlock, {
            "slip": f"{wheels}.slip", "a_local": f"{wheels}.a_local", "force": f"{wheels}.force",
            "target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
            "a_ref": "prev:drift.a_ref", "estimate": f"{control_est}.estimate", "rim": f"{wheels}.rim",
            "ground": f"{wheels}.ground"})] if wheel else []),
        *([Row("slip_test", eb.SlipTest, {"estimate": "estimator.estimate", "f": "accelerometer.f",
                                          "accel_error": "inputs.accel_error", "a_in": "prev:drift.a_in"})]
          if (logged or not wheel) else []),
        Row("preprocessor", mb.Preprocessor),
        Row("planner", mb.Planner, {"target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
                                   "limits": "preprocessor.limits",
                                   **({"a_limit": "wheel_traction.a_floor"} if wheel else {"slip": "slip_test.slip"})}),
        Row("parking_brake", mb.ParkingBrake, {"plan": "planner.out",
                                               **({"a_limit": "wheel_traction.a_floor",
                                                    "a_drive": "wheel_traction.a_drive"} if wheel else {})}),
        Row("phimaker", mb.Phimaker, {"target": "inputs.target", "ref_p": "prev:drift.ref_p", "ref_v": "prev:drift.ref_v",
                                     "limits": "preprocessor.limits",
                                     **({"phi_offset": "wheel_traction.phi_offset"} if wheel else {})}),
        Row("drift", cb.Drift, {"estimate": f"{control_est}.estimate", "ax": "parking_brake.ax", "ay": "parking_brake.ay",
                               "phi_plan": "phimaker.out", **({"limited": "prev:controller.limited"} if wheel else {})}),
        Row("controller", cb.Controller, {"ref_p": "drift.ref_p", "ref_v": "drift.ref_v", "a_in": "drift.a_in",
                                         "est_p": "drift.est_p", "est_v": "drift.est_v",
                                         **({"w_meas": f"{wheels}.rim"} if wheel else {})}),
        Row("motors", fb.Motors, {"U": "controller.U"}, fmu=True),
        Row("plant", fb.Plant, {"mu_scale": "inputs.mu_scale", "force": "inputs.force"}, fmu=True),
    ]
    return rows
