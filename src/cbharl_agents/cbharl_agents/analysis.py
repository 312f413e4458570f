"""The statistics of the experiment: Table 4's rows, windowed t-tests of the curves, and the paper's claims.

Student's two-sample t-test (pooled variance, ``scipy.stats.ttest_ind``) on
per-session rates; see :mod:`cbharl_agents.experiment` for what is compared and
why. Every function takes the merged per-trial arrays
(:func:`cbharl_agents.workers.merge_results`) and returns plain data.

Pure Python + numpy + scipy; no rclpy.
"""

from __future__ import annotations

import math

import numpy as np

from cbharl_agents.protocol import BASELINES, LEARNING, PRIMARY_READING, READING_LETTER, READINGS, ExperimentConfig
from cbharl_sim.vocabulary import Outcome

#: Table 4 of the paper (percent); to-goal = goal + close. The paper has no timeout
#: column and no random or rule rows.
PAPER_TABLE4 = {
    "cbr": {"goal": 35, "close": 5, "to_goal": 40, "blocked": 38, "out": 22},
    "q": {"goal": 2, "close": 2, "to_goal": 4, "blocked": 22, "out": 74},
    "haql": {"goal": 16, "close": 4, "to_goal": 20, "blocked": 20, "out": 60},
    "cbhaql": {"goal": 40, "close": 7, "to_goal": 47, "blocked": 36, "out": 17},
}
PAPER_HORIZON = 300  # "CB-HAQL is better than HAQL and Q-learning until the 300th trial"
METRICS = ("goal", "close", "to_goal", "blocked", "out", "timeout")
#: The outcomes each metric counts.
METRIC_OUTCOMES = {
    "goal": (Outcome.GOAL,),
    "close": (Outcome.CLOSE,),
    "to_goal": (Outcome.GOAL, Outcome.CLOSE),
    "blocked": (Outcome.BLOCK,),
    "out": (Outcome.OUT,),
    "timeout": (Outcome.TIMEOUT,),
}
#: The windowed t-test comparisons (first better than second).
COMPARISONS = (("cbhaql", "haql"), ("cbhaql", "q"), ("haql", "q"), ("cbhaql_wrong", "haql"), ("cbhaql_wrong", "q"))
#: Where the paper's wrong-case claim is read: "the agent will learn the optimal solution anyway, by using the
#: RL component" is about what Q learns (off-policy), so the greedy reading; beside it, the training curves.
WRONG_CASES_READING = "greedy"


def rate(outcomes: np.ndarray, metric: str) -> np.ndarray:
    """Per-row share (0..1) of trials counted by ``metric``; -1 entries (no trial) are left out."""
    outcomes = np.asarray(outcomes)
    played = outcomes >= 0
    hit = np.isin(outcomes, [int(o) for o in METRIC_OUTCOMES[metric]])
    return hit.sum(axis=-1) / np.maximum(played.sum(axis=-1), 1)


def window_rates(hits: np.ndarray, window: int) -> np.ndarray:
    """Per-session mean of ``hits`` (S, T) in non-overlapping windows: ``(S, T // window)``."""
    hits = np.asarray(hits, dtype=float)
    n = hits.shape[1] // window
    return hits[:, : n * window].reshape(hits.shape[0], n, window).mean(axis=2)


def ttest(a: np.ndarray, b: np.ndarray, alternative: str = "greater") -> tuple[float, float]:
    """Student's two-sample t-test (pooled variance) of ``a`` against ``b`` along axis 0: (t, p).

    ``alternative``: "greater" (a > b), "less" or "two-sided". NaN where both
    samples have zero variance (no test).
    """
    import warnings

    from scipy import stats

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = stats.ttest_ind(np.asarray(a, float), np.asarray(b, float), axis=0, equal_var=True, alternative=alternative)
    return result.statistic, result.pvalue


def window_ttests(a_hits: np.ndarray, b_hits: np.ndarray, window: int, alpha: float, alternative: str = "greater") -> dict:
    """The windowed t-tests of two sets of per-trial 0/1 curves ``(S, T)``: per window start, end, means, t, p, significant.

    ``significant`` reads "a better than b" at level ``alpha`` (for a two-sided
    test: significant and a's mean the higher).
    """
    wa, wb = window_rates(a_hits, window), window_rates(b_hits, window)
    t, p = ttest(wa, wb, alternative)
    t, p = np.atleast_1d(t), np.atleast_1d(p)
    starts = np.arange(wa.shape[1]) * window
    return {
        "start": starts,
        "end": starts + window,
        "mean_a": wa.mean(axis=0),
        "mean_b": wb.mean(axis=0),
        "t": t,
        "p": p,
        # "a better than b": with a two-sided test, only the windows where a's mean is the higher one.
        "significant": (np.nan_to_num(p, nan=1.0) < alpha)
        & ((wa.mean(axis=0) > wb.mean(axis=0)) | (alternative != "two-sided")),
    }


def first_run(significant: np.ndarray) -> tuple[int, int] | None:
    """(first, last) window index of the first run of consecutive True, or None."""
    idx = np.flatnonzero(significant)
    if not len(idx):
        return None
    first = last = int(idx[0])
    while last + 1 < len(significant) and significant[last + 1]:
        last += 1
    return first, last


def _scipy_alternative(config: ExperimentConfig) -> str:
    return "greater" if config.alternative == "one-sided" else "two-sided"


def table4(raw: dict, config: ExperimentConfig) -> dict:
    """Per reading, per approach: mean % and standard error across sessions of each metric, and the trials."""
    out = {}
    for reading in READINGS:
        rows = {}
        for a in config.algorithm_list():
            rows[a] = _row(raw["learning"][a][reading]["outcome"])
        for b in BASELINES:
            rows[b] = _row(raw["baselines"][b]["outcome"])
        out[reading] = rows
    return out


def _row(outcomes: np.ndarray) -> dict:
    outcomes = np.asarray(outcomes)
    outcomes = outcomes[(outcomes >= 0).any(axis=1)]  # sessions that played (a baseline may skip some)
    played = outcomes >= 0
    row = {"trials": int(played.sum()), "sessions": int(outcomes.shape[0])}
    for m in METRICS:
        per_session = rate(outcomes, m) * 100
        hits = np.isin(outcomes, [int(o) for o in METRIC_OUTCOMES[m]]) & played
        row[m] = 100.0 * hits.sum() / max(played.sum(), 1)  # pooled over all trials
        row[m + "_se"] = float(per_session.std(ddof=1) / math.sqrt(len(per_session))) if len(per_session) > 1 else float("nan")
    return row


def curve_tests(raw: dict, config: ExperimentConfig) -> dict:
    """The windowed t-tests of the goal curves, for each comparison whose algorithms ran."""
    algorithms = config.algorithm_list()
    return {f"{a}_vs_{b}": goal_curve_test(raw, config, a, b) for a, b in COMPARISONS if a in algorithms and b in algorithms}


def goal_curve_test(raw: dict, config: ExperimentConfig, a: str, b: str) -> dict:
    """The windowed t-tests of learner ``a``'s training goal curve against ``b``'s, with their first significant run."""
    hits = lambda name: raw["learning"][name]["train"]["outcome"] == Outcome.GOAL  # noqa: E731
    res = window_ttests(hits(a), hits(b), config.window, config.alpha, _scipy_alternative(config))
    run = first_run(res["significant"])
    res["first_run"] = None if run is None else {"start": int(res["start"][run[0]]), "end": int(res["end"][run[1]])}
    return res


def difference_tests(raw: dict, config: ExperimentConfig) -> dict:
    """t-tests of Table 4 differences on per-session rates: per reading, pair and metric, both one-sided p and two-sided."""
    algorithms = config.algorithm_list()
    pairs = [(a, b) for a, b in COMPARISONS if a in algorithms and b in algorithms]
    pairs += [(a, "cbr") for a in algorithms]
    out = {}
    for reading in READINGS:

        def per_session(name: str, metric: str) -> np.ndarray:
            source = raw["learning"][name][reading] if name in LEARNING else raw["baselines"][name]
            outcomes = source["outcome"]
            return rate(outcomes[(outcomes >= 0).any(axis=1)], metric) * 100

        out[reading] = {}
        for a, b in pairs:
            for m in METRICS[:-1]:
                xa, xb = per_session(a, m), per_session(b, m)
                t, p_greater = ttest(xa, xb, "greater")
                _, p_less = ttest(xa, xb, "less")
                _, p_two = ttest(xa, xb, "two-sided")
                out[reading][f"{a}_vs_{b}:{m}"] = {
                    "a": a, "b": b, "metric": m, "mean_a": float(xa.mean()), "mean_b": float(xb.mean()),
                    "t": float(t), "p_greater": float(p_greater), "p_less": float(p_less), "p_two_sided": float(p_two),
                }  # fmt: skip
    return out


def check_claims(raw: dict, config: ExperimentConfig, table: dict, curves: dict, diffs: dict) -> list[dict]:
    """The paper's claims, each with holds (True/False/None if not checkable), the reading and the numbers."""
    algorithms = set(config.algorithm_list())
    claims = []

    def p(reading: str, key: str, field: str) -> float:
        return diffs[reading].get(key, {}).get(field, float("nan"))

    for reading in READINGS:
        rows = table[reading]
        tag = f" [{READING_LETTER[reading]}: {reading}{' (primary)' if reading == PRIMARY_READING else ''}]"
        if {"q", "haql", "cbhaql"} <= algorithms:
            g = {a: rows[a]["goal"] for a in ("cbhaql", "haql", "q")}
            claims.append({
                "claim": "CB-HAQL > HAQL > Q-learning in goals" + tag, "reading": reading,
                "holds": bool(g["cbhaql"] > g["haql"] > g["q"]),
                "detail": f"goal % CB-HAQL {g['cbhaql']:.1f}, HAQL {g['haql']:.1f}, Q {g['q']:.1f} "
                          f"(paper 40, 16, 2); one-sided p CB-HAQL>HAQL {p(reading, 'cbhaql_vs_haql:goal', 'p_greater'):.3g}, "
                          f"HAQL>Q {p(reading, 'haql_vs_q:goal', 'p_greater'):.3g}",
            })  # fmt: skip
            o = {a: rows[a]["out"] for a in ("q", "haql", "cbhaql")}
            claims.append({
                "claim": "Q-learning has the most balls out" + tag, "reading": reading,
                "holds": bool(o["q"] > o["haql"] and o["q"] > o["cbhaql"]),
                "detail": f"out % Q {o['q']:.1f}, HAQL {o['haql']:.1f}, CB-HAQL {o['cbhaql']:.1f} (paper 74, 60, 17); "
                          f"one-sided p Q>HAQL {p(reading, 'haql_vs_q:out', 'p_less'):.3g}, "
                          f"Q>CB-HAQL {p(reading, 'cbhaql_vs_q:out', 'p_less'):.3g}",
            })  # fmt: skip
        if "cbhaql" in algorithms:
            c, b = rows["cbhaql"]["goal"], rows["cbr"]["goal"]
            claims.append({
                "claim": "CB-HAQL at least as good as CBR alone in goals" + tag, "reading": reading,
                "holds": bool(c >= b),
                "detail": f"goal % CB-HAQL {c:.1f}, CBR {b:.1f} (paper 40, 35); "
                          f"one-sided p CBR>CB-HAQL {p(reading, 'cbhaql_vs_cbr:goal', 'p_less'):.3g}",
            })  # fmt: skip
    if "cbhaql_vs_haql" in curves:
        res = curves["cbhaql_vs_haql"]
        early = bool(res["significant"][0]) if len(res["significant"]) else False
        hits = {a: raw["learning"][a]["train"]["outcome"] == Outcome.GOAL for a in ("cbhaql", "haql")}
        half = config.trials // 2
        late_a, late_b = (hits[a][:, half:].mean(axis=1) * 100 for a in ("cbhaql", "haql"))
        _, p_late = ttest(late_a, late_b, "two-sided")
        p_late = float(p_late)
        late_ok = not (p_late < config.alpha)
        run = res["first_run"]
        horizon = "none" if run is None else f"trials {run['start']}-{run['end']}"
        claims.append({
            "claim": "CB-HAQL better than HAQL early and comparable late [training curves]", "reading": "train",
            "holds": bool(early and late_ok),
            "detail": f"first {config.window}-trial window significant: {'yes' if early else 'no'} "
                      f"(p {float(np.nan_to_num(res['p'][0], nan=1.0)) if len(res['p']) else float('nan'):.3g}); "
                      f"first significant run: {horizon} (paper: up to trial {PAPER_HORIZON}); "
                      f"second half of training goal % CB-HAQL {late_a.mean():.1f}, HAQL {late_b.mean():.1f}, "
                      f"two-sided p {p_late:.3g} ({'comparable' if late_ok else 'different'})",
        })  # fmt: skip
    if {"cbhaql_wrong", "haql"} <= algorithms:
        claims.append(_wrong_cases_claim(raw, config))
    if {"cbhaql_wrong", "haql", "q"} <= algorithms:
        claims.append(_wrong_cases_learned_claim(table, diffs, config))
    return claims


def _wrong_cases_learned_claim(table: dict, diffs: dict, config: ExperimentConfig) -> dict:
    """Claim 5 where the paper makes it: what Q learns with wrong cases, played greedily, is not significantly
    below what HAQL's and Q-learning's tables learn (two-sided, per-session goal rates)."""
    reading = WRONG_CASES_READING
    rows, tests = table[reading], diffs[reading]
    below = {}
    for other in ("haql", "q"):
        test = tests[f"cbhaql_wrong_vs_{other}:goal"]
        below[other] = test["p_two_sided"] < config.alpha and test["mean_a"] < test["mean_b"]
    return {
        "claim": f"CB-HAQL with wrong cases learns what HAQL and Q-learning learn [{READING_LETTER[reading]}: {reading}]",
        "reading": reading,
        "holds": not any(below.values()),
        "detail": f"goal % wrong cases {rows['cbhaql_wrong']['goal']:.1f}, HAQL {rows['haql']['goal']:.1f}, "
                  f"Q {rows['q']['goal']:.1f}; two-sided p vs HAQL {tests['cbhaql_wrong_vs_haql:goal']['p_two_sided']:.3g}, "
                  f"vs Q {tests['cbhaql_wrong_vs_q:goal']['p_two_sided']:.3g}",
    }  # fmt: skip


def _wrong_cases_claim(raw: dict, config: ExperimentConfig) -> dict:
    """Claim 5: the first trial from which CB-HAQL on wrong cases is never significantly below HAQL (goal curves)."""
    hits = {a: raw["learning"][a]["train"]["outcome"] == Outcome.GOAL for a in ("cbhaql_wrong", "haql")}
    res = window_ttests(hits["cbhaql_wrong"], hits["haql"], config.window, config.alpha, "two-sided")
    below = (np.nan_to_num(res["p"], nan=1.0) < config.alpha) & (res["mean_a"] < res["mean_b"])
    claim = {"claim": "CB-HAQL with wrong cases reaches HAQL's level [training curves]", "reading": "train"}
    if not len(below):
        return claim | {"holds": None, "detail": "no complete window", "reached_at": None}
    reached = None if below[-1] else (int(res["end"][np.flatnonzero(below)[-1]]) if below.any() else 0)
    last = f"last window goal % wrong cases {100 * res['mean_a'][-1]:.1f}, HAQL {100 * res['mean_b'][-1]:.1f}"
    if reached is None:
        detail = f"no: its goal curve is still significantly below HAQL's in the last {config.window}-trial window; {last}"
    else:
        detail = f"from trial {reached} no {config.window}-trial window is significantly below HAQL's (two-sided); {last}"
    return claim | {"holds": reached is not None, "detail": detail, "reached_at": reached}
