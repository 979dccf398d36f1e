"""The BLAS thread policy (admittance._threads): one thread below the crossover, the user's setting wins.

The test session runs with OPENBLAS_NUM_THREADS=1 (conftest), under which the policy stands aside by
design; each case therefore runs in a child process whose environment has no thread variable (the
other variables, OPENBLAS_CORETYPE included, are passed on unchanged).
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from admittance import _threads

threadpoolctl = pytest.importorskip("threadpoolctl")

# Inside an entry point, the thread counts of the BLAS libraries, as seen by the probe below.
_PROBE = textwrap.dedent("""
    import json, sys
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits
    import admittance.analysis.norms as norms
    from admittance import _threads

    seen = {}

    def counts():
        return sorted(d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas" and
                      d["filepath"] in _threads._REGISTRY.defaults)

    real = norms._hinf
    def spy(*args, **kwargs):
        seen.setdefault(label, []).append(counts())
        return real(*args, **kwargs)
    norms._hinf = spy
    G = (-np.eye(3), np.ones((3, 1)), np.ones((1, 3)), np.zeros((1, 1)))
    big = norms.hinf_norm  # order 2n: the policy's threshold is moved below it for the large case

    label = "before"; seen[label] = [counts()]
    label = "small"; norms.hinf_norm(G)
    label = "after"; seen[label] = [counts()]
    label = "large"
    threshold, _threads.ONE_THREAD_BELOW = _threads.ONE_THREAD_BELOW, 6
    norms.hinf_norm(G)
    _threads.ONE_THREAD_BELOW = threshold
    label = "user limit"
    with threadpool_limits(limits=3, user_api="blas"):
        norms.hinf_norm(G)
    label = "nested"
    def outer():
        return norms.hinf_norm(G)
    with _threads.blas_policy(10):
        outer()
    label = "error"
    try:
        norms.hinf_norm(([[1.0]], [[1.0]], [[1.0]], [[0.0]]))  # unstable: raises inside the policy
    except Exception:
        pass
    seen["error"] = [counts()]
    seen["user_setting"] = _threads.user_setting()
    print(json.dumps(seen))
""")


def _child_env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in _threads.THREAD_VARIABLES}
    env.update(extra)
    return env


def _run(env):
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_policy_in_the_default_environment():
    seen = _run(_child_env())
    default = seen["before"][0]
    if max(default) == 1:
        pytest.skip("the BLAS libraries run one thread by default here (one core?): nothing to switch")
    assert seen["small"] == [[1] * len(default)]          # below the crossover: one thread
    assert seen["after"] == [default]                      # restored on return
    assert seen["large"] == [default]                      # above it: the libraries' default
    assert seen["user limit"] == [[3] * len(default)]      # the user's own threadpool_limits wins
    assert seen["nested"] == [[1] * len(default)]          # inner calls inherit the outer decision
    assert seen["error"] == [default]                      # restored when the call raises
    assert seen["user_setting"] is None


def test_an_environment_variable_wins():
    seen = _run(_child_env(OPENBLAS_NUM_THREADS="2"))
    assert seen["small"] == seen["before"] == [[2] * len(seen["before"][0])]
    assert seen["user_setting"] == "OPENBLAS_NUM_THREADS=2"


def test_order_estimates():
    from admittance.examples import chain

    assert _threads.system_order(([[-1.0, 0], [0, -2.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]])) == 4
    assert _threads.state_order(object()) == 0
    p = chain(25)
    assert _threads.problem_order(p) == 8 * p.plant.n + 2 * p.desired.Ad.shape[0]
    assert _threads.problem_order(p) < _threads.ONE_THREAD_BELOW  # chain 25 runs on one thread


def test_policy_is_a_noop_under_the_test_sessions_variable():
    # conftest sets OPENBLAS_NUM_THREADS=1 before anything loads: the policy stands aside. The session's
    # one thread cannot show that (setting one thread changes nothing), so a known other count is set
    # first and must survive an entry point (the children above test the policy where it acts).
    from threadpoolctl import threadpool_info, threadpool_limits

    from admittance.analysis.norms import hinf_norm

    assert _threads.user_setting() == f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
    seen = []
    real = _threads._REGISTRY.exit

    def counts():
        return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]

    with threadpool_limits(limits=2, user_api="blas"):
        before = counts()
        if 2 not in before:  # a library built single-threaded (cvxopt's OpenBLAS) stays at 1; one at 2 suffices
            pytest.skip(f"no BLAS library here takes a limit of 2 threads (counts {before})")
        _threads._REGISTRY.exit = lambda: (seen.append(counts()), real())[1]  # the counts inside the call
        try:
            hinf_norm((-np.eye(3), np.ones((3, 1)), np.ones((1, 3)), np.zeros((1, 1))))
        finally:
            _threads._REGISTRY.exit = real
        assert seen and all(c == before for c in seen)
