"""Operator models measured from people: ``dcpp-sumo operator fit RUN_DIRS... --out F.toml``.

Reads the human decisions of console runs (the rows of ``requests.csv`` whose ``operator`` is
``human:NAME`` and whose ``action`` is an answer: approve, reject, replan; runs whose
``study.json`` marks them as practice are left out, and so are timeouts: a request the person
never answered has no response time), and writes an ``[operator]`` table that scenario and
sweep files accept:

- the response time (``decision_wall_s``, wall-clock seconds from the candidates on screen to
  the answer) fitted as a lognormal by maximum likelihood: ``median = exp(mean(log t))``,
  ``sigma`` = the standard deviation of ``log t`` with divisor n; exact confidence intervals
  for the median (Student's t for the mean of ``log t``) and for sigma (chi-square of
  ``(n−1) s² / σ²``);
- the choice behaviour: the share of approvals that took the recommended candidate, and the
  simulated policy that reproduces the most choices: ``recommended``, or ``preference_order``
  with the order over O+ parameters that agrees with the most choices whose candidate sets
  the run kept (the ego's ``candidates/round-N.json``); without candidate sets, the order of
  how often the chosen candidates used each parameter.

Beside ``F.toml``: ``F-empirical.csv`` (the observed times, the ``empirical`` distribution's
file), ``F-fit.json`` (estimates, intervals, counts) and ``F-fit.png`` (empirical CDF with
the fitted one, and a Q-Q plot). Details: ``docs/operator.md``.
"""

from __future__ import annotations

import itertools
import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import check_writable, read_input_text, write_json, write_text
from dcpp_sumo.operators.remote_operator import EMPIRICAL_HEADER, POLICIES
from dcpp_sumo.operators.requests import ACTIONS, HUMAN_PREFIX
from dcpp_sumo.run import folder as runs
from dcpp_sumo.study.participants import read_study_json

CONFIDENCE = 0.95
MAX_SEARCHED = 7
"""Up to this many O+ parameters every order is tried (7! = 5040); beyond, by frequency."""


@dataclass(frozen=True)
class LognormalFit:
    """A lognormal fitted to ``n`` times [s]: ``median`` [s] and ``sigma`` (maximum
    likelihood) with their ``confidence`` intervals, and the Kolmogorov–Smirnov distance of
    the times to the fitted distribution (``ks_statistic``)."""

    n: int
    median: float
    sigma: float
    median_ci: tuple[float, float]
    sigma_ci: tuple[float, float]
    confidence: float
    ks_statistic: float


def fit_lognormal(times: Sequence[float], confidence: float = CONFIDENCE) -> LognormalFit:
    """Maximum-likelihood lognormal of ``times`` (> 0, at least 2) with exact intervals."""
    from scipy import stats

    x = np.asarray(times, dtype=float)
    if len(x) < 2 or not np.all(np.isfinite(x)) or np.any(x <= 0):
        raise InputError(f"a lognormal fit needs at least 2 positive times, got {len(x)}")
    y = np.log(x)
    n, mu, s = len(y), float(y.mean()), float(y.std(ddof=1))
    a = 1.0 - confidence
    half = float(stats.t.ppf(1 - a / 2, n - 1)) * s / math.sqrt(n)
    lo, hi = (float(stats.chi2.ppf(q, n - 1)) for q in (1 - a / 2, a / 2))
    sigma = s * math.sqrt((n - 1) / n)
    ks = float(stats.kstest(y, "norm", args=(mu, sigma)).statistic) if sigma > 0 else 1.0
    return LognormalFit(
        n, math.exp(mu), sigma, (math.exp(mu - half), math.exp(mu + half)),
        (s * math.sqrt((n - 1) / lo), s * math.sqrt((n - 1) / hi)), confidence, ks,
    )  # fmt: skip


# --- reading the decisions -------------------------------------------------------------------


@dataclass
class Decisions:
    """The human answers of the runs read: ``rows`` (``requests.csv`` rows as dicts, with
    ``run``), the candidate sets of those the run kept (``sets``: row index → the round's
    candidates JSON), the ``runs`` used, the ``practice`` runs left out, and ``timeouts``."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    sets: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    runs: list[str] = field(default_factory=list)
    practice: list[str] = field(default_factory=list)
    timeouts: int = 0


def run_folders(paths: Sequence[Path]) -> list[Path]:
    """The run folders with a ``requests.csv`` in or under each of ``paths`` (a run, or a
    folder of runs such as a study's output)."""
    found: list[Path] = []
    for path in map(Path, paths):
        if not path.is_dir():
            raise InputError(f"{path}: not a folder")
        inside = [path] if (path / runs.REQUESTS).is_file() else sorted(
            p.parent for p in path.rglob(runs.REQUESTS)
        )  # fmt: skip
        if not inside:
            raise InputError(f"{path}: no run with {runs.REQUESTS} (a run with a control centre)")
        found += [p for p in inside if p not in found]
    return found


def human_decisions(paths: Sequence[Path]) -> Decisions:
    """The answers people gave in the runs in or under ``paths`` (practice runs left out)."""
    out = Decisions()
    for folder in run_folders(paths):
        study = read_study_json(folder)
        if study is not None and study["practice"]:
            out.practice.append(str(folder))
            continue
        table = runs.read_requests(folder)
        if "action" not in table.columns:
            continue
        table["run"] = str(folder)
        rows = table.to_dict("records")
        people = [r for r in rows if str(r["operator"]).startswith(HUMAN_PREFIX)]
        out.timeouts += sum(1 for r in people if r["action"] == "timeout")
        answered = [r for r in people if r["action"] in ACTIONS]
        if not answered:
            continue
        out.runs.append(str(folder))
        rounds = _ego_rounds(folder, rows)
        for r in answered:
            if r["request"] in rounds:
                out.sets[len(out.rows)] = rounds[r["request"]]
            out.rows.append(r)
    return out


def _ego_rounds(folder: Path, rows: list[dict[str, Any]]) -> dict[int, list[dict[str, Any]]]:
    """Request number → the candidates the ego sent with it: the ego's k-th request is its
    k-th round (``candidates/round-k.json``)."""
    ego = runs.ego_id(folder)
    out = {}
    mine = [r["request"] for r in rows if str(r["vehicle"]) == ego]
    for k, number in enumerate(mine, start=1):
        path = runs.candidates_path(folder, k)
        if path.is_file():
            try:
                out[int(number)] = json.loads(read_input_text(path))["candidates"]
            except (ValueError, KeyError, TypeError) as exc:
                raise InputError(f"{path}: not a candidates file ({exc})") from exc
    return out


# --- the choice behaviour --------------------------------------------------------------------


@dataclass(frozen=True)
class _Mod:
    parameter: str


@dataclass(frozen=True)
class _Cand:
    rank: int
    cost: float
    odd_modifications: tuple[_Mod, ...]


@dataclass(frozen=True)
class _Set:
    candidates: tuple[_Cand, ...]

    @property
    def recommended(self) -> _Cand:
        return self.candidates[0]


def _candidate_set(cands: list[dict[str, Any]]) -> _Set:
    return _Set(tuple(
        _Cand(int(c["rank"]), float(c["cost"]),
              tuple(_Mod(m["parameter"]) for m in c["odd_modifications"]))
        for c in sorted(cands, key=lambda c: c["rank"])
    ))  # fmt: skip


def _agreement(policy: str, params: dict[str, Any], cases: list[tuple[_Set, int]]) -> float:
    """The share of ``cases`` (candidate set, rank chosen) in which ``policy`` chooses the
    rank the person chose."""
    rng = np.random.default_rng(0)
    hits = 0
    for cset, rank in cases:
        i, _ = POLICIES[policy](cset, rng, {**params, "request_number": 1})
        hits += i is not None and cset.candidates[i].rank == rank
    return hits / len(cases)


def choice_behaviour(decisions: Decisions) -> dict[str, Any]:
    """Shares of the answers, the parameters chosen, and the simulated policy (with its
    ``preference_order``) that reproduces the most choices."""
    from dcpp_sumo.dcpp.odd import PARAMETERS

    rows = decisions.rows
    approved = [i for i, r in enumerate(rows) if r["action"] == "approve"]
    took = sum(1 for i in approved if rows[i]["chosen_rank"] == rows[i]["recommended_rank"])
    used: Counter[str] = Counter()
    for i in approved:
        mods = rows[i]["odd_modifications"]
        used.update(p for p in (mods.split(";") if isinstance(mods, str) else []) if p)
    by_use = sorted(used, key=lambda p: (-used[p], p))
    out: dict[str, Any] = {
        "decisions": len(rows),
        "approved": len(approved),
        "rejected": sum(1 for r in rows if r["action"] == "reject"),
        "replan": sum(1 for r in rows if r["action"] == "replan"),
        "share_recommended": round(took / len(approved), 4) if approved else None,
        "chosen_parameters": dict(used.most_common()),
    }
    cases = [(_candidate_set(decisions.sets[i]), int(rows[i]["chosen_rank"]))
             for i in approved if i in decisions.sets]  # fmt: skip
    out["with_candidate_sets"] = len(cases)
    if not cases:  # the order of use; the recommended one when most approvals took it
        order = [p for p in by_use if p in PARAMETERS]
        simulated = "recommended" if not approved or took / len(approved) >= 0.5 else None
        out.update(policy=simulated or ("preference_order" if order else "recommended"),
                   preference_order=order, agreement=None)  # fmt: skip
        return out
    params = sorted({m.parameter for c, _ in cases for cand in c.candidates
                     for m in cand.odd_modifications if m.parameter in PARAMETERS})  # fmt: skip
    orders = (itertools.permutations(params) if len(params) <= MAX_SEARCHED
              else [tuple(p for p in by_use if p in params)])  # fmt: skip
    best, best_order = -1.0, ()
    for order in orders:
        agree = _agreement("preference_order", {"preference_order": order}, cases)
        if agree > best:
            best, best_order = agree, order
    recommended = _agreement("recommended", {}, cases)
    chosen = "preference_order" if best_order and best > recommended else "recommended"
    out.update(policy=chosen, preference_order=list(best_order),
               agreement=round(max(best, recommended), 4),
               agreement_recommended=round(recommended, 4))  # fmt: skip
    return out


# --- writing ---------------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def operator_table(rt: LognormalFit, choice: dict[str, Any]) -> dict[str, Any]:
    """The ``[operator]`` table of a fit."""
    table: dict[str, Any] = {"policy": choice["policy"]}
    if choice["policy"] == "preference_order":
        table["preference_order"] = choice["preference_order"]
    table["response_time"] = {"dist": "lognormal", "median": round(rt.median, 4),
                              "sigma": round(rt.sigma, 4)}  # fmt: skip
    return table


def fit_text(table: dict[str, Any], rt: LognormalFit, choice: dict[str, Any],
             d: Decisions, names: dict[str, str]) -> str:  # fmt: skip
    """``F.toml``: the table, with the fit in comments."""
    pct = f"{rt.confidence:.0%}"
    share = choice["share_recommended"]
    lines = [
        f"# operator model fitted by dcpp-sumo operator fit from {rt.n} human decisions in "
        f"{len(d.runs)} run(s)",
        f"# ({len(d.practice)} practice run(s) and {d.timeouts} timeout(s) left out)",
        "# response time: lognormal by maximum likelihood of decision_wall_s [s]:",
        f"#   median {rt.median:.3f} s ({pct} CI {rt.median_ci[0]:.3f} .. {rt.median_ci[1]:.3f}),"
        f" sigma {rt.sigma:.4f} ({pct} CI {rt.sigma_ci[0]:.4f} .. {rt.sigma_ci[1]:.4f})",
        '# the observed times instead: response_time = { dist = "empirical", file = '
        f'"{names["empirical"]}" }}',
        "# choice: the recommended candidate in "
        + ("no approval" if share is None else f"{share:.0%} of {choice['approved']} approvals")
        + f"; {choice['rejected']} rejection(s), {choice['replan']} re-plan(s)",
        f"# details: {names['json']}, {names['png']}",
        "[operator]",
    ]
    for key, value in table.items():
        if isinstance(value, dict):
            inner = ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items())
            lines.append(f"{key} = {{ {inner} }}")
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def draw_fit(times: np.ndarray, rt: LognormalFit, path: Path) -> None:
    """Goodness of fit: the empirical CDF with the fitted lognormal's, and a Q-Q plot of
    ``log t`` against the fitted normal's quantiles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    x = np.sort(times)
    n = len(x)
    mu = math.log(rt.median)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    left.step(x, np.arange(1, n + 1) / n, where="post", label=f"observed (n = {n})")
    grid = np.geomspace(x[0] * 0.8, x[-1] * 1.2, 300)
    fitted = stats.norm.cdf((np.log(grid) - mu) / max(rt.sigma, 1e-12))
    left.plot(grid, fitted, label=f"lognormal: median {rt.median:.2f} s, σ {rt.sigma:.3f}")
    left.set_xscale("log")
    left.set_xlabel("decision time (wall clock) [s]")
    left.set_ylabel("share of decisions at most this fast")
    left.set_title(f"CDF (KS distance {rt.ks_statistic:.3f})")
    left.legend(loc="lower right", fontsize=8)
    q = stats.norm.ppf((np.arange(1, n + 1) - 0.5) / n) * rt.sigma + mu
    right.scatter(np.exp(q), x, s=8)
    right.plot([x[0], x[-1]], [x[0], x[-1]], color="grey", lw=1)
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlabel("fitted lognormal quantile [s]")
    right.set_ylabel("observed quantile [s]")
    right.set_title("Q-Q")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def output_names(out: Path) -> dict[str, str]:
    """The files written beside ``out`` (``F.toml``): ``F-empirical.csv``, ``F-fit.json``,
    ``F-fit.png``."""
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    files = (("empirical", "empirical.csv"), ("json", "fit.json"), ("png", "fit.png"))
    return {k: f"{stem}-{v}" for k, v in files}


def fit_operator(paths: Sequence[Path], out: Path, confidence: float = CONFIDENCE,
                 force: bool = False) -> dict:  # fmt: skip
    """Fit the people's decisions in or under ``paths``; write ``out`` (the ``[operator]``
    table) and beside it the files of :func:`output_names`; an existing one is an error
    unless ``force`` (checked before anything is written). Returns the fit's JSON."""
    names = output_names(out)
    for path in (out, *(out.parent / n for n in names.values())):
        check_writable(path, force)
    d = human_decisions(paths)
    times = np.array([r["decision_wall_s"] for r in d.rows], dtype=float)
    good = np.isfinite(times) & (times > 0)
    people: dict[str, list[float]] = {}
    for r, t, ok in zip(d.rows, times, good, strict=True):
        if ok:
            people.setdefault(str(r["operator"]), []).append(float(t))
    if good.sum() < 2:
        where = ", ".join(map(str, paths))
        found = f"{int(good.sum())} human decision(s) with a decision time"
        raise InputError(f"{where}: {found} (practice runs left out: {len(d.practice)}): "
                         "at least 2 needed")  # fmt: skip
    times = times[good]
    rt = fit_lognormal(times, confidence)
    choice = choice_behaviour(d)
    table = operator_table(rt, choice)
    write_text(out.parent / names["empirical"],
               EMPIRICAL_HEADER + "\n" + "".join(f"{float(t)!r}\n" for t in times))  # fmt: skip
    draw_fit(times, rt, out.parent / names["png"])
    report = {
        "schema": 1,
        "runs": d.runs,
        "practice_runs_left_out": d.practice,
        "timeouts_left_out": d.timeouts,
        "response_time": {**asdict(rt), "source": "decision_wall_s"},
        "people": {
            name: {"n": len(ts), "median_s": round(float(np.median(ts)), 3)}
            for name, ts in sorted(people.items())
        },
        "choice": choice,
        "operator": table,
        "files": names,
    }
    write_json(out.parent / names["json"], report)
    write_text(out, fit_text(table, rt, choice, d, names))
    return report
