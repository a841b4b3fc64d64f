"""Environment configuration: action mode, rewards, observations, episode end, and the scenario.

An :class:`EnvConfig` holds everything the environments need; it is frozen and validated. Build
one from keyword arguments (``EnvConfig.from_kwargs(n_robots=5, action_mode="residual")``): keys
that name an :class:`EnvConfig` field go there, keys that name a
:class:`~carformation_env.scenario.Scenario` field modify the scenario (by default the paper's
run, :func:`~carformation_env.scenario.paper_scenario`; with a ``scenario`` mapping, that
scenario), and anything else is an error that names the key and lists the allowed ones.
``EnvConfig.from_file(path)`` reads the same layout from YAML or JSON (a top-level
``scenario:`` mapping may hold the scenario's fields); a bare name such as ``"paper"`` is one
of the files shipped in ``carformation_env/scenarios``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carformation_env.envs.actions import ACTION_MODES, RESIDUAL_BASES
from carformation_env.params import check_nonnegative, check_positive
from carformation_env.scenario import Scenario, paper_scenario, to_plain

__all__ = ["ACTION_MODES", "RESIDUAL_BASES", "RewardWeights", "EnvConfig", "load_mapping"]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the per-agent reward (the env's manual, ``envs/parallel.py``, *Rewards*, gives
    each term's per-step magnitude under the scripted controller; ``envs/rewards.py`` computes
    them).

    reward_i = - formation * min(e_i, formation_cap) - collision * c_i - overlap * o_i
               - effort * |a_i|^2 - residual_saturation * s_i

    with e_i the distance to the robot's slot [m], c_i = 1 on a step with any collision of robot i
    (body overlap, centre distance < R_R or obstacle clearance < R_o), o_i = 1 on a step with body
    overlap, a_i the normalised action in [-1, 1]^2 and s_i = 1 when eq (13) scaled the command
    *because of the residual* (the command saturated and the residual's base alone would not
    have): the saturation of the scripted command itself is no agent's doing and costs nothing.

    The formation term is linear and bounded (issue 16): a squared error lets the few steps of a
    broken formation (e of 5-17 m) outweigh every nominal step, and ranks episodes unlike the
    per-episode RMS error the evaluation reports (``baselines.reward_ranking`` measures the
    agreement). With the defaults a collision step (6) and an overlap step (6 more) cost more
    than the worst formation step (5, at formation_cap = 5 m).
    """

    formation: float = 1.0
    """Weight of the bounded formation error [1/m]."""
    formation_cap: float = 5.0
    """Bound of the formation error in the formation term [m] (> 0)."""
    collision: float = 6.0
    """Penalty per agent-step in collision (body overlap, centre distance < R_R, clearance <
    R_o)."""
    overlap: float = 6.0
    """Extra penalty per agent-step with body overlap (on top of ``collision``)."""
    effort: float = 0.0
    """Weight of the squared normalised action (optional; 0 by default)."""
    residual_saturation: float = 0.0
    """Penalty per agent-step in which eq (13) scaled the command because of the residual
    (optional; 0 by default)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_nonnegative("RewardWeights", f.name, getattr(self, f.name))
        check_positive("RewardWeights", "formation_cap", self.formation_cap)


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of the environments (PettingZoo and Gymnasium alike)."""

    scenario: Scenario = field(default_factory=paper_scenario)
    """The world: robots, formations, leader path, obstacles, parameter preset. Default: the
    paper's run (7 robots, arrowhead, three obstacles, 70 s)."""
    action_mode: str = "residual"
    """One of ``ACTION_MODES`` (the table ``envs/actions.py``). "torque": a in [-1, 1]^2
    scaled to (tau1max, tau2max); "residual": the scripted controller's command plus
    a * residual_scale, saturated after the sum; "acceleration": a * acceleration_scale is the
    V of eq (8)/(11), turned into torques by the feedback linearization of eq (10)."""
    residual_scale: tuple[float, float] = (0.5, 0.5)
    """Per-channel scale of the residual, (N, rad/s); one number sets both."""
    residual_base: str = "raw"
    """What the residual is added to: "raw", the scripted command as the controller computes it
    (then the sum is saturated by eq (13)); "saturated", the scripted command already saturated
    by eq (13) (then the sum is saturated again); "lagcomp", the saturated scripted command plus
    the lead compensation of the actuator lag with gain ``lagcomp_gain`` (then saturated
    again). Where the paper's controller fails its command is many times the limits, and
    U / rho keeps its direction: a residual added to the raw command has almost no effect
    there, one added to the saturated command always has its full scale. A zero residual gives
    the scripted run bit for bit on "raw" and "saturated" (eq (13) is exactly idempotent,
    ``actuators.saturate``), and the lead-compensated run on "lagcomp"."""
    lagcomp_gain: float = 3.0
    """k of ``residual_base="lagcomp"`` (dimensionless, >= 0): the base is the saturated
    scripted command plus the lead compensation of the actuator lag, ``sat(tau_s) +
    clip(k (sat(tau_s) - tau_applied), -limits, limits)`` (``baselines.policies`` names it
    ``lagcomp:K``). With lag time constant tau_f the one-step inverse of the lag is k = a/(1-a),
    a = exp(-dt/tau_f): 1.5, 3.5 and 5.5 at tau_f = 0.1, 0.2, 0.3 s."""
    observe_plant: bool = False
    """Add the ``plant`` entry to the observation: the lag's pole a = exp(-dt/tau_f) (0 without
    lag), which a memoryless residual otherwise cannot know."""
    history_length: int = 0
    """H >= 0: add the ``history`` entry, the lag input and applied input (divided by the limits)
    of the H steps before the last one, newest first (zeros before the episode's start)."""
    acceleration_scale: float = 0.5
    """Scale of the commanded acceleration in "acceleration" mode [m/s^2]."""
    leader_is_agent: bool = False
    """If True the leader (robot 0) is an agent too; otherwise it drives its path with the
    scripted controller."""
    rewards: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights."""
    terminate_on_collision: bool = False
    """If True an agent in collision is terminated (and removed); by default collisions are
    penalised and reported but agents stay alive."""
    max_episode_steps: int | None = None
    """Truncation step limit; None means the scenario's duration / dt (70 s -> 1400 steps)."""
    n_obstacles_observed: int = 4
    """K nearest obstacles in each observation (padded, with a mask)."""
    n_robots_observed: int = 4
    """K nearest other robots in each observation (padded, with a mask)."""
    obstacle_sensing_range: float = 3.0
    """Obstacles beyond this clearance [m] are not observed."""
    robot_sensing_range: float = 2.0
    """Robots beyond this centre distance [m] are not observed."""

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario):
            raise TypeError(f"EnvConfig.scenario must be a Scenario, got {type(self.scenario)}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(
                f"EnvConfig.action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}"
            )
        rs = self.residual_scale
        if isinstance(rs, (int, float)) and not isinstance(rs, bool):
            object.__setattr__(self, "residual_scale", (float(rs), float(rs)))  # one number: both
        elif isinstance(rs, list):
            object.__setattr__(self, "residual_scale", tuple(rs))
        if not isinstance(self.residual_scale, tuple) or len(self.residual_scale) != 2:
            raise ValueError(
                f"EnvConfig.residual_scale must be one number or two numbers (N, rad/s), "
                f"got {self.residual_scale!r}"
            )
        for v in self.residual_scale:
            check_positive("EnvConfig", "residual_scale", float(v))
        if self.residual_base not in RESIDUAL_BASES:
            raise ValueError(
                f"EnvConfig.residual_base must be one of {RESIDUAL_BASES}, "
                f"got {self.residual_base!r}"
            )
        check_positive("EnvConfig", "acceleration_scale", self.acceleration_scale)
        if isinstance(self.lagcomp_gain, bool) or not isinstance(self.lagcomp_gain, int | float):
            raise ValueError(f"EnvConfig.lagcomp_gain must be a number >= 0, "
                             f"got {self.lagcomp_gain!r}")
        check_nonnegative("EnvConfig", "lagcomp_gain", float(self.lagcomp_gain))
        if isinstance(self.history_length, bool) or not isinstance(self.history_length, int) \
                or self.history_length < 0:
            raise ValueError(f"EnvConfig.history_length must be an int >= 0, "
                             f"got {self.history_length!r}")
        if not isinstance(self.rewards, RewardWeights):
            raise TypeError(f"EnvConfig.rewards must be RewardWeights, got {type(self.rewards)}")
        if self.max_episode_steps is not None and (
            not isinstance(self.max_episode_steps, int) or self.max_episode_steps < 1
        ):
            raise ValueError(
                f"EnvConfig.max_episode_steps must be None or an int >= 1, "
                f"got {self.max_episode_steps!r}"
            )
        for name in ("n_obstacles_observed", "n_robots_observed"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ValueError(f"EnvConfig.{name} must be an int >= 0, got {v!r}")
        check_positive("EnvConfig", "obstacle_sensing_range", self.obstacle_sensing_range)
        check_positive("EnvConfig", "robot_sensing_range", self.robot_sensing_range)
        for name in ("leader_is_agent", "terminate_on_collision", "observe_plant"):
            v = getattr(self, name)
            if not isinstance(v, bool):
                raise ValueError(f"EnvConfig.{name} must be True or False, got {v!r}")

    @property
    def episode_steps(self) -> int:
        """The truncation limit in steps."""
        if self.max_episode_steps is not None:
            return self.max_episode_steps
        return max(1, int(math.ceil(self.scenario.duration / self.scenario.dt - 1e-9)))

    # ----------------------------------------------------------------------------- building
    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> EnvConfig:
        """Build from keyword arguments; see the module docstring for how keys are routed."""
        return cls.from_dict(kwargs)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """Build from a mapping of env fields, scenario fields, and an optional ``scenario``."""
        if isinstance(data, EnvConfig):
            return data
        if not isinstance(data, Mapping):
            raise TypeError(f"config must be a mapping, got {type(data).__name__}")
        data = to_plain(dict(data))  # numpy scalars, parameter dataclasses -> plain data
        env_names = set(cls.field_names())
        scen_names = {f.name for f in dataclasses.fields(Scenario)}
        scenario = data.pop("scenario", None)
        if isinstance(scenario, (str, Path)):
            scenario = load_mapping(scenario)
        if scenario is None:  # top-level scenario keys modify the paper's run
            scen_kwargs: dict[str, Any] = paper_scenario().to_dict()
        elif isinstance(scenario, Scenario):
            scen_kwargs = scenario.to_dict()
        elif isinstance(scenario, Mapping):
            scen_kwargs = dict(scenario)
        else:
            raise TypeError(
                f"config key 'scenario' must be a Scenario, a mapping or a file path, "
                f"got {type(scenario).__name__}"
            )
        env_kwargs: dict[str, Any] = {}
        unknown = []
        for key, value in data.items():
            if key in env_names:
                env_kwargs[key] = value
            elif key in scen_names:
                scen_kwargs[key] = value
            else:
                unknown.append(key)
        if unknown:
            raise ValueError(
                f"unknown config key(s) {sorted(unknown)}; allowed env keys: "
                f"{sorted(env_names)}; scenario keys: {sorted(scen_names)}"
            )
        if "rewards" in env_kwargs and isinstance(env_kwargs["rewards"], Mapping):
            rw = dict(env_kwargs["rewards"])
            allowed = {f.name for f in dataclasses.fields(RewardWeights)}
            bad = sorted(set(rw) - allowed)
            if bad:
                raise ValueError(
                    f"unknown config key(s) rewards.{bad}; allowed: {sorted(allowed)}"
                )
            env_kwargs["rewards"] = RewardWeights(**rw)
        if "residual_scale" in env_kwargs:
            rs = env_kwargs["residual_scale"]
            if isinstance(rs, (int, float)) and not isinstance(rs, bool):
                rs = (rs, rs)  # one number: the same scale on both channels
            if not isinstance(rs, (list, tuple)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in rs):
                raise ValueError(
                    f"EnvConfig.residual_scale must be one number or two numbers (N, rad/s), "
                    f"got {rs!r}"
                )
            env_kwargs["residual_scale"] = tuple(float(v) for v in rs)
        return cls(scenario=Scenario.from_dict(scen_kwargs), **env_kwargs)

    @classmethod
    def from_file(cls, path: str | Path) -> EnvConfig:
        """Read a YAML (``.yaml``/``.yml``) or JSON file."""
        return cls.from_dict(load_mapping(path))

    def to_dict(self) -> dict[str, Any]:
        """A plain mapping that :meth:`from_dict` turns back into an equal config."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, Scenario):
                out[f.name] = v.to_dict()
            elif isinstance(v, RewardWeights):
                out[f.name] = dataclasses.asdict(v)
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            else:
                out[f.name] = v
        return out


def load_mapping(path: str | Path) -> dict[str, Any]:
    """Read a mapping from a YAML or JSON file; a bare name is looked up among the shipped
    scenarios (``carformation_env/scenarios/NAME.yaml``)."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and p.parent == Path("."):
        shipped = Path(__file__).resolve().parent.parent / "scenarios" / f"{p.name}.yaml"
        if shipped.exists():
            p = shipped
    if not p.exists():
        raise FileNotFoundError(f"config file not found: {path}")
    if p.suffix.lower() not in (".yaml", ".yml", ".json"):
        raise ValueError(f"config file must end in .yaml, .yml or .json, got {p.name!r}")
    data = _parse(p, p.read_text())
    if not isinstance(data, Mapping):
        raise ValueError(f"config file {p} must hold a mapping at the top level")
    return dict(data)


def _parse(p: Path, text: str) -> Any:
    """The data of a YAML or JSON file's text; a syntax error is a ``ValueError`` naming the
    file and the line (PyYAML is a core dependency)."""
    import yaml

    if p.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{p}: line {e.lineno}, column {e.colno}: invalid JSON: {e.msg}"
                             ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        what = getattr(e, "problem", None) or str(e)
        raise ValueError(f"{p}: {where}invalid YAML: {what}") from None
