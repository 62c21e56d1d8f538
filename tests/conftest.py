"""Shared pytest fixtures. Others add theirs here too."""

import pytest


@pytest.fixture(scope="session")
def fmus():
    """{model: path} of the built FMUs; builds once per session, only if their sources changed."""
    from cosim.fmu.build import ensure_fmus

    return ensure_fmus()


@pytest.fixture(scope="session")
def local_pool(fmus):
    """A 2-worker local process pool (cosim.sweep), shared by the sweep and tune tests."""
    from cosim.sweep import LocalPool

    pool = LocalPool(2)
    yield pool
    pool.close()


@pytest.fixture(scope="session")
def builtin_logs(tmp_path_factory, fmus):
    """{name: path} of a short real log (0.3 s) of every built-in scenario, for the schema and
    layout tests (what Foxglove gets to open)."""
    from cosim.api import Simulation, load_scenario, override
    from cosim.config.scenario import builtin_names

    folder = tmp_path_factory.mktemp("builtin-logs")
    logs = {}
    for name in builtin_names():
        path = folder / f"{name}.mcap"
        summary = Simulation(override(load_scenario(name), ["duration=0.3"]), path, fmu_paths=fmus).run()
        assert summary.completed, (name, summary.error)
        logs[name] = path
    return logs


def pytest_configure(config):
    """`cosim` keeps a stop signal it was started ignoring (cosim.run.signals.inherit), as programs
    do; a pytest started so (`nohup make test`, a background job of a script) would hand SIG_IGN to
    every `cosim` process the signal tests start. A handler that does nothing ignores the signal
    here as well, and exec resets it to the default in the children."""
    import signal

    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) == signal.SIG_IGN:
            signal.signal(sig, lambda *_: None)
