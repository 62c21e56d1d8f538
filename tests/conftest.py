"""Shared pytest fixtures. Others add theirs here too."""

import pytest


@pytest.fixture(scope="session")
def fmus():
    """{model: path} of the built FMUs; builds once per session, only if their sources changed."""
    from cosim.build_fmus import ensure_fmus

    return ensure_fmus()


@pytest.fixture(scope="session")
def local_pool(fmus):
    """A 2-worker local process pool (cosim.sweep), shared by the sweep and tune tests."""
    from cosim.sweep import LocalPool

    pool = LocalPool(2)
    yield pool
    pool.close()
