"""Exact analysis tools: H-infinity and H2 norms, passivity margin and indices.

Everything here is exact in the sense of a certificate, not a frequency grid:
the H-infinity norm and the passivity quantities come from a level-set
iteration on Hamiltonian pencils (:mod:`._levelset`), the H2 norm from a
Lyapunov equation.
"""

from __future__ import annotations

# Norms: hinf_norm (level set, Bruinsma-Steinbuch), h2_norm (Gramian).
from .norms import h2_norm, hinf_norm

# Passivity: margin, input/output/relative indices, imaginary-axis poles (module positive_real: a
# module named passivity would be shadowed by the function exported here).
from .positive_real import PassivityResult, passivity, passivity_verdict

__all__ = ["hinf_norm", "h2_norm", "passivity", "passivity_verdict", "PassivityResult"]
