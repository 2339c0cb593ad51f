"""``tune`` as a library call: study, held-out evaluation, files.

:func:`tune` runs (or resumes) one study, evaluates the factory's default gains and the tuned ones on a
held-out set of cases whose seeds never appear in tuning, and writes ``best.json``, ``trials.csv`` and the
figures. The fair comparison of several methods is :func:`fnftsm.tuning.comparison.compare`.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from fnftsm import _limits
from fnftsm._interrupts import STOP
from fnftsm._io import atomic_group, check_writable, jsonable
from fnftsm._validation import bounded_count
from fnftsm.scenarios import Scenario
from fnftsm.studies.executor import Evaluator
from fnftsm.tuning.outputs import trial_state, trials_csv, write_figures
from fnftsm.tuning.study import Tuner, storage_errors

__all__ = ["tune"]


def tune(
    tuner: Tuner,
    trials: int,
    evaluator: Evaluator,
    out: str | Path,
    *,
    heldout: int = 8,
    progress: bool = False,
    figures: bool = True,
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Run the study to ``trials`` finished trials, evaluate held out, write ``best.json`` and ``trials.csv``.

    Args:
        tuner: the study's definition.
        trials: number of finished trials the study ends with (>= 1).
        evaluator: the executor the cases run on (entered).
        out: output directory.
        heldout: number of held-out cases (fresh plant and noise seeds).
        progress: show a progress bar (tqdm when installed).
        figures: write the figures (needs matplotlib).

    Returns:
        ``(best, records)``: the ``best.json`` content and the held-out records (``"default"``, ``"tuned"``).
    """
    bounded_count("heldout", heldout, _limits.MAX_CASES, "held-out cases")
    bounded_count("trials", trials, _limits.MAX_TRIALS, "finished trials")
    out = check_writable(out)
    with STOP:  # SIGINT/SIGTERM stop at a check point, never inside a storage call or between the files
        return _tune(tuner, trials, evaluator, out, int(heldout), progress, figures)


def _tune(
    tuner: Tuner, trials: int, evaluator: Evaluator, out: Path, heldout: int, progress: bool, figures: bool
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    start = time.perf_counter()
    with storage_errors(tuner.storage):  # a read-only or broken storage: one line, not Optuna's traceback
        study = tuner.optimize(trials, evaluator, progress=progress)
    best = tuner.best_trial(study)
    params = dict(best.user_attrs["params"])
    assert isinstance(tuner.scenario, Scenario)
    n_held = int(heldout) if (tuner.scenario.randomized or tuner.scenario.noisy) else 1
    defaults = tuner.default_gains()
    default_score, default_records = tuner.evaluate({**defaults}, n_held, evaluator)
    tuned_score, tuned_records = tuner.evaluate(params, n_held, evaluator)
    all_trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    states = [trial_state(t) for t in all_trials]
    result = {
        "robot": tuner.robot,
        "method": tuner.method,
        "scenario": tuner.scenario.name,
        "params": jsonable(params),
        "tuning": {
            "trials": int(trials),
            "complete": states.count("complete"),
            "infeasible": states.count("infeasible"),
            "interrupted": states.count("interrupted"),
            "trials_with_divergence": sum(1 for t in all_trials if t.user_attrs.get("diverged")),
            "objective": tuner.objective,
            "constraints": list(tuner.constraints),
            "aggregate": tuner.aggregate,
            "cvar_level": tuner.cvar_level if tuner.aggregate == "cvar" else None,
            "plants": tuner.plants,
            "seed": tuner.seed,
            "storage": tuner.storage,
            "study_name": tuner.study_name,
            "best_trial": best.number,
            "values": dict(zip(tuner.objective_spec.value_names, best.values, strict=True)),
            "objectives": best.user_attrs.get("objectives", {}),
            "space_params": dict(best.params),
            "default_params": jsonable(defaults),
            "space": tuner.space.to_dict() if tuner.space is not None else None,
            "scenario": tuner.scenario.to_dict(),
            "executor": evaluator.description,
            "heldout_cases": n_held,
            "heldout_seeds": "numpy.random.SeedSequence(seed, spawn_key=(1, i)); tuning uses spawn_key=(0, i)",
            "wall_time_s": time.perf_counter() - start,
        },
        "heldout": {"default": default_score, "tuned": tuned_score},
    }
    STOP.check()  # a signal during the held-out runs: no file is written from an incomplete evaluation
    param_names = tuner.space.names if tuner.space is not None else []
    # trials.csv, the figures and best.json describe one state of the study: all new or all old (a full disk)
    text = trials_csv(all_trials, tuner.objective_spec, param_names)
    with atomic_group(out) as group:
        group.write("trials.csv", text)
        if figures:
            result["tuning"]["figures"] = write_figures(out, tuner.objective_spec, param_names, text, group)
        group.write_json("best.json", result)
    return result, {"default": default_records, "tuned": tuned_records}
