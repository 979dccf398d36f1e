"""Test-session set-up.

BLAS runs single-threaded: every matrix here is small, and on a loaded 2-core machine a spinning
second OpenBLAS thread made single factorizations hundreds of times slower (measured: a 10-state
H-infinity norm went from 1.4 ms to 0.37 s). The variables are set before numpy loads, so the
OpenBLAS copies of numpy, scipy, slycot and cvxpy's solvers and the CLI subprocesses all see them.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# Box certificates are computed, never read from a user's cache (tests/test_envelope_cache.py turns it on).
os.environ["ADMITTANCE_CACHE"] = "off"

try:  # libraries already loaded by plugins: limit them too
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")
except ImportError:  # threadpoolctl is a test extra; without it the variables above suffice
    pass

# Hypothesis: the default profile is derandomized, so that every run (CI included) draws the same
# examples and a red build is reproducible; `HYPOTHESIS_PROFILE=explore pytest` draws new ones.
from hypothesis import HealthCheck, settings  # noqa: E402

# The random-plant strategies reject ill-posed draws with assume(); with a fixed draw sequence that
# rejection rate is a property of the strategy, not a flaky failure.
settings.register_profile("repro", derandomize=True, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repro"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def paper_gamma11():
    """The paper's problem, its H2 design (13) and the robust design at gamma = 11 (Section IV)."""
    from admittance.examples import paper
    from admittance.nominal import h2_design
    from admittance.robust import robust_design

    p = paper()
    nom = h2_design(p)
    return p, nom, robust_design(p, nom, 11.0)
