"""Bounds on the memory a run, a study or a load may use, before it starts.

- the limit is half of the memory the system reports available (``MemAvailable`` of
  ``/proc/meminfo``; 4 GB when that cannot be read), or ``FNFTSM_MEMORY_LIMIT`` (bytes, or a
  number with a ``k``/``M``/``G``/``T`` suffix, e.g. ``FNFTSM_MEMORY_LIMIT=2G``);
- the estimate of a run counts every array it allocates per sample (the logged signals, the
  reference, a time-only disturbance on the RK4 stage grid) and the delay line.
"""

from __future__ import annotations

import math
import os
import re

from fnftsm.errors import ParameterError, ResourceLimitError

__all__ = ["MAX_CASES", "MAX_TRIALS", "check_study", "estimate_run_bytes", "memory_limit"]

#: Most cases one study runs: tuning plants per trial, held-out cases, Monte Carlo samples. Each case is a
#: whole simulation kept as a record (and its seeds are drawn up front), so a mistyped count (``--heldout
#: 100000000``) would fill the memory for minutes before the first run, deaf to Ctrl-C.
MAX_CASES = 100_000
#: Most trials one tuning study runs to (each a K-case evaluation, stored in the study).
MAX_TRIALS = 100_000

#: Bytes a Python tuple of two array references costs in the delay line (deque slot + tuple), and per
#: delayed sample the two measured arrays (headers + data).
_DELAY_SLOT_BYTES = 8 + 56
_ARRAY_HEADER_BYTES = 112
_DEFAULT_AVAILABLE = 8e9
_SUFFIX = {"": 1.0, "k": 1e3, "m": 1e6, "g": 1e9, "t": 1e12}


def _available_bytes() -> float:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:  # reading, not writing
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return _DEFAULT_AVAILABLE


def memory_limit() -> float:
    """The memory limit a run, a study or a load must stay under [bytes].

    ``FNFTSM_MEMORY_LIMIT`` when set (e.g. ``2G``, ``500M``, ``1e9``), else half the available memory.

    Raises:
        ParameterError: ``FNFTSM_MEMORY_LIMIT`` is not a positive size.
    """
    text = os.environ.get("FNFTSM_MEMORY_LIMIT", "").strip()
    if not text:
        return 0.5 * _available_bytes()
    m = re.fullmatch(r"([0-9.eE+]+)\s*([kKmMgGtT]?)[bB]?", text)
    value = None
    if m:
        try:
            value = float(m.group(1)) * _SUFFIX[m.group(2).lower()]
        except ValueError:
            value = None
    if value is None or not math.isfinite(value) or value <= 0:
        raise ParameterError(
            f"FNFTSM_MEMORY_LIMIT = {text!r} is not a positive size; use bytes or a suffix, e.g. 2G or 500M"
        )
    return value


def estimate_run_bytes(
    n_samples: int,
    nq: int,
    nv: int,
    *,
    substeps: int = 1,
    delay: int = 0,
    time_only_disturbance: bool = False,
    n_extra_signals: int = 3,
    n_states: int = 0,
) -> float:
    """Memory a run allocates [bytes]: its logged arrays, the reference, the disturbance grid, the delay line.

    Args:
        n_samples: number of logged samples N.
        nq: configuration size.
        nv: velocity size.
        substeps: RK4 plant steps per period (a time-only disturbance is tabulated on that grid).
        delay: measurement delay [control periods].
        time_only_disturbance: the disturbance depends on time only (tabulated before the loop).
        n_extra_signals: extra (N, nv) controller signals logged.
        n_states: controller states integrated with the plant (continuous mode: the solver's output).
    """
    # logged: q, q_ref (nq); v, tau, tau_cmd, v_ref, a_ref, e, tau_dist, tau_hat, s and the extra signals (nv);
    # t. The Result holds views of them; 25 % covers the temporaries of the vectorized post-processing.
    per_sample = 8.0 * (2 * nq + (9 + n_extra_signals) * nv + 1)
    total = 1.25 * per_sample * n_samples
    total += 8.0 * (2 * nv + n_states) * n_samples  # the solver's dense output (continuous) or reference temporaries
    if time_only_disturbance:
        total += 2 * 8.0 * nv * (max(n_samples - 1, 0) * substeps + 1)  # stage grid and midpoints
    if delay:
        total += (delay + 1) * (_DELAY_SLOT_BYTES + 2 * _ARRAY_HEADER_BYTES + 8.0 * (nq + nv))
    return total


def check_study(n_cases: int, run_bytes: float, workers: int, keep_results: bool) -> None:
    """Refuse a study whose runs (``workers`` at a time, plus every kept result) exceed :func:`memory_limit`.

    Raises:
        ResourceLimitError: with the estimate and the fix.
    """
    need = run_bytes * max(1, workers) + (run_bytes * n_cases / 2 if keep_results else 0.0)
    limit = memory_limit()
    if need > limit:
        raise ResourceLimitError(
            f"a study of {n_cases} cases ({workers} at a time{', results kept' if keep_results else ''})",
            need,
            limit,
            "Pass keep_results=False (records keep the metrics), fewer workers, shorter cases, or raise "
            "FNFTSM_MEMORY_LIMIT.",
        )
