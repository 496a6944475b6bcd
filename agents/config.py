"""The configuration of a training run: its schema, validation and the checks before training.

:func:`build_configs` validates every section of a composed Hydra config (one
:class:`ConfigError` line naming the bad key or value) and returns the task's
:class:`~eyesim.env.SaccadeConfig`, the agent's :class:`~agents.sac.SACConfig` and the train
dict; :func:`check_resume` refuses a resume that would change the run; :func:`preflight` runs
every check before anything is written (also from the Hydra callback ``on_run_start``, before
Hydra writes ``.hydra/``). :func:`load_run_config` reads a stored run's config over today's
defaults. The training loop is :mod:`agents.train`.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from agents import rundir
from agents.checkpoint import (
    ADDED_KEYS,
    allowed_summary,
    format_changes,
    load_checkpoint,
    resume_changes,
)
from agents.sac import SACConfig
from eyesim.env import RESTART_SETTLES, SaccadeConfig
from eyesim.live import DEFAULT_PORT, DEFAULT_WEB_PORT
from eyesim.plant import ModelLoadError
from eyesim.reward import Reward, RewardWeights
from eyesim.testsets import EVAL_SEED


# ------------------------------------------------------------------------------- schema
# The one source of every default: these dataclasses, the task's SaccadeConfig (eyesim/env.py),
# the agent's SACConfig (agents/sac.py) and the reward's RewardWeights (eyesim/reward.py). They
# are registered with Hydra's ConfigStore (:func:`register`) as ``base_config``,
# ``agent/base_sac`` and ``env/base_saccade``; the YAML files of conf/ hold only presets and
# what ``make train`` sets differently (each with its reason).
@dataclass
class TrainConfig:
    """``train.*``: the training loop (agents/train.py). Saccades are episodes."""

    episodes: int = 30000  # training budget, saccades (whole batches)
    batch_envs: int = 128  # saccades simulated per batch (vector env size)
    updates_per_saccade: float = 2.0  # gradient updates per collected saccade at the start ...
    updates_per_saccade_final: float | None = None  # ... and at the end (linear; None: constant)
    lr_final_fraction: float = 0.1  # learning rates decay linearly to this fraction at the end
    overlap: bool = True  # simulate the next batch while the last one's updates run
    random_episodes: int = 2048  # first saccades act uniformly at random (exploration)
    explore_fraction: float = 0.0  # fraction of each batch acting with wide Gaussian noise
    explore_std: float = 0.3  # its std in the pre-tanh action at the start ...
    explore_std_final: float = 0.3  # ... and at the end (linear)
    explore_pulse_only: bool = False  # the wide noise moves each motor's pulse (B, k), not D
    restart_fraction: float = 0.25  # a chain restarts after a saccade with this probability,
    restart_range_deg: float = 15.0  # settled at motor angles uniform in primary +- this
    small_goal_fraction: float = 0.0  # fraction of training goals with log-uniform amplitude
    small_goal_min_deg: float = 2.0  # ... from this amplitude (eyesim.goals.training_goals)
    restart_settle: str = "solve"  # the eye at rest there: "solve" its static equilibrium,
    # or "simulate" holding the motors 2.4 s (the same to 0.012 deg, 14-37 x the CPU)
    learning_starts: int = 1024  # no updates before the buffer holds this many saccades
    buffer_size: int = 10000  # replay capacity, saccades
    reward_transform: str = "log"  # critic target: "log" = -log(cost + reward_eps), or "none"
    reward_eps: float = 0.01  # offset of the log transform (cost units of eq. 7)
    eval_every: int = 4000  # saccades between evaluations (metrics.csv rows, checkpoint)
    eval_chains: int = 8  # quick evaluation: parallel chains ...
    eval_saccades: int = 32  # ... of this many chained saccades each (fixed seed)
    snapshot_fractions: list[float] = field(
        default_factory=lambda: [0.0, 0.1, 0.25, 0.5, 1.0])  # actor snapshots (Fig. 7)
    torch_threads: int = 1  # torch intra-op threads (the paper's nets are tiny)
    progress: bool = True  # tqdm progress bar


@dataclass
class EvalConfig:
    """``eval.*``: the final evaluation (agents/evaluate.py)."""

    enabled: bool = True  # table1.json, figures, report.md at the end of training
    n_chained: int = 1000  # the standard chained test set
    n_mild: int = 300  # the milder set: 5-30 deg saccades within +-30 deg
    seed: int = EVAL_SEED  # seed of the test sets' goals: the same test set for every run


@dataclass
class RecordConfig:
    """``record.*``: recordings and the live viewer (eyesim/recording.py, eyesim/live.py)."""

    enabled: bool = True  # training.rrd (Fig. 7 goals per evaluation) and saccades.rrd
    every: int = 2  # log every k-th simulation step
    max_saccades: int = 200  # saccades of the test sets written to saccades.rrd
    live: Any = False  # false, spawn, serve (browser) or a viewer's rerun+http://HOST:PORT/proxy
    live_port: int = DEFAULT_PORT  # gRPC port for live=spawn / live=serve
    live_web_port: int = DEFAULT_WEB_PORT  # web-viewer port for live=serve


@dataclass
class RunConfig:
    """The top level of a run's config besides its groups (agent, env, reward)."""

    seed: int = 0  # seeds the env chains, the agent and the test sets' policy noise
    resume: bool = False  # continue from <run_dir>/checkpoint.pt (hydra.run.dir = the run)
    overwrite: bool = False  # a fresh run may replace another run's results in its directory
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    record: RecordConfig = field(default_factory=RecordConfig)


#: SACConfig fields that are not the user's: set from ``seed``, ``train.reward_eps`` and the
#: reward's terms by :func:`build_configs` (``device``: the learner runs on the CPU).
AGENT_DERIVED = ("seed", "n_costs", "cost_eps")


def _kind(default) -> type | None:
    return bool if isinstance(default, bool) else int if isinstance(default, int) else None


def _plain_defaults(cls, exclude=()) -> dict:
    """The field defaults of dataclass ``cls`` as plain YAML values (tuples as lists, nested
    dataclasses as dicts; not what ``__post_init__`` makes of them), minus ``exclude``."""
    def plain(v):
        if is_dataclass(v):
            return _plain_defaults(type(v))
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v
    return {f.name: plain(f.default if f.default is not MISSING else f.default_factory())
            for f in fields(cls) if f.name not in exclude}


def schema_defaults() -> dict[str, dict]:
    """The registered default nodes: ``base_config``, ``agent/base_sac``, ``env/base_saccade``."""
    return {"base_config": _plain_defaults(RunConfig),
            "agent/base_sac": _plain_defaults(SACConfig, AGENT_DERIVED),
            "env/base_saccade": _plain_defaults(SaccadeConfig, ("weights",))}


def register() -> None:
    """Put the defaults into Hydra's ConfigStore (plain, untyped nodes: the values are checked
    by :func:`build_configs`, whose messages name the key; Hydra's type errors would not)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for name, node in schema_defaults().items():
        group, _, leaf = name.rpartition("/")
        cs.store(name=leaf, group=group or None, node=node)


register()

TRAIN_KEYS = {f.name for f in fields(TrainConfig)}
#: The Hydra configs: package data of an installed agents (``agents/conf``), else the
#: checkout's ``conf/`` folder beside the package.
CONF_DIR = next(p for p in (Path(__file__).resolve().parent / "conf",
                            Path(__file__).resolve().parent.parent / "conf") if p.is_dir())


def load_run_config(stored: dict) -> DictConfig:
    """A run's stored config merged over today's defaults (keys added since keep defaults).

    A run stored before the learner presets (its ``env`` has no ``k_scale``) was trained by
    the paper's learner, so its missing keys come from ``preset=paper``: an old run is read,
    evaluated and resumed as it was trained, not with today's default action map.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    stored = {k: v for k, v in stored.items() if k != "hydra"}
    overrides = [] if "k_scale" in (stored.get("env") or {}) else ["preset=paper"]
    if GlobalHydra.instance().is_initialized():
        base = compose("config", overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            base = compose("config", overrides=overrides)
    OmegaConf.set_struct(base, False)
    return OmegaConf.merge(base, OmegaConf.create(stored))


class ConfigError(ValueError):
    """A bad configuration value, found before training starts."""


# ------------------------------------------------------------------------- configuration
TOP_KEYS = {"agent", "env", "reward"} | {f.name for f in fields(RunConfig)}
def _field_kind(f) -> type | None:
    """The type :func:`_check_section` enforces: a field typed ``Any`` (record.live: a flag or
    an address, eyesim.live's to check) none, the others their default's."""
    return None if f.type in ("Any", Any) else _kind(f.default)


EVAL_KEYS = {f.name: _field_kind(f) for f in fields(EvalConfig)}
RECORD_KEYS = {f.name: _field_kind(f) for f in fields(RecordConfig)}


def _plain(node) -> dict:
    return OmegaConf.to_container(node, resolve=True) if node is not None else {}


def _check_keys(section: str, given: dict, known) -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ConfigError(f"unknown {section} key(s) {unknown}; known: {sorted(known)}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _integer(value, key: str, minimum: int | None = None) -> int:
    """``value`` as an int (an integral float such as 1e3 is accepted), else ConfigError."""
    if not _is_number(value) or not float(value).is_integer():
        raise ConfigError(f"{key} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{key} must be >= {minimum}, got {value!r}")
    return int(value)


def _real(value, key: str, minimum: float | None = None) -> float:
    if not _is_number(value) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{key} must be >= {minimum}, got {value!r}")
    return float(value)


def _flag(value, key: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    return value


def _check_types(section: str, given: dict, cls) -> None:
    """Numbers, flags and strings where the dataclass's defaults are (None defaults: any)."""
    defaults = {f.name: f.default for f in fields(cls)}
    optional = {f.name for f in fields(cls) if "None" in str(f.type)}  # e.g. "float | None"
    for key, value in given.items():
        d = defaults.get(key)
        if value is None and key in optional:
            continue
        if isinstance(d, bool):
            _flag(value, f"{section}.{key}")
        elif _is_number(d) and not _is_number(value):
            raise ConfigError(f"{section}.{key} must be a number, got {value!r}")
        elif isinstance(d, str) and not isinstance(value, str):
            raise ConfigError(f"{section}.{key} must be a string, got {value!r}")


#: The smallest value of each count of the eval and record sections.
MINIMUMS = {"eval.n_chained": 1, "eval.n_mild": 0, "eval.seed": 0, "record.every": 1,
            "record.max_saccades": 0, "record.live_port": 1, "record.live_web_port": 1}


def _check_section(section: str, given: dict, kinds: dict) -> None:
    _check_keys(section, given, kinds)
    for key, kind in kinds.items():
        if key in given and kind is not None:
            name = f"{section}.{key}"
            if kind is bool:
                _flag(given[key], name)
            else:
                _integer(given[key], name, MINIMUMS.get(name))


def _env_message(exc: Exception) -> str:
    """``env.<key> ...`` when SaccadeConfig's message starts with a key, else ``env: ...``."""
    msg = str(exc)
    first = msg.split(" ", 1)[0]
    return f"env.{msg}" if first in {f.name for f in fields(SaccadeConfig)} else f"env: {msg}"


def build_configs(cfg: DictConfig) -> tuple[SaccadeConfig, SACConfig, dict]:
    """Validate every section; raise ConfigError naming the bad key or value."""
    _check_keys("top-level", [k for k in cfg if k != "hydra"], TOP_KEYS)
    seed = _integer(cfg.get("seed"), "seed", 0)
    _flag(cfg.get("resume"), "resume")
    if _flag(cfg.get("overwrite", False), "overwrite") and cfg.get("resume"):
        raise ConfigError("resume=true continues the run in the directory, overwrite=true "
                          "replaces it: give one of them")
    weights = _plain(cfg.get("reward"))
    _check_keys("reward", weights, {f.name for f in fields(RewardWeights)})
    _check_types("reward", weights, RewardWeights)
    try:
        w = RewardWeights(**weights)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"reward: {exc}") from exc
    env = _plain(cfg.get("env"))
    _check_types("env", env, SaccadeConfig)
    try:
        env_cfg = SaccadeConfig.from_dict({**env, "weights": w})
    except (TypeError, ValueError) as exc:
        raise ConfigError(_env_message(exc)) from exc
    agent = _plain(cfg.get("agent"))
    _check_keys("agent", agent, {f.name for f in fields(SACConfig)})
    _check_types("agent", agent, SACConfig)
    try:
        sac_cfg = SACConfig(**{**agent, "seed": seed})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"agent: {exc}") from exc
    _check_section("eval", _plain(cfg.get("eval")), EVAL_KEYS)
    _check_section("record", _plain(cfg.get("record")), RECORD_KEYS)
    train = _plain(cfg.get("train"))
    _check_keys("train", train, TRAIN_KEYS)
    for key in ("episodes", "batch_envs", "buffer_size", "eval_every", "eval_chains",
                "eval_saccades", "torch_threads"):
        train[key] = _integer(train[key], f"train.{key}", 1)
    for key in ("random_episodes", "learning_starts"):
        train[key] = _integer(train[key], f"train.{key}", 0)
        if train["episodes"] < train[key]:  # the run would end before the policy acts/learns
            raise ConfigError(
                f"train.episodes ({train['episodes']}) is below train.{key} ({train[key]}): "
                f"the run would end before the policy " + (
                    "ever acts" if key == "random_episodes" else "learns anything")
                + f"; raise the budget or lower train.{key}")
    for key, value in ADDED_KEYS.items():  # a config written before the key existed
        if key.startswith("train."):
            train.setdefault(key.removeprefix("train."), value)
    for key in ("updates_per_saccade", "reward_eps", "explore_std", "explore_std_final"):
        train[key] = _real(train[key], f"train.{key}", 0.0)
    if train["updates_per_saccade_final"] is not None:
        train["updates_per_saccade_final"] = _real(train["updates_per_saccade_final"],
                                                   "train.updates_per_saccade_final", 0.0)
    frac = _real(train["explore_fraction"], "train.explore_fraction")
    if not 0.0 <= frac <= 1.0:
        raise ConfigError(f"train.explore_fraction must be in [0, 1], got {frac}")
    train["explore_fraction"] = frac
    if not isinstance(train["explore_pulse_only"], bool):
        raise ConfigError(f"train.explore_pulse_only must be true or false, got "
                          f"{train['explore_pulse_only']!r}")
    restart = _real(train["restart_fraction"], "train.restart_fraction")
    if not 0.0 <= restart <= 1.0:
        raise ConfigError(f"train.restart_fraction must be in [0, 1], got {restart}")
    train["restart_fraction"] = restart
    train["restart_range_deg"] = _real(train["restart_range_deg"], "train.restart_range_deg", 0.0)
    small = _real(train["small_goal_fraction"], "train.small_goal_fraction")
    if not 0.0 <= small <= 1.0:
        raise ConfigError(f"train.small_goal_fraction must be in [0, 1], got {small}")
    train["small_goal_fraction"] = small
    train["small_goal_min_deg"] = _real(train["small_goal_min_deg"], "train.small_goal_min_deg",
                                        0.0)
    if small > 0 and not train["small_goal_min_deg"] > 0:
        raise ConfigError("train.small_goal_min_deg must be > 0 deg when "
                          "train.small_goal_fraction > 0")
    if train["restart_settle"] not in RESTART_SETTLES:
        raise ConfigError(f"train.restart_settle must be one of {list(RESTART_SETTLES)}, got "
                          f"{train['restart_settle']!r}")
    lr_final = _real(train["lr_final_fraction"], "train.lr_final_fraction")
    if not 0.0 < lr_final <= 1.0:
        raise ConfigError(f"train.lr_final_fraction must be in (0, 1], got {lr_final}")
    fractions = train["snapshot_fractions"]
    if not isinstance(fractions, list) or not all(
            _is_number(f) and 0.0 <= f <= 1.0 for f in fractions):
        raise ConfigError(f"train.snapshot_fractions must be a list of numbers in [0, 1], got "
                          f"{fractions!r}")
    _flag(train["progress"], "train.progress")
    _flag(train["overlap"], "train.overlap")
    if train["reward_transform"] not in ("log", "none"):
        raise ConfigError(f"train.reward_transform must be 'log' or 'none', got "
                          f"{train['reward_transform']!r}")
    if train["reward_transform"] == "log" and train["reward_eps"] <= 0:
        raise ConfigError("train.reward_eps must be > 0 with reward_transform=log")
    if sac_cfg.critic_heads == "costs":
        if train["reward_transform"] != "log":
            raise ConfigError("agent.critic_heads=costs predicts -log(sum of the costs + eps): "
                              "it needs train.reward_transform=log")
        sac_cfg.cost_eps = float(train["reward_eps"])  # the critic's transform is the target's
        sac_cfg.n_costs = len(Reward.from_weights(env_cfg.weights).weights)
    return env_cfg, sac_cfg, train


def check_resume(cfg: DictConfig, ck: dict, ckpt_path: Path) -> None:
    """ConfigError naming every key (both values) where ``cfg`` changes the checkpoint's run."""
    stored = _plain(load_run_config(ck["config"]))
    new = {k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k])
           else cfg[k] for k in cfg if k != "hydra"}
    changes = resume_changes(stored, new)
    if changes:
        overrides = ckpt_path.parent / ".hydra" / "overrides.yaml"
        hint = f" (its overrides: {overrides})" if overrides.is_file() else ""
        raise ConfigError(
            f"resume=true would change the run in {ckpt_path.parent}: {format_changes(changes)}. "
            f"Only {allowed_summary()} may change on resume; give the run's own settings"
            f"{hint}")


def _check_run_dir(run_dir: Path) -> None:
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"hydra.run.dir: cannot create the run directory {run_dir}: "
                          f"{exc.strerror or exc}") from exc
    if not os.access(run_dir, os.W_OK):
        raise ConfigError(f"hydra.run.dir: run directory {run_dir} is not writable")


_WARNED: set[str] = set()


def preflight(cfg: DictConfig, run_dir: str | Path):
    """Every check before training: config values, the resume, the run directory, recordings.

    Returns ``(env config, SAC config, train dict, checkpoint or None)``. Nothing in ``run_dir``
    is written but the directory itself (and a scratch file where recordings go). A fresh run
    refuses a directory that holds another run's results (unless ``overwrite=true``), and every
    run one whose lock another live process holds (:mod:`agents.rundir`).
    """
    run_dir = Path(run_dir)
    env_cfg, sac_cfg, tr = build_configs(cfg)
    ck = None
    try:
        rundir.RunLock.check(run_dir)
        if not cfg.resume:
            rundir.check_fresh(run_dir, overwrite=bool(cfg.get("overwrite", False)))
    except rundir.RunDirError as exc:
        raise ConfigError(str(exc)) from None
    if cfg.resume:
        ckpt_path = run_dir / "checkpoint.pt"
        if not ckpt_path.is_file():
            raise ConfigError(f"resume=true but no checkpoint at {ckpt_path}")
        ck = load_checkpoint(ckpt_path)
        check_resume(cfg, ck, ckpt_path)
    try:  # what only the model file knows: that it loads, and its plant's motors
        description = env_cfg.check_model()
        if not env_cfg.matches_plant(description) and env_cfg.model_path not in _WARNED:
            _WARNED.add(env_cfg.model_path)  # your own model: say whose numbers it gets (once)
            print(f"warning: env.model_path {env_cfg.model_path} has motors "
                  f"{list(description.motor_names)}, not plant {env_cfg.plant!r}'s: the task "
                  f"numbers (ranges, scales) are conf/plant/{env_cfg.plant}.yaml's; a plant of "
                  f"its own is models/<name>/ and conf/plant/<name>.yaml", file=sys.stderr)
    except ModelLoadError as exc:
        raise ConfigError(f"env.model_path: {exc}") from None
    except ValueError as exc:
        raise ConfigError(_env_message(exc)) from None
    _check_run_dir(run_dir)
    _check_recordings(cfg, run_dir)
    return env_cfg, sac_cfg, tr, ck


def _check_recordings(cfg: DictConfig, run_dir: Path) -> None:
    if not cfg.record.enabled:
        return
    from eyesim import recording

    try:
        recording.check_writable(run_dir / "training.rrd")
        recording.check_writable(run_dir / "saccades.rrd")  # written by the final evaluation
    except recording.RecordingPathError as exc:
        raise ConfigError(str(exc)) from exc


#: Config groups whose choice a user names on the command line (``plant=eye6``).
CHOICE_GROUPS = ("plant", "preset", "reward")


def group_choices(group: str, conf_dir: Path = CONF_DIR) -> list[str]:
    """The options of config group ``group``: the names of ``conf/<group>/*.yaml``."""
    return sorted(p.stem for p in (Path(conf_dir) / group).glob("*.yaml"))


def check_choices(argv: list[str], conf_dir: Path = CONF_DIR) -> str | None:
    """The problem with an unknown ``plant=`` / ``preset=`` / ``reward=`` choice in ``argv``
    (one line listing the options), else None. Sweep values (``a,b``) are checked one by one;
    Hydra's sweep functions (``choice(...)``) are left to Hydra."""
    for arg in argv:
        key, sep, value = arg.partition("=")
        key = key.lstrip("+~")
        if not sep or key not in CHOICE_GROUPS or "(" in value:
            continue
        options = group_choices(key, conf_dir)
        bad = [v for v in value.split(",") if v.strip() not in options]
        if bad:
            return (f"{key}={bad[0]}: no such {key} (conf/{key}/{bad[0]}.yaml); "
                    f"{key}s: {', '.join(options)}")
    return None


def exit_on_bad_choice(argv: list[str]) -> None:
    """Before Hydra composes: one line and exit status 2 for an unknown group choice."""
    problem = check_choices(argv)
    if problem is not None:
        import sys

        print(f"error: {problem}", file=sys.stderr)
        raise SystemExit(2)
