"""Tuning studies: Optuna asks for gains, fnftsm's executors run the trial's cases, Optuna is told the score.

One trial evaluates the controller on K cases of a :class:`~fnftsm.scenarios.Scenario` (sampled plants and
noise seeds from the ``"tuning"`` seed stream, the same K for every trial), aggregates each objective over
them (:mod:`fnftsm.tuning.objectives`) and tells Optuna. Everything a trial did is stored with it as user
attributes: the factory keywords, the per-case values, the divergences (time and check) and, for a sample the
controller refuses (the sampled-data stability check, an invalid combination), the reason.

The study lives in Optuna storage (an SQLite file by default, any SQLAlchemy URL otherwise) and is
recognised by its name and by what it was created with (robot, method, scenario, space, objective,
aggregation, K, seed): running the same command again resumes it, and a study created differently is an
error. A finished trial is committed as soon as it is told, so Ctrl-C or ``kill -9`` loses only the trials
in flight; trials left ``RUNNING`` by a dead process of this host are marked failed (``interrupted``) and do
not count. A driver records a heartbeat of its trials in flight in the storage (Optuna's RDB heartbeat, every
``grace_period / 4`` s, from a thread of its own); a ``RUNNING`` trial whose heartbeat is older than
``grace_period`` (a driver killed on another host, or cut off from the storage) is failed the same way by any
driver of the study. A study ends with exactly the requested number of *finished* trials (complete or
infeasible).

The driver, :meth:`Tuner.optimize`, keeps :attr:`Evaluator.window` trials in flight on the executor
(:mod:`fnftsm.studies.executor`) and tells them in the order they were asked.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import socket
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm import _limits
from fnftsm._interrupts import STOP
from fnftsm._io import check_writable, jsonable, pid_alive
from fnftsm._progress import Progress
from fnftsm._validation import bounded_count
from fnftsm.control.registry import ControllerSpec, ParameterSpace, get_controller
from fnftsm.errors import (
    FnftsmError,
    FnftsmWarning,
    ParameterError,
    StudyMismatchError,
    StudyStorageError,
    WorkerLostError,
    require,
)
from fnftsm.scenarios import Scenario, get_scenario, scenario_seeds
from fnftsm.studies.case import Case
from fnftsm.studies.executor import LOST_WORKER, Batch, Evaluator
from fnftsm.tuning.objectives import AGGREGATES, ObjectiveSpec, aggregate, case_values, parse_objective

__all__ = ["Tuner", "heldout_score", "storage_url"]

#: How often a driver whose remaining trials run in other drivers looks at the shared storage again [s].
SHARED_POLL_S = 0.5
#: Default grace period [s]: a RUNNING trial with no heartbeat for this long is failed by any driver of the study.
GRACE_PERIOD_S = 60
#: Fields of a held-out score (``best.json``'s ``heldout.default`` / ``heldout.tuned``, compare rows).
SCORE_FIELDS = (
    "n",
    "diverged",
    "rmse_median_rad",
    "rmse_p95_rad",
    "chattering_median",
    "effort_rms_median",
    "peak_torque_median",
    "saturation_median",
    "task_rmse_median_mm",
)


def _optuna() -> Any:
    optuna = require("optuna", "tune", "tuning (python -m fnftsm tune / compare)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def storage_url(storage: str | os.PathLike[str] | None, out: str | os.PathLike[str] | None) -> str:
    """The SQLAlchemy URL of a study's storage: a URL as given, a path as SQLite, None as ``out/study.db``."""
    if storage is None:
        if out is None:
            raise ParameterError("a study needs storage: pass storage=PATH_OR_URL or an output directory")
        storage = check_writable(out) / "study.db"  # the output directory the user named is created
    text = os.fspath(storage)
    if "://" in text:
        return text
    return f"sqlite:///{Path(text).resolve()}"


def _check_sqlite_directory(url: str) -> None:
    """An SQLite storage's directory must exist and be writable: it is never created (a typo made a tree)."""
    if not url.startswith("sqlite:///") or len(url) == len("sqlite:///"):
        return
    name = url[len("sqlite:///") :].split("?", 1)[0]
    if name.startswith("file:"):  # an SQLite URI filename (``sqlite:///file:PATH?mode=ro&uri=true``)
        name = name[len("file:") :]
    path = Path(name)
    if not path.parent.is_dir():
        raise StudyStorageError(
            f"storage {str(path)!r}: its directory {str(path.parent)!r} does not exist (fnftsm never creates it); "
            "create it first or give a path in an existing directory"
        )
    check_writable(path.parent)


def _upgraded(stored: dict[str, Any], ident: dict[str, Any]) -> dict[str, Any]:
    """A stored identity with the scenario fields added since it was written, at their default (``None``).

    A study created before a scenario field existed (e.g. ``path`` and ``frame`` of task-space references)
    ran with that field unset: it resumes. Any other difference is a mismatch.
    """
    scen, cur = stored.get("scenario"), ident.get("scenario")
    if not (isinstance(scen, dict) and isinstance(cur, dict)):
        return stored
    added = {k: None for k, v in cur.items() if k not in scen and v is None}
    return {**stored, "scenario": {**scen, **added}} if added else stored


def _worst(values: Any) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return max(vals) if vals and len(vals) == len(values) and all(math.isfinite(v) for v in vals) else None


def case_summary(record: Mapping[str, Any], t0: float) -> dict[str, Any]:
    """One case's worst-joint metrics (None where the run diverged)."""
    m = record.get("metrics") if record.get("status") == "complete" else None
    tag = f"{float(t0):g}"
    keys = {
        "rmse": f"rmse_after_{tag}s_rad",
        "chattering": "chattering_Nm_per_s",
        "effort_rms": "torque_rms_Nm",
        "peak_torque": "torque_peak_Nm",
        "saturation": "saturation_fraction",
    }
    out = {k: (None if m is None else _worst(m[key])) for k, key in keys.items()}
    task = None if m is None else m.get(f"task_rmse_after_{tag}s_mm")  # runs that follow a tool path
    out["task_rmse"] = float(task) if isinstance(task, int | float) and math.isfinite(task) else None
    return out


def heldout_score(records: Sequence[Mapping[str, Any]], t0: float) -> dict[str, Any]:
    """The held-out score S of a set of runs: per case the worst joint, then median / 95th percentile.

    Diverged (or failed) cases are counted in ``diverged`` and left out of the medians; a statistic
    with no complete case is None.
    """
    rows = [case_summary(r, t0) for r in records]
    ok = [r for r in rows if r["rmse"] is not None]

    def stat(key: str, q: float) -> float | None:
        vals = [r[key] for r in ok if r[key] is not None]
        return float(np.percentile(vals, q)) if vals else None

    return {
        "n": len(records),
        "diverged": len(records) - len(ok),
        "rmse_median_rad": stat("rmse", 50),
        "rmse_p95_rad": stat("rmse", 95),
        "chattering_median": stat("chattering", 50),
        "effort_rms_median": stat("effort_rms", 50),
        "peak_torque_median": stat("peak_torque", 50),
        "saturation_median": stat("saturation", 50),
        "task_rmse_median_mm": stat("task_rmse", 50),
    }


def default_point(spec: ControllerSpec, space: ParameterSpace, defaults: Mapping[str, Any]) -> dict[str, Any] | None:
    """The factory's default gains as a point of ``space`` (space names), or None if one lies outside it."""
    kw = {**spec.factory_defaults(), **defaults}
    point: dict[str, Any] = {}
    for p in space.params:
        value = f"{kw.get('p')}/{kw.get('q')}" if p.name == "pq" else kw.get(p.name)
        if isinstance(value, list | tuple | np.ndarray):
            arr = np.asarray(value, dtype=float).ravel()
            if arr.size == 0 or not np.all(arr == arr[0]):
                return None
            value = float(arr[0])
        if value is None or not p.contains(value):
            return None
        point[p.name] = value
    return point


@dataclass
class Tuner:
    """A tuning study of one controller on one robot and scenario.

    Args:
        robot: robot name or URDF path.
        method: controller name or alias.
        scenario: a :class:`~fnftsm.scenarios.Scenario`, a built-in name or a TOML/JSON path.
        objective: objective specification (see :func:`~fnftsm.tuning.objectives.parse_objective`).
        aggregate: ``"mean"``, ``"worst"`` or ``"cvar"`` over the K cases of a trial.
        cvar_level: level of ``cvar`` (the mean of the worst ``1 - level`` fraction).
        plants: K, cases per trial (plant and noise seeds; 1 when the scenario has neither).
        seed: master seed of the sampler and of the case seeds.
        space: the parameter space (default: the registry's), e.g. ``spec.space.narrowed(a=(10, 100))``.
        fixed: factory keywords set in every trial (not tuned).
        storage: SQLAlchemy URL (see :func:`storage_url`).
        study_name: name in the storage (default ``"<robot>-<method>-<scenario>"``).
        constraints: ``"NAME<=BOUND"`` with an objective name and a number or ``default`` (the aggregated
            value of the default gains, trial 0), e.g. ``("chattering<=default",)``; a trial that breaks one
            is kept but never chosen as the best (Optuna's constrained optimisation).
        prune: run a trial's K cases one after the other and stop it early (state ``pruned``, counted as a
            finished trial): at once when a case diverges, and, in a single-objective study, when Optuna's
            median pruner finds the objective aggregated over the cases run so far worse than the median of
            the earlier trials at that case (while a numeric constraint is broken on those cases, the value
            compared is the objective's penalty times the ratio of the constrained value to its bound).
            The default gains' trial is never stopped early.
        grace_period: seconds without a heartbeat after which a ``RUNNING`` trial is failed (``interrupted``) by
            any driver of the study: a driver killed on another host (whose pid this host cannot check) or cut off
            from the storage. Heartbeats are recorded every ``grace_period // 4`` s (at least 1 s). Not part of
            the study's identity; each driver applies its own.
    """

    robot: str
    method: str
    scenario: Scenario | str = "realistic"
    objective: str = "rmse"
    aggregate: str = "mean"
    cvar_level: float = 0.75
    plants: int = 3
    seed: int = 0
    space: ParameterSpace | None = None
    fixed: dict[str, Any] = field(default_factory=dict)
    storage: str = ""
    study_name: str | None = None
    constraints: tuple[str, ...] = ()
    prune: bool = False
    grace_period: int = GRACE_PERIOD_S

    def __post_init__(self) -> None:
        self.spec = get_controller(self.method)
        self.method = self.spec.name
        self.scenario = get_scenario(self.scenario)
        self.scenario.check_robot(self.robot)
        self.objective_spec: ObjectiveSpec = parse_objective(self.objective)
        self.objective = self.objective_spec.text()
        if self.aggregate not in AGGREGATES:
            raise ParameterError(f"aggregate = {self.aggregate!r} is unknown; valid: {', '.join(AGGREGATES)}")
        self.plants = bounded_count("plants", self.plants, _limits.MAX_CASES, "cases per trial")
        if not (self.scenario.randomized or self.scenario.noisy):
            self.plants = 1  # every case would be the same run
        if self.space is None:
            self.space = self.spec.space
        self.spec.check_params({**self.space.kwargs({p.name: _any_value(p) for p in self.space.params}), **self.fixed})
        if not self.storage:
            raise ParameterError("storage is empty: pass an SQLAlchemy URL, e.g. sqlite:///study.db")
        if isinstance(self.grace_period, bool) or not isinstance(self.grace_period, int) or self.grace_period < 2:
            raise ParameterError(
                f"grace_period = {self.grace_period!r} must be an integer number of seconds >= 2 (a heartbeat is "
                f"recorded every grace_period // 4 s); the default is {GRACE_PERIOD_S}"
            )
        self.study_name = self.study_name or f"{self.robot}-{self.method}-{self.scenario.name}"
        self.seeds = scenario_seeds(self.seed, self.plants, "tuning")
        self.constraints = tuple(self.constraints)
        self._constraints = [_parse_constraint(c) for c in self.constraints]

    # -- description and storage ---------------------------------------------------------------------------

    def identity(self) -> dict[str, Any]:
        """What the study was created with; a stored study must match it to be resumed."""
        assert isinstance(self.scenario, Scenario) and self.space is not None
        return jsonable(
            {
                "robot": self.robot,
                "method": self.method,
                "scenario": self.scenario.to_dict(),
                "objective": self.objective,
                "aggregate": self.aggregate,
                "cvar_level": self.cvar_level if self.aggregate == "cvar" else None,
                "plants": self.plants,
                "seed": self.seed,
                "space": self.space.to_dict(),
                "fixed": self.fixed,
                "constraints": list(self.constraints),
                **({"prune": True} if self.prune else {}),
            }
        )

    def open_study(self) -> Any:
        """Create the study, or load it and check it was created with the same identity."""
        optuna = _optuna()
        _check_sqlite_directory(self.storage)
        for attempt in range(3):
            try:
                with warnings.catch_warnings():  # the heartbeat arguments are "experimental" since Optuna 2.9
                    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                    storage = optuna.storages.RDBStorage(
                        self.storage, heartbeat_interval=self.heartbeat_interval, grace_period=int(self.grace_period)
                    )
                break
            except Exception as exc:
                # Two drivers creating one new storage at once: the second finds the schema half made (a table
                # that already exists, alembic_version's unique key); it is complete a moment later.
                if attempt < 2 and type(exc).__module__.startswith("sqlalchemy"):
                    time.sleep(0.5)
                    continue
                raise StudyStorageError(
                    f"cannot open study storage {self.storage!r}: {storage_reason(exc)}. Pass --storage a "
                    "writable SQLite path or a reachable SQLAlchemy URL (e.g. postgresql://user@host/db)"
                ) from exc
        directions = ["minimize"] * self.objective_spec.n_values
        with storage_errors(self.storage):
            study = optuna.create_study(
                storage=storage, study_name=self.study_name, directions=directions, load_if_exists=True
            )
        ident = self.identity()
        stored = study.user_attrs.get("fnftsm")
        if stored is None:
            if study.trials:
                raise StudyMismatchError(
                    f"study {self.study_name!r} in {self.storage!r} was not created by fnftsm tune; choose another "
                    "--study-name or --storage"
                )
            study.set_user_attr("fnftsm", ident)
        elif _upgraded(stored, ident) != ident:
            stored = _upgraded(stored, ident)
            diff = sorted(k for k in set(stored) | set(ident) if stored.get(k) != ident.get(k))
            raise StudyMismatchError(
                f"study {self.study_name!r} in {self.storage!r} was created with another {', '.join(diff)} "
                f"(stored: {', '.join(f'{k}={stored.get(k)!r}' for k in diff)}); a study is never silently mixed. "
                "Rerun with the same options to resume it, or pass another --out, --storage or --study-name"
            )
        if len(study.directions) != len(directions):
            raise StudyMismatchError(
                f"study {self.study_name!r} has {len(study.directions)} objectives, not {len(directions)}"
            )
        return study

    @property
    def heartbeat_interval(self) -> int:
        """How often a driver records the heartbeat of its trials in flight [s]: a quarter of the grace period."""
        return max(1, int(self.grace_period) // 4)

    # -- trials --------------------------------------------------------------------------------------------

    def cases(self, params: Mapping[str, Any], seeds: Sequence[tuple[int, int]]) -> list[Case]:
        """The cases of a parameter set on these (plant, noise) seeds."""
        assert isinstance(self.scenario, Scenario)
        return self.scenario.cases(self.robot, self.method, {**self.fixed, **params}, list(seeds))

    def default_gains(self) -> dict[str, Any]:
        """The controller's default gains on the nominal robot at the scenario's control period."""
        assert isinstance(self.scenario, Scenario)
        return self.spec.defaults(_nominal(self.robot), self.scenario.dt)

    def finished(self, study: Any) -> list[Any]:
        """The trials that count: complete, pruned and infeasible ones (the last two with their reason)."""
        optuna = _optuna()
        ts = optuna.trial.TrialState
        return [
            t
            for t in study.get_trials(deepcopy=False)
            if t.state in (ts.COMPLETE, ts.PRUNED) or (t.state == ts.FAIL and "infeasible" in t.user_attrs)
        ]

    @staticmethod
    def _default_pending_or_done(trial: Any) -> bool:
        """The trial of the default gains, finished (complete or infeasible), queued or running."""
        if not trial.user_attrs.get("default_gains"):
            return False
        return trial.state.name in {"COMPLETE", "WAITING", "RUNNING"} or "infeasible" in trial.user_attrs

    def _budget(self, study: Any) -> tuple[int, int]:
        """``(finished, pending)`` over every driver of the study: trials that count, and ones running.

        A queued (``WAITING``) trial is not pending: it runs only when a driver asks for it, so counting it
        left a driver waiting forever for its own enqueued default-gains trial (``--trials 1``).
        """
        trials = study.get_trials(deepcopy=False)
        finished = len(self.finished(study))
        pending = sum(1 for t in trials if t.state.name == "RUNNING")
        return finished, pending

    def _admitted(self, study: Any, trial: Any, trials: int) -> bool:
        """Whether ``trial`` is within the budget: fewer than ``trials`` earlier trials count or may still count.

        Trial numbers are handed out one at a time by the storage (Optuna locks the study row), so every
        driver sees the same earlier trials: the admitted trials that finish are never more than ``trials``.
        """
        ts = [t for t in study.get_trials(deepcopy=False) if t.number < trial.number]
        ahead = sum(
            1
            for t in ts
            if t.state.name in {"COMPLETE", "PRUNED", "RUNNING", "WAITING"}
            or (t.state.name == "FAIL" and "infeasible" in t.user_attrs)
        )
        return ahead < trials

    def _fail_stale(self, study: Any, ownerless: dict[int, float] | None = None) -> None:
        """Mark RUNNING trials of dead drivers as failed (``interrupted``; they do not count).

        On this host a dead driver's pid tells at once; elsewhere its trials' heartbeat, older than the grace
        period (the storage's clock on both sides: the hosts' clocks need not agree). A trial with no owner yet
        (its driver died inside Optuna's ``ask``, which creates the trial before it samples it, so before the
        driver could record its owner or heartbeat) is failed once this driver has seen it so for the grace
        period (``ownerless``: trial id -> when first seen, this process's monotonic clock): a live driver
        records both within the same ``ask``-and-record step.
        """
        optuna = _optuna()
        host = socket.gethostname()
        now = time.monotonic()
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            owner = t.user_attrs.get("owner")
            if owner is None:
                if ownerless is not None and now - ownerless.setdefault(t._trial_id, now) > self.grace_period:
                    study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
                continue
            if owner.get("host") == host and not pid_alive(int(owner.get("pid", -1))):
                study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)

    @staticmethod
    def _failed_meanwhile(study: Any, trial: Any) -> bool:
        """Whether another driver failed ``trial`` while this one ran it (its heartbeat was late)."""
        with contextlib.suppress(Exception):
            return bool(study._storage.get_trial(trial._trial_id).state.name == "FAIL")
        return False

    def _finish(self, study: Any, trial: Any, tell: Callable[..., object], *args: Any) -> None:
        """``tell(study, trial, *args)``; a trial failed meanwhile by another driver is left so, with a warning.

        Its heartbeat was older than the grace period (this process paused, or cut off from the storage):
        it does not count, and the budget asks for another.
        """
        optuna = _optuna()
        try:
            tell(study, trial, *args)
        except (optuna.exceptions.UpdateFinishedTrialError, ValueError):
            if not self._failed_meanwhile(study, trial):
                raise
            warnings.warn(
                f"trial {trial.number} was failed by another driver of study {self.study_name!r} while this one ran "
                f"it: its heartbeat was older than the grace period ({self.grace_period} s; was this process paused "
                "or cut off from the storage?); it does not count and another trial is run",
                FnftsmWarning,
                stacklevel=2,
            )

    def _tell(self, study: Any, trial: Any, records: Sequence[Mapping[str, Any]]) -> bool:
        """Tell the study a trial's outcome; False when a lost worker left it unevaluated (it does not count)."""
        optuna = _optuna()
        assert isinstance(self.scenario, Scenario)
        errors = [r for r in records if r.get("status") == "error"]
        if errors:
            err = errors[0]["error"]
            lost = _lost(records)  # a lost worker says nothing about the sample: not counted
            if not lost:
                trial.set_user_attr("infeasible", f"{err['type']}: {err['message']}")
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            return not lost
        agg = self._record_cases(trial, records)
        for (name, bound), text in zip(self._constraints, self.constraints, strict=True):
            limit = self._default_value(study, name, trial, agg) if bound is None else bound
            trial.set_constraint(text, agg[name] - limit)
        study.tell(trial, self.objective_spec.combine(agg))
        return True

    def _record_cases(self, trial: Any, records: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """Store what the trial's cases did (values, divergences, workers); return the aggregated objectives."""
        assert isinstance(self.scenario, Scenario)
        names = list(dict.fromkeys([*self.objective_spec.names, *(c[0] for c in self._constraints)]))
        per_case = [case_values(r, names, self.scenario.metric_t0) for r in records]
        agg = {n: aggregate([v[n] for v in per_case], self.aggregate, self.cvar_level) for n in names}
        diverged = [
            {"case": i, "time_s": r["divergence"]["time_s"], "reason": r["divergence"]["check"]}
            for i, r in enumerate(records)
            if r.get("status") == "diverged"
        ]
        # per case: the worker, the wall-clock interval it ran in [s since the epoch] and its CPU time [s]
        runs = [
            {
                "worker": f"{r['worker']['host']}:{r['worker']['pid']}",
                "start_unix_s": r["ran_unix_s"][0],
                "end_unix_s": r["ran_unix_s"][1],
                "cpu_s": r["cpu_time_s"],
            }
            for r in records
        ]
        trial.set_user_attr("case_runs", runs)
        trial.set_user_attr("workers", sorted({run["worker"] for run in runs}))
        trial.set_user_attr("objectives", agg)
        trial.set_user_attr("cases", per_case)
        trial.set_user_attr("diverged", diverged)
        if diverged:
            trial.set_user_attr(
                "penalty", "a diverged case counts as each objective's penalty (fnftsm.tuning.OBJECTIVES)"
            )
        return agg

    def _stop_early(self, trial: Any, records: Sequence[Mapping[str, Any]]) -> str | None:
        """Why a trial whose first cases ran should stop now (``prune``), or None to run its next case."""
        from fnftsm.tuning.objectives import OBJECTIVES

        last = records[-1]
        if last.get("status") == "diverged":
            div = last["divergence"]
            return f"case {len(records) - 1} diverged at {div['time_s']:.3g} s ({div['check']}): stopped at once"
        if self.objective_spec.multi:
            return None  # Optuna's pruners take one objective; a multi-objective trial stops only at a divergence
        assert isinstance(self.scenario, Scenario)
        names = list(dict.fromkeys([*self.objective_spec.names, *(c[0] for c in self._constraints)]))
        per_case = [case_values(r, names, self.scenario.metric_t0) for r in records]
        agg = {n: aggregate([v[n] for v in per_case], self.aggregate, self.cvar_level) for n in names}
        value = self.objective_spec.combine(agg)[0]
        over = {
            text: (agg[n] / b if b > 0 else 1.0 + agg[n])
            for (n, b), text in zip(self._constraints, self.constraints, strict=True)
            if b is not None and agg[n] > b
        }
        if over:  # over a budget on the cases so far: the penalty times how far over (most samples may be over)
            value = max(value, OBJECTIVES[self.objective_spec.names[0]].penalty * max(over.values()))
        step = len(records) - 1
        trial.report(value, step)
        if trial.should_prune():
            what = f" ({', '.join(over)} broken)" if over else ""
            return f"pruned after case {step}: value {value:.4g}{what} worse than the median of earlier trials"
        return None

    def _prune(self, study: Any, trial: Any, records: Sequence[Mapping[str, Any]], reason: str) -> None:
        """Tell the study that a trial stopped early (state ``pruned``), with its cases and the reason."""
        optuna = _optuna()
        if not self.objective_spec.multi and records[-1].get("status") == "diverged":
            # what a pruned trial's last value says: the penalty (TPE ranks pruned trials by it)
            names = self.objective_spec.names
            trial.report(self.objective_spec.combine(case_values(records[-1], names, 0.0))[0], len(records) - 1)
        self._record_cases(trial, records)
        trial.set_user_attr("pruned", reason)
        study.tell(trial, state=optuna.trial.TrialState.PRUNED)

    def _default_value(self, study: Any, name: str, trial: Any, agg: Mapping[str, float]) -> float:
        if trial.user_attrs.get("default_gains"):
            return agg[name]
        defaults = [t for t in study.get_trials(deepcopy=False) if t.user_attrs.get("default_gains")]
        for t in defaults:
            if "objectives" in t.user_attrs:
                return float(t.user_attrs["objectives"][name])
        if any(t.state.name == "FAIL" and "infeasible" not in t.user_attrs for t in defaults):
            raise WorkerLostError(
                f"constraint '{name}<=default' needs the default gains' value, but their trial lost its worker "
                "twice (or was interrupted); rerun the same command: it evaluates the default gains first"
            )
        raise ParameterError(
            f"constraint '{name}<=default' needs the default gains evaluated as trial 0, but they are not in the "
            "space (or were infeasible); give a number instead of 'default'"
        )

    def optimize(
        self,
        trials: int,
        evaluator: Evaluator,
        *,
        progress: bool = False,
        on_trial: Callable[[int, int], None] | None = None,
    ) -> Any:
        """Run trials until the study holds exactly ``trials`` finished ones; return the study.

        Up to ``evaluator.window`` trials are in flight (one serially, one more than the workers otherwise),
        each trial's K cases submitted as K tasks, so a worker that finishes a case finds the next one
        queued. Trials are told in the order they were asked, and trial ``n`` is asked once trial
        ``n - window`` is told: what Optuna knows when it draws a trial does not depend on which worker
        finished first, so the same seed and window give the same trials.
        """
        optuna = _optuna()
        trials = bounded_count("trials", trials, _limits.MAX_TRIALS, "finished trials")
        study = self.open_study()
        ownerless: dict[int, float] = {}  # RUNNING trials seen without an owner: when first seen (_fail_stale)
        self._fail_stale(study, ownerless)
        done = len(self.finished(study))
        # Seeded from the seed and the history: a rerun of the same command draws the same trials.
        ss = np.random.SeedSequence(int(self.seed), spawn_key=(len(study.trials),))
        # Random start-up trials: a quarter of the budget, 5 to 10 (Optuna's default is 10 whatever the budget).
        startup = max(5, min(10, int(trials) // 4))
        study.sampler = optuna.samplers.TPESampler(
            seed=int(ss.generate_state(1)[0] % 2**31), n_startup_trials=startup, multivariate=True
        )
        if self.prune:  # compares a trial's first cases with the earlier trials' once the random start-up is over
            study.pruner = optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=0)
        assert self.space is not None
        if not any(self._default_pending_or_done(t) for t in study.get_trials(deepcopy=False)):
            # first run, or the default gains' trial was interrupted: they are trial 0's or the next trial's
            point = default_point(self.spec, self.space, self.default_gains())
            if point is not None:
                study.enqueue_trial(point, user_attrs={"default_gains": True})
        bar = Progress(int(trials), progress, f"{self.robot} {self.method}", "trial", initial=min(done, int(trials)))
        told = done
        owner = {"host": socket.gethostname(), "pid": os.getpid()}
        # asked, not yet told: (trial, its cases, the records gathered, the batch running); gathered in this order
        flight: deque[_InFlight] = deque()
        asked: Any = None  # asked, not yet in flight (an interrupt there must not leave it RUNNING)
        # A signal stops the study at a check point, never inside a storage call (see StopRequest).
        with STOP as stop, _Heartbeat(study, self.heartbeat_interval) as beat:
            try:
                while True:
                    stop.check()
                    # Counted afresh from the storage each time: other drivers may share the study.
                    self._fail_stale(study, ownerless)
                    done, pending = self._budget(study)
                    bar.set(min(done, int(trials)))
                    if on_trial is not None and done != told:
                        told = done
                        on_trial(done, int(trials))
                    if done >= trials and not flight:
                        break
                    while len(flight) < evaluator.window and done + pending < trials:
                        stop.check()
                        with warnings.catch_warnings():  # "heartbeat ... supposed to be used with Study.optimize"
                            warnings.filterwarnings("ignore", message="Heartbeat of storage", category=UserWarning)
                            trial = asked = study.ask()
                        beat.add(trial)  # fnftsm records the heartbeats itself (_Heartbeat)
                        trial.set_user_attr("owner", owner)
                        if not self._admitted(study, trial, int(trials)):  # another driver took the last places
                            trial.set_user_attr("surplus", True)
                            study.tell(trial, state=optuna.trial.TrialState.FAIL)
                            beat.discard(trial)
                            asked = None
                            break
                        params = jsonable(self.space.kwargs(self.space.suggest(trial)))
                        trial.set_user_attr("params", {**self.fixed, **params})
                        try:
                            cases = self.cases(params, self.seeds)
                        except FnftsmError as exc:  # refused before any case runs: infeasible at once
                            trial.set_user_attr("infeasible", f"{type(exc).__name__}: {exc}")
                            study.tell(trial, state=optuna.trial.TrialState.FAIL)
                            beat.discard(trial)
                            asked = None
                            done += 1
                            continue
                        # what the controller refuses (the sampled-data check) raises in the worker building it;
                        # pruned, a trial's cases run one at a time (the default gains' all at once: never stopped)
                        stop.check()
                        whole = not self.prune or bool(trial.user_attrs.get("default_gains"))
                        flight.append(_InFlight(trial, cases, [], evaluator.submit(cases if whole else cases[:1])))
                        asked = None
                        pending += 1
                    if not flight:
                        if done < trials:  # the remaining trials run in other drivers: wait for them
                            with stop.waiting():
                                time.sleep(SHARED_POLL_S)
                        continue
                    entry = flight[0]
                    trial = entry.trial
                    records = evaluator.gather(entry.batch)  # a signal ends the wait at once
                    stop.check()  # a case stopped by the signal (serially, in this process) is not told
                    if trial.user_attrs.get("default_gains") and _lost(records):
                        # the reference of 'objective<=default' constraints: evaluated once more before later trials
                        records = evaluator.run([task.case for task in entry.batch.tasks])
                        stop.check()
                    entry.records.extend(records)
                    if len(entry.records) < len(entry.cases) and not _lost(records):
                        reason = self._stop_early(trial, entry.records)
                        if reason is None:  # its next case, queued behind the other trials' cases
                            stop.check()
                            entry.batch = evaluator.submit(entry.cases[len(entry.records) : len(entry.records) + 1])
                            flight.rotate(-1)
                            continue
                        self._finish(study, trial, self._prune, entry.records, reason)
                    else:
                        self._finish(study, trial, self._tell, entry.records)
                    beat.discard(trial)
                    flight.popleft()
            except BaseException:
                for entry in flight:
                    evaluator.cancel(entry.batch)
                _abandon(study, [t for t in (asked, *(e.trial for e in flight)) if t is not None])
                raise
            finally:
                bar.close()
        return study

    # -- results -------------------------------------------------------------------------------------------

    def best_trial(self, study: Any) -> Any:
        """The best complete trial (multi-objective: the Pareto trial best on the first objective)."""
        if self.objective_spec.multi:
            front = study.best_trials
            if not front:
                raise ParameterError(self._no_complete_trial(study))
            return min(front, key=lambda t: t.values[0])
        try:
            return study.best_trial
        except ValueError as exc:
            raise ParameterError(self._no_complete_trial(study)) from exc

    def _no_complete_trial(self, study: Any) -> str:
        """Why no trial completed, in one line: the commonest reason the trials were refused, and how often.

        A scenario error or a memory-guard refusal holds for every gain: it is named, not hidden behind
        "every sample was infeasible".
        """
        from collections import Counter

        trials = study.get_trials(deepcopy=False)
        texts = [" ".join(str(t.user_attrs["infeasible"]).split()) for t in trials if "infeasible" in t.user_attrs]
        # reasons that differ only in their numbers are one reason (a memory refusal names the memory
        # available at that moment, which changes from trial to trial)
        shapes = {re.sub(r"\d[\d.,]*", "#", text): text for text in reversed(texts)}
        reasons = Counter(re.sub(r"\d[\d.,]*", "#", text) for text in texts)
        head = f"study {self.study_name!r} has no complete trial"
        if not reasons:
            return (
                f"{head} ({len(trials)} trials): every sample diverged or was interrupted; narrow the space or "
                "check the scenario"
            )
        shape, count = reasons.most_common(1)[0]
        reason = shapes[shape]
        short = reason if len(reason) <= 500 else reason[:497] + "..."
        others = f" ({len(reasons) - 1} other reasons)" if len(reasons) > 1 else ""
        return (
            f"{head}: {count} of {len(trials)} trials were refused with: {short}{others}; fix the scenario or "
            "the option it names (a refusal that holds for every gain is not the space's fault)"
        )

    def heldout_seeds(self, n: int) -> list[tuple[int, int]]:
        """Seeds of the held-out set: the ``"heldout"`` stream, checked disjoint from the tuning seeds."""
        seeds = scenario_seeds(self.seed, n, "heldout")
        shared = {s for pair in seeds for s in pair} & {s for pair in self.seeds for s in pair}
        if shared:  # pragma: no cover - 64-bit draws from independent streams
            raise ParameterError(f"held-out seeds {sorted(shared)} also appear in tuning; pass another seed")
        return seeds

    def evaluate(
        self, params: Mapping[str, Any], n: int, evaluator: Evaluator, keep_results: bool = False
    ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Held-out score of a parameter set on ``n`` fresh cases, and their records."""
        assert isinstance(self.scenario, Scenario)
        records = evaluator.run(self.cases(params, self.heldout_seeds(n)), keep_results=keep_results)
        return heldout_score(records, self.scenario.metric_t0), records


def storage_reason(exc: BaseException) -> str:
    """One line saying why a storage call failed: the database driver's own message, without SQL or links.

    SQLAlchemy appends the statement (``[SQL: ...]``, many lines) and a link to its docs; Optuna wraps
    that in ``StorageInternalError``; the cause is the driver's first line ("attempt to write a readonly
    database").
    """
    cause: BaseException = exc
    while True:
        inner = getattr(cause, "orig", None) or cause.__cause__
        if inner is None or inner is cause:
            break
        cause = inner
    text = str(cause).split("\n", 1)[0].split("[SQL:", 1)[0].strip() or type(cause).__name__
    return f"{type(cause).__name__}: {text}"


@contextlib.contextmanager
def storage_errors(url: str) -> Iterator[None]:
    """Turn Optuna's and SQLAlchemy's storage failures inside into one-line :class:`StudyStorageError`."""
    optuna = _optuna()
    try:
        yield
    except optuna.exceptions.StorageInternalError as exc:
        raise StudyStorageError(_storage_message(url, exc)) from exc
    except Exception as exc:
        if type(exc).__module__.split(".")[0] != "sqlalchemy":
            raise
        raise StudyStorageError(_storage_message(url, exc)) from exc


def _storage_message(url: str, exc: BaseException) -> str:
    return (
        f"study storage {url!r} failed ({storage_reason(exc)}); the finished trials it holds are kept. Pass "
        "--storage a writable SQLite path (a read-only file cannot hold a study) or a reachable SQLAlchemy URL"
    )


class _Heartbeat:
    """Records the heartbeat of this driver's trials in flight in the storage, every ``interval`` s, from a thread.

    Optuna records heartbeats only inside ``Study.optimize``; fnftsm asks and tells, so it records them itself:
    once when a trial is asked (a trial without any heartbeat is never failed by it) and then from this
    thread, so a case that runs for minutes in the driver (serial executor) keeps its trial alive. A failed
    write (the storage unreachable for a moment) is tried again at the next beat.
    """

    def __init__(self, study: Any, interval: int) -> None:
        self.study = study
        self.interval = float(interval)
        self._ids: set[int] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def add(self, trial: Any) -> None:
        """Beat for ``trial`` from now on (its first heartbeat is recorded at once)."""
        with self._lock:
            self._ids.add(int(trial._trial_id))
        self._beat(int(trial._trial_id))

    def discard(self, trial: Any) -> None:
        """Stop beating for ``trial`` (told)."""
        with self._lock:
            self._ids.discard(int(trial._trial_id))

    def _beat(self, trial_id: int) -> None:
        with contextlib.suppress(Exception):
            self.study._storage.record_heartbeat(trial_id)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            with self._lock:
                ids = sorted(self._ids)
            for trial_id in ids:
                self._beat(trial_id)

    def __enter__(self) -> _Heartbeat:
        self._thread = threading.Thread(target=self._run, name="fnftsm-heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.interval + 5.0)  # a daemon: a write hung on a lost server is left


@dataclass(eq=False)
class _InFlight:
    """A trial on the executor: its cases, the records gathered so far and the batch still running."""

    trial: Any
    cases: list[Case]
    records: list[dict[str, Any]]
    batch: Batch


def _parse_constraint(text: str) -> tuple[str, float | None]:
    from fnftsm.tuning.objectives import OBJECTIVES

    name, sep, bound = str(text).partition("<=")
    name, bound = name.strip(), bound.strip()
    if not sep or name not in OBJECTIVES:
        raise ParameterError(
            f"constraint {text!r} must be NAME<=BOUND with NAME one of {', '.join(OBJECTIVES)} and BOUND a number "
            "or 'default', e.g. 'chattering<=default'"
        )
    if bound == "default":
        return name, None
    try:
        value = float(bound)
    except ValueError as exc:
        raise ParameterError(f"constraint {text!r}: bound {bound!r} must be a number or 'default'") from exc
    if not math.isfinite(value):
        raise ParameterError(
            f"constraint {text!r}: bound {bound!r} must be a finite number or 'default' (a NaN or infinite bound "
            "constrains nothing, and Optuna refuses NaN after the first trial)"
        )
    return name, value


def _any_value(p: Any) -> Any:
    return p.choices[0] if p.choices is not None else p.low


def _nominal(robot: str) -> Any:
    from fnftsm.dynamics import load_robot
    from fnftsm.scenarios import default_lock

    return load_robot(robot, lock=default_lock(robot), geometry=False)


def _lost(records: Sequence[Mapping[str, Any]]) -> bool:
    """Whether the trial's first error is a lost worker (not the sample's fault: the trial does not count)."""
    errors = [r for r in records if r.get("status") == "error"]
    return bool(errors) and errors[0]["error"]["type"] in LOST_WORKER


def _abandon(study: Any, trials: Sequence[Any]) -> None:
    """Mark the trials left unfinished by an interrupt as failed (``interrupted``), as far as the storage lets us.

    The interrupt may have struck inside a storage transaction, whose session would then hold SQLite's
    lock: the session is dropped first. Nothing here may hide the interrupt itself; a trial that stays
    RUNNING is failed by the next run on this host (``_fail_stale``).
    """
    optuna = _optuna()
    with contextlib.suppress(Exception):
        study._storage.remove_session()  # Optuna's RDB storage: roll back a transaction cut by the interrupt
    for trial in trials:
        with contextlib.suppress(Exception):  # already told (interrupted right after its tell)
            trial.set_user_attr("interrupted", True)
        with contextlib.suppress(Exception):
            study.tell(trial, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
