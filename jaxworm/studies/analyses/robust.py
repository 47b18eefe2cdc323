"""How far to trust a ranking: designs judged over the model's uncertainty, and a robust optimum.

The model's prototype rests on estimates (:mod:`jaxworm.studies.analyses.uncertainty`): every ``[est.]``
parameter has a range and a source, and a drawn model is one prototype consistent with what the paper
printed. A ranking of designs made in the nominal model may not hold in the others. This module judges
a set of designs (:class:`Candidate`: the best of a grid, the prototype, an optimum) in the same drawn
models: every design at its peak over frequency in every model, in one batched run
(:func:`jaxworm.studies.sweeps.sweep.run_designs`: designs x models, chunked, resumable), beside the
prototype's own speed-load curve in every model, which weighs the models.

**The ensemble** (:class:`Ensemble`) is the uncertainty study's draw (scrambled Sobol', log-uniform
in every range, each model closed on the measured mass and blocked force), with the loop's compliance
placed anew in each model when asked (:func:`jaxworm.studies.analyses.uncertainty.place_compliance`: the stall
fit fixes how much compliance the actuator has beyond its modelled parts, not where it sits). **The
conditioning** (:data:`jaxworm.studies.analyses.uncertainty.CONDITIONINGS`): every model alike, the uncertainty
study's hard cut (the prototype's speed at 500 N inside its band), or -- the default -- each model
weighed by the likelihood of the prototype's measured points (speed at 500 N, rated load, stall load,
each with its band as a 95 % interval; :func:`jaxworm.studies.analyses.uncertainty.likelihood_weights`), with its
effective sample size. Every summary is given under all three, so that what depends on the
conditioning shows.

**What a ranking says** (:func:`summarise`): per design its nominal power density, its weighted 5th,
50th and 95th percentiles over the models, the weighted fraction of models in which it is the best of
the set (``p_best``: summing to 1; ties share) and in which it beats the prototype, and its rank by the
5th percentile (``robust_rank``); for every pair the fraction of models in which the first beats the
second (:func:`pairs`); and which drawn parameters decide the ranking (:func:`attribution`: for each
parameter, how far ``p_best`` differs between the models in the lower and the upper half of its range,
as a total-variation distance, against the same distance between random halves). A run that gave no
usable speed (a design that cannot move in that model, or a model outside the model's range) counts as
0 W/kg.

**A robust optimum** (:func:`optimize`): maximise a statistic of the power density over the models --
a smooth quantile (the weighted Harrell-Davis estimator, :func:`quantile_weights`) or the mean minus
k standard deviations (k the normal quantile) -- over the continuous factors and one drive frequency
per model, with the buildability limits as constraints (the augmented Lagrangian and Adam of
:mod:`jaxworm.studies.design.optimize`). The statistic is an L-statistic of the models' power densities, so
its gradient is the same weighted sum of the models' gradients, each the central differences of
:mod:`jaxworm.studies.design.gradients`: every (design +- h, model) run of an iteration in one batch of the
one batcher (the pathwise derivative through the nuts' chatter is unusable, see that module). The
result is verified by plain peak searches in every model beside the nominal optimum (:func:`evaluate`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS, DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS
from jaxworm.engine.observables import STATUS, usable_status
from jaxworm.physics import factors as fct
from jaxworm.physics import limits
from jaxworm.physics.design import Design

from . import uncertainty as unc

#: The statistics a robust optimum can maximise (:func:`statistic`).
STATISTICS = ("quantile", "mean_sigma")
#: The quantile maximised by default (the 10th percentile).
DEFAULT_QUANTILE = 0.1
#: Random halvings of the models behind each parameter's noise floor in :func:`attribution`.
ATTRIBUTION_DRAWS = 1000
#: The columns of ``robust.csv`` besides the factors (:func:`summarise`).
ROBUST_COLUMNS = ("label", "source_rank", "tube_material", "power_density_nominal_W_per_kg",
                  "power_density_p5_W_per_kg", "power_density_p50_W_per_kg", "power_density_p95_W_per_kg",
                  "p_best", "p_beats_prototype", "robust_rank", "nominal_rank", "usable_share")
PAIR_COLUMNS = ("first", "second", "p_first_beats_second", "p_tie")
ATTRIBUTION_COLUMNS = ("parameter", "score", "noise_floor", "p_value", "decides", "best_low", "best_high")
CONDITIONING_COLUMNS = ("label", "conditioning", "effective_sample_size", "power_density_p5_W_per_kg",
                        "power_density_p50_W_per_kg", "power_density_p95_W_per_kg", "p_best", "p_beats_prototype",
                        "robust_rank")


# --- the designs judged ------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Candidate:
    """One design of a ranking: continuous factors on a model and a tube material (None: the model's)."""

    label: str
    factors: tuple[tuple[str, float], ...] = ()
    material: str | None = None
    source_rank: int | None = None  # its rank in the table it came from

    @staticmethod
    def of(label: str, factors: Mapping[str, float] | None = None, material: str | None = None,
           source_rank: int | None = None) -> Candidate:
        items = tuple((k, float(v)) for k, v in sorted((factors or {}).items()) if float(v) != 1.0)
        return Candidate(label, items, material, source_rank)

    @property
    def factor_dict(self) -> dict:
        return dict(self.factors)

    def design(self, model: Design, envelope: str = fct.DEFAULT_ENVELOPE) -> Design:
        """This design built on ``model`` (its factors multiply the model's dimensions)."""
        return fct.apply_factors(model, self.factor_dict, self.material, envelope)

    def row(self) -> dict:
        """Its factors as columns (every continuous factor, then the tube material)."""
        f = self.factor_dict
        return {**{n: float(f.get(n, 1.0)) for n in fct.CONTINUOUS_FACTORS},
                "tube_material": self.material or fct.DEFAULT_MATERIAL}


PROTOTYPE_CANDIDATE = Candidate("prototype")


def candidate_problems(c: Candidate, load_N: float, envelope: str = fct.DEFAULT_ENVELOPE) -> list[str]:
    """Why ``c`` cannot be judged (an unknown factor or material, a factor outside its model range, a
    design that cannot be built in the nominal model at ``load_N``), as lines; empty when it can."""
    return fct.check_design(c.factor_dict, c.material, envelope=envelope, load_N=load_N)


def buildable(candidates: Sequence[Candidate], load_N: float, envelope: str = fct.DEFAULT_ENVELOPE) -> np.ndarray:
    """Whether each candidate can be built in the nominal model at ``load_N`` (:mod:`jaxworm.physics.limits`),
    evaluated as one batch."""
    import jax
    import jax.numpy as jnp

    from jaxworm.physics import limits

    from ..sweeps.sweep import Case, case_designs

    if not candidates:
        return np.zeros(0, bool)
    cases = [Case.of(c.factor_dict, c.material) for c in candidates]
    designs = jax.tree_util.tree_map(jnp.asarray, case_designs(cases, envelope=envelope))
    ranges = np.asarray(fct.in_range({n: np.array([c.factor_dict.get(n, 1.0) for c in candidates])
                                      for n in fct.CONTINUOUS_FACTORS}), bool)
    return np.asarray(limits.describe(designs, load_N=float(load_N))["buildable"], bool) & ranges


def read_candidates(path: str | Path, *, load_N: float, top: int | None = None,
                    envelope: str | None = None) -> tuple[list[Candidate], dict]:
    """The designs of a table (the one reader of this module's inputs): a grid table (a row per design
    and load, :meth:`jaxworm.studies.sweeps.sweep_spec.GridSpec.frame`) gives its ``top`` best designs at
    ``load_N`` that can be built (status ok, by power density; buildable as the table says, or by the
    limits at ``load_N`` with ``envelope`` where it does not), labelled ``grid 1`` .. in that order,
    each with its rank among all the table's designs at the load (``source_rank``); any other table
    (a ``.csv`` or ``.parquet`` with a column per design factor, missing factors 1.0, an optional
    ``label``) gives each of its rows. Returns the candidates and the table's
    provenance; a ``ValueError`` names the file and the first bad cell.
    """
    from jaxworm.io.tables import read_table

    frame, meta = read_table(path)
    present = [f for f in fct.FACTOR_NAMES if f in frame.columns]
    if not present:
        raise ValueError(f"{path}: no column names a design factor ({', '.join(fct.FACTOR_NAMES)})")
    for f in present:
        if f == "tube_material":
            bad = ~frame[f].astype(str).isin(fct.MATERIAL_NAMES)
            if bad.any():
                i = int(np.flatnonzero(bad.to_numpy())[0])
                raise ValueError(f"{path}: column tube_material, row {i + 1}: {frame[f].iloc[i]!r} is not a known "
                                 f"material ({', '.join(fct.MATERIAL_NAMES)})")
        else:
            values = np.asarray(frame[f], dtype=object)
            try:
                numbers = values.astype(float)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: column {f} holds a cell that is not a number") from None
            bad = ~np.isfinite(numbers) | ~np.asarray(fct.in_range({f: numbers}), bool)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                lo, hi = fct.FACTOR_RANGES[f]
                raise ValueError(f"{path}: column {f}, row {i + 1}: {values[i]!r} is outside the factor's model "
                                 f"range {lo:.4g}..{hi:.4g}")
    grid = {"load_N", "power_density_W_per_kg", "status"} <= set(frame.columns)
    if grid:
        from .grid_report import best_designs

        loads = frame["load_N"].astype(float)
        if not np.isclose(loads, load_N).any():
            raise ValueError(f"{path}: the grid holds no design at {load_N:g} N (its loads: "
                             f"{', '.join(f'{x:g}' for x in sorted(set(loads)))})")
        want = top or 10
        ranked = best_designs(frame[np.isclose(loads, load_N)], len(frame))
        rows = []
        env = envelope or ((meta.get("settings") or {}).get("envelope") or fct.DEFAULT_ENVELOPE)
        for start in range(0, len(ranked), 4 * want):  # the table says nothing of the limits: ask them
            part = ranked.iloc[start:start + 4 * want]
            cands = [_row_candidate("", r, present) for _, r in part.iterrows()]
            ok = np.ones(len(cands), bool) if "buildable" in frame.columns else buildable(cands, load_N, env)
            rows += [r for (_, r), good in zip(part.iterrows(), ok) if good]
            if len(rows) >= want:
                break
        rows = [(f"grid {i + 1}", r, int(r["rank"])) for i, r in enumerate(rows[:want])]
        if not rows:
            raise ValueError(f"{path}: no design at {load_N:g} N has status ok and can be built")
    else:
        if "label" in frame.columns:
            labels = frame["label"].astype(str).tolist()
        else:
            labels = [f"design {i + 1}" for i in range(len(frame))]
        if len(set(labels)) != len(labels):
            raise ValueError(f"{path}: the label {next(x for x in labels if labels.count(x) > 1)!r} names two rows")
        rows = [(lab, r, None) for lab, (_, r) in zip(labels, frame.iterrows())]
        if top is not None:
            rows = rows[:top]
    out = [_row_candidate(label, r, present, rank) for label, r, rank in rows]
    if not out:
        raise ValueError(f"{path}: no designs")
    return out, meta


def _row_candidate(label: str, row, present, rank: int | None = None) -> Candidate:
    factors = {f: float(row[f]) for f in present if f != "tube_material"}
    material = str(row["tube_material"]) if "tube_material" in present else None
    return Candidate.of(label, factors, None if material == fct.DEFAULT_MATERIAL else material, rank)


def candidate_from_optimum(result: Mapping, label: str = "optimum") -> Candidate:
    """The verified optimum of a ``jaxworm optimize`` result (its parsed JSON) as a candidate."""
    opt = result.get("optimum") if isinstance(result, Mapping) else None
    if not isinstance(opt, Mapping) or not isinstance(opt.get("factors"), Mapping):
        raise ValueError("the optimisation result has no 'optimum' with 'factors'")
    material = opt.get("material")
    return Candidate.of(label, {k: float(v) for k, v in opt["factors"].items()},
                        None if material in (None, fct.DEFAULT_MATERIAL) else str(material))


# --- the ensemble -----------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Ensemble:
    """Drawn models (:func:`jaxworm.studies.analyses.uncertainty.draw_with_units`) and the unit-cube points
    behind them."""

    models: tuple[Design, ...]
    units: np.ndarray  # (n, d): each drawn parameter's place in its range (the placements' shares last)
    names: tuple[str, ...]  # the drawn parameters, in the order of units' columns
    seed: int = 0
    placements: bool = True

    @staticmethod
    def draw(n: int, *, seed: int = 0, placements: bool = True) -> Ensemble:
        """``n`` models (a power of two) as the uncertainty study draws them, the compliance placed anew
        in each with ``placements``."""
        models, units, names = unc.draw_with_units(n, seed=seed, placements=placements)
        return Ensemble(tuple(models), np.asarray(units, float), tuple(names), seed, placements)

    def __len__(self) -> int:
        return len(self.models)


# --- one batched run: designs x models --------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Evaluation:
    """Every candidate's peak power density in the nominal model and in every drawn model."""

    candidates: tuple[Candidate, ...]
    load_N: float
    nominal: np.ndarray  # (C,) W/kg in the nominal model (NaN: no usable run)
    power_density: np.ndarray  # (C, M) W/kg (NaN: no usable run)
    frequency_Hz: np.ndarray  # (C, M) each run's best frequency
    status: np.ndarray  # (C, M) status codes (-1: not simulated, outside the model's range)
    points: tuple[dict, ...]  # each model's measured points (jaxworm.studies.analyses.uncertainty.curve_points)
    ensemble: Ensemble
    info: dict
    speed_mm_s: np.ndarray | None = None  # (C, M) peak speeds (NaN: no usable run)
    nominal_speed_mm_s: np.ndarray | None = None  # (C,)
    nominal_mass_kg: np.ndarray | None = None  # (C,)

    @property
    def labels(self) -> list[str]:
        return [c.label for c in self.candidates]

    def subset(self, indices: Sequence[int]) -> Evaluation:
        """The same evaluation of the candidates ``indices`` alone (in that order)."""
        idx = list(indices)

        def rows(a):
            return None if a is None else np.asarray(a)[idx]

        return dataclasses.replace(self, candidates=tuple(self.candidates[i] for i in idx), nominal=rows(self.nominal),
                                   power_density=rows(self.power_density), frequency_Hz=rows(self.frequency_Hz),
                                   status=rows(self.status), speed_mm_s=rows(self.speed_mm_s),
                                   nominal_speed_mm_s=rows(self.nominal_speed_mm_s),
                                   nominal_mass_kg=rows(self.nominal_mass_kg))

    def scores(self) -> np.ndarray:
        """(C, M) power densities with an unusable run as 0 W/kg (the design does not move there)."""
        return np.where(np.isfinite(self.power_density), self.power_density, 0.0)

    def weights(self, conditioning: str = "likelihood") -> np.ndarray:
        """The models' weights under one of :data:`jaxworm.studies.analyses.uncertainty.CONDITIONINGS`."""
        return unc.conditioning_weights(self.points, conditioning)


def _usable(res) -> np.ndarray:
    return usable_status(res["status"]) & np.isfinite(res["speed_m_per_s"])


def _default_config():
    """The uncertainty study's runs (its settling and a window of 4 periods; a steady start)."""
    from jaxworm.engine.plans import RunConfig

    return RunConfig(settle_s=0.4, n_measure=4)


def evaluate(candidates: Sequence[Candidate], load_N: float, ensemble: Ensemble, *, config=None,
             grid_Hz=DEFAULT_GRID_HZ, refine_points: int = DEFAULT_REFINE_POINTS,
             envelope: str = fct.DEFAULT_ENVELOPE, condition_loads_N=unc.CONDITION_LOADS_N, base: Design | None = None,
             workers: int = 1, store=None, keep_store: bool = False, executor=None,
             chunk_points: int = DEFAULT_CHUNK_POINTS,
             progress: Callable[[int, int], None] | None = None, stop_after: int | None = None,
             points: Sequence[dict] | None = None) -> Evaluation:
    """Every candidate at its peak over frequency at ``load_N`` in the nominal model (``base``, the
    prototype by default) and in every model of ``ensemble``, and the prototype's speed-load curve at
    ``condition_loads_N`` in every model (its measured points weigh the models): one call of
    :func:`jaxworm.studies.sweeps.sweep.run_designs` (chunks of ``chunk_points`` points on ``executor`` /
    ``workers``, kept in ``store`` for a rerun to resume). Every drawn model's design is run whether or
    not its drawn dimensions let it be built (a drawn model is a hypothesis about the prototype).
    ``points`` (the models' measured points of an earlier evaluation of the same ensemble) skips the
    prototype's curves."""
    from jaxworm.physics.prototype import PROTOTYPE

    from ..sweeps.sweep import DEFAULT_BATCH, run_designs

    config = _default_config() if config is None else config
    base = PROTOTYPE if base is None else base
    cands = tuple(candidates)
    if not cands:
        raise ValueError("no designs to judge")
    cond = () if points is not None else tuple(float(x) for x in condition_loads_N)
    if points is not None and len(points) != len(ensemble):
        raise ValueError(f"{len(points)} models' measured points for an ensemble of {len(ensemble)}")
    if points is None and unc.CONDITION[0] not in cond:
        raise ValueError(f"the conditioning loads must hold {unc.CONDITION[0]:g} N (the measured speed's)")
    n_c, n_m = len(cands), len(ensemble)
    designs, loads = [], []
    for c in cands:  # the nominal model first, then every drawn model
        for model in (base, *ensemble.models):
            designs.append(c.design(model, envelope))
            loads.append(float(load_N))
    for model in ensemble.models:
        for load in cond:
            designs.append(model)
            loads.append(load)
    res = run_designs(designs, np.array(loads), "push", grid=np.asarray(grid_Hz, float), refine_points=refine_points,
                      config=config, settling=None, chunk_points=chunk_points, batch=DEFAULT_BATCH, workers=workers,
                      store=store, keep_store=keep_store, progress=progress, stop_after=stop_after, executor=executor)
    ok = _usable(res)
    pd = np.where(ok, res["power_density_W_per_kg"], np.nan)
    status = np.where(res["status"] == STATUS["infeasible"], -1, res["status"]).astype(int)
    k = n_c * (n_m + 1)
    grid = pd[:k].reshape(n_c, n_m + 1)
    v = np.where(ok, 1e3 * res["speed_m_per_s"], np.nan)
    speeds = v[k:].reshape(n_m, len(cond))
    measured = tuple(points) if points is not None else tuple(unc.curve_points(cond, speeds[m]) for m in range(n_m))
    v_grid = v[:k].reshape(n_c, n_m + 1)
    freq = res["best_frequency_Hz"][:k].reshape(n_c, n_m + 1)
    status = status[:k].reshape(n_c, n_m + 1)
    return Evaluation(cands, float(load_N), grid[:, 0], grid[:, 1:], freq[:, 1:], status[:, 1:], measured, ensemble,
                      res["info"], v_grid[:, 1:], v_grid[:, 0], res["mass_kg"][:k].reshape(n_c, n_m + 1)[:, 0])


def evaluate_budget(candidates: Sequence[Candidate], load_N: float, n_models: int, *, config=None,
                    grid_Hz=DEFAULT_GRID_HZ, refine_points: int = DEFAULT_REFINE_POINTS,
                    envelope: str = fct.DEFAULT_ENVELOPE, condition_loads_N=unc.CONDITION_LOADS_N):
    """What :func:`evaluate` will cost (a :class:`jaxworm.studies.sweeps.budget.Budget`): the candidates' peak
    searches on the nominal model, once per model and once nominal, and the prototype's curve once per
    model (:func:`jaxworm.studies.sweeps.budget.sweep_estimate`, every design run)."""
    from jaxworm.engine import timestep
    from jaxworm.physics.prototype import PROTOTYPE

    from ..sweeps import budget as bd
    from ..sweeps.sweep import Case

    config = _default_config() if config is None else config
    timestep.valid_time_step(PROTOTYPE, "push", grid_Hz, config.dt_s)
    cases = [Case.of(c.factor_dict, c.material) for c in candidates]
    designs = bd.sweep_estimate("robust", cases, [float(load_N)], "push", grid_Hz, refine_points, config, None,
                                envelope=envelope, skip_unbuildable=False).budget
    curve = bd.sweep_estimate("robust", [Case.of()], list(condition_loads_N), "push", grid_Hz, refine_points, config,
                              None, skip_unbuildable=False).budget
    return bd.combine("robust", bd.scaled(designs, n_models + 1), bd.scaled(curve, n_models))


# --- what the ranking says ----------------------------------------------------------------------------

def _normalised(w) -> np.ndarray:
    w = np.asarray(w, float)
    return w / w.sum() if w.sum() > 0 else w


def best_shares(scores: np.ndarray) -> np.ndarray:
    """(C, M): 1 where a design is the best of its model, shared among ties."""
    top = scores.max(axis=0, keepdims=True)
    best = (scores == top).astype(float)
    return best / best.sum(axis=0, keepdims=True)


def summarise(ev: Evaluation, conditioning: str = "likelihood") -> list[dict]:
    """One row per candidate (:data:`ROBUST_COLUMNS` and its factors) under ``conditioning``."""
    w = ev.weights(conditioning)
    if not w.sum() > 0:
        raise ValueError(f"no drawn model has weight under the conditioning {conditioning!r}: draw more models")
    s = ev.scores()
    proto = [i for i, c in enumerate(ev.candidates) if c.label == PROTOTYPE_CANDIDATE.label]
    p_best = best_shares(s) @ w
    rows = []
    for i, c in enumerate(ev.candidates):
        p5, p50, p95 = unc.weighted_percentiles(s[i], w, (5, 50, 95))
        beats = float(np.sum(w * (s[i] > s[proto[0]]))) if proto else np.nan
        rows.append({"label": c.label, "source_rank": c.source_rank, **c.row(),
                     "power_density_nominal_W_per_kg": float(ev.nominal[i]),
                     "power_density_p5_W_per_kg": float(p5), "power_density_p50_W_per_kg": float(p50),
                     "power_density_p95_W_per_kg": float(p95), "p_best": float(p_best[i]),
                     "p_beats_prototype": beats, "usable_share": float(np.sum(w * np.isfinite(ev.power_density[i])))})
    robust = sorted(range(len(rows)), key=lambda i: (-rows[i]["power_density_p5_W_per_kg"],
                                                     -rows[i]["power_density_p50_W_per_kg"]))
    nominal = sorted(range(len(rows)), key=lambda i: -np.nan_to_num(rows[i]["power_density_nominal_W_per_kg"],
                                                                  nan=-np.inf))
    for r, i in enumerate(robust, start=1):
        rows[i]["robust_rank"] = r
    for r, i in enumerate(nominal, start=1):
        rows[i]["nominal_rank"] = r
    return rows


def pairs(ev: Evaluation, conditioning: str = "likelihood") -> list[dict]:
    """For every pair (in the candidates' order, first before second), the weighted fraction of models
    in which the first beats the second, and in which they tie."""
    w = ev.weights(conditioning)
    s = ev.scores()
    rows = []
    for i in range(len(ev.candidates)):
        for j in range(i + 1, len(ev.candidates)):
            rows.append({"first": ev.candidates[i].label, "second": ev.candidates[j].label,
                         "p_first_beats_second": float(np.sum(w * (s[i] > s[j]))),
                         "p_tie": float(np.sum(w * (s[i] == s[j])))})
    return rows


def conditioning_table(ev: Evaluation) -> list[dict]:
    """The ranking's summaries under each of :data:`jaxworm.studies.analyses.uncertainty.CONDITIONINGS` (those a
    model has weight under), with each one's effective sample size."""
    rows = []
    for how in unc.CONDITIONINGS:
        w = ev.weights(how)
        if not w.sum() > 0:
            continue
        ess = unc.effective_sample_size(w)
        for r in summarise(ev, how):
            rows.append({"label": r["label"], "conditioning": how, "effective_sample_size": ess,
                         **{k: r[k] for k in CONDITIONING_COLUMNS[3:]}})
    return rows


def attribution(ev: Evaluation, conditioning: str = "likelihood", *, draws: int = ATTRIBUTION_DRAWS,
                seed: int = 0) -> list[dict]:
    """Which drawn parameters decide who is best: for each, ``score`` the total-variation distance
    between ``p_best`` over the models in the lower half of its drawn values and over those in the upper
    half (0: the same winners, 1: others), beside ``noise_floor``, the mean of the same distance between
    random halves of the models, and ``p_value``, the share of random halves as far apart;
    ``decides`` where the p-value is below 0.05 over the number of parameters (Bonferroni). At least
    ``draws`` random halves, and ten times as many as that threshold's inverse, so that a p-value can
    fall below it. Sorted by score."""
    w = ev.weights(conditioning)
    best = best_shares(ev.scores())
    units = ev.ensemble.units
    n = units.shape[0]
    labels = ev.labels
    alpha = 0.05 / len(ev.ensemble.names)

    def splits(masks):
        """Per row of ``masks`` (the lower half of the models): the distance between ``p_best`` over the
        lower and over the upper half (NaN where a half has no weight) and each half's ``p_best``."""
        wl, wh = masks * w, ~masks * w
        sl, sh = wl.sum(axis=1, keepdims=True), wh.sum(axis=1, keepdims=True)
        ok = (sl[:, 0] > 0) & (sh[:, 0] > 0)
        pl = np.where(sl > 0, wl / np.where(sl > 0, sl, 1.0), 0.0) @ best.T
        ph = np.where(sh > 0, wh / np.where(sh > 0, sh, 1.0), 0.0) @ best.T
        return np.where(ok, 0.5 * np.abs(pl - ph).sum(axis=1), np.nan), pl, ph

    rng = np.random.default_rng(seed)
    halves = max(int(draws), math.ceil(10.0 / alpha))
    masks = np.zeros((halves, n), bool)
    np.put_along_axis(masks, rng.permuted(np.tile(np.arange(n), (halves, 1)), axis=1)[:, : n // 2], True, axis=1)
    null = splits(masks)[0]
    null = null[np.isfinite(null)]
    scores, pl, ph = splits((units < np.median(units, axis=0)).T)
    rows = []
    for j, name in enumerate(ev.ensemble.names):
        score = float(scores[j])
        # (a distance equal to the parameter's to rounding counts as reaching it)
        p = float((1 + np.sum(null >= score - 1e-9)) / (1 + null.size)) if np.isfinite(score) and null.size else np.nan
        lo, hi = (labels[int(np.argmax(pl[j]))], labels[int(np.argmax(ph[j]))]) if np.isfinite(score) else (None, None)
        rows.append({"parameter": name, "score": score, "noise_floor": float(null.mean()) if null.size else np.nan,
                     "p_value": p, "decides": bool(np.isfinite(p) and p < alpha),
                     "best_low": lo, "best_high": hi})
    return sorted(rows, key=lambda r: -np.nan_to_num(r["score"], nan=-1.0))


RUN_COLUMNS = ("label", "model", "power_density_W_per_kg", "speed_mm_s", "best_frequency_Hz", "status")


def run_rows(ev: Evaluation) -> list[dict]:
    """Every run of the ranking: each candidate in the nominal model (``model`` -1) and in every drawn one
    (NaN where no run was usable; status -1 where the design was outside the model's range)."""
    rows = []
    for i, c in enumerate(ev.candidates):
        rows.append({"label": c.label, "model": -1, "power_density_W_per_kg": float(ev.nominal[i]),
                     "speed_mm_s": float(ev.nominal_speed_mm_s[i]), "best_frequency_Hz": np.nan, "status": np.nan})
        for m in range(len(ev.ensemble)):
            rows.append({"label": c.label, "model": m, "power_density_W_per_kg": float(ev.power_density[i, m]),
                         "speed_mm_s": float(ev.speed_mm_s[i, m]), "best_frequency_Hz": float(ev.frequency_Hz[i, m]),
                         "status": int(ev.status[i, m])})
    return rows


def model_rows(ev: Evaluation) -> list[dict]:
    """One row per drawn model: its weights, its prototype's measured points and its drawn parameters."""
    w = {how: ev.weights(how) for how in unc.CONDITIONINGS}
    rows = []
    for m, pts in enumerate(ev.points):
        rows.append({"model": m, **{f"weight_{how}": float(w[how][m]) for how in unc.CONDITIONINGS},
                     **{k: pts[k] for k in unc.MEASURED_POINTS},
                     **{name: float(ev.ensemble.units[m, j]) for j, name in enumerate(ev.ensemble.names)}})
    return rows


def statistics_check(ev: Evaluation, quantile: float = DEFAULT_QUANTILE,
                     conditioning: str = "likelihood") -> list[dict]:
    """Per candidate, the weighted empirical ``quantile`` of its power density beside the two smooth
    statistics a robust optimum may maximise (:func:`statistic`): how well each tracks it."""
    w = ev.weights(conditioning)
    s = ev.scores()
    rows = []
    for i, c in enumerate(ev.candidates):
        emp = float(unc.weighted_percentiles(s[i], w, 100.0 * quantile)[0])
        rows.append({"label": c.label, "empirical": emp,
                     **{name: statistic(s[i], w, quantile, name)[0] for name in STATISTICS}})
    return rows


# --- the robust statistic ----------------------------------------------------------------------------

def quantile_weights(values, weights, q: float) -> np.ndarray:
    """Weights a (one per value, summing to 1) of the weighted Harrell-Davis estimate of the
    ``q``-quantile, sum a_i x_i: the sorted values weighed by the increments of the Beta((n+1) q,
    (n+1)(1-q)) distribution over their cumulative model weights, n the effective sample size. An
    L-statistic: continuous in the values, its derivative the same weights (where no two values tie)."""
    from scipy.special import betainc

    x = np.asarray(values, float)
    w = _normalised(np.broadcast_to(np.asarray(weights, float), x.shape))
    n = unc.effective_sample_size(w)
    if not 0.0 < q < 1.0:
        raise ValueError(f"the quantile must lie strictly between 0 and 1, got {q}")
    order = np.argsort(x, kind="stable")
    edges = np.concatenate([[0.0], np.cumsum(w[order])])
    edges = np.clip(edges / edges[-1], 0.0, 1.0)
    cdf = betainc((n + 1.0) * q, (n + 1.0) * (1.0 - q), edges)
    a = np.zeros_like(x)
    a[order] = np.diff(cdf)
    return a


def statistic(values, weights, q: float = DEFAULT_QUANTILE, kind: str = "quantile") -> tuple[float, np.ndarray]:
    """A robust statistic of the models' values and its derivative in each value: the smooth
    ``q``-quantile (:func:`quantile_weights`) or, with ``kind="mean_sigma"``, the weighted mean minus
    z_(1-q) standard deviations."""
    x = np.asarray(values, float)
    w = _normalised(np.broadcast_to(np.asarray(weights, float), x.shape))
    if kind == "quantile":
        a = quantile_weights(x, w, q)
        return float(a @ x), a
    if kind == "mean_sigma":
        from scipy.stats import norm

        k = float(norm.ppf(1.0 - q))
        mean = float(w @ x)
        sd = float(np.sqrt(w @ (x - mean) ** 2))
        grad = w - (k * w * (x - mean) / sd if sd > 0 else 0.0)
        return mean - k * sd, grad
    raise ValueError(f"unknown statistic {kind!r}; use one of {', '.join(STATISTICS)}")


# --- gradient search over the models ---------------------------------------------------------------

#: A rescan moves a model's frequency to its peak searched again when that is this much faster.
RESCAN_GAIN = 0.02


def model_bases(models: Sequence[Design], material: str | None = None) -> Design:
    """The models as one batch (leaves of shape (M,)), each with the tube material replaced if given."""
    import jax

    ms = [fct.apply_factors(m, None, material) if material is not None else m for m in models]
    return jax.tree_util.tree_map(lambda *xs: np.asarray(xs, float), *ms)


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def _logit(u):
    u = np.clip(u, 1e-3, 1.0 - 1e-3)
    return np.log(u / (1.0 - u))


@dataclasses.dataclass(frozen=True)
class Objective:
    """What a search over the models maximises, from each iteration's runs.

    ``fn(runs, x)`` gets :func:`jaxworm.studies.design.gradients.sensitivities`' dict of the M model runs at
    the factors ``x`` (unusable runs' values NaN) and returns ``(value, d value / d x (k,), d value / d
    f (M,), constraints, extra)``: ``constraints`` a list of ``(name, g, dg/dx, dg/df)`` for g <= 0
    (each scaled to O(1)), ``extra`` a dict logged with the iteration.
    """

    fn: Callable
    scale: float = 1.0  # the value's scale (the objective is value / scale)


def search(problem, models: Sequence[Design], objective: Objective, x0: Mapping[str, float], *,
           iterations: int = 30, learning_rate: float = 0.15, mu: float = 10.0, outer_every: int = 8,
           rescan: bool = True, tol: float = 1e-3, rel_step: float | None = None, grid_Hz=DEFAULT_GRID_HZ,
           base: Design | None = None, log: Callable[[dict], None] | None = None) -> dict:
    """Maximise ``objective`` over the continuous factors of ``problem`` (an
    :class:`jaxworm.studies.design.optimize.Problem`: bounds, load, material, run settings, settling constraint,
    envelope) and one drive frequency per model, from ``x0``, with every limit of the design as a
    constraint in ``base`` (the nominal model, the prototype by default), and the model's own limits in
    every one of ``models`` too.

    The model's own limits (kind ``model`` of :mod:`jaxworm.physics.limits`: where its laws hold, such as a
    thread that locks) in every drawn model, not in the nominal one alone: a design outside a drawn
    model's range (a lead that no longer locks under that model's drawn lead and friction) gives that
    model no speed (:func:`evaluate`: ``infeasible``), and a statistic over the models sees a zero with
    no slope to climb out of it; taken as constraints, those margins give the slope. It is the
    scenario approach to a chance constraint (Calafiore and Campi, IEEE Trans. Autom. Control 51, 2006):
    a design that holds in every one of N drawn models holds, with a confidence set by N, in all but a
    small share of the models the draws stand for. The fits and strengths are the nominal model's: the
    drawn dimensions say how well the prototype is known, not what a new design would be built to.

    Adam (optax) on the sigmoid-bounded variables, the augmented Lagrangian of
    :mod:`jaxworm.studies.design.optimize` for the limits and the objective's own constraints: the
    multipliers are updated every ``outer_every`` iterations, the penalty grows where the worst violation
    stalls (:func:`jaxworm.studies.design.optimize.grown_penalty`), and each model's peak is searched again
    at the current design, its frequency moved where that is :data:`RESCAN_GAIN` faster. Each iteration's
    derivatives are central differences of the steady runs (:func:`jaxworm.studies.design.gradients.sensitivities`),
    every (design +- h, model) run in one batch. The frequencies start at each model's peak at ``x0``.
    A start that breaks a limit (a nominal optimum on the edge of a limit that some drawn model
    crosses), and every step that leaves one, is moved to the nearest design that keeps every limit by
    :data:`START_MARGIN` (:func:`within_limits`: the margins alone, no run), a projected gradient step:
    from outside, the penalty's pull on a factor near its bound moves it by little per step through
    the bounds' sigmoid, and the statistic sees zeros with no slope.
    Returns ``best`` (the feasible iterate of the largest value: every limit and constraint within
    ``tol``), ``feasible`` (every feasible iterate, best first), ``path``, ``runs``, ``steps`` and
    ``start`` (the factors given, the ones the search started from, whether it ``moved``).
    """
    import jax

    from jaxworm.engine.peak import peak_over_frequency
    from jaxworm.physics.model import direction_weight
    from jaxworm.physics.prototype import PROTOTYPE

    from ..design import gradients as grd
    from ..design import optimize as opt

    p = problem
    names = p.names
    k, n_m = len(names), len(models)
    lo, hi = p.lo, p.hi
    flo, fhi = (math.log(v) for v in p.frequency_bounds_Hz)
    step = grd.DEFAULT_REL_STEP if rel_step is None else rel_step
    push = direction_weight(p.direction)
    nominal = fct.apply_factors(PROTOTYPE if base is None else base, None, p.material) if p.material else (
        PROTOTYPE if base is None else base)
    bases = model_bases(models, p.material)
    fmap = grd.FactorMap(names, p.envelope)
    grid = np.asarray(grid_Hz, float)
    runs = steps = 0

    def peaks(x):
        designs = grd.designs_at(bases, np.concatenate([np.tile(x, (n_m, 1)), np.ones((n_m, 1))], 1), to_design=fmap)
        res = peak_over_frequency(designs, push, np.full(n_m, p.load_N), grid, p.config)
        return res

    in_models = np.array([n in limits.MODEL_LIMITS for n in limits.NAMES] + [False])  # the settling margin last

    def margins(x):
        """The nominal model's margins, the model's own limits at their smallest over every drawn model."""
        m0, j0 = opt.limit_margins(nominal, p, x)
        m1, j1 = opt.scenario_margins(bases, p, x)
        take = in_models & (m1 < m0)
        return np.where(take, m1, m0), np.where(take[:, None], j1, j0)

    inner_lo, inner_hi = lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo)  # where the bounds' sigmoid can reach
    x_given = np.clip(np.array([float(x0.get(n, 1.0)) for n in names]), inner_lo, inner_hi)
    x_start = within_limits(margins, x_given, inner_lo, inner_hi)
    start = {"given": {n: float(v) for n, v in zip(names, x_given)}, "moved": bool(np.any(x_start != x_given)),
             **{n: float(v) for n, v in zip(names, x_start)}}
    pk = peaks(x_start)
    runs += int(np.sum(pk["runs"]))
    steps += int(np.sum(pk["steps"]))
    f_start = np.where(np.isfinite(pk["best_frequency_Hz"]), pk["best_frequency_Hz"], math.sqrt(math.exp(flo + fhi)))
    z = np.concatenate([_logit((x_start - lo) / (hi - lo)), _logit((np.log(f_start) - flo) / (fhi - flo))])
    tx = opt.adam(learning_rate, iterations)
    adam = tx.init(jax.numpy.asarray(z))
    n_phys = margins(x_start)[0].size
    lam_phys = np.zeros(n_phys)
    lam_user: np.ndarray | None = None
    violation = math.inf  # the worst violation at the last multiplier update (the penalty grows where it stalls)
    growth = opt.Options(tol=tol)
    path, feasible = [], []
    for it in range(iterations):
        t0 = time.perf_counter()
        sx = _sigmoid(z[:k])
        x, dx_dz = lo + (hi - lo) * sx, (hi - lo) * sx * (1 - sx)
        sf = _sigmoid(z[k:])
        f = np.exp(flo + (fhi - flo) * sf)
        df_dz = f * (fhi - flo) * sf * (1 - sf)
        r = model_runs(p, bases, x, f, rel_step=step)
        runs += int(r["runs"])
        steps += int(r["steps"])
        ok = np.isfinite(r["power_density_W_per_kg"])
        value, g_x, g_f, cons, extra = objective.fn(r, x)
        obj = -value / objective.scale
        grad_x = -np.asarray(g_x, float) / objective.scale
        grad_f = -np.asarray(g_f, float) / objective.scale
        if lam_user is None:
            lam_user = np.zeros(len(cons))
        for i, (_, g, dg_x, dg_f) in enumerate(cons):
            pen, t = opt.penalty(g, lam_user[i], mu)
            obj += float(pen)
            grad_x = grad_x + t * np.asarray(dg_x, float)
            grad_f = grad_f + t * np.asarray(dg_f, float)
        marg, jac = margins(x)
        pen, t = opt.penalty(-marg, lam_phys, mu)
        obj += float(np.sum(pen))
        grad_x = grad_x - t @ jac
        grad_z = np.concatenate([grad_x * dx_dz, grad_f * df_dz])
        good = bool(np.isfinite(value)) and bool(np.all(marg > 0)) and all(g <= tol for _, g, _, _ in cons)
        row = {"iteration": it, **{n: float(v) for n, v in zip(names, x)}, "value": float(value),
               "objective": float(obj), "usable_models": int(ok.sum()), "feasible": good,
               "min_margin": float(np.min(marg)), "mu": float(mu), **{f"g_{name}": float(g) for name, g, _, _ in cons},
               **extra,
               "frequencies_Hz": [float(v) for v in f], "seconds": time.perf_counter() - t0}
        path.append(row)
        if good:
            feasible.append(row)
        if log is not None:
            log(row)
        if not np.all(np.isfinite(grad_z)):
            grad_z = np.zeros_like(grad_z)
        upd, adam = tx.update(jax.numpy.asarray(grad_z), adam, jax.numpy.asarray(z))
        z = np.array(z + np.asarray(upd))
        # a step that leaves the limits is projected back to the nearest design inside them
        x_step = lo + (hi - lo) * _sigmoid(z[:k])
        x_in = within_limits(margins, x_step, inner_lo, inner_hi)
        if np.any(x_in != x_step):
            z[:k] = _logit((x_in - lo) / (hi - lo))
        if (it + 1) % outer_every == 0:
            gs = np.array([g for _, g, _, _ in cons])
            lam_user, lam_phys, mu, violation = opt.multiplier_update(lam_user, lam_phys, gs, marg, mu, violation,
                                                                      growth)
            if rescan and it + 1 < iterations:
                sx = _sigmoid(z[:k])
                pk = peaks(lo + (hi - lo) * sx)
                runs += int(np.sum(pk["runs"]))
                steps += int(np.sum(pk["steps"]))
                now = np.where(ok, r["speed_m_per_s"], 0.0)
                move = np.isfinite(pk["best_frequency_Hz"]) & (pk["speed_m_per_s"] > (1.0 + RESCAN_GAIN) * now)
                z[k:][move] = _logit((np.log(pk["best_frequency_Hz"][move]) - flo) / (fhi - flo))
    feasible.sort(key=lambda row: -row["value"])
    return {"best": feasible[0] if feasible else None, "feasible": feasible, "path": path, "runs": runs,
            "steps": steps, "names": list(names), "start": start}


#: The margin every limit keeps where a search's start or step is moved inside the limits
#: (:func:`within_limits`): margins are relative to each limit's allowed value, so 1 % is just inside,
#: by more than the feasibility test's rounding.
START_MARGIN = 0.01


def within_limits(margins: Callable, x0, lo, hi, *, margin: float = START_MARGIN):
    """``x0`` where every margin of ``margins(x) -> (values, Jacobian)`` is at least ``margin`` there; else
    the design nearest ``x0`` (in units of the box ``[lo, hi]``) whose margins are: SLSQP (SciPy) on
    the margins and their Jacobian, which cost no simulation. Where that fails, ``x0``."""
    from scipy.optimize import minimize

    x0 = np.asarray(x0, float)
    if np.all(margins(x0)[0] >= margin):
        return x0
    width = np.asarray(hi, float) - np.asarray(lo, float)

    def cons(u):
        return margins(x0 + u * width)[0] - margin

    def cons_jac(u):
        return margins(x0 + u * width)[1] * width[None, :]

    res = minimize(lambda u: 0.5 * float(u @ u), np.zeros_like(x0), jac=lambda u: u, method="SLSQP",
                   bounds=list(zip((lo - x0) / width, (hi - x0) / width)),
                   constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}], options={"maxiter": 200})
    x = np.clip(x0 + res.x * width, lo, hi)
    return x if np.all(margins(x)[0] > 0.0) else x0


def model_runs(problem, bases: Design, x, frequencies_Hz, *, rel_step: float | None = None) -> dict:
    """The design of factors ``x`` (in ``problem.names``) in every model of ``bases`` (a batch of M, see
    :func:`model_bases`), model m at ``frequencies_Hz[m]``, with its central differences in x and the
    frequency: :func:`jaxworm.studies.design.gradients.sensitivities`, all (2 (k + 1) + 1) M runs in one batch.
    Values of an unusable run are NaN; a difference with an unusable side is 0."""
    from jaxworm.physics.model import direction_weight

    from ..design import gradients as grd

    x = np.asarray(x, float)
    f = np.asarray(frequencies_Hz, float)
    n_m = f.size
    theta = np.concatenate([np.tile(x, (n_m, 1)), f[:, None]], 1)
    r = grd.sensitivities(bases, theta, direction_weight(problem.direction), np.full(n_m, problem.load_N),
                          to_design=grd.FactorMap(problem.names, problem.envelope), config=problem.config,
                          method="fd", rel_step=grd.DEFAULT_REL_STEP if rel_step is None else rel_step)
    ok = usable_status(r["status"]) & np.isfinite(r["power_density_W_per_kg"])
    for key in ("speed_m_per_s", "power_density_W_per_kg"):
        r[key] = np.where(ok, r[key], np.nan)
    for key in ("d_speed", "d_power_density"):  # a difference with a failed side says nothing
        r[key] = np.where(ok[:, None] & r["d_ok"] & np.isfinite(r[key]), r[key], 0.0)
    return r


def robust_gradient(problem, models: Sequence[Design], weights, x, frequencies_Hz, *,
                    quantile: float = DEFAULT_QUANTILE, kind: str = "quantile", rel_step: float | None = None):
    """The robust statistic of power density over ``models`` (:func:`power_density_objective`) at
    factors ``x`` and the models' frequencies, and its gradient in x and in each frequency: what one
    iteration of :func:`optimize` computes. Returns (value, d/dx (k,), d/df (M,), the runs)."""
    r = model_runs(problem, model_bases(models, problem.material), x, frequencies_Hz, rel_step=rel_step)
    value, g_x, g_f, _, _ = power_density_objective(weights, quantile, kind).fn(r, np.asarray(x, float))
    return value, np.asarray(g_x), np.asarray(g_f), r


def power_density_objective(weights, quantile: float = DEFAULT_QUANTILE, kind: str = "quantile",
                            scale: float = 1.0) -> Objective:
    """The robust optimum's objective: :func:`statistic` of the models' power densities (an unusable
    run counting 0 W/kg), its derivative the statistic's weights on the models' derivatives."""
    w = np.asarray(weights, float)

    def fn(r, x):
        pd = np.nan_to_num(r["power_density_W_per_kg"], nan=0.0)
        value, a = statistic(pd, w, quantile, kind)
        d = r["d_power_density"]
        return value, a @ d[:, :-1], a * d[:, -1], [], {
            "median_W_per_kg": float(unc.weighted_percentiles(pd, w, 50.0)[0])}

    return Objective(fn, scale)


def optimize(problem, models: Sequence[Design], weights, x0: Mapping[str, float], *,
             quantile: float = DEFAULT_QUANTILE, kind: str = "quantile", **kw) -> dict:
    """The robust optimum: :func:`search` of :func:`power_density_objective` (the ``quantile`` of power
    density over ``models`` under ``weights``) from ``x0``; the objective is scaled by its first value."""
    first = {"scale": None}
    user_log = kw.pop("log", None)
    if user_log is not None:
        kw["log"] = lambda row: user_log({**row, "statistic_W_per_kg": row["value"] * first["scale"]})

    def scaled(r, x):
        out = power_density_objective(weights, quantile, kind).fn(r, x)
        if first["scale"] is None:
            first["scale"] = max(abs(out[0]), 1e-3)
        s = first["scale"]
        return out[0] / s, out[1] / s, out[2] / s, out[3], out[4]

    res = search(problem, models, Objective(scaled), x0, **kw)
    for row in res["path"]:
        row["statistic_W_per_kg"] = row["value"] * first["scale"]
    res["scale_W_per_kg"] = first["scale"]
    res["quantile"], res["statistic"] = quantile, kind
    return res


def search_budget(problem, *, n_models: int, iterations: int, screen: int = 0, materials: int = 1, verify: int = 0,
                  conditioning: bool = False):
    """What :func:`search` costs (a :class:`jaxworm.studies.sweeps.budget.Budget`), per material: a screening of
    ``screen`` runs, the models' peak searches at the start and at every rescan, ``iterations``
    difference gradients of ``2 (k + 1) + 1`` runs per model, then ``verify`` designs' peak searches in
    every model (and the nominal one), and with ``conditioning`` the prototype's curve in every model.
    Every run as long as one at the lowest frequency of the search at the stiffest corner's step."""
    from jaxworm.engine import timestep
    from jaxworm.physics.prototype import PROTOTYPE

    from ..sweeps import budget as bd

    p = problem
    k = len(p.names)
    mat = p.material or fct.DEFAULT_MATERIAL
    dt = min(timestep.model_time_step(fct.apply_factors(PROTOTYPE, dict(zip(p.names, corner)), mat), p.direction,
                                      p.config.dt_s)[0] for corner in (p.lo, p.hi))
    search_runs = len(DEFAULT_GRID_HZ) + DEFAULT_REFINE_POINTS
    peaks = (1 + iterations // 8) * n_models * search_runs
    per_material = screen + peaks + iterations * (2 * (k + 1) + 1) * n_models
    per_material += verify * (n_models + 1) * search_runs
    runs = per_material * materials + (n_models * len(unc.CONDITION_LOADS_N) * search_runs if conditioning else 0)
    return bd.batch_budget("search", int(runs), float(p.frequency_bounds_Hz[0]), dt, settle_s=p.config.settle_s,
                           periods=p.config.n_measure + 1, chunk=64)


#: Feasible iterates of a robust search verified by plain runs, best first.
VERIFY_ITERATES = 3


def robust_optimum(problem, ensemble: Ensemble, nominal: Candidate, *, quantile: float = DEFAULT_QUANTILE,
                   kind: str = "quantile", conditioning: str = "likelihood", iterations: int = 30,
                   learning_rate: float = 0.15, rel_step: float | None = None, verify_config=None,
                   grid_Hz=DEFAULT_GRID_HZ, refine_points: int = DEFAULT_REFINE_POINTS, workers: int = 1,
                   executor=None, log: Callable[[dict], None] | None = None,
                   progress: Callable[[int, int], None] | None = None) -> dict:
    """The robust optimum beside the nominal one, both verified by plain runs on the same drawn models.

    1. The prototype and ``nominal`` (the nominal optimum) at their peaks in every model of ``ensemble``
       and the prototype's curve in each (:func:`evaluate`): the models' weights under ``conditioning``.
    2. :func:`optimize` of the ``quantile`` statistic (``kind``) of power density from the nominal
       optimum, in ``problem``'s bounds and limits (its material: the nominal optimum's).
    3. The :data:`VERIFY_ITERATES` best feasible iterates at their peaks in every model
       (:func:`evaluate`, the same models and weights); the robust optimum is the candidate -- these
       and the nominal optimum it started from -- of the largest verified weighted ``quantile``.

    Returns ``rows`` (:func:`summarise` of the prototype, the nominal and the robust optimum, with each
    one's verified ``quantile`` and smooth statistic), ``search`` (the path), ``optimum`` (the robust
    optimum as ``jaxworm optimize`` writes one), ``improved`` (whether it is not the nominal optimum)
    and ``info``.
    """
    import dataclasses as dc

    config = verify_config if verify_config is not None else _default_config()
    kw = dict(config=config, grid_Hz=grid_Hz, refine_points=refine_points, envelope=problem.envelope,
              workers=workers, executor=executor, progress=progress)
    ev0 = evaluate([PROTOTYPE_CANDIDATE, nominal], problem.load_N, ensemble, **kw)
    weights = ev0.weights(conditioning)
    if not weights.sum() > 0:
        raise ValueError(f"no drawn model has weight under the conditioning {conditioning!r}: draw more models")
    pm = dc.replace(problem, material=nominal.material or fct.DEFAULT_MATERIAL)
    res = optimize(pm, ensemble.models, weights, nominal.factor_dict, quantile=quantile, kind=kind,
                   iterations=iterations, learning_rate=learning_rate, rel_step=rel_step, grid_Hz=grid_Hz, log=log)
    picks, seen = [], set()
    for row in res["feasible"]:
        key = tuple(round(row[n], 6) for n in pm.names)
        if key not in seen:
            seen.add(key)
            picks.append(row)
        if len(picks) == VERIFY_ITERATES:
            break
    material = None if pm.material == fct.DEFAULT_MATERIAL else pm.material
    iterates = [Candidate.of(f"robust iterate {row['iteration']}", {n: row[n] for n in pm.names}, material)
                for row in picks]
    cands = [PROTOTYPE_CANDIDATE, dc.replace(nominal, label="nominal optimum"), *iterates]
    ev = evaluate(cands, problem.load_N, ensemble, points=ev0.points, **kw)
    s = ev.scores()

    def verified(e):
        rows = summarise(e, conditioning)
        for i, r in enumerate(rows):
            sc = e.scores()[i]
            r["power_density_quantile_W_per_kg"] = float(unc.weighted_percentiles(sc, weights, 100.0 * quantile)[0])
            r["statistic_W_per_kg"] = statistic(sc, weights, quantile, kind)[0]
        return rows

    q = [float(unc.weighted_percentiles(s[i], weights, 100.0 * quantile)[0]) for i in range(len(cands))]
    best = max(range(1, len(cands)), key=lambda i: q[i])
    cand = cands[best]
    summary = verified(ev.subset([0, 1] if best == 1 else [0, 1, best]))
    if best == 1:  # the search found nothing better than its start
        summary.append(dict(summary[1]))
    summary[2]["label"] = "robust optimum"
    chosen = summary[2]
    rows = verified(ev)
    optimum = {"label": "robust optimum", "factors": {n: float(cand.factor_dict.get(n, 1.0)) for n in pm.names},
               "material": pm.material, "power_density_W_per_kg": chosen["power_density_nominal_W_per_kg"],
               "quantile": quantile, "statistic": kind,
               "power_density_quantile_W_per_kg": chosen["power_density_quantile_W_per_kg"],
               "power_density_p50_W_per_kg": chosen["power_density_p50_W_per_kg"],
               "from": cand.label}
    info = {"simulated_steps": int(ev0.info["simulated_steps"] + ev.info["simulated_steps"] + res["steps"]),
            "search_runs": res["runs"], "search_steps": res["steps"],
            "effective_sample_size": unc.effective_sample_size(weights)}
    return {"rows": summary, "verified": rows, "search": res, "optimum": optimum, "improved": best != 1,
            "weights": [float(w) for w in weights], "info": info}
