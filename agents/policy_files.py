r"""Trained policies on disk: the model file, its record, and loading either back as a policy with ``predict``.

A trained policy is stored as ``<algo>_<env>_seed<S>.zip`` (the SB3 model) beside ``<same stem>.json``: the
algorithm, env id and env options, the observation normalisation statistics (``mean``, ``var``, ``clip_obs``,
``epsilon`` of ``VecNormalize``, as ``obs_n = clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)``), the
hyperparameters, seed, budget and the command that trained it. :func:`load_policy` returns an object with SB3's
``predict`` that applies that normalisation, so a shipped model is evaluated exactly like the PID
(:func:`lathe_env.evaluation.evaluate` and every other function that takes a policy run it with its own
``env_kwargs``: :func:`lathe_env.evaluation.policy_env_config`).
Records written elsewhere are read too: an rl-zoo3 run folder (``config.yml``, ``args.yml``,
``vecnormalize.pkl``), or a bare SB3 model with its env options and a ``VecNormalize.save`` file passed along.
Loading unpickles the model's objects (SB3's format): load model files from trusted sources only.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agents.sb3 import ALGOS, BACKENDS, algo_class, normalize_kwargs
from lathe_env.atomic import atomic_output, atomic_write
from lathe_env.envs.config import EnvConfig

if TYPE_CHECKING:
    import yaml

__all__ = [
    "SB3Policy",
    "atomic_json",
    "check_normalization",
    "check_record_normalises",
    "check_spaces",
    "env_config_for",
    "load_policy",
    "normalization_from_vecnormalize",
    "normalization_stats",
    "read_record",
    "record_env_config",
    "save_model_atomic",
    "save_policy",
    "zoo_record",
]


def normalization_stats(venv: Any) -> dict[str, Any] | None:
    """The observation statistics of a ``VecNormalize`` in ``venv``'s wrapper chain (JSON-able), or None."""
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_wrapper

    vn = unwrap_vec_wrapper(venv, VecNormalize) if venv is not None else None
    if vn is None or not isinstance(vn, VecNormalize) or not vn.norm_obs:
        return None
    return _stats_of(vn)


def _stats_of(vn: Any) -> dict[str, Any]:
    """The observation statistics of a ``VecNormalize`` (its ``obs_rms`` a RunningMeanStd of Box observations)."""
    rms: Any = vn.obs_rms
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
        "clip_obs": float(vn.clip_obs),
        "epsilon": float(vn.epsilon),
    }


class SB3Policy:
    """A trained SB3 model with its observation normalisation, behind SB3's ``predict``.

    ``predict(observation, state, episode_start, deterministic)`` normalises the raw env observations as
    ``VecNormalize`` did in training and calls the model (recurrent models get ``state`` and ``episode_start``).
    ``env_config`` holds the env options the model was trained with (observation history, action range; the
    evaluation draws no conditions itself, so its ``randomize`` does not matter there).
    """

    def __init__(
        self,
        model: Any,
        norm: dict[str, Any] | None,
        env_config: EnvConfig | dict[str, Any],
        name: str,
        algo: str,
        residual_volts: float | None = None,
        residual_on: str = "pid",
    ) -> None:
        self.model = model
        self.residual_volts = residual_volts
        self.name = name
        self.algo = algo
        self.env_config = EnvConfig.from_kwargs(env_config)
        self.residual: Any = None
        if residual_volts is not None:
            from agents.residual import ResidualController

            # the base of the model's rig (the tuned PID or the scheduled LQG)
            self.residual = ResidualController(residual_volts, residual_on, self.env_config.version)
        self._norm = norm
        if norm is not None:
            self._mean = np.asarray(norm["mean"], dtype=np.float64)
            self._scale = 1.0 / np.sqrt(np.asarray(norm["var"], dtype=np.float64) + norm["epsilon"])
            self._clip = float(norm["clip_obs"])
            shape = getattr(model.observation_space, "shape", None)
            if shape is not None and tuple(shape) != self._mean.shape:
                raise ValueError(
                    f"{name}: normalisation statistics of shape {self._mean.shape} for observations {shape}"
                )

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env options as keyword arguments (``gym.make``); the functions of :mod:`lathe_env.evaluation` that
        take a policy read them as its own (:func:`lathe_env.evaluation.policy_env_config`)."""
        return self.env_config.to_kwargs()

    @property
    def normalization(self) -> dict[str, Any] | None:
        """The observation statistics applied by :meth:`normalize` (None: observations pass unchanged)."""
        return self._norm

    def normalize(self, observation: NDArray[Any]) -> NDArray[np.float32]:
        """``clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)`` (identity without statistics)."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._norm is None:
            return obs.astype(np.float32)
        return np.clip((obs - self._mean) * self._scale, -self._clip, self._clip).astype(np.float32)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], Any]:
        """SB3's interface on raw TurningEnv observations ``(n_envs, obs_dim)``; a residual policy's ``state`` is
        the pair (base controller's memory, model state) and its action the sum of :mod:`agents.residual`."""
        if self.residual is None:
            return self.model.predict(
                self.normalize(observation), state=state, episode_start=episode_start, deterministic=deterministic
            )
        base_state, model_state = (None, None) if state is None else state
        base, base_state = self.residual.base_action(observation, base_state, episode_start)
        act, model_state = self.model.predict(
            self.normalize(observation), state=model_state, episode_start=episode_start, deterministic=deterministic
        )
        sent, base_state = self.residual.combine(base, act, base_state)
        return sent, (base_state, model_state)

    @property
    def backend(self) -> str:
        """The library of the model (:data:`agents.sb3.BACKENDS`): ``"sbx"`` for SBX's JAX models, else ``"sb3"``."""
        return "sbx" if type(self.model).__module__.startswith("sbx") else "sb3"

    #: where :func:`load_policy` read the model: (path, env_config, vecnormalize); None for one built in memory
    source: tuple[str, EnvConfig | None, str | None] | None = None

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled as the file it was loaded from (:func:`load_policy` again in the other process: the processes
        of :mod:`lathe_env.evaluation.parallel_search` need the policy, and a JAX or torch model does not pickle
        by itself); a policy built in memory does not pickle."""
        if self.source is None:
            raise TypeError(f"{self.name}: an SB3Policy pickles only as the file it was loaded from (load_policy)")
        return (load_policy, self.source)

    def schedule(self, rpm: Any, b0: Any, position: Any = None) -> None:
        """Each env's programmed condition, for a residual policy on the scheduled LQG
        (:meth:`agents.lqg.LQG.schedule`; the evaluation calls it after each reset); otherwise nothing."""
        if self.residual is not None:
            self.residual.schedule(rpm, b0, position)


def atomic_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    text = json.dumps(data, indent=2, sort_keys=False, default=_json_default) + "\n"
    atomic_write(path, text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to ``path`` (a .zip) through a temporary file and a rename."""
    # SB3 appends .zip to names without it: the temporary name must end in .zip itself
    atomic_output(path, lambda tmp: model.save(tmp), suffix=".zip")


def save_policy(model: Any, path: str | Path, config: dict[str, Any], venv: Any = None) -> Path:
    """Write the model ``path`` (.zip) and its sidecar ``path.with_suffix('.json')``: ``config`` plus the
    observation normalisation statistics of ``venv``. Both atomically, the model first."""
    p = Path(path)
    if p.suffix != ".zip":
        raise ValueError(f"model path must end in .zip, got {str(p)!r}")
    save_model_atomic(model, p)
    meta = {**config, "normalization": normalization_stats(venv)}
    atomic_json(p.with_suffix(".json"), meta)
    return p


def env_config_for(env_id: str, env_kwargs: dict[str, Any] | None = None) -> EnvConfig:
    """The full env configuration of ``env_id`` (its registered options) with ``env_kwargs`` on top."""
    import gymnasium as gym

    spec = gym.spec(env_id)
    return EnvConfig.from_kwargs(dict(spec.kwargs), **(env_kwargs or {}))


def record_env_config(meta: dict[str, Any], where: str) -> EnvConfig | None:
    """The env configuration a model record stores: ``env_config`` (every option), or for records written before
    it existed ``env_id`` + ``env_kwargs`` (the registered options of the id with the run's on top); ``None``
    when the record has neither."""
    try:
        if "env_config" in meta:
            return EnvConfig.from_dict(meta["env_config"])
        if "env_kwargs" in meta:
            return env_config_for(str(meta.get("env_id", "lathe_env/Turning-v0")), dict(meta["env_kwargs"]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: bad env options in the model record: {exc}") from None
    return None


def read_record(path: Path) -> dict[str, Any]:
    """The JSON record ``path`` of a model, or ``{}`` when there is none; a file that is not a JSON object is a
    ``ValueError`` naming it."""
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable model record: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: a model record must be a JSON object, got {type(meta).__name__}")
    return meta


def _positive_number(v: Any) -> bool:
    """A finite real number > 0 (not a bool)."""
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) and v > 0


def check_normalization(norm: Any, n_obs: int, where: str) -> dict[str, Any] | None:
    """The observation statistics of a record, checked: ``mean`` and ``var`` finite of length ``n_obs`` with
    ``var > 0``, ``clip_obs`` and ``epsilon`` finite and > 0. ``None`` passes (no normalisation)."""
    if norm is None:
        return None
    if not isinstance(norm, dict):
        raise ValueError(f"{where}: normalization must be an object or null, got {type(norm).__name__}")
    for key in ("mean", "var", "clip_obs", "epsilon"):
        if key not in norm:
            raise ValueError(f"{where}: normalization.{key} is missing")
    for key in ("mean", "var"):
        try:
            arr = np.asarray(norm[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: normalization.{key} must be a list of numbers") from None
        if arr.shape != (n_obs,):
            raise ValueError(f"{where}: normalization.{key} has shape {arr.shape}, the observations ({n_obs},)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{where}: normalization.{key} must be finite")
        if key == "var" and not np.all(arr > 0):
            raise ValueError(f"{where}: normalization.var must be > 0 everywhere, got {arr.min():g}")
    for key in ("clip_obs", "epsilon"):
        v = norm[key]
        if not _positive_number(v):
            raise ValueError(f"{where}: normalization.{key} must be a finite number > 0, got {v!r}")
    return norm


def check_record_normalises(meta: dict[str, Any], where: str) -> None:
    """A record whose own hyperparameters normalise observations (``normalize`` with ``norm_obs`` on, read as
    training reads it: :func:`agents.sb3.normalize_kwargs`) must carry the statistics: without them the policy
    would be fed raw observations and scored silently wrong. Records without hyperparameters (rl-zoo3's, a bare
    model's) are not ours to judge here."""
    hp = meta.get("hyperparams")
    if not isinstance(hp, dict) or meta.get("normalization") is not None or "normalize" not in hp:
        return
    kwargs = normalize_kwargs(hp["normalize"], f"{where}: hyperparams")
    if kwargs is not None and kwargs.get("norm_obs", True):
        state = "null" if "normalization" in meta else "missing"
        raise ValueError(
            f"{where}: the record's hyperparameters normalise observations (normalize: {hp['normalize']!r}, "
            f"norm_obs on) but its normalization statistics are {state}: restore the record (or pass the run's "
            "vecnormalize.pkl) rather than score the policy on raw observations"
        )


def check_spaces(model: Any, cfg: EnvConfig, where: str) -> None:
    """The model's spaces must be a lathe_env policy's under ``cfg``: observations ``Box((cfg.n_obs,))``, actions
    ``Box(-1, 1, (1,))``; a model of another env (or of other options) is refused, not scored."""
    from gymnasium import spaces

    obs_space, act_space = model.observation_space, model.action_space
    if not isinstance(obs_space, spaces.Box) or tuple(obs_space.shape) != (cfg.n_obs,):
        raise ValueError(
            f"{where}: the model observes {obs_space}, but its env options give observations of shape ({cfg.n_obs},)"
            f" (rig version {cfg.version}, obs={cfg.obs!r}, history={cfg.history}){_rig_hint(cfg, obs_space)}"
        )
    if (
        not isinstance(act_space, spaces.Box)
        or tuple(act_space.shape) != (1,)
        or not (np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0))
    ):
        raise ValueError(f"{where}: the model acts in {act_space}, a lathe_env policy in Box(-1.0, 1.0, (1,))")


def _rig_hint(cfg: EnvConfig, obs_space: Any) -> str:
    """For a shape mismatch: the rig versions whose observations (with the record's other options) have the
    model's shape, i.e. the record names another rig than the model was trained on (edited, or another model's)."""
    from lathe_env.params import VERSIONS

    shape = tuple(getattr(obs_space, "shape", None) or ())
    fits = []
    for v in VERSIONS:
        if v == cfg.version:
            continue
        try:
            other = dataclasses.replace(cfg, version=v)
        except ValueError:  # options of one rig only (v1's null bias on v0): not that rig
            continue
        if shape == (other.n_obs,):
            fits.append(f"rig version {v}")
    if not fits:
        return ""
    return f"; the model's shape is that of {' or '.join(fits)}: the record names another rig than the model's"


@functools.cache
def _zoo_loader() -> type[yaml.SafeLoader]:
    """rl-zoo3's ``config.yml``/``args.yml`` with their ``OrderedDict`` tags read as plain dicts (no code runs).
    Made on first use: PyYAML is the sb3 extra's, and a core install imports this module with the command line."""
    import yaml

    class _ZooLoader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        pairs = loader.construct_sequence(node.value[0], deep=True) if isinstance(node, yaml.SequenceNode) else []
        return {k: v for k, v in pairs}

    _ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    return _ZooLoader


def _zoo_yaml(path: Path) -> dict[str, Any]:
    import yaml  # the sb3 extra (pyyaml): imported when used

    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_zoo_loader())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: unreadable rl-zoo3 file: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping, got {type(data).__name__}")
    return data


def normalization_from_vecnormalize(path: Path) -> dict[str, Any] | None:
    """The observation statistics of a ``VecNormalize`` saved by SB3 or rl-zoo3 (``vecnormalize.pkl``), as the
    record's ``normalization``; None when it does not normalise observations. Unpickles: trusted files only."""
    import pickle

    try:
        with path.open("rb") as fh:
            vn = pickle.load(fh)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ValueError(f"{path}: not a VecNormalize file ({type(exc).__name__}: {exc})") from None
    rms = getattr(vn, "obs_rms", None)
    if rms is None or not hasattr(rms, "mean"):
        raise ValueError(f"{path}: not a VecNormalize of a Box observation space")
    if not getattr(vn, "norm_obs", True):
        return None
    return _stats_of(vn)


def zoo_record(model_path: Path) -> dict[str, Any]:
    """The record of a model saved by rl-zoo3 (``<run>/<env>.zip`` beside ``<run>/<env>/`` with ``config.yml``,
    ``args.yml`` and ``vecnormalize.pkl``): algorithm, env id, env options (the hyperparameter entry's, then
    the command line's) and normalisation; ``{}`` when ``model_path`` is not in such a run folder."""
    stats = model_path.with_suffix("")
    if not (stats / "config.yml").is_file():
        return {}
    config = _zoo_yaml(stats / "config.yml")
    args = _zoo_yaml(stats / "args.yml") if (stats / "args.yml").is_file() else {}
    record: dict[str, Any] = {"source": f"rl-zoo3 run {model_path.parent}"}
    if args.get("algo"):
        record["algo"] = str(args["algo"]).lower()
    env_id = args.get("env")
    env_kwargs = {**(config.get("env_kwargs") or {}), **(args.get("env_kwargs") or {})}
    if env_id:
        record["env_id"] = str(env_id)
        record["env_kwargs"] = env_kwargs
    if (stats / "vecnormalize.pkl").is_file():
        record["normalization"] = normalization_from_vecnormalize(stats / "vecnormalize.pkl")
    return record


def _model_file(path: Path) -> Path:
    """The model ``.zip`` of ``path``: the file itself, or in an rl-zoo3 run folder its ``<env>.zip``."""
    if path.is_dir():
        zips = sorted(z for z in path.glob("*.zip") if (z.with_suffix("") / "config.yml").is_file())
        if len(zips) != 1:
            raise ValueError(f"{path}: a run folder must hold one model <env>.zip beside its <env>/config.yml")
        return zips[0]
    return path


def load_policy(
    path: str | Path, env_config: EnvConfig | None = None, vecnormalize: str | Path | None = None
) -> SB3Policy:
    """The policy stored at ``path`` (a .zip with its .json record) as an :class:`SB3Policy`.

    The algorithm, the env options (:class:`EnvConfig`) and the normalisation come from the record (ours, or an
    rl-zoo3 run's ``config.yml``, ``args.yml`` and ``vecnormalize.pkl``; ``path`` may be the run folder), and are
    checked against the model (:func:`check_spaces`, :func:`check_normalization`). A bare SB3 file (no record)
    gets its algorithm from the file name prefix (``ppo_``, ``sac_``, ...; without one PPO, SAC and TD3 are
    tried), its normalisation from ``vecnormalize`` (a ``VecNormalize.save`` file) and its env options from
    ``env_config``: they are not guessed from the observation shape (a wrong guess scores a policy on
    observations it never saw). Errors are one-line ``ValueError`` naming the file and the field.

    Loading unpickles the model's objects: load model files from trusted sources only.
    """
    p = _model_file(Path(path))
    if not p.is_file():
        raise ValueError(f"no such model file: {str(p)!r}")
    meta_path = p.with_suffix(".json")
    meta = read_record(meta_path) or zoo_record(p)
    if vecnormalize is not None:  # the normaliser a bare model was trained with, saved by SB3's VecNormalize.save
        meta = {**meta, "normalization": normalization_from_vecnormalize(Path(vecnormalize))}
    check_record_normalises(meta, str(meta_path))
    cfg = env_config if env_config is not None else record_env_config(meta, str(meta_path))
    if cfg is None:
        what = "no model record" if not meta else "a model record without env options"
        raise ValueError(f"{p}: {what} ({meta_path.name}); pass env_config=EnvConfig(...)")
    residual = meta.get("residual_volts")
    if residual is not None and not _positive_number(residual):
        raise ValueError(f"{meta_path}: residual_volts must be a finite number > 0 or null, got {residual!r}")
    from agents.baselines.registry import residual_bases

    bases = residual_bases()
    residual_on = meta.get("residual_on") or "pid"
    if residual_on not in bases:
        raise ValueError(f"{meta_path}: residual_on must be one of {', '.join(bases)} or null, got {residual_on!r}")
    backend = str(meta.get("backend") or "sb3")
    if backend not in BACKENDS:
        raise ValueError(f"{meta_path}: backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    table = BACKENDS[backend]
    algo = str(meta.get("algo", "")).lower()
    if algo and algo not in table:
        raise ValueError(f"{meta_path}: algo must be one of {sorted(table)} (backend {backend}), got {algo!r}")
    if not algo:
        algo = next((a for a in sorted(ALGOS, key=len, reverse=True) if p.stem.lower().startswith(a + "_")), "")
    candidates = [algo] if algo else ["ppo", "sac", "td3"]
    errors = []
    for name in candidates:
        cls = algo_class(name, backend)
        try:
            model = cls.load(p, device="cpu")
        except Exception as exc:  # a file of another algorithm fails in many ways
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
            continue
        check_spaces(model, cfg, str(p))
        norm = check_normalization(meta.get("normalization"), cfg.n_obs, str(meta_path))
        pol = SB3Policy(model, norm, cfg, p.stem, name, residual_volts=residual, residual_on=residual_on)
        pol.source = (str(path), env_config, None if vecnormalize is None else str(vecnormalize))
        return pol
    raise ValueError(f"{p}: cannot load as {' / '.join(candidates)}: " + "; ".join(errors))
