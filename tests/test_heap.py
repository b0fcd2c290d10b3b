"""agent.rl.heap.keep_heap: memory a process frees and takes again is reused, not faulted in."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from tests.helpers.cli import REPO

#: The faults of a reused 16 MiB buffer (tests/helpers/malloc_faults.py) on the main thread and
#: on a second thread (its own arena), before and after ``keep_heap``. Run in a fresh process:
#: the setting is process-wide.
_PROBE = """
import json
from agent.rl.heap import keep_heap
from tests.helpers.malloc_faults import reused_buffer_faults as on_main
from tests.helpers.malloc_faults import reused_buffer_faults_on_thread as on_thread

result = {"default": [on_main(), on_thread()]}
result["kept"] = keep_heap()
result["after"] = [on_main(), on_thread()]
result["again"] = keep_heap()
print(json.dumps(result))
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
def test_keep_heap_reuses_freed_memory_even_under_a_small_trim_threshold() -> None:
    # Dask's nanny starts workers so; it turns glibc's dynamic thresholds off, so every round
    # maps its 4,096 pages afresh: the case keep_heap must also mend
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536", "PYTHONPATH": str(REPO)}
    run = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert min(result["default"]) > 3000, result  # the probe sees the faults ...
    assert result["kept"]
    assert result["again"]
    assert max(result["after"]) < 256, result  # ... and keep_heap removes them, on each arena
