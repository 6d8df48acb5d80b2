"""A study's outputs: the sessions CSV, per-subject outcomes, statistics, figures, report.md.

Statistics (scipy.stats), each with an effect size and a 95 % bootstrap CI
(percentile method, 2000 resamples, seeded by the study seed):

- ``paired_t``: two sessions within a group; effect d_z = mean(diff)/sd(diff).
- ``welch_t``: two groups at one session; effect Hedges' g.
- ``mann_whitney``: two groups; effect rank-biserial r = 2U/(n1 n2) - 1.
- ``kruskal``: two or more groups; effect epsilon^2 = (H - k + 1)/(n - k),
  with pairwise Mann-Whitney tests, Holm-corrected.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any  # Any: values of study files and metrics (JSON)

import numpy as np

from game.study.outcomes import flat_metric
from game.study.spec import Statistic, StudySpec, SubjectOutcome

ALPHA = 0.05
BOOTSTRAP = 2000


def with_outcomes(spec: StudySpec, row: Mapping[str, Any]) -> dict[str, Any]:
    """A session row with every session outcome of ``spec``: one the row lacks (a
    spec's outcome added after its sessions ran) is read from the row's metrics."""
    out = dict(row)
    missing = [o for o in spec.session_outcomes if o not in out]
    if missing:
        try:
            metrics = json.loads(str(row.get("metrics_json") or "{}"))
        except ValueError:
            metrics = {}
        for name in missing:
            out[name] = flat_metric(metrics if isinstance(metrics, dict) else {}, name)
    return out


def subject_values(
    spec: StudySpec, rows: Sequence[Mapping[str, Any]]
) -> dict[tuple[str, int], dict[str, float]]:
    """Per subject: each session outcome at each visit (``name@label``), the subject outcomes."""
    by_subject: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        by_subject.setdefault((r["group"], int(r["subject"])), []).append(r)
    out: dict[tuple[str, int], dict[str, float]] = {}
    for key, srows in by_subject.items():
        srows = sorted(srows, key=lambda r: int(r["session"]))
        vals: dict[str, float] = {}
        for r in srows:
            ok = r.get("status") == "complete"
            for name in spec.session_outcomes:
                vals[f"{name}@{r['label']}"] = float(r.get(name, math.nan)) if ok else math.nan
        for so in spec.subject_outcomes:
            vals[so.name] = _subject_outcome(so, srows)
        out[key] = vals
    return out


def _subject_outcome(so: SubjectOutcome, srows: Sequence[Mapping[str, Any]]) -> float:
    def at(label: str) -> float:
        for r in srows:
            if r["label"] == label and r.get("status") == "complete":
                return float(r.get(so.metric, math.nan))
        return math.nan

    if so.rule == "first_session_at_or_below":
        for r in srows:
            v = float(r.get(so.metric, math.nan))
            if r.get("status") == "complete" and math.isfinite(v) and v <= so.threshold:
                return float(r["session"])
        return float(len(srows) + 1)
    if so.rule == "value_at":
        return at(so.at)
    return at(so.to) - at(so.from_)


def _finite(values: Sequence[float]) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    return arr[np.isfinite(arr)]


#: the smallest sample a bootstrap CI is given for: below it a percentile
#: interval is made of a handful of distinct resamples and means nothing
MIN_CI_N = 5
#: a CI is given only when at least this share of the resamples has an effect
#: (a resample of identical values has no spread, and no d_z or g)
MIN_CI_SHARE = 0.9


def _boot_ci(
    rng: np.random.Generator,
    samples: Sequence[np.ndarray],
    effect: Callable[..., float],
    *,
    needs_spread: bool = False,
) -> tuple[tuple[float, float], str]:
    """Percentile bootstrap 95 % CI of ``effect`` and a note when there is none.

    Resamples without spread are dropped when ``needs_spread`` (an effect
    divided by an SD: a resample of identical values has none, and rounding
    would turn it into +-1e15); an interval needs every sample of at least
    :data:`MIN_CI_N` and :data:`MIN_CI_SHARE` of the resamples kept.
    """
    nan = (math.nan, math.nan)
    small = min(s.size for s in samples)
    if small < MIN_CI_N:
        return nan, f"n too small for a bootstrap CI (n = {small} < {MIN_CI_N})"
    draws = []
    for _ in range(BOOTSTRAP):
        resampled = [s[rng.integers(0, s.size, s.size)] for s in samples]
        if needs_spread and any(_no_spread(r) for r in resampled):
            continue
        v = effect(*resampled)
        if math.isfinite(v):
            draws.append(v)
    if len(draws) < MIN_CI_SHARE * BOOTSTRAP:
        kept = 100.0 * len(draws) / BOOTSTRAP
        return nan, f"no CI: only {kept:.0f} % of the resamples have an effect"
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return (float(lo), float(hi)), ""


def _no_spread(x: np.ndarray) -> bool:
    """True when the values are identical up to rounding (no SD to divide by)."""
    if x.size < 2:
        return True
    scale = max(float(np.max(np.abs(x))), 1e-300)
    return float(np.ptp(x)) <= 1e-12 * scale


def _dz(diff: np.ndarray) -> float:
    """Cohen's d_z = mean(diff) / sd(diff) (ddof 1); NaN without spread."""
    if _no_spread(diff):
        return math.nan
    return float(np.mean(diff)) / float(np.std(diff, ddof=1))


def _hedges_g(a: np.ndarray, b: np.ndarray) -> float:
    """Hedges' g of b against a: J * (mean b - mean a) / pooled sd, J = 1 - 3/(4(na+nb) - 9)."""
    na, nb = a.size, b.size
    if na < 2 or nb < 2 or (_no_spread(a) and _no_spread(b)):
        return math.nan
    pooled = math.sqrt(
        ((na - 1) * np.var(a, ddof=1) + (nb - 1) * np.var(b, ddof=1)) / (na + nb - 2)
    )
    if pooled == 0:
        return math.nan
    j = 1.0 - 3.0 / (4.0 * (na + nb) - 9.0)
    return j * float(np.mean(b) - np.mean(a)) / pooled


def _rank_biserial(a: np.ndarray, b: np.ndarray) -> float:
    """r = 2 U_b / (na nb) - 1: +1 when every b is above every a."""
    from scipy.stats import mannwhitneyu

    if a.size == 0 or b.size == 0:
        return math.nan
    u = mannwhitneyu(b, a, alternative="two-sided").statistic
    return 2.0 * float(u) / (a.size * b.size) - 1.0


def _hodges_lehmann(a: np.ndarray, b: np.ndarray) -> float:
    """The Hodges-Lehmann shift of b against a: median of every b_i - a_j."""
    if a.size == 0 or b.size == 0:
        return math.nan
    return float(np.median(np.subtract.outer(b, a)))


def _epsilon2(*groups: np.ndarray) -> float:
    """epsilon^2 = (H - k + 1) / (n - k) of the Kruskal-Wallis H."""
    from scipy.stats import kruskal

    n = sum(g.size for g in groups)
    k = len(groups)
    if n <= k or any(g.size == 0 for g in groups):
        return math.nan
    try:
        h = float(kruskal(*groups).statistic)
    except ValueError:
        return math.nan
    return (h - k + 1) / (n - k)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the input order."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted


def run_statistic(
    st: Statistic,
    spec: StudySpec,
    values: Mapping[tuple[str, int], Mapping[str, float]],
    rng: np.random.Generator,
) -> list[dict[str, Any]]:
    """The rows of one statistic: a paired test gives one row per group it judges,
    Kruskal-Wallis one row and its pairwise Mann-Whitney rows (``pairwise``: True).

    Every row names its groups, its n per group, and what its estimate is in
    words (``estimate_of``: e.g. "Hodges-Lehmann shift, adaptive minus pd").
    """
    from scipy import stats as sps

    subject_level = st.outcome in {s.name for s in spec.subject_outcomes}

    def column(group: str, session: str | None) -> list[float]:
        key = st.outcome if subject_level or session is None else f"{st.outcome}@{session}"
        return [v.get(key, math.nan) for (g, _), v in sorted(values.items()) if g == group]

    rows: list[dict[str, Any]] = []
    if st.test == "paired_t":
        a_lab, b_lab = st.sessions
        for group in st.groups:
            a, b = np.asarray(column(group, a_lab)), np.asarray(column(group, b_lab))
            keep = np.isfinite(a) & np.isfinite(b)
            diff = b[keep] - a[keep]
            row = _row(st, f"{group}: {b_lab} - {a_lab}", (group,), {group: int(keep.sum())})
            row["estimate_of"] = f"mean of {b_lab} minus {a_lab}, {group}"
            row["statistic_name"] = "t"
            if diff.size >= 2 and not _no_spread(diff):
                res = sps.ttest_rel(b[keep], a[keep])
                ci, note = _boot_ci(rng, [diff], _dz, needs_spread=True)
                row.update(
                    statistic=float(res.statistic),
                    p=float(res.pvalue),
                    effect=_dz(diff),
                    effect_name="d_z",
                    ci=ci,
                    ci_note=note,
                    estimate=float(np.mean(diff)),
                )
            elif diff.size >= 2:
                row["ci_note"] = "every difference is the same: no test"
            rows.append(row)
        return rows
    session = st.sessions[0] if st.sessions else None
    samples = [_finite(column(g, session)) for g in st.groups]
    ns = {g: int(x.size) for g, x in zip(st.groups, samples, strict=True)}
    where = f" at {session}" if session and not subject_level else ""
    if st.test in ("welch_t", "mann_whitney"):
        a, b = samples
        g0, g1 = st.groups
        row = _row(st, f"{g1} vs {g0}{where}", (g0, g1), ns)
        if st.test == "welch_t":
            row.update(statistic_name="t", estimate_of=f"difference of means, {g1} minus {g0}")
        else:
            row.update(
                statistic_name="U",
                estimate_of=f"Hodges-Lehmann shift, {g1} minus {g0}",
            )
        if a.size >= 2 and b.size >= 2:
            if st.test == "welch_t":
                if _no_spread(a) and _no_spread(b):
                    row["ci_note"] = "no spread in either group: no test"
                    return [row]
                res = sps.ttest_ind(b, a, equal_var=False)
                eff, name = _hedges_g(a, b), "Hedges g"
                ci, note = _boot_ci(rng, [a, b], _hedges_g, needs_spread=True)
                est = float(np.mean(b) - np.mean(a))
            else:
                res = sps.mannwhitneyu(b, a, alternative="two-sided")
                eff, name = _rank_biserial(a, b), "rank-biserial r"
                ci, note = _boot_ci(rng, [a, b], _rank_biserial)
                est = _hodges_lehmann(a, b)
            row.update(
                statistic=float(res.statistic),
                p=float(res.pvalue),
                effect=eff,
                effect_name=name,
                ci=ci,
                ci_note=note,
                estimate=est,
            )
        return [row]
    # kruskal + pairwise Mann-Whitney (Holm)
    first, last = st.groups[0], st.groups[-1]
    row = _row(st, f"{', '.join(st.groups)}{where}", tuple(st.groups), ns)
    row.update(statistic_name="H", estimate_of=f"difference of medians, {last} minus {first}")
    if all(x.size >= 2 for x in samples):
        try:
            res = sps.kruskal(*samples)
        except ValueError:  # all values identical
            row["ci_note"] = "every value is the same: no test"
        else:
            ci, note = _boot_ci(rng, samples, _epsilon2)
            row.update(
                statistic=float(res.statistic),
                p=float(res.pvalue),
                effect=_epsilon2(*samples),
                effect_name="epsilon^2",
                ci=ci,
                ci_note=note,
                estimate=float(np.median(samples[-1]) - np.median(samples[0])),
            )
    rows.append(row)
    pairs = [(i, j) for i in range(len(samples)) for j in range(i + 1, len(samples))]
    raw, u_stats = [], []
    for i, j in pairs:
        a, b = samples[i], samples[j]
        p = u = math.nan
        if a.size >= 1 and b.size >= 1:
            res = sps.mannwhitneyu(b, a, alternative="two-sided")
            p, u = float(res.pvalue), float(res.statistic)
        raw.append(p)
        u_stats.append(u)
    finite = [p if math.isfinite(p) else 1.0 for p in raw]
    for (i, j), p, u, adj in zip(pairs, raw, u_stats, holm(finite), strict=True):
        gi, gj = st.groups[i], st.groups[j]
        pair = _row(st, f"{gj} vs {gi} (Holm)", (gi, gj), {gi: ns[gi], gj: ns[gj]}, pairwise=True)
        ci, note = _boot_ci(rng, [samples[i], samples[j]], _rank_biserial)
        pair.update(
            test="mann_whitney",
            statistic_name="U",
            statistic=u,
            p=adj if math.isfinite(p) else math.nan,
            effect=_rank_biserial(samples[i], samples[j]),
            effect_name="rank-biserial r",
            ci=ci,
            ci_note=note,
            estimate=_hodges_lehmann(samples[i], samples[j]),
            estimate_of=f"Hodges-Lehmann shift, {gj} minus {gi}",
        )
        rows.append(pair)
    return rows


def _row(
    st: Statistic,
    what: str,
    groups: tuple[str, ...],
    ns: Mapping[str, int],
    *,
    pairwise: bool = False,
) -> dict[str, Any]:
    return {
        "name": st.name,
        "test": st.test,
        "outcome": st.outcome,
        "what": what,
        "groups": list(groups),
        "sessions": list(st.sessions),
        "pairwise": pairwise,
        "n_per_group": dict(ns),
        "n": int(sum(ns.values())),
        "statistic_name": "",
        "statistic": math.nan,
        "p": math.nan,
        "effect": math.nan,
        "effect_name": "",
        "ci": (math.nan, math.nan),
        "ci_note": "",
        "estimate": math.nan,
        "estimate_of": "",
    }


def observed(row: Mapping[str, Any]) -> str:
    """What one row shows: ``increase`` or ``decrease`` (p < 0.05, by the sign of its
    estimate), ``difference`` (p < 0.05, estimate 0), ``no difference`` (p >= 0.05)
    or ``not testable`` (too few finite values)."""
    p, est = row["p"], row["estimate"]
    if not math.isfinite(p):
        return "not testable"
    if p >= ALPHA:
        return "no difference"
    if math.isfinite(est) and est > 0:
        return "increase"
    if math.isfinite(est) and est < 0:
        return "decrease"
    return "difference"


def verdict(expect: str, rows: Sequence[Mapping[str, Any]]) -> tuple[bool, str]:
    """Whether the in-silico result reproduces the source's.

    Judged on the statistic's main rows (one per group a paired test judges;
    never the pairwise rows of Kruskal-Wallis): each must show what the source
    did: ``increase``/``decrease`` a significant estimate of that sign,
    ``difference`` a significant one of either sign, ``no difference`` p >= 0.05.
    """
    main = [r for r in rows if not r.get("pairwise", str(r["what"]).startswith("  "))]
    seen = [observed(r) for r in main]
    if not main or "not testable" in seen:
        return False, "not testable (too few finite values)"
    if expect == "difference":
        ok = all(o in ("increase", "decrease", "difference") for o in seen)
    else:
        ok = all(o == expect for o in seen)
    return ok, "reproduces" if ok else "does not reproduce"


# -- outputs ------------------------------------------------------------------
CSV_FIXED = (
    "group",
    "subject",
    "subject_seed",
    "session",
    "label",
    "protocol",
    "rest_h",
    "duration_s",
    "status",
    "score",
    "latent_skill",
)


def write_csv(spec: StudySpec, rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    extra = [o for o in spec.session_outcomes if o != "score"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*CSV_FIXED, *extra])
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in (*CSV_FIXED, *extra)])


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return "" if v is None else str(v)


def _fmt(v: float, digits: int = 3) -> str:
    if not isinstance(v, int | float) or not math.isfinite(v):
        return "n/a"
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
        return f"{v:.{digits}g}" if abs(v) >= 1e-300 else "0"
    return f"{v:.{digits}g}"


def _ns(r: Mapping[str, Any]) -> str:
    per = r.get("n_per_group") or {}
    return str(r["n"]) if len(per) < 2 else " + ".join(str(v) for v in per.values())


def _effect(r: Mapping[str, Any]) -> str:
    if not r["effect_name"]:
        return r.get("ci_note") or "n/a"
    lo, hi = r["ci"]
    head = f"{r['effect_name']} = {_fmt(r['effect'])}"
    if math.isfinite(lo) and math.isfinite(hi):
        return f"{head} [{_fmt(lo)}, {_fmt(hi)}]"
    return f"{head} ({r.get('ci_note') or 'no CI'})"


def _duration_h(seconds: float) -> str:
    m = int(round(seconds / 60.0))
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{seconds / 60.0:.1f} min"


def _p(v: float) -> str:
    if not math.isfinite(v):
        return "n/a"
    return "< 0.001" if v < 1e-3 else f"{v:.3f}"


def figures(spec: StudySpec, rows: Sequence[Mapping[str, Any]], out: Path) -> list[str]:
    """Learning curves per group (median with 25-75 and 10-90 percentile bands) per outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [v.label for v in spec.schedule]
    names = []
    for outcome in spec.session_outcomes:
        fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
        x = np.arange(1, len(labels) + 1)
        for gi, group in enumerate(spec.groups):
            grid = np.full((0, len(labels)), np.nan)
            per: dict[int, list[float]] = {}
            for r in rows:
                if r["group"] == group.name and r.get("status") == "complete":
                    per.setdefault(int(r["subject"]), [math.nan] * len(labels))[
                        int(r["session"]) - 1
                    ] = float(r.get(outcome, math.nan))
            if per:
                grid = np.array(list(per.values()), dtype=float)
            if grid.size == 0 or not np.isfinite(grid).any():
                continue
            colour = f"C{gi}"
            with np.errstate(all="ignore"):
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    q10, q25, q50, q75, q90 = np.nanpercentile(grid, [10, 25, 50, 75, 90], axis=0)
            ax.fill_between(x, q10, q90, color=colour, alpha=0.12, linewidth=0)
            ax.fill_between(x, q25, q75, color=colour, alpha=0.25, linewidth=0)
            ax.plot(x, q50, "-o", color=colour, label=f"{group.name} (n={grid.shape[0]})", ms=4)
        ax.set_xticks(x, labels, rotation=30 if len(labels) > 6 else 0)
        ax.set_xlabel("session")
        ax.set_ylabel(outcome)
        ax.set_title(f"{spec.name}: {outcome} (median, 25-75 % and 10-90 % bands)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"fig_{outcome.replace('.', '_')}.png"
        fig.savefig(out / name)
        plt.close(fig)
        names.append(name)
    return names


def write_outputs(
    spec: StudySpec,
    rows: Sequence[Mapping[str, Any]],
    out: Path,
    *,
    n_per_group: int,
    duration_scale: float,
    runs: Sequence[Mapping[str, Any]] = (),
    subjects_planned: int | None = None,
) -> dict[str, Any]:
    """Write sessions.csv, subjects.csv, the figures, report.md and results.json.

    ``subjects_planned``: the design's subject count when ``rows`` hold fewer
    (a report of a study stopped part way says so at its top).

    ``runs``: the runs that made the sessions (workers, wall time), as the
    study file keeps them. Returns a summary (also what the CLI prints).
    """
    rows = [with_outcomes(spec, r) for r in rows]
    write_csv(spec, rows, out / "sessions.csv")
    values = subject_values(spec, rows)
    rng = np.random.default_rng(spec.seed)
    stat_rows = {st.name: run_statistic(st, spec, values, rng) for st in spec.statistics}
    figs = figures(spec, rows, out)
    with (out / "subjects.csv").open("w", newline="", encoding="utf-8") as fh:
        cols = sorted({k for v in values.values() for k in v})
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["group", "subject", *cols])
        for (g, i), v in sorted(values.items()):
            w.writerow([g, i, *(_cell(v.get(c, math.nan)) for c in cols)])
    planned = len(values) if subjects_planned is None else subjects_planned
    report = _report(
        spec, rows, values, stat_rows, figs, n_per_group, duration_scale, runs, planned
    )
    (out / "report.md").write_text(report, encoding="utf-8")
    results = results_json(
        spec, rows, stat_rows, n_per_group=n_per_group, duration_scale=duration_scale, runs=runs
    )
    results["subjects"] = len(values)
    results["subjects_planned"] = planned
    results["full_design"] = results["full_design"] and len(values) == planned
    (out / "results.json").write_text(
        json.dumps(results, indent=1, allow_nan=False) + "\n", encoding="utf-8"
    )
    return {
        "sessions": len(rows),
        "subjects": len(values),
        "statistics": {
            k: [
                {kk: (list(vv) if isinstance(vv, tuple) else vv) for kk, vv in r.items()} for r in v
            ]
            for k, v in stat_rows.items()
        },
        "verdicts": {
            p.statistic: verdict(p.expect, stat_rows[p.statistic])[1] for p in spec.published
        },
        "figures": figs,
    }


def _num(v: Any) -> float | None:
    """A JSON number: NaN and infinities become null."""
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def results_json(
    spec: StudySpec,
    rows: Sequence[Mapping[str, Any]],
    stat_rows: Mapping[str, list[dict[str, Any]]],
    *,
    n_per_group: int,
    duration_scale: float,
    runs: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """results.json: the design as run, every statistic's rows, every published row.

    Per statistic row: name, test, outcome, groups, sessions, n (per group and in
    all), statistic, p, estimate with its direction in words, and the effect size
    with its CI (null with a note when there is none). Per published row: the
    source's result, what was expected, what was observed, the verdict. Values
    that are not finite are null.
    """
    statistics = []
    for st in spec.statistics:
        out_rows = []
        for r in stat_rows[st.name]:
            lo, hi = r["ci"]
            out_rows.append(
                {
                    "comparison": str(r["what"]).strip(),
                    "test": r["test"],
                    "groups": list(r["groups"]),
                    "sessions": list(r["sessions"]),
                    "pairwise": bool(r["pairwise"]),
                    "n": r["n"],
                    "n_per_group": dict(r["n_per_group"]),
                    "statistic_name": r["statistic_name"],
                    "statistic": _num(r["statistic"]),
                    "p": _num(r["p"]),
                    "estimate": _num(r["estimate"]),
                    "estimate_of": r["estimate_of"],
                    "observed": observed(r),
                    "effect": {
                        "name": r["effect_name"] or None,
                        "value": _num(r["effect"]),
                        "ci95": [_num(lo), _num(hi)]
                        if _num(lo) is not None and _num(hi) is not None
                        else None,
                        "ci_note": r["ci_note"] or None,
                    },
                }
            )
        statistics.append(
            {
                "name": st.name,
                "test": st.test,
                "outcome": st.outcome,
                "groups": list(st.groups),
                "sessions": list(st.sessions),
                "direction": st.direction(),
                "rows": out_rows,
            }
        )
    published = []
    for pub in spec.published:
        ok, word = verdict(pub.expect, stat_rows[pub.statistic])
        main = [r for r in stat_rows[pub.statistic] if not r["pairwise"]]
        published.append(
            {
                "statistic": pub.statistic,
                "source": pub.source,
                "direction": pub.direction,
                "expected": pub.expect,
                "observed": "; ".join(f"{str(r['what']).strip()}: {observed(r)}" for r in main),
                "reproduces": ok,
                "verdict": word,
            }
        )
    return {
        "study": spec.name,
        "game": spec.game,
        "spec": spec.path_name,
        "sha256": spec.digest,
        "seed": spec.seed,
        "n_per_group": n_per_group,
        "spec_n_per_group": spec.n_per_group,
        "duration_scale": duration_scale,
        "full_design": n_per_group == spec.n_per_group and duration_scale == 1.0,
        "groups": [g.name for g in spec.groups],
        "sessions": len(rows),
        "incomplete_sessions": sum(1 for r in rows if r.get("status") != "complete"),
        "runs": [dict(r) for r in runs],
        "alpha": ALPHA,
        "bootstrap_resamples": BOOTSTRAP,
        "statistics": statistics,
        "published": published,
    }


def _report(
    spec: StudySpec,
    rows: Sequence[Mapping[str, Any]],
    values: Mapping[tuple[str, int], Mapping[str, float]],
    stat_rows: Mapping[str, list[dict[str, Any]]],
    figs: Sequence[str],
    n_per_group: int,
    duration_scale: float,
    runs: Sequence[Mapping[str, Any]] = (),
    planned: int | None = None,
) -> str:
    lines = [f"# In-silico study: {spec.name}", ""]
    if spec.description:
        lines += [spec.description, ""]
    quick = n_per_group != spec.n_per_group or duration_scale != 1.0
    lines += [
        f"- game: `{spec.game}`; spec `{spec.path_name}` (sha256 {spec.digest[:12] or 'n/a'})",
        f"- study seed {spec.seed}; {n_per_group} subjects per group "
        f"(spec: {spec.n_per_group}); duration scale {duration_scale:g}",
        f"- groups: {', '.join(g.name for g in spec.groups)}; "
        f"{len(spec.schedule)} sessions per subject",
    ]
    if runs:
        wall = sum(float(r.get("wall_s", 0.0)) for r in runs)
        workers = sorted({int(r.get("workers", 0)) for r in runs})
        lines.append(
            f"- run time {_duration_h(wall)} on {'/'.join(map(str, workers))} Dask worker(s)"
            f" in {len(runs)} run(s)"
        )
    aborted = sum(1 for r in rows if r.get("status") != "complete")
    if aborted:
        lines.append(f"- {aborted} session(s) did not complete and are left out of every statistic")
    if planned is not None and len(values) < planned:
        lines += [
            "",
            f"**Part way**: {len(values)} of the {planned} subjects have finished; the "
            "statistics are of those (`--resume` runs the rest).",
        ]
    if quick:
        lines += [
            "",
            f"**Quick look**: run with `--subjects {n_per_group}` and `--duration-scale "
            f"{duration_scale:g}`, not the spec's full design; its statistics are not the study's.",
        ]
        if duration_scale != 1.0:
            kept = [f"{v.label} ({v.unscaled_s:g} s)" for v in spec.schedule if v.unscaled_s]
            lines += [
                "",
                "Sessions are scaled, the rests between them are the design's (forgetting "
                "is a fraction of what was learned per hour of rest, so scaled rests would "
                "remove most of it)"
                + (f"; kept whole at the start of {', '.join(kept)}" if kept else "")
                + ".",
            ]
    lines += ["", "## Sessions (median [25-75 %])", ""]
    header = "| outcome | group | " + " | ".join(v.label for v in spec.schedule) + " |"
    lines += [header, "|" + "---|" * (2 + len(spec.schedule))]
    for outcome in spec.session_outcomes:
        for g in spec.groups:
            cells = []
            for v in spec.schedule:
                col = _finite(
                    [
                        vals.get(f"{outcome}@{v.label}", math.nan)
                        for (gg, _), vals in values.items()
                        if gg == g.name
                    ]
                )
                if col.size:
                    q25, q50, q75 = np.percentile(col, [25, 50, 75])
                    cells.append(f"{_fmt(q50)} [{_fmt(q25)}, {_fmt(q75)}]")
                else:
                    cells.append("n/a")
            lines.append(f"| {outcome} | {g.name} | " + " | ".join(cells) + " |")
    if spec.subject_outcomes:
        lines += ["", "## Per-subject outcomes (median [25-75 %])", ""]
        lines += [
            "| outcome | " + " | ".join(g.name for g in spec.groups) + " |",
            "|" + "---|" * (1 + len(spec.groups)),
        ]
        for so in spec.subject_outcomes:
            cells = []
            for g in spec.groups:
                col = _finite(
                    [v.get(so.name, math.nan) for (gg, _), v in values.items() if gg == g.name]
                )
                if col.size:
                    q25, q50, q75 = np.percentile(col, [25, 50, 75])
                    cells.append(f"{_fmt(q50)} [{_fmt(q25)}, {_fmt(q75)}]")
                else:
                    cells.append("n/a")
            lines.append(f"| {so.name} ({so.rule} {so.metric}) | " + " | ".join(cells) + " |")
    if stat_rows:
        lines += ["", "## Statistics", ""]
        lines += [
            "| statistic | test | comparison | n | statistic | p | estimate | effect [95 % CI] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, srows in stat_rows.items():
            for r in srows:
                lines.append(
                    f"| {name} | {r['test']} | {r['what'].strip()} | {_ns(r)} | "
                    f"{r['statistic_name'] or 'statistic'} = {_fmt(r['statistic'])} | "
                    f"{_p(r['p'])} | {_fmt(r['estimate'])} ({r['estimate_of'] or 'n/a'}) | "
                    f"{_effect(r)} |"
                )
    if spec.published:
        lines += ["", "## Beside the source", ""]
        lines += [
            "| statistic | the source | expected | observed | verdict |",
            "|---|---|---|---|---|",
        ]
        for pub in spec.published:
            ok, word = verdict(pub.expect, stat_rows[pub.statistic])
            main = [r for r in stat_rows[pub.statistic] if not r["pairwise"]]
            got = "; ".join(
                f"{r['what'].strip()}: {observed(r)} (p {_p(r['p'])}, {r['estimate_of']} "
                f"{_fmt(r['estimate'])})"
                for r in main
            )
            lines.append(
                f"| {pub.statistic} | {pub.source} | {pub.expect} ({pub.direction}) | {got} "
                f"| **{word}** |"
            )
        lines.append("")
        bad = [
            p.statistic for p in spec.published if not verdict(p.expect, stat_rows[p.statistic])[0]
        ]
        if bad:
            lines.append(
                f"The in-silico result does **not** reproduce the source for: {', '.join(bad)}."
            )
        else:
            lines.append("The in-silico result reproduces every published comparison listed.")
    if figs:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    lines.append("")
    return "\n".join(lines)
