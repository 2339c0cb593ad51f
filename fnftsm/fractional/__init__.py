"""Online fractional-order derivatives D^alpha, 0 < alpha < 1, for sampled-data controllers.

Build operators with :func:`derivative` (or the classes directly) and call ``step(x)`` once per
control sample; :func:`apply` runs one over a whole signal. Continuous-time simulators that
integrate the controller states with the plant use :class:`OustaloupFilter`.

Schemes: "gl" (full-memory Grünwald–Letnikov), "l1" (full-memory L1 / L1-2 Caputo), "soe"
(L1 / L1-2 with a sum-of-exponentials history: constant cost) and "oustaloup" (FOMCON's
band-limited filter, exact ZOH). Semantics "caputo" or "rl" for every scheme.
"""

from fnftsm.fractional.base import SEMANTICS, FractionalOperator
from fnftsm.fractional.factory import SCHEMES, apply, derivative
from fnftsm.fractional.gl import GrunwaldLetnikov, gl_weights
from fnftsm.fractional.l1 import L1Caputo, l1_weights, l12_weights
from fnftsm.fractional.oustaloup import OustaloupFilter, OustaloupOperator, oustaloup_state_space, oustaloup_zpk
from fnftsm.fractional.soe import SOECaputo, SOEKernel, soe_kernel

__all__ = [
    "SCHEMES",
    "SEMANTICS",
    "FractionalOperator",
    "GrunwaldLetnikov",
    "L1Caputo",
    "OustaloupFilter",
    "OustaloupOperator",
    "SOECaputo",
    "SOEKernel",
    "apply",
    "derivative",
    "gl_weights",
    "l1_weights",
    "l12_weights",
    "oustaloup_state_space",
    "oustaloup_zpk",
    "soe_kernel",
]
