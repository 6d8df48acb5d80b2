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
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any  # Any: values of study files and metrics (JSON)

import numpy as np

from game.study.spec import Statistic, StudySpec, SubjectOutcome

ALPHA = 0.05
BOOTSTRAP = 2000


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


def _boot_ci(
    rng: np.random.Generator, samples: Sequence[np.ndarray], effect: Callable[..., float]
) -> tuple[float, float]:
    draws = []
    for _ in range(BOOTSTRAP):
        resampled = [s[rng.integers(0, s.size, s.size)] for s in samples]
        v = effect(*resampled)
        if math.isfinite(v):
            draws.append(v)
    if len(draws) < BOOTSTRAP // 2:
        return (math.nan, math.nan)
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return (float(lo), float(hi))


def _dz(diff: np.ndarray) -> float:
    sd = float(np.std(diff, ddof=1)) if diff.size > 1 else 0.0
    return float(np.mean(diff)) / sd if sd > 0 else math.nan


def _hedges_g(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = a.size, b.size
    if na < 2 or nb < 2:
        return math.nan
    pooled = math.sqrt(
        ((na - 1) * np.var(a, ddof=1) + (nb - 1) * np.var(b, ddof=1)) / (na + nb - 2)
    )
    if pooled == 0:
        return math.nan
    j = 1.0 - 3.0 / (4.0 * (na + nb) - 9.0)
    return j * float(np.mean(b) - np.mean(a)) / pooled


def _rank_biserial(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import mannwhitneyu

    if a.size == 0 or b.size == 0:
        return math.nan
    u = mannwhitneyu(b, a, alternative="two-sided").statistic
    return 2.0 * float(u) / (a.size * b.size) - 1.0


def _epsilon2(*groups: np.ndarray) -> float:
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
    """The rows of one statistic (a paired test gives one row per group)."""
    from scipy import stats as sps

    subject_level = st.outcome in {s.name for s in spec.subject_outcomes}

    def column(group: str, session: str | None) -> list[float]:
        key = st.outcome if subject_level or session is None else f"{st.outcome}@{session}"
        return [v.get(key, math.nan) for (g, _), v in sorted(values.items()) if g == group]

    rows: list[dict[str, Any]] = []
    if st.test == "paired_t":
        a_lab, b_lab = st.sessions
        for group in st.groups or [g.name for g in spec.groups]:
            a, b = np.asarray(column(group, a_lab)), np.asarray(column(group, b_lab))
            keep = np.isfinite(a) & np.isfinite(b)
            diff = b[keep] - a[keep]
            row = _row(st, f"{group}: {b_lab} - {a_lab}", int(keep.sum()))
            if diff.size >= 2 and np.std(diff) > 0:
                res = sps.ttest_rel(b[keep], a[keep])
                row.update(
                    statistic=float(res.statistic),
                    p=float(res.pvalue),
                    effect=_dz(diff),
                    effect_name="d_z",
                    ci=_boot_ci(rng, [diff], _dz),
                    estimate=float(np.mean(diff)),
                )
            rows.append(row)
        return rows
    session = st.sessions[0] if st.sessions else None
    samples = [_finite(column(g, session)) for g in st.groups]
    n = sum(s.size for s in samples)
    where = f" at {session}" if session and not subject_level else ""
    if st.test in ("welch_t", "mann_whitney"):
        a, b = samples
        row = _row(st, f"{st.groups[1]} vs {st.groups[0]}{where}", n)
        if a.size >= 2 and b.size >= 2:
            if st.test == "welch_t":
                res = sps.ttest_ind(b, a, equal_var=False)
                eff, name, fn = _hedges_g(a, b), "Hedges g", _hedges_g
            else:
                res = sps.mannwhitneyu(b, a, alternative="two-sided")
                eff, name, fn = _rank_biserial(a, b), "rank-biserial r", _rank_biserial
            row.update(
                statistic=float(res.statistic),
                p=float(res.pvalue),
                effect=eff,
                effect_name=name,
                ci=_boot_ci(rng, [a, b], fn),
                estimate=float(np.median(b) - np.median(a)),
            )
        return [row]
    # kruskal + pairwise Mann-Whitney (Holm)
    row = _row(st, f"{', '.join(st.groups)}{where}", n)
    if all(s.size >= 2 for s in samples):
        try:
            res = sps.kruskal(*samples)
            row.update(
                statistic=float(res.statistic),
                p=float(res.pvalue),
                effect=_epsilon2(*samples),
                effect_name="epsilon^2",
                ci=_boot_ci(rng, samples, _epsilon2),
            )
        except ValueError:  # all values identical
            pass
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
        pair = _row(
            st, f"  {st.groups[j]} vs {st.groups[i]} (Holm)", samples[i].size + samples[j].size
        )
        pair.update(
            test="mann_whitney",
            statistic=u,
            p=adj if math.isfinite(p) else math.nan,
            effect=_rank_biserial(samples[i], samples[j]),
            effect_name="rank-biserial r",
            ci=_boot_ci(rng, [samples[i], samples[j]], _rank_biserial),
            estimate=float(np.median(samples[j]) - np.median(samples[i]))
            if samples[i].size and samples[j].size
            else math.nan,
        )
        rows.append(pair)
    return rows


def _row(st: Statistic, what: str, n: int) -> dict[str, Any]:
    return {
        "name": st.name,
        "test": st.test,
        "outcome": st.outcome,
        "what": what,
        "n": n,
        "statistic": math.nan,
        "p": math.nan,
        "effect": math.nan,
        "effect_name": "",
        "ci": (math.nan, math.nan),
        "estimate": math.nan,
    }


def verdict(expect: str, rows: Sequence[Mapping[str, Any]]) -> tuple[bool, str]:
    """Whether the in-silico result reproduces the source's (direction and p < 0.05)."""
    main = [r for r in rows if not str(r["what"]).startswith("  ")]
    if not main or not all(math.isfinite(r["p"]) for r in main):
        return False, "not testable (too few finite values)"
    sig = all(r["p"] < ALPHA for r in main)
    if expect == "no difference":
        ok = all(r["p"] >= ALPHA for r in main)
    elif expect == "difference":
        ok = sig
    else:
        sign = 1.0 if expect == "increase" else -1.0
        ok = sig and all(sign * r["estimate"] > 0 for r in main if math.isfinite(r["estimate"]))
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
) -> dict[str, Any]:
    """Write sessions.csv, subjects.csv, the figures and report.md; return a summary."""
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
    report = _report(spec, rows, values, stat_rows, figs, n_per_group, duration_scale)
    (out / "report.md").write_text(report, encoding="utf-8")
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


def _report(
    spec: StudySpec,
    rows: Sequence[Mapping[str, Any]],
    values: Mapping[tuple[str, int], Mapping[str, float]],
    stat_rows: Mapping[str, list[dict[str, Any]]],
    figs: Sequence[str],
    n_per_group: int,
    duration_scale: float,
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
    aborted = sum(1 for r in rows if r.get("status") != "complete")
    if aborted:
        lines.append(f"- {aborted} session(s) did not complete and are left out of every statistic")
    if quick:
        lines += [
            "",
            f"**Quick look**: run with `--subjects {n_per_group}` and `--duration-scale "
            f"{duration_scale:g}`, not the spec's full design; its statistics are not the study's.",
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
            "| statistic | test | comparison | n | statistic | p | effect [95 % CI] |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, srows in stat_rows.items():
            for r in srows:
                lo, hi = r["ci"]
                eff = (
                    f"{r['effect_name']} = {_fmt(r['effect'])} [{_fmt(lo)}, {_fmt(hi)}]"
                    if r["effect_name"]
                    else "n/a"
                )
                lines.append(
                    f"| {name} | {r['test']} | {r['what'].strip()} | {r['n']} | "
                    f"{_fmt(r['statistic'])} | {_p(r['p'])} | {eff} |"
                )
    if spec.published:
        lines += ["", "## Beside the source", ""]
        lines += ["| statistic | the source | expected | in silico |", "|---|---|---|---|"]
        for pub in spec.published:
            ok, word = verdict(pub.expect, stat_rows[pub.statistic])
            main = [r for r in stat_rows[pub.statistic] if not str(r["what"]).startswith("  ")]
            got = "; ".join(
                f"{r['what'].strip()}: p {_p(r['p'])}, estimate {_fmt(r['estimate'])}" for r in main
            )
            lines.append(f"| {pub.statistic} | {pub.source} | {pub.expect} | {word}: {got} |")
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
