"""The validated settings of one training run, built from a plain (resolved) config dict.

This is the boundary between Hydra's world and the core: the command line hands over a
plain dict, and what comes out is frozen dataclasses whose every field is checked. Each
error names the key, the value and what is allowed, in one line, so that a typo in a
sweep fails before anything is trained or logged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from mcq.channels import BOUNDS_MODES, CHANNELS, MODALITIES, channel_bounds, modality_label
from mcq.discretizer import UniformGrid
from mcq.q_table import dense_bytes

__all__ = [
    "ConfigError",
    "EnvSettings",
    "ModalitySettings",
    "DiscretizerSettings",
    "AgentSettings",
    "RunSettings",
    "TrackingSettings",
    "EvalSettings",
    "SOLVE_RULES",
    "Settings",
    "settings_from_dict",
    "fast_engine_unsupported",
    "flatten",
]

ENGINES = ("auto", "fast", "gym")
FAST_ENV_IDS = ("MountainCar-v0",)
TABLE_KINDS = ("auto", "dense", "sparse")

#: Top-level keys only experiment overlays (conf/experiment/) set: they steer Hydra's sweep,
#: not the run, so they are checked here but are not part of :class:`Settings`.
OVERLAY_KEYS = ("seeds",)


class ConfigError(ValueError):
    """A config value is not allowed; the message names key, value and what is allowed."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}={_show(value)} is not allowed; {allowed}")


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_show(v) for v in value) + "]"
    return str(value)


@dataclass(frozen=True)
class EnvSettings:
    id: str = "MountainCar-v0"
    """Gymnasium id; the fast engine reproduces only MountainCar-v0's dynamics."""
    max_episode_steps: int = 200
    """Time limit of an episode (MountainCar-v0's own is 200)."""


@dataclass(frozen=True)
class ModalitySettings:
    name: str = "fm0"
    """Preset name (fm0 ... fm4, Table II) or a label for a custom channel list."""
    channels: tuple[str, ...] = MODALITIES["fm0"]
    """Feedback channels the agent observes, a subset of x, v, x_prev, v_prev, dx, dv."""
    bounds: tuple[tuple[str, float, float], ...] = ()
    """Per-channel bounds that replace the discretizer's mode, e.g. ``{v: [-1.2, 0.6]}``
    (how the paper code's FM4 squeezed velocity into position's bounds)."""

    @property
    def label(self) -> str:
        """The preset's name, or the channels joined by '+' when they were overridden."""
        return modality_label(self.name, self.channels) if not self.bounds else self.name


@dataclass(frozen=True)
class DiscretizerSettings:
    name: str = "uniform"
    """Only a uniform grid exists today."""
    bins: tuple[int, ...] = (10, 10)
    """Bins per channel (a single int in the config applies to every channel)."""
    bounds: str = "physical"
    """'physical' (environment and dynamics bounds) or 'paper' (the paper code's doubled deltas)."""


@dataclass(frozen=True)
class AgentSettings:
    name: str = "q_learning"
    alpha: float = 0.1
    """Learning rate, in (0, 1]."""
    gamma: float = 0.95
    """Discount, in [0, 1]."""
    epsilon: float = 0.95
    """Exploration probability of the first episode, in [0, 1]."""
    epsilon_decay: float = 0.35
    """Factor applied to epsilon after every episode, in (0, 1]."""
    epsilon_min: float = 0.0
    """Floor of epsilon, in [0, epsilon]."""
    q_init: tuple[float, float] = (0.0, 2.0)
    """Initial Q-values are uniform in [low, high): the paper's optimistic start."""
    goal_reward: float = 0.0
    """Target of the step that reaches the goal (no bootstrap)."""
    max_table_mb: float = 256.0
    """Budget of a dense table; above it 'auto' chooses a sparse one."""
    table: str = "auto"
    """'auto', 'dense' or 'sparse'."""


@dataclass(frozen=True)
class RunSettings:
    seed: int = 0
    """Seeds the environment, the exploration stream and the initial Q-values."""
    max_episodes: int = 10000
    """Episodes at most."""
    wins_to_solve: int = 10
    """Consecutive wins that count as solved (the run stops there)."""
    stats_every: int = 100
    """Window of the min/mean/max reward series (the paper used 2)."""
    record_every: int = 25
    """Keep the trajectory of every k-th episode (and of the last one)."""
    snapshot_episodes: tuple[int, ...] = (400, 800, 1200)
    """Episodes after which a copy of the Q-table is kept for the figures."""
    solve_rule: str = "streak"
    """When the run stops before ``max_episodes``: 'streak' (``wins_to_solve`` wins in a row, the
    paper's rule), 'greedy' (the first ``eval.consecutive`` greedy evaluations in a row at or above
    ``eval.threshold``; needs ``eval.every`` > 0) or 'none' (train the whole budget)."""


@dataclass(frozen=True)
class TrackingSettings:
    uri: str = "sqlite:///mlflow.db"
    """MLflow tracking URI."""
    experiment: str = "mcq"
    """MLflow experiment name."""
    enabled: bool = True
    """Log the run to MLflow at all."""
    tags: tuple[tuple[str, str], ...] = ()
    """Extra MLflow tags of the run (an experiment overlay sets ``experiment: exp3``)."""
    figures: bool = True
    """Draw and log the run's figures (a sweep of hundreds of runs may skip them: the
    report redraws them from the artifacts, and they cost more than the training)."""
    series_every: int = 1
    """Log every k-th episode of the per-episode series (the artifacts keep every episode)."""


# --- greedy evaluation (issue 12) ------------------------------------------------------

SOLVE_RULES = ("streak", "greedy", "none")


@dataclass(frozen=True)
class EvalSettings:
    """Greedy evaluation during training: no learning, no exploration, the same starts for every agent.

    Ten wins in a row while exploring (the paper's criterion) says little about the policy that was
    learned; playing the table greedily from fixed starts says what it does.
    """

    every: int = 100
    """Episodes between two evaluations (after episodes every, 2 * every, ...); 0 turns evaluation off.
    The final table is evaluated too, when the run ends between two evaluations."""
    starts: int = 100
    """Start states of an evaluation: MountainCar-v0's first ``starts`` resets after seeding it with
    ``seed``, the same for every agent, seed, modality and evaluation."""
    seed: int = 1_000_000
    """Environment seed of the start states (far from the training seeds 0, 1, ...)."""
    threshold: float = 0.9
    """Share of starts reaching the goal that counts as a successful evaluation, in [0, 1]."""
    consecutive: int = 3
    """Successful scheduled evaluations in a row that count as a robust solve."""


def _eval_settings(cfg: Any) -> EvalSettings:
    e, d = _section(cfg, "eval", EvalSettings), EvalSettings()
    return EvalSettings(
        every=_integer("eval.every", e.get("every", d.every), 0),
        starts=_integer("eval.starts", e.get("starts", d.starts), 1),
        seed=_integer("eval.seed", e.get("seed", d.seed), 0),
        threshold=_number("eval.threshold", e.get("threshold", d.threshold), 0, 1, what=", 0 <= threshold <= 1"),
        consecutive=_integer("eval.consecutive", e.get("consecutive", d.consecutive), 1),
    )


# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    env: EnvSettings = EnvSettings()
    modality: ModalitySettings = ModalitySettings()
    discretizer: DiscretizerSettings = DiscretizerSettings()
    agent: AgentSettings = AgentSettings()
    run: RunSettings = RunSettings()
    engine: str = "auto"
    """Which engine runs the loop: 'fast' (the compiled kernel), 'gym' (the reference, around the
    Gymnasium object) or 'auto' (fast when :func:`fast_engine_unsupported` finds nothing, else gym)."""
    tracking: TrackingSettings = TrackingSettings()
    eval: EvalSettings = EvalSettings()

    def channel_bounds(self):
        """Low and high bound of each channel: the bounds mode, then the modality's overrides."""
        return channel_bounds(self.modality.channels, self.discretizer.bounds, self.modality.bounds)

    def grid(self) -> UniformGrid:
        low, high = self.channel_bounds()
        return UniformGrid.build(low, high, self.discretizer.bins)

    @property
    def n_states(self) -> int:
        n = 1
        for b in self.discretizer.bins:
            n *= b
        return n

    @property
    def dense_table(self) -> bool:
        """Whether the Q-table is dense (decided from ``agent.table`` and the budget)."""
        if self.agent.table == "auto":
            return dense_bytes(self.n_states) <= self.agent.max_table_mb * 2**20
        return self.agent.table == "dense"

    def to_dict(self) -> dict:
        """Plain nested dict (lists for tuples), the form logged and written as config.yaml."""
        d = _plain(asdict(self))
        d["modality"]["bounds"] = {n: [lo, hi] for n, lo, hi in self.modality.bounds}
        d["tracking"]["tags"] = dict(self.tracking.tags)
        return d


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """``{'agent': {'alpha': 0.1}}`` -> ``{'agent.alpha': 0.1}`` (lists stay values)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


# --- validation -----------------------------------------------------------------------


def _section(d: Any, name: str, cls) -> dict:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise ConfigError(name, d, f"expected a mapping with keys {', '.join(f.name for f in fields(cls))}")
    allowed = [f.name for f in fields(cls)]
    for k in d:
        if k not in allowed:
            raise ConfigError(
                f"{name}.{k}", d[k], f"unknown config key; allowed keys in '{name}': {', '.join(allowed)}"
            )
    return d


def _number(key, value, lo=None, hi=None, lo_open=False, hi_open=False, what="") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(key, value, f"allowed: a finite number{what}")
    ok = True
    if lo is not None:
        ok &= value > lo if lo_open else value >= lo
    if hi is not None:
        ok &= value < hi if hi_open else value <= hi
    if not ok:
        raise ConfigError(key, value, f"allowed: {what.strip(' ,') or 'in range'}")
    return float(value)


def _integer(key, value, minimum=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(key, value, "allowed: an integer" + (f" >= {minimum}" if minimum is not None else ""))
    if minimum is not None and value < minimum:
        raise ConfigError(key, value, f"allowed: an integer >= {minimum}")
    return int(value)


def _choice(key, value, options) -> str:
    if value not in options:
        raise ConfigError(key, value, f"allowed: {', '.join(options)}")
    return value


def fast_engine_unsupported(s: Settings) -> str | None:
    """Why the fast engine cannot run ``s`` (one line naming the key and value), or None.

    The kernel reproduces MountainCar-v0's dynamics and nothing else; every channel, grid,
    table kind and run option is supported.
    """
    if s.env.id not in FAST_ENV_IDS:
        return f"the fast engine cannot run env.id={s.env.id}, only {', '.join(FAST_ENV_IDS)}"
    return None


def settings_from_dict(cfg: dict) -> Settings:
    """Validate a resolved config dict and return :class:`Settings` (raises :class:`ConfigError`)."""
    top = {f.name for f in fields(Settings)} | set(OVERLAY_KEYS)
    for k in cfg:
        if k not in top:
            raise ConfigError(k, cfg[k], f"unknown config key; allowed top-level keys: {', '.join(sorted(top))}")
    if "seeds" in cfg:
        _integer("seeds", cfg["seeds"], 1)

    e = _section(cfg.get("env"), "env", EnvSettings)
    env = EnvSettings(
        id=_choice("env.id", e.get("id", "MountainCar-v0"), ("MountainCar-v0",)),
        max_episode_steps=_integer("env.max_episode_steps", e.get("max_episode_steps", 200), 1),
    )

    m = _section(cfg.get("modality"), "modality", ModalitySettings)
    name = m.get("name", "fm0")
    if not isinstance(name, str) or not name:
        raise ConfigError("modality.name", name, f"allowed: {', '.join(MODALITIES)} or a label")
    channels = m.get("channels", MODALITIES.get(name))
    if channels is None:
        raise ConfigError("modality.name", name, f"allowed: {', '.join(MODALITIES)} (or give modality.channels)")
    if isinstance(channels, str) or not isinstance(channels, (list, tuple)) or len(channels) == 0:
        raise ConfigError("modality.channels", channels, f"allowed: a non-empty list of {', '.join(CHANNELS)}")
    for c in channels:
        if c not in CHANNELS:
            raise ConfigError("modality.channels", channels, f"unknown channel {c!r}; allowed: {', '.join(CHANNELS)}")
    if len(set(channels)) != len(channels):
        raise ConfigError("modality.channels", channels, "allowed: each channel at most once")
    overrides = m.get("bounds") or {}
    if not isinstance(overrides, dict):
        raise ConfigError("modality.bounds", overrides, "allowed: a mapping channel -> [low, high]")
    bounds = []
    for c, lh in overrides.items():
        if c not in channels:
            raise ConfigError(
                f"modality.bounds.{c}", lh, f"allowed: bounds only for this modality's channels ({', '.join(channels)})"
            )
        if not isinstance(lh, (list, tuple)) or len(lh) != 2:
            raise ConfigError(f"modality.bounds.{c}", lh, "allowed: [low, high] with low < high")
        lo = _number(f"modality.bounds.{c}", lh[0])
        hi = _number(f"modality.bounds.{c}", lh[1])
        if not lo < hi:
            raise ConfigError(f"modality.bounds.{c}", lh, "allowed: [low, high] with low < high")
        bounds.append((c, lo, hi))
    modality = ModalitySettings(name=name, channels=tuple(channels), bounds=tuple(bounds))

    dz = _section(cfg.get("discretizer"), "discretizer", DiscretizerSettings)
    _choice("discretizer.name", dz.get("name", "uniform"), ("uniform",))
    bins = dz.get("bins", 10)
    if isinstance(bins, (list, tuple)):
        if len(bins) != len(channels):
            raise ConfigError("discretizer.bins", bins, f"allowed: one int, or one per channel ({len(channels)})")
        bins_t = tuple(_integer("discretizer.bins", b, 1) for b in bins)
    else:
        bins_t = (_integer("discretizer.bins", bins, 1),) * len(channels)
    discretizer = DiscretizerSettings(
        bins=bins_t, bounds=_choice("discretizer.bounds", dz.get("bounds", "physical"), tuple(BOUNDS_MODES))
    )

    a = _section(cfg.get("agent"), "agent", AgentSettings)
    _choice("agent.name", a.get("name", "q_learning"), ("q_learning",))
    epsilon = _number("agent.epsilon", a.get("epsilon", 0.95), 0, 1, what=", 0 <= epsilon <= 1")
    q_init = a.get("q_init", [0.0, 2.0])
    if not isinstance(q_init, (list, tuple)) or len(q_init) != 2:
        raise ConfigError("agent.q_init", q_init, "allowed: [low, high] with low <= high")
    q_lo = _number("agent.q_init", q_init[0])
    q_hi = _number("agent.q_init", q_init[1])
    if q_hi < q_lo:
        raise ConfigError("agent.q_init", q_init, "allowed: [low, high] with low <= high")
    agent = AgentSettings(
        alpha=_number("agent.alpha", a.get("alpha", 0.1), 0, 1, lo_open=True, what=", 0 < alpha <= 1"),
        gamma=_number("agent.gamma", a.get("gamma", 0.95), 0, 1, what=", 0 <= gamma <= 1"),
        epsilon=epsilon,
        epsilon_decay=_number(
            "agent.epsilon_decay", a.get("epsilon_decay", 0.35), 0, 1, lo_open=True, what=", 0 < epsilon_decay <= 1"
        ),
        epsilon_min=_number(
            "agent.epsilon_min", a.get("epsilon_min", 0.0), 0, epsilon, what=", 0 <= epsilon_min <= epsilon"
        ),
        q_init=(q_lo, q_hi),
        goal_reward=_number("agent.goal_reward", a.get("goal_reward", 0.0)),
        max_table_mb=_number("agent.max_table_mb", a.get("max_table_mb", 256.0), 0, None, lo_open=True, what=", > 0"),
        table=_choice("agent.table", a.get("table", "auto"), TABLE_KINDS),
    )

    r = _section(cfg.get("run"), "run", RunSettings)
    snaps = r.get("snapshot_episodes", [400, 800, 1200])
    if not isinstance(snaps, (list, tuple)):
        raise ConfigError("run.snapshot_episodes", snaps, "allowed: a list of episode numbers >= 1")
    run = RunSettings(
        seed=_integer("run.seed", r.get("seed", 0), 0),
        max_episodes=_integer("run.max_episodes", r.get("max_episodes", 10000), 1),
        wins_to_solve=_integer("run.wins_to_solve", r.get("wins_to_solve", 10), 1),
        stats_every=_integer("run.stats_every", r.get("stats_every", 100), 1),
        record_every=_integer("run.record_every", r.get("record_every", 25), 1),
        snapshot_episodes=tuple(sorted({_integer("run.snapshot_episodes", s, 1) for s in snaps})),
        solve_rule=_choice("run.solve_rule", r.get("solve_rule", "streak"), SOLVE_RULES),
    )
    evaluation = _eval_settings(cfg.get("eval"))
    if run.solve_rule == "greedy" and evaluation.every == 0:
        raise ConfigError("run.solve_rule", "greedy", "allowed only with eval.every > 0; or streak, none")

    engine = _choice("engine", cfg.get("engine", "auto"), ENGINES)

    t = _section(cfg.get("tracking"), "tracking", TrackingSettings)
    uri = t.get("uri", "sqlite:///mlflow.db")
    if not isinstance(uri, str) or not uri:
        raise ConfigError("tracking.uri", uri, "allowed: an MLflow tracking URI")
    experiment = t.get("experiment", "mcq")
    if not isinstance(experiment, str) or not experiment:
        raise ConfigError("tracking.experiment", experiment, "allowed: a non-empty name")
    enabled = t.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError("tracking.enabled", enabled, "allowed: true, false")
    tags = t.get("tags") or {}
    if not isinstance(tags, dict):
        raise ConfigError("tracking.tags", tags, "allowed: a mapping of tag name -> value")
    figures = t.get("figures", True)
    if not isinstance(figures, bool):
        raise ConfigError("tracking.figures", figures, "allowed: true, false")
    tracking = TrackingSettings(
        uri=uri,
        experiment=experiment,
        enabled=enabled,
        tags=tuple((str(k), str(v)) for k, v in tags.items()),
        figures=figures,
        series_every=_integer("tracking.series_every", t.get("series_every", 1), 1),
    )

    settings = Settings(env, modality, discretizer, agent, run, engine, tracking, evaluation)
    if settings.n_states * 3 >= 2**63:  # state indices and the init hash's (state, action) are 64-bit
        raise ConfigError(
            "discretizer.bins",
            list(bins_t),
            f"{settings.n_states} cells overflow a 64-bit state index; allowed: fewer bins",
        )
    if engine == "fast" and (reason := fast_engine_unsupported(settings)) is not None:
        raise ConfigError("engine", engine, f"{reason}; allowed: gym, auto")
    if agent.table == "dense" and dense_bytes(settings.n_states) > agent.max_table_mb * 2**20:
        need = dense_bytes(settings.n_states) / 2**20
        raise ConfigError(
            "agent.table",
            "dense",
            f"a dense table of {settings.n_states} states needs {need:.0f} MB "
            f"> agent.max_table_mb={agent.max_table_mb:g}; "
            "allowed: sparse, auto, or a larger agent.max_table_mb",
        )
    return settings
