"""What of a task's data crosses the pipe to a sandboxed child: one declared, minimal view.

The parent's datasets carry provenance a submission must never see: the synthesis seed (the
hidden one on an official run), every person's drawn profile (the held-out people's included),
per-reach body parameters and via points. `public_view` is the one place that decides what a
child is sent to fit on: each reach's frames (``t``, ``hand``, ``joints``, ``arm_angles``), its
target and start, the layout, the sampling rate, the sensor's name, the reach's place in a task
sequence (``sequence``, ``step``) and an opaque id of its person. Nothing else is copied: a key
added to a dataset's meta later stays in the parent until it is added to an allow-list here.
"""

from __future__ import annotations

from typing import Any

from human_models.data import ReachDataset, ReachTrajectory

#: dataset meta keys a child receives (everything else stays in the parent)
DATASET_KEYS: tuple[str, ...] = ("rate_hz", "sensor")
#: per-reach meta keys a child receives
REACH_KEYS: tuple[str, ...] = ("rate_hz", "sensor", "sequence", "step")
#: the JSON types an allowed meta value may have
_PLAIN = (int, float, str, bool)


def _allowed(meta: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    """The entries of `meta` named in `keys` whose values are plain scalars."""
    out: dict[str, Any] = {}
    for key in keys:
        value = meta.get(key)
        if isinstance(value, _PLAIN):
            out[key] = value
    return out


def person_ids(subjects: list[str]) -> dict[str, str]:
    """Opaque ids ``p000``, ``p001``... of the distinct `subjects`, numbered in their sorted
    order (so a predictor that sorts people sees them in the same order)."""
    distinct = sorted(set(subjects))
    width = max(3, len(str(len(distinct))))
    return {s: f"p{i:0{width}d}" for i, s in enumerate(distinct)}


def _public_reach(tr: ReachTrajectory, person: str) -> ReachTrajectory:
    return ReachTrajectory(
        t=tr.t,
        hand=tr.hand,
        target=tr.target,
        start=tr.start,
        subject=person,
        layout=tr.layout,
        joints=tr.joints,
        arm_angles=tr.arm_angles,
        meta=_allowed(tr.meta, REACH_KEYS),
    )


def public_view(dataset: ReachDataset) -> ReachDataset:
    """The reaches of `dataset` as a child may see them (see the module docstring): a new
    dataset whose meta holds only `DATASET_KEYS` (the sampling rate in Hz) and whose
    reaches hold only their frames, labels, `REACH_KEYS` and an opaque person id."""
    ids = person_ids([tr.subject for tr in dataset])
    meta = _allowed(dataset.meta, DATASET_KEYS)
    reaches = [_public_reach(tr, ids[tr.subject]) for tr in dataset]
    return ReachDataset(reaches, dataset.layout, meta)
