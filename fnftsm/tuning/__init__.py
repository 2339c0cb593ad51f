"""Tuning and fair comparison: Optuna studies over the registry's parameter spaces, robust and resumable.

::

    from fnftsm.tuning import Evaluator, Tuner, tune

    tuner = Tuner("ur5", "method1", "realistic", objective="rmse", plants=3, storage="sqlite:///ur5.db")
    with Evaluator("process", workers=2) as ev:
        best, _ = tune(tuner, 40, ev, "out/ur5-method1")
    print(best["heldout"]["tuned"]["rmse_median_rad"])

``import fnftsm`` does not import this package; Optuna is imported when a study is opened.
"""

from fnftsm.studies.executor import Evaluator
from fnftsm.tuning.comparison import compare
from fnftsm.tuning.objectives import AGGREGATES, OBJECTIVES, Objective, ObjectiveSpec, aggregate, parse_objective
from fnftsm.tuning.run import tune
from fnftsm.tuning.study import SCORE_FIELDS, Tuner, heldout_score, storage_url

__all__ = [
    "AGGREGATES",
    "OBJECTIVES",
    "SCORE_FIELDS",
    "Evaluator",
    "Objective",
    "ObjectiveSpec",
    "Tuner",
    "aggregate",
    "compare",
    "heldout_score",
    "parse_objective",
    "storage_url",
    "tune",
]
