"""Studies: Monte Carlo over plant perturbations and gain sweeps, on one machine or a Dask cluster.

A study is a list of :class:`Case` objects (declarative and picklable: names, numbers, seeds), each
run by :func:`run_case` in a worker that rebuilds its robot from the name, and a
:class:`StudyResult` of small JSON-friendly records with aggregate statistics::

    from fnftsm.dynamics import RandomPerturbation
    from fnftsm.paper import paper_case
    from fnftsm.studies import monte_carlo, sweep

    base = paper_case("method1", mode="sampled", duration=5.0)  # the paper's case at 1 kHz
    mc = monte_carlo(base, 100, perturbation=RandomPerturbation(0.1, 0.1, 0.01), seed=1, executor="process")
    print(mc.table())
    sw = sweep(base, {"a": [30, 60, 90], "c": [20, 50, 200]}, executor="dask", max_workers=2)

``import fnftsm`` does not import this package; importing it does not import Dask.
"""

from fnftsm.studies.case import DISTURBANCES, REFERENCES, Case, controller_parameters
from fnftsm.studies.designs import monte_carlo, run_batch, sample_seeds, sweep
from fnftsm.studies.executor import EXECUTORS, CaseFailedError, Evaluator, execute
from fnftsm.studies.study_result import PERCENTILES, StudyJournal, StudyResult, aggregate
from fnftsm.studies.worker import build_case, nominal_robot, run_case

__all__ = [
    "DISTURBANCES",
    "EXECUTORS",
    "PERCENTILES",
    "REFERENCES",
    "Case",
    "CaseFailedError",
    "Evaluator",
    "StudyJournal",
    "StudyResult",
    "aggregate",
    "build_case",
    "controller_parameters",
    "execute",
    "monte_carlo",
    "nominal_robot",
    "run_batch",
    "run_case",
    "sample_seeds",
    "sweep",
]
