"""`orchard config RUN | head`: a reader that goes away stops the command quietly, not as an internal error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_closed_pipe_on_stdout_is_not_reported_as_a_bug():
    # the reader is closed before the child writes anything: every write to its stdout fails with EPIPE
    child = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "config", "tiny"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()
    err = child.stderr.read().decode()
    assert child.wait(timeout=120) == 141, err
    assert "internal error" not in err and "Traceback" not in err and "Exception ignored" not in err, err
