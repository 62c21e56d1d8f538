"""The CLI called in-process, as the tests of its error messages use it."""

from __future__ import annotations

import contextlib
import io

from cosim import cli


def run_cli(*argv) -> tuple[int, str]:
    """`cosim ARGV...` in this process: (exit code, what it printed on stderr); stdout is dropped."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main([str(a) for a in argv])
    return rc, err.getvalue()


def assert_one_error(rc, err, *fragments, code=2, internal=False):
    """Exit `code`, one line "cosim: error: ..." holding every fragment; no traceback, and not the
    "internal error" line (a bug is not a clean error) unless `internal`."""
    assert rc == code and "Traceback" not in err and internal == ("internal error" in err), (rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
