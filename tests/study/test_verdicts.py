"""Verdicts that can come out either way: synthetic cohorts of known truth for every test.

Each test kind the spec supports gets three cohorts: an effect planted in the
expected direction (reproduces), the same effect the other way (does not) and
a null (does not). The statistics are checked against scipy called directly
and against effect sizes computed here by hand.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from scipy import stats as sps

from game.study.report import (
    BOOTSTRAP,
    MIN_CI_N,
    observed,
    run_statistic,
    verdict,
    write_outputs,
)
from game.study.spec import StudySpecError, parse_spec

N = 20  # subjects per group

BASE = """
[study]
name = "synthetic"
game = "tunnels"
seed = 5
[cohort]
n_per_group = 20
[[groups]]
name = "a"
[[groups]]
name = "b"
[[groups]]
name = "c"
[[schedule]]
label = "pre"
minutes = 1
day = 1
[[schedule]]
label = "post"
minutes = 1
day = 2
[outcomes]
session = ["score"]
subject = [{ name = "gain", rule = "change", metric = "score", from = "pre", to = "post" }]
"""

STATS = {
    "paired_t": '[[statistics]]\nname = "s"\ntest = "paired_t"\noutcome = "score"\n'
    'sessions = ["pre", "post"]\ngroups = ["a"]\n',
    "welch_t": '[[statistics]]\nname = "s"\ntest = "welch_t"\noutcome = "score"\n'
    'session = "post"\ngroups = ["a", "b"]\n',
    "mann_whitney": '[[statistics]]\nname = "s"\ntest = "mann_whitney"\noutcome = "score"\n'
    'session = "post"\ngroups = ["a", "b"]\n',
    "kruskal": '[[statistics]]\nname = "s"\ntest = "kruskal"\noutcome = "score"\n'
    'session = "post"\ngroups = ["a", "b", "c"]\n',
}


def spec_for(test: str, expect: str = "increase", extra: str = ""):
    text = BASE + STATS[test] + f'[[published]]\nstatistic = "s"\nexpect = "{expect}"\n' + extra
    return parse_spec(tomllib.loads(text), "synthetic.toml")


def base_values(seed: int = 1) -> np.ndarray:
    """Standard-normal draws, centred and scaled to sd 1 exactly (the truth is known)."""
    x = np.random.default_rng(seed).normal(size=N)
    return (x - x.mean()) / x.std(ddof=1)


def cohort(test: str, effect: float) -> dict[tuple[str, int], dict[str, float]]:
    """Values per (group, subject) with ``effect`` (in SDs) planted in the judged direction.

    paired: post = pre + effect + noise (noise symmetric: a null has mean difference 0);
    two groups: b = a + effect; kruskal: a, b, c step up by ``effect`` each. A null
    (effect 0) gives groups with the very same values, shuffled.
    """
    x = base_values()
    out: dict[tuple[str, int], dict[str, float]] = {}
    if test == "paired_t":
        half = base_values(2)[: N // 2]
        noise = np.concatenate([half, -half])  # mean exactly 0, sd > 0
        for i in range(N):
            out[("a", i)] = {"score@pre": 50 + x[i], "score@post": 50 + x[i] + effect + noise[i]}
        return out
    perm = np.random.default_rng(3).permutation(N)
    for gi, g in enumerate("abc"):
        vals = x if gi == 0 else x[np.roll(perm, gi)]
        for i in range(N):
            out[(g, i)] = {"score@pre": 0.0, "score@post": 10 + vals[i] + gi * effect}
    return out


TESTS = tuple(STATS)


@pytest.mark.parametrize("test", TESTS)
@pytest.mark.parametrize(
    ("expect", "effect", "reproduces"),
    [
        ("increase", 2.0, True),  # planted in the expected direction
        ("increase", -2.0, False),  # the other direction
        ("increase", 0.0, False),  # null
        ("decrease", -2.0, True),
        ("decrease", 2.0, False),
        ("decrease", 0.0, False),
        ("difference", 2.0, True),
        ("difference", -2.0, True),
        ("difference", 0.0, False),
        ("no difference", 0.0, True),
        ("no difference", 2.0, False),
    ],
)
def test_a_planted_effect_reproduces_only_in_its_direction(test, expect, effect, reproduces):
    spec = spec_for(test, expect)
    rows = run_statistic(spec.statistics[0], spec, cohort(test, effect), np.random.default_rng(0))
    ok, word = verdict(expect, rows)
    assert ok is reproduces, (test, expect, effect, rows[0]["p"], rows[0]["estimate"])
    assert word == ("reproduces" if reproduces else "does not reproduce")
    main = rows[0]
    if effect == 0.0:
        assert observed(main) == "no difference" and main["p"] > 0.5
    else:
        assert observed(main) == ("increase" if effect > 0 else "decrease")
        assert main["p"] < 1e-3


def test_paired_t_against_scipy_and_hand_values():
    spec = spec_for("paired_t")
    values = cohort("paired_t", 0.7)
    (row,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    pre = np.array([values[("a", i)]["score@pre"] for i in range(N)])
    post = np.array([values[("a", i)]["score@post"] for i in range(N)])
    ref = sps.ttest_rel(post, pre)
    d = post - pre
    assert row["statistic"] == pytest.approx(ref.statistic, rel=1e-12)
    assert row["p"] == pytest.approx(ref.pvalue, rel=1e-12)
    assert row["estimate"] == pytest.approx(d.mean())
    assert row["effect"] == pytest.approx(d.mean() / d.std(ddof=1))
    assert row["groups"] == ["a"] and row["n"] == N and row["n_per_group"] == {"a": N}
    assert row["estimate_of"] == "mean of post minus pre, a"
    lo, hi = row["ci"]
    assert lo < row["effect"] < hi and row["ci_note"] == ""


def test_welch_and_mann_whitney_against_scipy_and_hand_values():
    values = cohort("welch_t", 0.8)
    a = np.array([values[("a", i)]["score@post"] for i in range(N)])
    b = np.array([values[("b", i)]["score@post"] for i in range(N)])
    spec = spec_for("welch_t")
    (w,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    ref = sps.ttest_ind(b, a, equal_var=False)
    assert w["statistic"] == pytest.approx(ref.statistic) and w["p"] == pytest.approx(ref.pvalue)
    pooled = math.sqrt(((N - 1) * a.var(ddof=1) + (N - 1) * b.var(ddof=1)) / (2 * N - 2))
    j = 1 - 3 / (4 * (2 * N) - 9)
    assert w["effect"] == pytest.approx(j * (b.mean() - a.mean()) / pooled)
    assert w["estimate"] == pytest.approx(b.mean() - a.mean())
    assert w["estimate_of"] == "difference of means, b minus a"
    spec = spec_for("mann_whitney")
    (m,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    ref = sps.mannwhitneyu(b, a, alternative="two-sided")
    assert m["statistic"] == ref.statistic and m["p"] == pytest.approx(ref.pvalue)
    # U counted by hand: pairs with b above a, ties as a half
    u = sum((bi > ai) + 0.5 * (bi == ai) for bi in b for ai in a)
    assert m["effect"] == pytest.approx(2 * u / N**2 - 1)
    assert m["estimate"] == pytest.approx(np.median([bi - ai for bi in b for ai in a]))
    assert m["estimate_of"] == "Hodges-Lehmann shift, b minus a"


def test_kruskal_against_scipy_with_holm_pairs():
    values = cohort("kruskal", 0.6)
    groups = [np.array([values[(g, i)]["score@post"] for i in range(N)]) for g in "abc"]
    spec = spec_for("kruskal")
    rows = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    main, *pairs = rows
    ref = sps.kruskal(*groups)
    assert main["statistic"] == pytest.approx(ref.statistic) and main["p"] == pytest.approx(
        ref.pvalue
    )
    assert main["effect"] == pytest.approx((ref.statistic - 3 + 1) / (3 * N - 3))
    assert main["estimate"] == pytest.approx(np.median(groups[2]) - np.median(groups[0]))
    assert main["groups"] == ["a", "b", "c"] and not main["pairwise"]
    assert [p["groups"] for p in pairs] == [["a", "b"], ["a", "c"], ["b", "c"]]
    raw = [
        sps.mannwhitneyu(groups[j], groups[i], alternative="two-sided").pvalue
        for i, j in ((0, 1), (0, 2), (1, 2))
    ]
    order = np.argsort(raw)
    holm_ref = np.empty(3)
    running = 0.0
    for rank, k in enumerate(order):
        running = max(running, min(1.0, (3 - rank) * raw[k]))
        holm_ref[k] = running
    assert [p["p"] for p in pairs] == pytest.approx(list(holm_ref))
    # the pairwise rows never decide the verdict: a null main row does not reproduce
    null = dict(main, p=0.5)
    assert not verdict("difference", [null, *[dict(p, p=1e-9) for p in pairs]])[0]


def test_a_paired_statistic_judges_only_the_groups_it_names():
    """Tunnels' post-vs-pre: the source had only the adaptive arm. An arm that does not
    improve, and is not named, cannot make the verdict fail."""
    text = BASE + (
        '[[statistics]]\nname = "s"\ntest = "paired_t"\noutcome = "score"\n'
        'sessions = ["pre", "post"]\ngroups = ["b"]\n'
        '[[published]]\nstatistic = "s"\nexpect = "increase"\n'
    )
    spec = parse_spec(tomllib.loads(text))
    values = cohort("paired_t", 2.0)
    values = {("b", i): v for (_, i), v in values.items()}
    values |= {("a", i): {"score@pre": 1.0 + i, "score@post": 1.0 + i} for i in range(N)}
    rows = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    assert [r["groups"] for r in rows] == [["b"]]
    assert verdict("increase", rows) == (True, "reproduces")
    # named, the arm without a change is judged as well, and the verdict says so
    both = parse_spec(tomllib.loads(text.replace('groups = ["b"]', 'groups = ["a", "b"]')))
    rows = run_statistic(both.statistics[0], both, values, np.random.default_rng(0))
    assert [r["groups"] for r in rows] == [["a"], ["b"]]
    assert verdict("increase", rows)[0] is False


def test_emg_trigger_a_lower_adaptive_error_is_a_decrease_and_reproduces():
    """The shipped spec's estimate is adaptive minus pd; the issue's example (PD higher,
    p = 0.001) must read as a decrease of the AFSMC against PD."""
    text = BASE.replace('name = "a"', 'name = "pd"').replace('name = "b"', 'name = "adaptive"')
    text += (
        '[[statistics]]\nname = "s"\ntest = "mann_whitney"\noutcome = "score"\n'
        'session = "post"\ngroups = ["pd", "adaptive"]\n'
        '[[published]]\nstatistic = "s"\nexpect = "decrease"\ndirection = "adaptive minus pd"\n'
    )
    spec = parse_spec(tomllib.loads(text))
    assert spec.statistics[0].direction() == "adaptive minus pd"
    x = base_values()
    values = {("pd", i): {"score@post": 0.05 + 0.003 * x[i]} for i in range(N)}
    values |= {("adaptive", i): {"score@post": 0.04 + 0.003 * x[i]} for i in range(N)}
    rows = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    assert rows[0]["estimate"] == pytest.approx(-0.01) and rows[0]["p"] < 1e-3
    assert verdict("decrease", rows) == (True, "reproduces")
    # the groups listed the other way round estimate pd minus adaptive: the spec is refused
    with pytest.raises(StudySpecError, match="estimates 'pd minus adaptive'"):
        parse_spec(tomllib.loads(text.replace('["pd", "adaptive"]', '["adaptive", "pd"]')))


def test_degenerate_bootstrap_intervals_are_said_not_printed():
    spec = spec_for("paired_t")
    # n = 3: no CI, and a note instead of [-7e15, 0.49]
    values = {("a", i): {"score@pre": 0.1, "score@post": 0.1 + d} for i, d in
              enumerate([0.1, 0.1, 0.3])}  # fmt: skip
    (row,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    assert math.isfinite(row["effect"])
    assert all(math.isnan(v) for v in row["ci"])
    assert row["ci_note"] == f"n too small for a bootstrap CI (n = 3 < {MIN_CI_N})"
    # n = 8 with 7 equal differences: most resamples have no spread; they are dropped and
    # the CI is refused rather than made of the few left
    diffs = [0.1] * 7 + [0.3]
    values = {("a", i): {"score@pre": 0.1, "score@post": 0.1 + d} for i, d in enumerate(diffs)}
    (row,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(0))
    assert all(math.isnan(v) for v in row["ci"]) and row["ci_note"].startswith("no CI: only")
    # rounding never turns a resample without spread into an effect of 1e15
    rng = np.random.default_rng(4)
    for _ in range(20):
        d = rng.choice([0.1, 0.2, 0.3], size=6)
        values = {("a", i): {"score@pre": 0.7, "score@post": 0.7 + v} for i, v in enumerate(d)}
        (row,) = run_statistic(spec.statistics[0], spec, values, np.random.default_rng(1))
        lo, hi = row["ci"]
        if math.isfinite(lo):
            assert -50 < lo <= hi < 50
    assert BOOTSTRAP == 2000


def _rows(spec, values):
    """Session rows as the runner gives them, from per-(group, subject) values."""
    out = []
    for (g, i), v in sorted(values.items()):
        for n, vis in enumerate(spec.schedule, 1):
            score = v.get(f"score@{vis.label}", math.nan)
            out.append(
                {"group": g, "subject": i, "subject_seed": i, "session": n,
                 "label": vis.label, "protocol": "training", "rest_h": 0.0,
                 "duration_s": 60.0, "status": "complete", "score": score,
                 "latent_skill": 0.5,
                 "metrics_json": json.dumps({"run_log": [{"score": score - 1},
                                                         {"score": score + 3}]})}
            )  # fmt: skip
    return out


def test_results_json_names_groups_directions_effects_and_verdicts(tmp_path):
    extra = (
        '[[statistics]]\nname = "tiny"\ntest = "paired_t"\noutcome = "run_log.score"\n'
        'sessions = ["pre", "post"]\ngroups = ["b"]\n'
    )
    text = BASE.replace('session = ["score"]', 'session = ["score", "run_log.score"]')
    text += STATS["welch_t"] + extra
    text += '[[published]]\nstatistic = "s"\nexpect = "increase"\ndirection = "b minus a"\n'
    spec = parse_spec(tomllib.loads(text), "synthetic.toml", "ab" * 32)
    values = cohort("welch_t", 2.0)
    values = {k: v for k, v in values.items() if k[0] != "c" and (k[0] == "a" or k[1] < 3)}
    runs = [{"workers": 2, "scheduler": "local", "subjects": 23, "wall_s": 12.5, "cores": 2}]
    write_outputs(spec, _rows(spec, values), tmp_path, n_per_group=20, duration_scale=1.0,
                  runs=runs)  # fmt: skip
    res = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))
    assert res["runs"] == runs and res["full_design"] is True
    s, tiny = res["statistics"]
    assert s["direction"] == "b minus a" and s["groups"] == ["a", "b"]
    (row,) = s["rows"]
    assert row["n_per_group"] == {"a": 20, "b": 3} and row["n"] == 23
    assert row["statistic_name"] == "t" and row["p"] < 0.05 and row["estimate"] > 0
    assert row["estimate_of"] == "difference of means, b minus a"
    # b has 3 subjects: no CI, null in JSON with the reason
    assert row["effect"]["name"] == "Hedges g" and row["effect"]["ci95"] is None
    assert row["effect"]["ci_note"] == "n too small for a bootstrap CI (n = 3 < 5)"
    # an outcome the rows lack is read from their metrics: the trials' mean is score + 1
    (trow,) = tiny["rows"]
    pre = [values[("b", i)]["score@pre"] for i in range(3)]
    post = [values[("b", i)]["score@post"] for i in range(3)]
    assert trow["estimate"] == pytest.approx(np.mean(np.subtract(post, pre)))
    (pub,) = res["published"]
    assert pub == {
        "statistic": "s", "source": "", "direction": "b minus a", "expected": "increase",
        "observed": "b vs a at post: increase", "reproduces": True, "verdict": "reproduces",
    }  # fmt: skip
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "| **reproduces** |" in report and "n too small for a bootstrap CI" in report
    assert "run time 0.2 min on 2 Dask worker(s)" in report
    assert "nan" not in (tmp_path / "results.json").read_text(encoding="utf-8").lower()
