"""A thin, fast, strict wrapper around one FMI 2.0 co-simulation FMU instance (fmpy underneath).

Life cycle (what the master does):

    plant = FmuInstance(paths["TurtlePlant"], "plant", {"m": 32.0})   # instantiated, set up, parameters set
    out = plant.vrs(["x", "y", "phi"])           # value references, resolved once (sliceable)
    tau = plant.vrs(["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"])
    plant.enter_initialization()
    plant.set(tau, [0.0, 0.0, 0.0])              # input start values
    plant.exit_initialization()                  # or: plant.initialize({"wheel[1].tau": 0.0})
    for k in range(n):
        plant.set(tau, torques); plant.do_step(k * 1e-3, 1e-3); x, y, phi = plant.get(out)
    plant.free()

Every FMI call's status is checked: fmi2Error / fmi2Fatal (and fmi2Discard, which a fixed-step master
cannot act on) raise `FmuError`, whose message names the instance, the call and the messages the FMU
logged. Bad arguments from the user (unknown names, non-finite parameters) raise `CosimError`.

Speed: `get`, `set` and `do_step` call the FMU's C functions directly through ctypes with buffers
prepared by `vrs` (one fmi2GetReal / fmi2SetReal per batch, no per-call allocation); benchmarks/
bench_fmus.py measures the overhead against fmpy's own FMU2Slave wrappers.
"""

from cosim.fmu.extraction import clean_stale_extractions
from cosim.fmu.files import REBUILD, model_info
from cosim.fmu.instance import FmuError, FmuInstance, FmuState, LogMessage
from cosim.fmu.refs import ValueRefs

__all__ = ["FmuError", "FmuInstance", "FmuState", "LogMessage", "REBUILD", "ValueRefs", "clean_stale_extractions",
           "model_info"]
