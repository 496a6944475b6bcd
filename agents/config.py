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
from dataclasses import fields
from pathlib import Path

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
from eyesim.env import SaccadeConfig
from eyesim.plant import ModelLoadError
from eyesim.reward import Reward, RewardWeights

TRAIN_KEYS = {
    "episodes", "batch_envs", "updates_per_saccade", "random_episodes", "learning_starts",
    "buffer_size", "reward_transform", "reward_eps", "eval_every", "eval_chains",
    "eval_saccades", "snapshot_fractions", "torch_threads", "progress", "lr_final_fraction",
    "overlap", "explore_fraction", "explore_std", "explore_std_final", "restart_fraction",
    "restart_range_deg",
}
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
TOP_KEYS = {"agent", "env", "reward", "train", "eval", "record", "seed", "resume", "overwrite"}
EVAL_KEYS = {"enabled": bool, "n_chained": int, "n_mild": int, "seed": int}
RECORD_KEYS = {"enabled": bool, "every": int, "max_saccades": int, "live": None,
               "live_port": int, "live_web_port": int}  # live: checked by eyesim.live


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
    for key, value in given.items():
        d = defaults.get(key)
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
    frac = _real(train["explore_fraction"], "train.explore_fraction")
    if not 0.0 <= frac <= 1.0:
        raise ConfigError(f"train.explore_fraction must be in [0, 1], got {frac}")
    train["explore_fraction"] = frac
    restart = _real(train["restart_fraction"], "train.restart_fraction")
    if not 0.0 <= restart <= 1.0:
        raise ConfigError(f"train.restart_fraction must be in [0, 1], got {restart}")
    train["restart_fraction"] = restart
    train["restart_range_deg"] = _real(train["restart_range_deg"], "train.restart_range_deg", 0.0)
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
        env_cfg.check_model()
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
