"""The env pages: one per row of the scene table, its tables parsed from the env docstring.

Every page holds the scene's facts (`human_models.layouts.SCENES`, its `Layout`, the Gymnasium
spec), its episode GIF (``docs/envs/<layout>.gif``), and the action, observation and reward
tables of `reach_envs.env.ReachEnv`'s docstring, each with the values of the env built for that
scene beside the documented ones (so a stale docstring shows on the page). Sections of the
docstring that have no table of their own are kept as text, in their order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from docstring_sections import Section, cell, sections

#: docstring sections rendered as tables (the others are kept as text)
ACTION, OBSERVATION, REWARDS = "Action Space", "Observation Space", "Rewards"
ARGUMENTS = "Arguments"
#: at most this many action rows are listed one by one (hint_grid has 177 actions)
MAX_ACTION_ROWS = 12


@dataclass(frozen=True)
class EnvFacts:
    """What one scene's page shows besides the docstring: the scene row, its layout, the
    registered spec and the spaces of the env built with the default arguments."""

    env_id: str
    layout: Any
    scene: Any
    spec: Any
    observation: dict[str, tuple[tuple[int, ...], str]]
    flat_size: int
    n_actions: int
    rate_hz: float
    sensor: str


def env_facts(env_id: str) -> EnvFacts:
    """Build the env `env_id` once (no rendering) and read its spaces."""
    import gymnasium as gym

    import reach_envs  # noqa: F401 - registers the ids
    from human_models.layouts import SCENES, get_layout
    from reach_envs.registration import ENV_LAYOUTS

    scene = next(s for s in SCENES if s.env_id == env_id)
    env = gym.make(env_id)
    try:
        u = env.unwrapped
        space = u.dict_observation_space
        obs = {k: (tuple(v.shape), str(v.dtype)) for k, v in space.items()}
        facts = EnvFacts(
            env_id,
            get_layout(ENV_LAYOUTS[env_id]),
            scene,
            gym.spec(env_id),
            obs,
            int(gym.spaces.flatdim(space)),
            int(env.action_space.n),
            float(u.rate_hz),
            u.sensor.name,
        )
    finally:
        env.close()
    return facts


def page_name(layout: str) -> str:
    """The page path of a scene, under the docs folder."""
    return f"envs/{layout}.md"


def _spec_rows(f: EnvFacts) -> list[tuple[str, str]]:
    lay, spec = f.layout, f.spec
    names = ", ".join(f"`{n}`" for n in lay.target_names[:MAX_ACTION_ROWS])
    more = f" … ({lay.n_targets} in all)" if lay.n_targets > MAX_ACTION_ROWS else ""
    starts = "free (drawn in a radius)" if lay.free_start else str(lay.n_starts)
    rules = {k: v for k, v in vars(f.scene.rules).items() if v not in (None, False)}
    return [
        ("layout", f'`{lay.name}` (`human_models.get_layout("{lay.name}")`), kind `{lay.kind}`'),
        ("from", f"{f.scene.source}: {f.scene.notes}"),
        ("targets K", f"{lay.n_targets}: {names}{more}"),
        ("starts", starts),
        ("posture", f"{lay.posture}, {lay.hand_side} hand"),
        ("task sequences", "yes" if lay.sequences else "no"),
        ("default sensor", f"`{f.sensor}` at {f.rate_hz:g} Hz (one env step per frame)"),
        ("scene rules", ", ".join(f"`{k}={v}`" for k, v in rules.items()) or "defaults"),
        ("entry point", f"`{spec.entry_point}`, kwargs `{spec.kwargs}`"),
        ("max_episode_steps", _or_none(getattr(spec, "max_episode_steps", None))),
        ("reward_threshold", _or_none(getattr(spec, "reward_threshold", None))),
    ]


def _or_none(value: Any) -> str:
    return "none" if value is None else f"`{value}`"


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return [*out, ""]


def _text(*parts: str) -> list[str]:
    return [p + "\n" for p in parts if p]


def action_table(sec: Section, f: EnvFacts) -> list[str]:
    """The action section's text and one row per action of this scene (the targets' names)."""
    names = f.layout.target_names
    ks = list(range(1, f.n_actions))
    shown = ks if len(ks) <= MAX_ACTION_ROWS else [*ks[:3], None, ks[-1]]
    rows = [("`0`", "wait")]
    for k in shown:
        if k is None:
            rows.append(("…", "…"))
        else:
            rows.append((f"`{k}`", f"commit to target {k - 1}, `{names[k - 1]}`"))
    return [
        *_text(sec.intro),
        f"In this scene: `Discrete({f.n_actions})`.",
        "",
        *_table(("action", "meaning"), rows),
        *_text(sec.outro),
    ]


def observation_table(sec: Section, f: EnvFacts) -> list[str]:
    """The observation keys as documented, beside their shape and dtype in this scene."""
    rows, seen = [], set()
    for item in sec.items:
        for name, paren in zip(item.names, item.parens, strict=True):
            seen.add(name)
            shape, dtype = f.observation.get(name, (None, ""))
            here = "absent in this scene" if shape is None else f"`{shape}` {dtype}"
            rows.append((f"`{name}`", f"`({paren})`" if paren else "", here, item.description))
        if not item.names:
            rows.append(("", "", "", item.description))
    for name, (shape, dtype) in f.observation.items():
        if name not in seen:
            rows.append((f"`{name}`", "not documented", f"`{shape}` {dtype}", ""))
    header = ("key", "documented shape", "in this scene", "description")
    flat = f"With `flatten=True`: a `Box` of {f.flat_size} values, in the key order above."
    return [*_text(sec.intro), *_table(header, rows), flat, "", *_text(sec.outro)]


def reward_table(sec: Section, weights: dict[str, float]) -> list[str]:
    """The reward terms as documented, beside the default weight in the code."""
    rows, seen = [], set()
    for item in sec.items:
        for name, paren in zip(item.names, item.parens, strict=True):
            seen.add(name)
            code = f"`{float(weights[name])!r}`" if name in weights else "not a term"
            rows.append((f"`{name}`", paren, code, item.description))
        if not item.names:
            rows.append(("", "", "", item.description))
    rows += [
        (f"`{n}`", "not documented", f"`{float(w)!r}`", "")
        for n, w in weights.items()
        if n not in seen
    ]
    header = ("term", "documented weight", "default weight (code)", "description")
    return [*_text(sec.intro), *_table(header, rows), *_text(sec.outro)]


def argument_table(sec: Section) -> list[str]:
    """The constructor's arguments as documented (`gym.make(id, **kwargs)`)."""
    rows = [(", ".join(f"`{n}`" for n in i.names), i.description) for i in sec.items]
    return [*_text(sec.intro), *_table(("argument", "description"), rows), *_text(sec.outro)]


def generic_section(sec: Section) -> list[str]:
    """A section without a table of its own: its named bullets as a table (name, the text in
    its parenthesis, description), other bullets as a list, its text around them."""
    if any(i.names for i in sec.items):
        rows = [
            (f"`{n}`", p, i.description)
            for i in sec.items
            for n, p in zip(i.names, i.parens, strict=True)
        ]
        rows += [("", "", i.description) for i in sec.items if not i.names]
        body = _table(("name", "type, shape or value", "description"), rows)
    elif sec.items:
        body = [*(f"- {i.description}" for i in sec.items), ""]
    else:
        return [sec.body, ""]
    return [*_text(sec.intro), *body, *_text(sec.outro)]


def _gif(f: EnvFacts, docs_dir: Path) -> list[str]:
    name = f.layout.name
    command = f"reach-envs render {f.env_id} --out docs/envs/{name}.gif"
    if not (docs_dir / "envs" / f"{name}.gif").is_file():
        return [f"No episode GIF yet: `{command}` writes it.", ""]
    return [
        f"![One episode of {f.env_id}: the oracle commits at the first step]({name}.gif)",
        "",
        f"*One episode, oracle policy, seed 0 (`{command}`).*",
        "",
    ]


def env_page(f: EnvFacts, doc: str | None, weights: dict[str, float], docs_dir: Path) -> str:
    """The page of one scene."""
    secs = sections(doc)
    out = [f"# `{f.env_id}`", "", *_gif(f, docs_dir)]
    out += _table(("property", "value"), _spec_rows(f))
    out += [
        "```python",
        "import gymnasium as gym",
        "import reach_envs  # registers the ids",
        "",
        f'env = gym.make("{f.env_id}", render_mode="rgb_array")',
        "```",
        "",
    ]
    render = {
        ACTION.lower(): lambda s: action_table(s, f),
        OBSERVATION.lower(): lambda s: observation_table(s, f),
        REWARDS.lower(): lambda s: reward_table(s, weights),
        ARGUMENTS.lower(): argument_table,
    }
    for title, sec in secs.items():
        if title in ("", "Description"):
            continue
        out += [f"## {title}", ""]
        out += render.get(title.lower(), generic_section)(sec)  # titles in any case
    return "\n".join(out)


def envs_index(facts: list[EnvFacts], doc: str | None) -> str:
    """The environments' overview: the shared description and one row per scene."""
    secs = sections(doc)
    rows = [
        (
            f"[`{f.env_id}`]({f.layout.name}.md)",
            f"`{f.layout.name}`",
            f.scene.source,
            str(f.layout.n_targets),
            f"`{f.sensor}`, {f.rate_hz:g} Hz",
        )
        for f in facts
    ]
    out = ["# Environments", "", secs[""].body if "" in secs else "", ""]
    out += _table(("env id", "layout", "from", "K", "default sensor"), rows)
    if "Description" in secs:
        out += ["## Description", "", secs["Description"].body, ""]
    out += [
        "Each scene's page has its action, observation and reward tables, parsed from the "
        "docstring of `reach_envs.env.ReachEnv` beside the values of the env built for "
        "the scene. The ids come from the scene table `human_models.layouts.SCENES` "
        "(`reach_envs.registration`).",
        "",
    ]
    return "\n".join(out)


def env_pages(docs_dir: Path) -> dict[str, str]:
    """Path -> content of the overview and of every scene's page."""
    from human_models.layouts import SCENES
    from reach_envs.env import ReachEnv
    from reach_envs.task import DEFAULT_REWARD_WEIGHTS

    facts = [env_facts(s.env_id) for s in SCENES]
    pages = {"envs/index.md": envs_index(facts, ReachEnv.__doc__)}
    for f in facts:
        pages[page_name(f.layout.name)] = env_page(
            f, ReachEnv.__doc__, dict(DEFAULT_REWARD_WEIGHTS), docs_dir
        )
    return pages
