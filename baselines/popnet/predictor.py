"""`PopNet`: the population-trained network as a streaming intent predictor (`baselines.popnet`).

Units: metres, seconds, world frame in `Frame`; the network's inputs are in the reach frame
(`baselines.popnet.features`).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from baselines import io
from baselines.base import Belief, Frame, Predictor, PredictorConfig, Pretraining, normalize_log
from baselines.popnet.config import PopNetConfig
from baselines.popnet.net import PopNetModule
from baselines.popnet.randomize import PEOPLE_TEXT, PRETRAIN_RANGES, PRETRAIN_SEED, population_sets
from baselines.popnet.stream import Example, ReachEncoder, encode_reach
from baselines.popnet.training import all_frame_logits, fit_temperature, train_network
from baselines.registry import register
from human_models import LAYOUTS, ReachDataset

#: file name of the shipped network in ``baselines/weights``
SHIPPED_NAME = "popnet_default.npz"
#: offset of the calibration sets' seeds from the training sets' (set seeds stay below it)
CALIBRATION_SEED_OFFSET = 50_000


def shipped_path() -> Path:
    """Path of the shipped population-trained checkpoint (``baselines/weights``)."""
    return Path(str(resources.files("baselines").joinpath("weights").joinpath(SHIPPED_NAME)))


@functools.cache
def shipped_meta() -> dict[str, Any]:
    """The shipped checkpoint's ``train_meta`` (read from its header, without the network; {}
    when the file is missing or unreadable)."""
    try:
        header, _ = io.read_header(shipped_path())
    except io.CheckpointError:
        return {}
    meta = (header.get("state") or {}).get("train_meta")
    if not isinstance(meta, dict):
        return {}
    return {"sets": (header.get("config") or {}).get("pretrain_sets"), **meta}


def pretraining_of(meta: Mapping[str, Any]) -> Pretraining | None:
    """The `Pretraining` a pretrained network's ``train_meta`` (`PopNet.pretrain`) records;
    None for a network trained on a task (no ``reaches``). Checkpoints written before the
    sets, layouts and people were recorded give what they have (``layouts: "all"``: every
    scene, ``perturb``: the former perturbed copies; the sets from the config's
    ``pretrain_sets``)."""
    if "reaches" not in meta:
        return None
    layouts = meta.get("layouts")
    first = int(meta.get("first_seed", PRETRAIN_SEED))
    sets = int(meta["sets"])
    return Pretraining(
        reaches=int(meta["reaches"]),
        sets=sets,
        layouts=tuple(LAYOUTS) if layouts in (None, "all") else tuple(map(str, layouts)),
        drawn_layouts=bool(meta.get("drawn_layouts", meta.get("perturb", False))),
        populations=tuple(map(str, meta.get("populations", ("not in the checkpoint",)))),
        seeds=(first, int(meta.get("last_seed", first + max(sets - 1, 0)))),
    )


@register
class PopNet(Predictor):
    """Population-trained target-token network (see `baselines.popnet`).

    `Belief.probs` is ``softmax(logits / T + log prior)``: one logit per target token, T the
    calibrated temperature, plus the log of the task prior when `reset` is given one. Before
    the first valid frame the belief is uniform (or the prior).
    """

    name: ClassVar[str] = "popnet"
    config_cls: ClassVar[type[PredictorConfig]] = PopNetConfig
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # the shipped network is as cheap at every size: the quick suite scores it as it is
        "tiny": {},
        # a very small network trained for a few steps on the given reaches (tests of training)
        "scratch": {
            "weights": "train",
            "hidden": 8,
            "scorer_sizes": (8,),
            "steps": 5,
            "batch_size": 8,
            "frames_per_reach": 4,
        },
    }
    config: PopNetConfig

    def __init__(self, config: PopNetConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self.net: PopNetModule | None = None
        self.temperature = 1.0
        self.n_fixed: int | None = self.config.n_fixed
        self.loss_history: list[float] = []
        self.train_meta: dict[str, Any] = {}
        self._enc: ReachEncoder | None = None
        self._h: torch.Tensor | None = None
        self._out: torch.Tensor | None = None
        self._t0: torch.Tensor | None = None
        self._belief: Belief | None = None

    def _new_net(self) -> PopNetModule:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.config.seed)
            return PopNetModule(self.config, self.n_fixed)

    def _net(self) -> PopNetModule:
        if self.net is None:
            raise RuntimeError(f"{self.who}: call fit(dataset) or load(path) first")
        return self.net

    def examples(self, dataset: ReachDataset) -> list[Example]:
        """The encoded reaches of `dataset` (reaches without a valid hand frame dropped)."""
        targets = np.asarray(dataset.layout.targets, dtype=np.float64)
        out = [encode_reach(self.config, tr, targets) for tr in dataset]
        return [e for e in out if e is not None]

    # -- fitting ------------------------------------------------------------------------------
    def _fit(self, dataset: ReachDataset) -> None:
        """``weights="shipped"``: load the shipped network; ``"train"``: train one on `dataset`.
        Then (``calibrate``) fit the temperature on `dataset`, the weights frozen."""
        if len(dataset) == 0:
            raise ValueError("cannot fit PopNet on an empty dataset")
        cfg = self.config
        examples = self.examples(dataset)
        if not examples:
            raise ValueError("no reach of the dataset has a valid hand frame; drop them first")
        if cfg.weights == "shipped":
            self._take_shipped()
        else:
            if cfg.head == "fixed" and self.n_fixed is None:
                self.n_fixed = dataset.layout.n_targets
            self.net = self._new_net()
            self.loss_history = self._train([examples], cfg.steps)
        if cfg.calibrate:
            self.temperature = fit_temperature(all_frame_logits(self._net(), examples))

    def calibrate(self, dataset: ReachDataset) -> float:
        """Fit the temperature on `dataset` (the weights stay frozen); returns it."""
        examples = self.examples(dataset)
        if not examples:
            raise ValueError("no reach of the dataset has a valid hand frame; drop them first")
        self.temperature = fit_temperature(all_frame_logits(self._net(), examples))
        return self.temperature

    def _take_shipped(self) -> None:
        path = shipped_path()
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: the shipped popnet checkpoint is missing; reinstall the package or "
                "make it with `reach-envs train-predictor popnet --layout all --out "
                f"{path.parent}`"
            )
        src = io.load_predictor(path)
        if not isinstance(src, PopNet) or src.net is None:
            raise io.CheckpointError(f"{path} does not hold a PopNet network")
        self.net = src.net
        self.temperature = src.temperature
        self.train_meta = dict(src.train_meta)

    def _train(self, groups: Sequence[Sequence[Example]], steps: int) -> list[float]:
        cfg = self.config
        return train_network(
            self._net(),
            groups,
            steps=steps,
            batch_size=cfg.batch_size,
            frames_per_reach=cfg.frames_per_reach,
            lr=cfg.lr,
            seed=cfg.seed,
            progress=cfg.progress,
        )

    @classmethod
    def pretrain(
        cls,
        *,
        layouts: Sequence[str] | None = None,
        perturb: bool = True,
        seed: int = 0,
        **options: Any,
    ) -> PopNet:
        """A network trained on ``pretrain_sets`` synthesized populations
        (`randomize.population_sets`: every layout of `layouts` (default: all), drawn copies
        unless not `perturb`, people around the ``recorded`` population, random trackers), set
        seeds ``PRETRAIN_SEED + 100_000·seed + i``; its temperature fitted on a quarter as many
        more sets (seeds offset by `CALIBRATION_SEED_OFFSET`). Not tied to a layout
        (`fitted_layout` is None): save it, load it for any scene. `options`: `PopNetConfig`
        options (``weights`` is ``train``). ``train_meta`` records what it was trained on
        (`pretraining`)."""
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        pred = cls(**{**options, "weights": "train"})
        cfg = pred.config
        if cfg.head != "tokens":
            raise ValueError("pretrain needs head='tokens' (a fixed head is tied to one layout)")
        if cfg.pretrain_sets >= CALIBRATION_SEED_OFFSET:
            raise ValueError(f"pretrain_sets must be < {CALIBRATION_SEED_OFFSET}")
        base = PRETRAIN_SEED + 100_000 * seed
        kw: dict[str, Any] = {
            "layouts": layouts,
            "reaches_per_set": cfg.pretrain_reaches,
            "perturb": perturb,
        }
        t0 = time.perf_counter()
        groups = [pred.examples(ds) for ds in population_sets(cfg.pretrain_sets, seed=base, **kw)]
        t_data = time.perf_counter() - t0
        pred.net = pred._new_net()
        n_cal = max(1, cfg.pretrain_sets // 4)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # small matrices: one thread is as fast and shares the CPU
        try:
            pred.loss_history = pred._train(groups, cfg.steps)
            cal = population_sets(n_cal, seed=base + CALIBRATION_SEED_OFFSET, **kw)
            per_reach = [r for ds in cal for r in all_frame_logits(pred._net(), pred.examples(ds))]
        finally:
            torch.set_num_threads(threads)
        pred.temperature = fit_temperature(per_reach) if cfg.calibrate else 1.0
        pred.train_meta = {
            "layouts": list(layouts or LAYOUTS),
            "drawn_layouts": perturb,
            "draw_ranges": dataclasses.asdict(PRETRAIN_RANGES) if perturb else None,
            "populations": [PEOPLE_TEXT],
            "sets": cfg.pretrain_sets,
            "reaches": sum(map(len, groups)),
            "first_seed": base,
            "last_seed": base + cfg.pretrain_sets - 1,
            "calibration_sets": n_cal,
            "calibration_reaches": len(per_reach),
            "calibration_first_seed": base + CALIBRATION_SEED_OFFSET,
            "data_seconds": t_data,
            "seconds": time.perf_counter() - t0,
        }
        pred.fitted_layout = None
        pred._mark_fitted()
        return pred

    def pretraining(self) -> Pretraining | None:
        """What the network was pretrained on: this predictor's own ``train_meta`` (a pretrained
        or loaded network), else, for ``weights="shipped"``, the shipped checkpoint's; None for a
        network trained on the task (``weights="train"``)."""
        meta = self.train_meta or (shipped_meta() if self.config.weights == "shipped" else {})
        return pretraining_of({"sets": self.config.pretrain_sets, **meta})

    def _mark_fitted(self) -> None:
        self.restore(self.get_state(), self.fitted_layout)

    # -- streaming ----------------------------------------------------------------------------
    def _reset(self) -> None:
        assert self.layout is not None
        self._enc = ReachEncoder(self.config, self.layout.targets)
        self._h = None
        self._out = None
        self._t0 = None
        k = self.layout.n_targets
        self._belief = Belief(np.full(k, 1.0 / k) if self._prior is None else self._prior.copy())

    def _update(self, frame: Frame) -> Belief:
        """One filter step, the GRU ticks the frame completes, the scorer over the K targets."""
        net = self._net()
        enc = self._enc
        assert enc is not None and self._belief is not None
        hand = np.asarray(frame.hand, dtype=np.float64)
        if hand.shape != (3,):
            raise ValueError(f"Frame.hand must have shape (3,) in metres, got {hand.shape}")
        ticks, inp = enc.step(float(frame.t), hand)
        if inp is None:
            return self._belief
        with torch.inference_mode():
            if ticks:
                x = torch.from_numpy(np.stack(ticks)).unsqueeze(0)
                out, self._h = net.encode(x, self._h)
                self._out = out[0, -1]
            if self._t0 is None:
                assert enc.t0 is not None  # set by the step that gave the first inputs
                self._t0 = torch.from_numpy(enc.t0.astype(np.float32))
            d = torch.from_numpy(inp.d.astype(np.float32))
            v = torch.from_numpy(inp.v.astype(np.float32))
            assert self._out is not None  # inputs come with the frame that completes a tick
            logits = net.score(self._out, self._t0, d, v).numpy().astype(np.float64)
        logp = logits / self.temperature
        if self._prior is not None:
            with np.errstate(divide="ignore"):
                logp = logp + np.log(self._prior)
        self._belief = Belief(normalize_log(logp))
        return self._belief

    # -- checkpoints --------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Weights (float32 arrays, exact), temperature, fixed-head K, losses, provenance."""
        net = self._net()
        return {
            "weights": {k: v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()},
            "temperature": float(self.temperature),
            "n_fixed": self.n_fixed,
            "loss_history": np.asarray(self.loss_history, dtype=np.float32),
            "train_meta": dict(self.train_meta),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Inverse of `get_state`; weights missing or of the wrong shape raise `ValueError`."""
        self.n_fixed = None if state.get("n_fixed") is None else int(state["n_fixed"])
        net = PopNetModule(self.config, self.n_fixed)
        io.load_weights(net, state["weights"])
        temperature = float(state["temperature"])
        if not (np.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature must be > 0, got {temperature!r}")
        self.net = net
        self.temperature = temperature
        self.loss_history = [float(v) for v in np.asarray(state.get("loss_history", []))]
        self.train_meta = dict(state.get("train_meta", {}))
