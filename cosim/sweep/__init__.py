"""Parameter sweeps and tuning: `cosim sweep SPEC.toml`, `cosim tune SPEC.toml` (README, "Sweeps").

    from cosim.sweep import load_spec, expand, make_executor, run_sweep
    spec = load_spec("sweeps/a_max.toml")
    runs = expand(spec)                       # validated before anything runs
    ex = make_executor(None, workers=2)       # or make_executor("tcp://host:8786", None)
    result = run_sweep(spec, runs, Path("sweeps/a_max.parquet"), ex)

spec.py (format and validation), worker.py (one run), executors.py (local pool, Dask),
table.py (Parquet/CSV, journal), runner.py (resumable execution), plots.py, tune.py (Optuna).
"""

from cosim.sweep.executors import DaskExecutor, LocalPool, make_executor
from cosim.sweep.runner import SweepResult, execute, run_sweep
from cosim.sweep.spec import Param, Run, SweepSpec, expand
from cosim.sweep.spec import load as load_spec
from cosim.sweep.table import read as read_table

__all__ = ["DaskExecutor", "LocalPool", "Param", "Run", "SweepResult", "SweepSpec", "execute", "expand",
           "load_spec", "make_executor", "read_table", "run_sweep"]
