"""The batch kernels' OpenMP threads wait passively (lumped.models sets OMP_WAIT_POLICY unless the user did):
spinning threads cost CPU time the full-car workers beside them need (docs/performance.md)."""

import os
import subprocess
import sys

import pytest

_PRINT = "import os, lumped.models; print(os.environ.get('OMP_WAIT_POLICY'))"


@pytest.mark.parametrize("given, expected", [(None, "PASSIVE"), ("active", "active")])
def test_omp_wait_policy_is_passive_unless_the_user_set_it(given, expected):
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if given is not None:
        env["OMP_WAIT_POLICY"] = given
    out = subprocess.run([sys.executable, "-c", _PRINT], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == expected
