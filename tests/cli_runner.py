"""``sunlit ...`` for the tests: in this process through :func:`estimator.cli.main` (no interpreter start-up,
no re-import of numpy, torch and ONNX Runtime: a second a run), or as a real subprocess where the test needs one
(its own environment, working folder, signals)."""

import contextlib
import io
import os
import subprocess
import sys
from types import SimpleNamespace


def run_cli(args, env=None, cwd=None, subprocess_run: bool = False):
    """(returncode, stdout, stderr) of ``sunlit ARGS``."""
    args = [str(a) for a in args]
    if env or cwd or subprocess_run:
        # the timeout bounds a regression that would go on to render, train or loop
        return subprocess.run([sys.executable, "-m", "estimator.cli", *args], check=False, capture_output=True,
                              text=True, env={**os.environ, **(env or {})}, cwd=cwd, timeout=300)
    from estimator.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(args)
        except SystemExit as exc:  # argparse's refusals and --help
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            if isinstance(exc.code, str):
                print(exc.code, file=sys.stderr)
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())
