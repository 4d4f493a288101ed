"""The board's tables, read from stored records (`leaderboard.protocol.results`) of one suite group.

Rows are ranked by the commit score (`leaderboard.protocol.commit_score`) when the record's overall
score is one (``score_name``), else, after them, by their overall score (the early accuracy;
in records of suite versions 1–2 the score they were ranked by then). Two reference rows,
never committing and the oracle committing to the true target at once, are computed from the
records' per-task reference returns (``online.reference``) and placed by their score.

ECE is the expected calibration error of a task's reliability diagram
(`leaderboard.protocol.reliability`); records made before the diagram was stored show "–".

A task block of a policy row (``"kind": "policy"``, scored by an RL policy) has only its
online part: its offline columns show "–". Every cell reads what the record has and shows "–"
for what it lacks, so records of every suite version render.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from leaderboard.protocol.commit_score import COMMIT_SCORE, normalised
from leaderboard.protocol.store import SIGNED
from leaderboard.protocol.suites import PRIMARY_SCORE
from leaderboard.trust.jail import REQUIRED_KEYS
from leaderboard.trust.names import md_text

#: (title, header, rows) of one table
Table = tuple[str, list[str], list[list[str]]]
Record = Mapping[str, Any]
DASH = "–"
#: label of the two reference rows, with the normalised score each has by definition
NEVER_COMMIT = "never commit *(reference)*"
ORACLE_COMMIT = "oracle commits at once *(reference)*"


def fmt(x: Any, nd: int = 1) -> str:
    """`x` with `nd` decimals; "–" for None, NaN or a non-number."""
    if not isinstance(x, int | float) or isinstance(x, bool) or not math.isfinite(x):
        return DASH
    return f"{x:.{nd}f}"


def fmt_ci(block: Mapping[str, Any] | None, nd: int = 1, key: str = "mean") -> str:
    """``mean [lo, hi]`` of a ``{"mean", "ci"}`` block ("–" without one)."""
    if not isinstance(block, Mapping) or key not in block:
        return DASH
    lo, hi = [*(block.get("ci") or []), None, None][:2]
    if fmt(lo) == DASH or fmt(hi) == DASH or fmt(block[key]) == DASH:
        return fmt(block[key], nd)
    return f"{fmt(block[key], nd)} [{fmt(lo, nd)}, {fmt(hi, nd)}]"


def label(rec: Record) -> str:
    """The row's name, its reference role in italics and a ⚠ when it is not signed."""
    ref = (rec.get("predictor") or {}).get("reference")
    name = md_text(rec["name"])
    text = f"{name} *({md_text(ref)})*" if ref else name
    sig = rec.get("_signature", SIGNED)
    return text if sig == SIGNED else f"{text} ⚠ {md_text(sig)}"


def provenance(rec: Record) -> str:
    """How far a row can be trusted: sealed or public seeds, its signature, network isolation
    and every other part of the jail that did not hold (`leaderboard.trust.jail.REQUIRED_KEYS`)."""
    fp = str(rec.get("secret_sha256") or "")
    parts = [f"sealed (secret {fp[:8]})" if rec.get("sealed") else "public seeds, self-reported"]
    parts.append(md_text(rec.get("_signature", SIGNED)))
    iso = rec.get("isolation") or {}
    if not iso.get("netns"):
        parts.append("no network isolation")
    missing = [k for k in REQUIRED_KEYS if k in iso and not iso[k] and k != "netns"]
    if missing:
        parts.append("weak isolation: no " + ", ".join(missing))
    return "; ".join(parts)


def pretrained_on(rec: Record) -> str:
    """What a built-in row's shipped weights were pre-trained on (the record's ``pretraining``,
    written by the scoring process from the built-in's checkpoint), "–" for a built-in without
    such weights; a submission's or a policy's pre-training is not verified."""
    kind = (rec.get("predictor") or {}).get("kind")
    if kind != "builtin":
        return "not verified (not a built-in)"
    p = rec.get("pretraining")
    if not isinstance(p, Mapping):
        return DASH
    copies = "drawn copies of " if p.get("drawn_layouts") else ""
    layouts = ", ".join(map(str, p.get("layouts") or ())) or "?"
    people = "; ".join(map(str, p.get("populations") or ())) or "?"
    n, sets = p.get("reaches"), p.get("sets")
    n_text = f"{n:,}" if isinstance(n, int) else "?"
    text = f"{n_text} synthesized reaches ({sets} sets), {copies}{layouts}; people: {people}"
    return md_text(text)


# -- what a record has ----------------------------------------------------------------------------


def is_policy(block: Mapping[str, Any]) -> bool:
    """A policy row's task block: only an online part."""
    return block.get("kind") == "policy" or ("online" in block and "primary" not in block)


def offline_ok(block: Mapping[str, Any] | None) -> bool:
    """The block was scored and has the offline scores."""
    return (
        block is not None and bool(block) and block.get("status") == "ok" and not is_policy(block)
    )


def online_stats(block: Mapping[str, Any] | None) -> dict[str, Any]:
    """The online statistics of a scored task block: the tuned rule's (``score``, ``reward``,
    …) or, in records of suite versions 1–2, the operating point's (no ``score``)."""
    if not block or block.get("status") != "ok":
        return {}
    on = block.get("online") or {}
    return dict(on) if "score" in on else dict(on.get("operating_point") or {})


def task_commit(block: Mapping[str, Any] | None) -> float | None:
    """The commit score of a task block (None: none)."""
    v = (online_stats(block).get("score") or {}).get("mean")
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def commit_ranked(rec: Record) -> bool:
    """The record's overall score is the commit score over every task."""
    ov = rec.get("overall") or {}
    if "score_name" in ov:
        return ov["score_name"] == COMMIT_SCORE
    cs = ov.get("commit_score") or {}
    return cs.get("score") is not None and cs.get("n_tasks") == ov.get("n_tasks")


def rank_key(rec: Record) -> tuple[bool, int, float, str]:
    """Sort key: complete rows first, commit-ranked before the rest, higher score first."""
    ov = rec.get("overall") or {}
    v = ov.get("score")
    v = float(v) if isinstance(v, int | float) and math.isfinite(v) else -math.inf
    return (not ov.get("complete", False), 0 if commit_ranked(rec) else 1, -v, str(rec["name"]))


def rule_text(stats: Mapping[str, Any]) -> str:
    """The tuned commit rule (`CommitRule.describe`) of every seed, seeds with the same rule
    listed together; a submitted policy's name; an old record's operating threshold."""
    rules = list(stats.get("rules") or [])
    if rules:
        by: dict[str, list[str]] = {}
        for i, r in enumerate(rules):
            by.setdefault(str(r.get("describe", r)), []).append(str(r.get("seed", i)))
        if len(by) == 1:
            return next(iter(by))
        return "; ".join(f"seed {','.join(s)}: {d}" for d, s in by.items())
    if stats.get("policy") and "score" in stats:
        return f"policy {md_text(str(stats['policy']).rsplit('.', 1)[-1])}"
    if "threshold" in stats:
        return f"p≥{fmt(stats['threshold'], 2)} (the suite's operating point)"
    return DASH


def references(recs: Sequence[Record], task: str) -> dict[str, float] | None:
    """Mean reference returns ``r_none``, ``r_oracle`` of a task over the records that have
    them (paired episodes: every record has the same), or None."""
    refs = [((b.get("online") or {}).get("reference") or {}) for b in _blocks(recs, task)]
    refs = [r for r in refs if fmt(r.get("r_none")) != DASH and fmt(r.get("r_oracle")) != DASH]
    if not refs:
        return None
    return {k: float(np.mean([r[k] for r in refs])) for k in ("r_none", "r_oracle")}


def reference_scores(refs: Mapping[str, float]) -> dict[str, float]:
    """The commit score of never committing (return ``r_none``) and of the oracle."""
    none, orc = np.array([refs["r_none"]]), np.array([refs["r_oracle"]])
    return {
        NEVER_COMMIT: normalised(none, none, orc),
        ORACLE_COMMIT: normalised(orc, none, orc),
    }


def _blocks(recs: Sequence[Record], task: str) -> list[Mapping[str, Any]]:
    return [b for r in recs if (b := (r.get("tasks") or {}).get(task))]


def task_names(recs: Sequence[Record]) -> list[str]:
    """Every task of the records, in their order."""
    names: list[str] = []
    for r in recs:
        for t in [*r.get("task_order", []), *(r.get("tasks") or {})]:
            if t not in names:
                names.append(t)
    return names


# -- the overall table ----------------------------------------------------------------------------


def people_held_out(recs: Sequence[Record]) -> bool:
    """Some task block scores seen people separately: the early accuracy is on new people."""
    return any("primary_seen_people" in b for r in recs for b in (r.get("tasks") or {}).values())


def _early_header(header: list[str], recs: Sequence[Record]) -> list[str]:
    new = "early acc. new people % (95 % CI)"
    return [new if h == "early acc. % (95 % CI)" and people_held_out(recs) else h for h in header]


def _m4_mean(block: Mapping[str, Any], key: str) -> Any:
    """The mean of the block's M4 score `key` (None when missing)."""
    return ((block.get("m4") or {}).get(key) or {}).get("mean")


def _mean_over(rec: Record, tasks: Sequence[str], get: Callable[[Mapping], Any]) -> float | None:
    """Mean of `get(block)` over the record's offline-scored tasks (None if any lacks it)."""
    vals = [get(b) for t in tasks if offline_ok(b := rec["tasks"].get(t))]
    if not vals or any(not isinstance(v, int | float) or not math.isfinite(v) for v in vals):
        return None
    return float(np.mean(vals))


def _mean_of(key: str) -> Callable[[Mapping], Any]:
    return lambda b: (b.get(key) or {}).get("mean")


def _early(rec: Record) -> str:
    ov = rec.get("overall") or {}
    ea = ov.get("early_accuracy")
    if isinstance(ea, Mapping):
        return fmt_ci(ea, key="score")
    oks = [b for b in rec["tasks"].values() if offline_ok(b)]
    if (
        "score_name" not in ov
        and oks
        and all((b.get("primary") or {}).get("name") == PRIMARY_SCORE for b in oks)
    ):  # suite version 2: the overall score was the early accuracy
        return fmt_ci(ov, key="score")
    return DASH


def _latency(rec: Record, tasks: Sequence[str]) -> str:
    lat = {
        t: rec["tasks"][t].get("latency_ms") or {} for t in tasks if offline_ok(rec["tasks"].get(t))
    }
    p95 = [v["p95"] for v in lat.values() if fmt(v.get("p95")) != DASH]
    if not p95:
        return DASH
    flagged = [t for t, v in lat.items() if v.get("flag")]
    return fmt(max(p95), 3) + (f" ⚠ >8.3 ms: {', '.join(flagged)}" if flagged else "")


def _task_cell(rec: Record, task: str, commit_mode: bool) -> str:
    b = rec["tasks"].get(task)
    if not b:
        return DASH
    if b.get("status") != "ok":
        cause = (b.get("failure") or {}).get("cause", "?")
        return "n/a" if cause == "not_applicable" else f"{b.get('status')} ({cause})"
    if commit_mode:
        return fmt(task_commit(b))
    return fmt((b.get("primary") or {}).get("mean")) if offline_ok(b) else DASH


def ece(block: Mapping[str, Any]) -> float | None:
    """The expected calibration error of a task block (None: a record without the
    reliability diagram)."""
    v = (block.get("reliability") or {}).get("ece")
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def _offline_summary(rec: Record, tasks: Sequence[str]) -> list[str]:
    """Early accuracy (new people, seen people), front AUC, M1, M2, M4, NLL, Brier, ECE,
    latency."""
    m4_keys = next(
        (
            list(b["m4"])
            for t in tasks
            if offline_ok(b := rec["tasks"].get(t)) and isinstance(b.get("m4"), Mapping)
        ),
        [],
    )
    m4 = [_mean_over(rec, tasks, functools.partial(_m4_mean, key=k)) for k in m4_keys]
    return [
        _early(rec),
        fmt(_mean_over(rec, tasks, _mean_of("primary_seen_people"))),
        fmt(_mean_over(rec, tasks, lambda b: b.get("front_auc"))),
        fmt(_mean_over(rec, tasks, _mean_of("m1"))),
        fmt(_mean_over(rec, tasks, _mean_of("m2"))),
        "/".join(fmt(v, 0) for v in m4) if m4 else DASH,
        fmt(_mean_over(rec, tasks, _mean_of("nll")), 2),
        fmt(_mean_over(rec, tasks, _mean_of("brier")), 3),
        fmt(_mean_over(rec, tasks, ece), 3),
        _latency(rec, tasks),
    ]


_OFFLINE_SUMMARY = [
    "early acc. % (95 % CI)",
    "early acc. seen people %",
    "front AUC %",
    "M1 %",
    "M2 %",
    "M4 20/40/60/80 %",
    "NLL",
    "Brier",
    "ECE",
    "update ms p95 (worst task)",
]


def overall_table(recs: Sequence[Record], tasks: Sequence[str]) -> Table:
    """Rank, score with CI, the score per task, the offline summary (means over tasks), status
    what a built-in's shipped weights were pre-trained on and provenance; the reference rows
    when any record has a commit score."""
    commit_mode = any(commit_ranked(r) for r in recs)
    score = "commit score" if commit_mode else "score"
    header = [
        "#",
        "predictor",
        f"{score} (95 % CI)",
        *tasks,
        *_OFFLINE_SUMMARY,
        "status",
        "pre-trained on",
        "provenance",
    ]
    keyed: list[tuple[tuple, bool, list[str]]] = []
    for r in recs:
        ov = r.get("overall") or {}
        cells = [label(r), fmt_ci(ov, key="score") if "score" in ov else DASH]
        cells += [_task_cell(r, t, commit_mode) for t in tasks]
        cells += [*_offline_summary(r, tasks), str(r.get("status", "?"))]
        cells += [pretrained_on(r), provenance(r)]
        keyed.append((rank_key(r), False, cells))
    refs = {t: ref for t in tasks if (ref := references(recs, t))}
    if commit_mode and refs:
        per_task = {t: reference_scores(ref) for t, ref in refs.items()}
        for name in (NEVER_COMMIT, ORACLE_COMMIT):
            v = float(np.mean([s[name] for s in per_task.values()]))
            cells = [
                name,
                fmt(v),
                *[fmt(per_task[t][name]) if t in per_task else DASH for t in tasks],
            ]
            cells += [DASH] * len(_OFFLINE_SUMMARY) + ["reference", DASH, "definition"]
            order = -v if math.isfinite(v) else math.inf
            keyed.append(((False, 0, order, "\uffff"), True, cells))  # after equal scores
    rows, rank = [], 0
    for key, is_ref, cells in sorted(keyed, key=lambda kc: kc[:2]):
        rank += 0 if is_ref or key[0] else 1
        rows.append([DASH if key[0] else ("ref" if is_ref else str(rank)), *cells])
    return ("Overall", _early_header(header, recs), rows)


# -- the task tables ------------------------------------------------------------------------------

#: online columns of a task's commit table: (stats key, header, decimals)
_ONLINE_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("score", "commit score (95 % CI)", 1),
    ("reward", "reward", 2),
    ("correct", "correct %", 0),
    ("committed", "committed %", 0),
    ("decision_time_s", "decision time s", 2),
    ("decision_fraction", "decision fraction", 2),
    ("conflict", "conflict %", 0),
    ("ti", "TI", 1),
    ("recommits", "re-commits", 2),
)
COMMIT_HEADER: list[str] = ["predictor", *(h for _, h, _ in _ONLINE_COLUMNS), "tuned rule"]
OFFLINE_HEADER: list[str] = [
    "predictor",
    "early acc. % (95 % CI)",
    "early acc. seen people % (95 % CI)",
    "front AUC %",
    "M1 %",
    "M2 %",
    "M4 20/40/60/80 %",
    "NLL",
    "Brier",
    "ECE",
    "update ms (median / p95)",
    "extra",
]


def _failed_row(rec: Record, b: Mapping[str, Any], width: int) -> list[str]:
    msg = (str(b.get("message") or b.get("status") or "failed").splitlines() or [""])[0][:160]
    status = md_text(b.get("status", "failed"))
    return [label(rec), f"{status}: {md_text(msg)}"] + [""] * (width - 2)


def commit_row(rec: Record, b: Mapping[str, Any]) -> list[str]:
    """A row of a task's commit table: the online statistics with CIs and the tuned rule."""
    if b.get("status") != "ok":
        return _failed_row(rec, b, len(COMMIT_HEADER))
    st = online_stats(b)
    if not st:
        note = md_text(b.get("online_note") or "no online part")
        return [label(rec), *[DASH] * len(_ONLINE_COLUMNS), note]
    return [label(rec), *(fmt_ci(st.get(k), nd) for k, _, nd in _ONLINE_COLUMNS), rule_text(st)]


def _reference_rows(refs: Mapping[str, float]) -> list[tuple[float, list[str]]]:
    """(score, row) of never committing and of the oracle: score and mean return."""
    out = []
    for name, v in reference_scores(refs).items():
        ret = refs["r_none"] if name == NEVER_COMMIT else refs["r_oracle"]
        rule = "R_none: never commits" if name == NEVER_COMMIT else "R_oracle: true target, frame 0"
        cells = [name, fmt(v), fmt(ret, 2)] + [DASH] * (len(_ONLINE_COLUMNS) - 2) + [rule]
        out.append((v, cells))
    return out


def commit_table(recs: Sequence[Record], task: str) -> Table:
    """One task's commit table: rows by the task's commit score (rows without one after, in
    the group's order), with the reference rows and their mean returns R_none and R_oracle."""
    keyed: list[tuple[tuple[bool, float, float], list[str]]] = []
    for i, r in enumerate(recs):
        if b := r["tasks"].get(task):
            v = task_commit(b)
            keyed.append(((v is None, -(v or 0.0), i), commit_row(r, b)))
    if refs := references(recs, task):
        for v, cells in _reference_rows(refs):
            keyed.append(((not math.isfinite(v), -v if math.isfinite(v) else 0.0, math.inf), cells))
    rows = [cells for _, cells in sorted(keyed, key=lambda kc: kc[0])]
    return (f"Task `{task}`: online", list(COMMIT_HEADER), rows)


def _extra(b: Mapping[str, Any]) -> str:
    """Seen/unseen targets and forecast errors of a task block, when it has them."""
    extra = []
    if "primary_unseen" in b and "primary_seen" in b:
        extra.append(
            f"seen targets {fmt(b['primary_seen'].get('mean'))} / unseen targets "
            f"{fmt(b['primary_unseen'].get('mean'))}"
        )
    if isinstance(fc := b.get("forecast"), Mapping):
        mpjpe, fde = fc.get("mpjpe_m"), fc.get("fde_m")
        cm = [fmt(v * 100 if isinstance(v, int | float) else None) for v in (mpjpe, fde)]
        extra.append(f"MPJPE {cm[0]} cm, FDE {cm[1]} cm")
    return "; ".join(extra)


def offline_row(rec: Record, b: Mapping[str, Any]) -> list[str]:
    """A row of a task's offline table ("–" for a policy row)."""
    if b.get("status") != "ok":
        return _failed_row(rec, b, len(OFFLINE_HEADER))
    if is_policy(b):
        return [label(rec), *[DASH] * (len(OFFLINE_HEADER) - 2), "policy: no beliefs"]
    lat = b.get("latency_ms") or {}
    flag = " ⚠ >8.3 ms" if lat.get("flag") else ""
    m4 = b.get("m4") or {}
    return [
        label(rec),
        fmt_ci(b.get("primary")),
        fmt_ci(b.get("primary_seen_people")),
        fmt(b.get("front_auc")),
        fmt((b.get("m1") or {}).get("mean")),
        fmt((b.get("m2") or {}).get("mean")),
        "/".join(fmt((m4[k] or {}).get("mean"), 0) for k in m4) or DASH,
        fmt((b.get("nll") or {}).get("mean"), 2),
        fmt((b.get("brier") or {}).get("mean"), 3),
        fmt(ece(b), 3),
        f"{fmt(lat.get('median'), 3)} / {fmt(lat.get('p95'), 3)}{flag}",
        _extra(b),
    ]


def offline_table(recs: Sequence[Record], task: str) -> Table:
    """One task's offline table, rows in the group's order."""
    rows = [offline_row(r, b) for r in recs if (b := r["tasks"].get(task))]
    return (f"Task `{task}`: offline", _early_header(OFFLINE_HEADER, recs), rows)


def tables(recs: Sequence[Record]) -> list[Table]:
    """The overall table, then per task its commit table and its offline table."""
    tasks = task_names(recs)
    out = [overall_table(recs, tasks)]
    for t in tasks:
        out += [commit_table(recs, t), offline_table(recs, t)]
    return out
