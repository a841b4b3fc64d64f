"""Policies with one interface, for evaluation and comparison.

Every policy has::

    policy.reset(env, seed)                 # at the start of each episode (env: the ParallelEnv)
    actions = policy.act(observations)      # {agent: obs} -> {agent: (2,) float32 action}
    policy.reset_batch(core, seeds)         # the same for B episodes at once (a BatchedCore),
    actions = policy.act_batch(obs, core)   # (B, A, D) -> (B, A, 2); what evaluation uses
    policy.action_mode                      # the action mode it needs, or None (any)

* :class:`ScriptedPolicy`: the paper's controller, the env's scripted command expressed as an
  action by the inverse of its mode's row of ``carformation_env.envs.actions.ACTIONS``, clipped
  to [-1, 1]. In residual mode on the "raw" base its action is zero (the scripted command is
  the env's base); in torque mode it is the scripted command divided by the actuator limits (it
  matches the scripted run except on steps where eq (13) saturates, since clipping per channel
  differs from eq (13)'s joint scaling). It reads the env's current world state.
* :class:`ZeroResidual`: zeros (residual mode: the scripted run, bit for bit).
* :class:`LagCompensation`: a hand-made residual (lead compensation of the actuator lag: the
  env's ``residual_base="lagcomp"`` with a zero residual), a reference for what a residual can
  do; ``lagcomp:K`` on the command line.
* :class:`LowPass`: a hand-made residual that low-passes the command (``lowpass:ALPHA``).
* :class:`RandomPolicy`: uniform in [-1, 1]^2, from its own ``np.random.Generator(seed)``.
* :class:`SB3Policy`: a saved stable-baselines3 model (``model.zip`` or a checkpoint), with the
  VecNormalize observation statistics saved beside it (``vecnormalize.pkl``, or the checkpoint's
  ``*_vecnormalize_*_steps.pkl``) applied, and its action mode and agent interface (residual
  scale, observed obstacles/robots, sensing ranges: :data:`INTERFACE_KEYS`) read from the
  ``config.yaml`` the trainer wrote beside it (``env_overrides``, applied by the evaluator).
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from baselines.protocol import INTERFACE_KEYS, algo_class, stats_path_for
from carformation_env.envs.actions import ACTIONS, ActionScales, residual_base

__all__ = ["INTERFACE_KEYS", "Policy", "ScriptedPolicy", "ZeroResidual", "LagCompensation",
           "LowPass", "RandomPolicy", "SB3Policy", "make_policy"]


class Policy:
    """Base class: ``reset(env, seed)`` then ``act(observations) -> actions``."""

    action_mode: str | None = None
    name: str = "policy"
    env_overrides: dict[str, Any] = {}
    """Env keyword arguments the policy needs (e.g. its training observation layout)."""

    def reset(self, env: Any, seed: int | None = None) -> None:
        self.env = env

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def reset_batch(self, core: Any, seeds=None) -> None:
        """At the start of a batch of episodes (``core``: a ``BatchedCore``)."""
        self.core = core

    def act_batch(self, obs: np.ndarray, core: Any) -> np.ndarray:
        """Actions ``(B, A, 2)`` for the batch's observations ``(B, A, D)``. By default
        :meth:`act` on each environment's agents (for policies that read only the
        observation)."""
        agents = core.possible_agents
        out = np.empty(obs.shape[:2] + (2,), dtype=np.float32)
        for b in range(obs.shape[0]):
            acts = self.act({a: obs[b, j] for j, a in enumerate(agents)})
            out[b] = np.stack([acts[a] for a in agents])
        return out


class ZeroResidual(Policy):
    """Zero action for every agent (in residual mode: exactly the paper's controller)."""

    action_mode = "residual"
    name = "zero"

    def act(self, observations):
        return {a: np.zeros(2, dtype=np.float32) for a in observations}

    def act_batch(self, obs, core):
        return np.zeros(obs.shape[:2] + (2,), dtype=np.float32)


class ScriptedPolicy(Policy):
    """The paper's controller as an action in the env's mode (see the module docstring)."""

    name = "scripted"

    def act(self, observations):
        # The env has already evaluated the controller at this state (with its own sensor-noise
        # draw, if any): express that command in the env's action mode.
        env = self.env
        cfg = env.config
        base = env.base_command
        scales = ActionScales.from_config(cfg)
        base_used = residual_base(base, env.world_state.applied, cfg, scales.limits)[0]
        rows = np.clip(ACTIONS[cfg.action_mode].action(base, base_used, env.world_state.robots,
                                                        scales), -1, 1)
        return {a: rows[env.agent_name_mapping[a]].astype(np.float32) for a in observations}

    def act_batch(self, obs, core):
        r = core.rows
        rows = ACTIONS[core.config.action_mode].action(
            core.base[:, r], core.base_used[:, r], core.world.robots[:, r],
            ActionScales.from_config(core.config))
        return np.clip(rows, -1, 1).astype(np.float32)


class LagCompensation(ZeroResidual):
    """A hand-made residual, not learned: lead compensation of the actuator lag.

    The env's ``residual_base="lagcomp"`` with gain ``k`` (``env_overrides``), and a zero
    residual on top: the command is ``sat(tau_s) + clip(k (sat(tau_s) - tau_applied), -limits,
    limits)``. The input the lag would need to reach the scripted command in one step is
    ``sat(tau_s) + a/(1-a) (sat(tau_s) - tau_applied)``, a = exp(-dt/tau_f), i.e. k = 1.5, 3.5
    and 5.5 for tau_f = 0.1, 0.2, 0.3 s; one fixed ``k`` is a compromise, and the limits clip
    the rest. ``make_policy("lagcomp:K")``.
    """

    def __init__(self, k: float = 2.0):
        if not np.isfinite(k) or k < 0:
            raise ValueError(f"LagCompensation k must be finite and >= 0, got {k!r}")
        self.k = float(k)
        self.name = f"lagcomp:{k:g}"
        self.env_overrides = {"residual_base": "lagcomp", "lagcomp_gain": self.k}


class LowPass(Policy):
    """A hand-made residual that low-passes the command: on the saturated base, the residual
    ``-alpha (base - applied)`` makes the command ``(1 - alpha) sat(tau_s) + alpha tau_applied``,
    between the scripted command and the input already applied (what the session-2 PPO policy
    learned; a reference for the reward's ranking test). Reads the observation's
    ``base_command`` and ``last_command`` entries. ``make_policy("lowpass:ALPHA")``."""

    action_mode = "residual"

    def __init__(self, alpha: float = 0.5):
        if not np.isfinite(alpha) or not 0 <= alpha <= 1:
            raise ValueError(f"LowPass alpha must be in [0, 1], got {alpha!r}")
        self.alpha = float(alpha)
        self.name = f"lowpass:{alpha:g}"
        self.env_overrides = {"residual_base": "saturated", "residual_scale": (1.0, 1.0)}

    def reset(self, env: Any, seed: int | None = None) -> None:
        super().reset(env, seed)
        self._bind(env)

    def _bind(self, env: Any) -> None:
        sl = env.observation_layout
        self._base, self._applied = sl["base_command"], sl["last_command"]
        self._scale = np.asarray(env.scenario.actuator.limits) / np.asarray(
            env.config.residual_scale)

    def reset_batch(self, core: Any, seeds=None) -> None:
        super().reset_batch(core, seeds)
        self._bind(core)

    def act_batch(self, obs, core):
        return self.act_array(obs)

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(..., 2)`` from observations ``(..., D)`` (normalised by the limits)."""
        d = obs[..., self._base] - obs[..., self._applied]
        return np.clip(-self.alpha * d * self._scale, -1.0, 1.0).astype(np.float32)

    def act(self, observations):
        return {a: self.act_array(o) for a, o in observations.items()}


class RandomPolicy(Policy):
    """Uniform random actions in [-1, 1]^2 from a generator seeded once, at construction."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def act(self, observations):
        return {a: self.rng.uniform(-1.0, 1.0, size=2).astype(np.float32) for a in observations}

    def act_batch(self, obs, core):
        return self.rng.uniform(-1.0, 1.0, size=obs.shape[:2] + (2,)).astype(np.float32)


class SB3Policy(Policy):
    """A saved SB3 PPO/SAC model acting for every agent (parameter sharing).

    Args:
        path: the model ``.zip``.
        deterministic: use the mean action (default) rather than a sample.
        algo: ``"ppo"`` or ``"sac"``; default: from ``config.yaml`` beside the model, else tried
            in that order.
    """

    def __init__(self, path: str | Path, deterministic: bool = True, algo: str | None = None):
        from stable_baselines3 import PPO, SAC

        self.path = Path(path)
        self.name = str(path)
        self.deterministic = deterministic
        cfg = self._config()
        self.config = cfg
        self.action_mode = cfg.get("mode") if cfg else None
        train_env = (cfg.get("env") or {}) if cfg else {}
        self.env_overrides = {k: v for k, v in train_env.items() if k in INTERFACE_KEYS}
        algo = algo or (cfg.get("algo") if cfg else None)
        if algo is not None:
            self.model = algo_class(algo).load(str(self.path), device="cpu")
        else:
            last: Exception | None = None
            for cls in (PPO, SAC):
                try:
                    self.model = cls.load(str(self.path), device="cpu")
                    break
                except Exception as e:  # noqa: BLE001 - wrong algorithm class
                    last = e
            else:
                raise ValueError(f"{path}: not a PPO or SAC model ({last})")
        self.recurrent = algo == "recurrentppo"
        self._lstm_state = None
        self._starts = None
        self.obs_rms = None
        self.clip_obs = 10.0
        self.epsilon = 1e-8
        stats = stats_path_for(self.path)
        if stats.exists():
            with open(stats, "rb") as f:
                vn = pickle.load(f)  # VecNormalize without its venv: only the statistics
            if vn.norm_obs:
                self.obs_rms = vn.obs_rms
                self.clip_obs = vn.clip_obs
                self.epsilon = vn.epsilon
        self.stats_path = stats if stats.exists() else None

    def _config(self) -> dict[str, Any] | None:
        for p in (self.path.parent / "config.yaml", self.path.parent.parent / "config.yaml"):
            if p.exists():
                import yaml

                return yaml.safe_load(p.read_text())
        return None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(np.float32)

    def act(self, observations):
        agents = list(observations)
        if not agents:
            return {}
        batch = np.stack([observations[a] for a in agents]).astype(np.float32)
        expected = self.model.observation_space.shape
        if batch.shape[1:] != expected:
            raise ValueError(f"{self.path}: the model expects observations of shape {expected}, "
                             f"the env gives {batch.shape[1:]} (another env config?)")
        actions, _ = self.model.predict(self.normalize(batch), deterministic=self.deterministic)
        return {a: np.asarray(actions[i], dtype=np.float32) for i, a in enumerate(agents)}

    def reset_batch(self, core: Any, seeds=None) -> None:
        super().reset_batch(core, seeds)
        self._lstm_state = None  # recurrent policies: a fresh memory per episode
        self._starts = None

    def act_batch(self, obs, core):
        flat = obs.reshape(-1, obs.shape[-1]).astype(np.float32)
        expected = self.model.observation_space.shape
        if flat.shape[1:] != expected:
            raise ValueError(f"{self.path}: the model expects observations of shape {expected}, "
                             f"the env gives {flat.shape[1:]} (another env config?)")
        if self.recurrent:
            starts = np.ones(flat.shape[0], bool) if self._starts is None else self._starts
            actions, self._lstm_state = self.model.predict(
                self.normalize(flat), state=self._lstm_state, episode_start=starts,
                deterministic=self.deterministic)
            self._starts = np.zeros(flat.shape[0], bool)
        else:
            actions, _ = self.model.predict(self.normalize(flat),
                                            deterministic=self.deterministic)
        return np.asarray(actions, dtype=np.float32).reshape(obs.shape[:2] + (2,))


def make_policy(spec: str, seed: int = 0) -> Policy:
    """``"scripted"``, ``"zero"``, ``"random"``, ``"lagcomp:K"``, ``"lowpass:ALPHA"`` or a saved
    SB3 model's path."""
    if spec == "scripted":
        return ScriptedPolicy()
    if spec == "zero":
        return ZeroResidual()
    if spec == "random":
        return RandomPolicy(seed)
    for prefix, cls, what in (("lagcomp", LagCompensation, "K"), ("lowpass", LowPass, "ALPHA")):
        if spec.startswith(prefix + ":"):
            try:
                value = float(spec.split(":", 1)[1])
            except ValueError:
                raise ValueError(f"policy {prefix}:{what} needs a number {what}, "
                                 f"got {spec!r}") from None
            return cls(value)
    if Path(spec).exists():
        return SB3Policy(spec)
    raise ValueError(f"policy must be scripted, zero, random, lagcomp:K, lowpass:ALPHA or a "
                     f"model path; got {spec!r}")
