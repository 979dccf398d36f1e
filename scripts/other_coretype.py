"""Print an OpenBLAS core type other than the one this machine runs (for `make test-other-cpu`).

OpenBLAS picks its kernels by CPU; results that depend on rounding change with them. CI runs the fast
test subset a second time with ``OPENBLAS_CORETYPE`` set to the name printed here, so that a test whose
verdict depends on this machine's rounding fails before it lands: Prescott (SSE3, no AVX) unless the
machine already runs it, then Haswell (AVX2).
"""

import numpy  # noqa: F401  (loads OpenBLAS so that threadpoolctl sees it)
from threadpoolctl import threadpool_info

current = {str(info.get("architecture", "")).lower() for info in threadpool_info()
           if info.get("internal_api") == "openblas"}
# OpenBLAS names the Prescott kernels "Katmai" in threadpoolctl's report.
print("Haswell" if current & {"prescott", "katmai"} else "Prescott")
