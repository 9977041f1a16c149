"""The lumped kernels' warm-up (lumped.models.warm_kernels.warm) and the job's background compile of them
(pipeline.job._KernelWarmup)."""

import os
import subprocess
import sys

from lumped.models.warm_kernels import compiled
from pipeline.job import _KernelWarmup


def _python(code_or_module: list[str], cache: str) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    return subprocess.run([sys.executable, *code_or_module], env=env, capture_output=True, text=True,
                          check=True).stdout


def test_the_warm_up_process_fills_an_empty_cache(tmp_path):
    cache = str(tmp_path / "numba")
    probe = ["-c", "from lumped.models.warm_kernels import compiled; print(compiled('quarter'), compiled('half'))"]
    assert _python(probe, cache).split() == ["False", "False"]
    assert _python(["-m", "lumped.models.warm_kernels", "quarter"], cache).split() == ["quarter"]
    assert _python(probe, cache).split() == ["True", "False"]


def test_no_background_compile_when_cached_or_nothing_to_overlap():
    from lumped.models.warm_kernels import warm

    warm(("quarter",))  # this process's cache now holds the quarter car's kernels
    assert compiled("quarter")
    for models in (["quarter", "quarter"], ["quarter"], []):
        w = _KernelWarmup(models)
        assert w.proc is None and not w.pending("quarter")
        w.wait("quarter")  # returns at once
        w.close()
