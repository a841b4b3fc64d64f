"""Controller, potential-field, switching and formation parameters, as named presets.

Every field carries its unit, the paper's symbol and equation, and the erratum of the
project's model-and-errata spec where the value departs from the paper. Three presets ship:

``"paper-calibrated"`` (the default)
    The calibration of spec section 7, with which the seven-robot run meets the paper's claims:
    k_po = 40 (1000x the printed 0.04, erratum 22), switching thresholds stated as F/k_po
    (0.25 and 1.0 m^-1), robot and obstacle sensing cut-offs with the forces shifted to zero there
    (erratum 21), a 0.5 m bound on the position error fed to eq (8), slots blended over 12 s
    after a switch, hysteresis and a 3 s dwell; and issue 15's robustness terms
    (:mod:`carformation_env.control.guards`): a heading guard (30-70 deg, 1 s lookahead) with
    its forward guard (no reversing while turned away, 1 1/s), a 3 s
    release time on loosening and a prediction of the looser formation's signal, the obstacle
    term's braking part turned sideways (swirl 1), moving obstacles' springs evaluated at their
    closest approach (4 s look-ahead), the path's steady turning rate fed forward (15 s window)
    and a leader reference that waits for the leader (at most 5 s of path ahead of its nearest
    path point), and a blend speed limit (no slot more than 65 deg off a straight path's
    heading during a blend; long formations). With them the paper's claims hold in 133 of
    140 placements of ``baselines.placement_family`` (docs/paper-reproduction.md).
``"prototype"``
    Spec section 7's calibration alone (the project's previous default): the same without the
    issue-15 terms (36 of 140 placements).
``"paper-literal"``
    The printed numbers (Table 1): k_po = 0.04, F1c = 60 N, F2c = 150 N, no cut-offs, no error
    bound, no blend, no hysteresis. Only the sign and singularity fixes of erratum 21 remain
    (a robot cannot be attracted into another, and the force is bounded), because without them
    the equations cannot be evaluated. With these numbers the thresholds are never reached and a
    robot aimed at an obstacle drives through it (erratum 22).

``get_preset(name)`` returns a :class:`Preset`; unknown names raise ``ValueError`` listing the
allowed ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

from carformation_env.params import check_nonnegative, check_positive

__all__ = [
    "ControllerParams",
    "FieldParams",
    "SwitchingParams",
    "FormationParams",
    "Preset",
    "PRESETS",
    "PRESET_NAMES",
    "DEFAULT_PRESET",
    "get_preset",
]


@dataclass(frozen=True)
class ControllerParams:
    """Feedback-linearising tracking controller, eq (8)-(10) (spec section 3)."""

    k1: float = 20.0
    """k1 [1/s], velocity gain in x, eq (8)-(9), Table 1 (erratum 13: k1, k3 multiply the
    velocity error, k2, k4 the position error; poles -0.25 and -19.7 1/s)."""
    k2: float = 5.0
    """k2 [1/s^2], position gain in x, eq (8)-(9), Table 1."""
    k3: float = 25.0
    """k3 [1/s], velocity gain in y, eq (8)-(9), Table 1 (poles -0.24 and -24.8 1/s)."""
    k4: float = 6.0
    """k4 [1/s^2], position gain in y, eq (8)-(9), Table 1."""
    u_min: float = 0.05
    """u_min [m/s], the wheel speed is regularised to sgn(u) max(|u|, u_min) inside the controller
    only (erratum 12; the paper clamps the physical state instead)."""
    position_error_bound: float = 0.5
    """e_max [m], the position error (x - x_d, y - y_d) fed to eq (8) is clipped to this norm
    (spec section 7: without it a robot that fell behind catches up at 1.5-2 m/s and weaves).
    inf disables it (the paper)."""
    heading_guard: float = math.inf
    """[deg], heading guard (issue 15; :func:`carformation_env.control.guards.heading_guard`):
    past this angle between a robot's heading and the leader path's heading, the part of eq
    (8)'s V that would turn it further away is faded out (to zero at heading_guard +
    heading_guard_width), so a robot held up at an obstacle does not turn back to reach a slot
    behind it. inf: off (the paper)."""
    heading_guard_width: float = 20.0
    """[deg], the angle over which the heading guard fades the outward turn to zero."""
    heading_guard_lookahead: float = 0.0
    """[s], the guard judges the heading deviation predicted this far ahead at the current yaw
    rate, dev + theta_dot T (at the 60 deg steering limit and 0.5 m/s a robot turns at 83 deg/s
    and needs about 1 s to unwind its steering at tau2max = 1 rad/s)."""
    forward_guard: float = 0.0
    """[1/s], forward guard (issue 15, deviation 36; part of
    :func:`carformation_env.control.guards.heading_guard`, needs ``heading_guard``): with the
    heading guard's fade f, the tangential part of V is raised towards -forward_guard u (u the
    wheel speed), so a robot turned away from the path's heading brakes at most at this rate
    and does not reverse. Under eq (10) the heading follows the centre's direction of motion,
    and moving backwards is its unstable equilibrium: a robot in a crossing was pushed
    backwards and turned round (457 deg). 0: off (the paper)."""
    path_rate_feedforward: float = 0.0
    """[-], gain on the slot velocity and acceleration of a formation turning with the leader's
    path, omega x r and -omega^2 r, omega the path's turning rate (issue 15; errata 18, 20 drop
    the predecessor's measured theta-dot, which destabilises the chain; the path's omega is
    exogenous). 0: off (as errata 18, 20); 1: the rigid rotation of the path."""
    path_rate_window: float = 0.0
    """[s], the path rate is fed forward only where steady: its smallest magnitude at t,
    t - window/2 and t - window, and 0 where it changed sign in that window
    (:func:`carformation_env.control.guards.steady_path_rate`). 0: the rate at t."""
    leader_wait: float = math.inf
    """[s], the leader's reference waits for the leader (issue 15;
    :func:`carformation_env.control.guards.leader_reference_time`): its path point, velocity
    and acceleration in eq (8), the path's heading the heading guard judges against and the
    path's turning rate are taken at min(t, s + leader_wait), s the path time of the point
    nearest the leader, instead of at the clock's t (held up on a curve, the clock's point ran
    on round the circle and the leader spun). The followers' slots follow the leader as
    before. inf: the clock (the paper)."""
    leader_wait_window: float = 30.0
    """[s], how far back from t the path point nearest the leader is searched."""

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "u_min"):
            check_positive("ControllerParams", name, getattr(self, name))
        check_positive("ControllerParams", "position_error_bound", self.position_error_bound,
                       allow_inf=True)
        check_positive("ControllerParams", "heading_guard", self.heading_guard, allow_inf=True)
        check_positive("ControllerParams", "heading_guard_width", self.heading_guard_width)
        if math.isfinite(self.heading_guard) and \
                self.heading_guard + self.heading_guard_width > 180.0:
            raise ValueError("ControllerParams.heading_guard + heading_guard_width must be <= 180"
                             f" deg, got {self.heading_guard!r} + {self.heading_guard_width!r}")
        check_nonnegative("ControllerParams", "forward_guard", self.forward_guard)
        if self.forward_guard > 0 and not math.isfinite(self.heading_guard):
            raise ValueError("ControllerParams.forward_guard needs a finite heading_guard (it acts "
                             f"with the guard's fade), got forward_guard={self.forward_guard!r} "
                             f"with heading_guard={self.heading_guard!r}")
        check_nonnegative("ControllerParams", "path_rate_feedforward", self.path_rate_feedforward)
        check_nonnegative("ControllerParams", "path_rate_window", self.path_rate_window)
        check_nonnegative("ControllerParams", "heading_guard_lookahead",
                          self.heading_guard_lookahead)
        if self.leader_wait != math.inf or isinstance(self.leader_wait, bool):
            check_nonnegative("ControllerParams", "leader_wait (or inf)", self.leader_wait)
        check_positive("ControllerParams", "leader_wait_window", self.leader_wait_window)


@dataclass(frozen=True)
class FieldParams:
    """Artificial potential field, eq (21), corrected (erratum 21).

    Agent term on robot i from robot j at centre distance R < robot_cutoff::

        F = k_p (1/max(R - R_R, delta) - 1/(robot_cutoff - R_R)) (p_i - p_j)/R
            + k_d w(R) (v_j - v_i),     w(R) = clip((robot_cutoff - R)/(robot_cutoff - R_R), 0, 1)^2

    Obstacle term from obstacle k at clearance c < obstacle_cutoff (the signed distance from p_i
    to its boundary, ``obstacles.surface``; a circle's |p_i - o_k| - r_k), the same with k_po,
    k_do, R_o, along the boundary's outward normal n instead of (p_i - p_j)/R. The acceleration
    is F / M (the paper's "1/m" is the obstacle count, erratum 21).
    """

    k_p: float = 3.0
    """k_p [N m], robot-robot spring coefficient, eq (21), Table 1 (20 in ``paper-calibrated``,
    deviation 41: eq (8)'s velocity gain k1 = 20 1/s takes up a field acceleration a as a
    velocity offset of only a/k1, so at 3 the spring could not keep two robots converging in a
    formation change apart)."""
    k_d: float = 26.0
    """k_d [N s/m], robot-robot damping coefficient, eq (21), Table 1; tapered to zero at the
    robot cut-off (spec section 7: so a 1 m convoy feels no force at rest)."""
    R_R: float = 0.1
    """R_R [m], robot-robot equilibrium (minimum allowable) centre distance, eq (21), Table 1."""
    robot_cutoff: float = 0.9
    """[m], robot sensing radius: no agent force beyond this centre distance (spec section 6);
    inf = unlimited (the paper)."""
    k_po: float = 40.0
    """k_po [N m], obstacle spring coefficient, eq (21). Table 1 prints 0.04; 40 (1000x) is the
    calibration of spec section 7 (erratum 22)."""
    k_do: float = 0.04
    """k_do [N s/m], obstacle damping coefficient, eq (21), Table 1; only within the cut-off."""
    R_o: float = 0.2
    """R_o [m], robot-obstacle equilibrium clearance (from the obstacle's surface), eq (21),
    Table 1."""
    obstacle_cutoff: float = 1.5
    """[m], obstacle sensing range as clearance from the obstacle's surface (spec section 7);
    inf = unlimited (the paper)."""
    delta: float = 0.05
    """delta [m], the spring's 1/(R - R_eq) is evaluated at max(R - R_eq, delta), so the force is
    bounded by k/delta near and below the equilibrium distance (erratum 21: the printed term is
    singular at R_R and flips sign below it)."""
    obstacle_swirl: float = 0.0
    """[-], sideways share of the obstacle term's braking part (issue 15;
    :func:`carformation_env.control.guards.obstacle_swirl`): an obstacle dead ahead only brakes
    a robot under eq (21) (a saddle: the group stops, spec section 7); this gain times the
    braking acceleration is added perpendicular to the heading, on the side the term already
    pushes to (left when straight back). 0: off (the paper)."""
    obstacle_lookahead: float = 0.0
    """[s], look-ahead horizon of eq (21)'s obstacle spring for moving obstacles (issue 15,
    deviation 38; :func:`carformation_env.control.field.lookahead_shift`): the spring, and so
    the switching signal, is evaluated on the geometry of robot and obstacle moved on, each at
    its own velocity, to their time of closest approach, at most this far ahead. An obstacle
    closing at 0.6-0.8 m/s crosses the 1.5 m cut-off in under 3 s, too little for the field to
    move the robots (bodies overlapped, clearances fell below R_o); so met, it pushes them out
    of its way early, and the formation tightens in time. Static obstacles are unchanged.
    0: off (the paper)."""

    def __post_init__(self) -> None:
        for name in ("k_p", "k_d", "k_po", "k_do", "obstacle_swirl", "obstacle_lookahead"):
            check_nonnegative("FieldParams", name, getattr(self, name))
        for name in ("R_R", "R_o", "delta"):
            check_positive("FieldParams", name, getattr(self, name))
        check_positive("FieldParams", "robot_cutoff", self.robot_cutoff, allow_inf=True)
        check_positive("FieldParams", "obstacle_cutoff", self.obstacle_cutoff, allow_inf=True)
        if self.robot_cutoff <= self.R_R:
            raise ValueError(
                f"FieldParams.robot_cutoff must exceed R_R={self.R_R}, got {self.robot_cutoff!r}"
            )
        if self.obstacle_cutoff <= self.R_o:
            raise ValueError(
                f"FieldParams.obstacle_cutoff must exceed R_o={self.R_o}, "
                f"got {self.obstacle_cutoff!r}"
            )


@dataclass(frozen=True)
class SwitchingParams:
    """Formation switching, paper section 7.

    The signal is the summed magnitude of the obstacle spring forces on all robots divided by
    k_po, S = sum_i sum_k |F_ik| / k_po [1/m], shared by all robots. The formation tightens from
    level m to m + 1 when S > thresholds[m], and loosens from m back to m - 1 when
    S < hysteresis * thresholds[m - 1] after at least ``dwell_time`` in level m.
    """

    thresholds: tuple[float, ...] = (0.25, 1.0)
    """[1/m], F/k_po thresholds for each tightening (paper: F1c, F2c). Calibrated (spec section
    7): 0.25 and 1.0 m^-1, i.e. F1c = 10 N, F2c = 40 N at k_po = 40. The printed 60 N and 150 N at
    k_po = 0.04 are 1500 and 3750 m^-1 (erratum 22). Strictly increasing."""
    hysteresis: float = 0.5
    """[-], loosen only below this fraction of the threshold that tightened (spec section 6);
    1 = no hysteresis (the paper)."""
    dwell_time: float = 3.0
    """[s], minimum time in a formation before loosening (spec section 7); 0 = none (the paper)."""
    release_time: float = 0.0
    """[s], loosen only after the signal has stayed below the loosening threshold for this long
    (issue 15: a signal that dips while the formation is still passing the obstacle loosened it
    into the obstacle, and the group chattered). 0: as soon as the dwell is over."""
    predict_loosening: bool = False
    """Loosen only if the looser formation, placed rigidly around the leader on the path's
    heading, would have a signal below the loosening threshold too, now and
    ``loosen_lookahead`` ahead (issue 15; ``world.loosen_signal``). False: the paper's rule."""
    passage_clearance: float = 0.0
    """[m], with ``predict_loosening``: the formation does not loosen while any robot is within
    this clearance of an obstacle and closing on it (``world.passage_pending``; issue 15,
    deviation 39). The rigid prediction places the looser shape on the leader's heading, and on
    a curve the rear robots are elsewhere: on the sinusoid the convoy loosened while its last
    two robots still had the obstacle 0.3-1.1 m ahead at 1.1-1.9 m clearance, and tightened
    again. 0: off."""
    loosen_lookahead: float = 6.0
    """[s], how far ahead (the leader along its path velocity, obstacles along theirs) the
    looser formation's signal is also predicted."""
    blend_time: float = 12.0
    """[s], after a switch each slot moves from the old formation's to the new one along a smooth
    step (C2 quintic) in the world frame over this time (spec section 7: jumping slots, or a 2 s
    blend, turn robots past 90 deg); 0 = jump (the paper)."""
    blend_clock: str = "leader_progress"
    """What advances the blend: ``"time"``, or ``"leader_progress"`` (default): the leader's
    measured progress along its path, in seconds of nominal travel, so the blend slows while an
    obstacle holds the group up and robots are not asked to move sideways faster than the group
    moves forward (this project's addition; in the paper run a blend in time turns robots to
    107 deg and overlaps bodies; docs/paper-reproduction.md)."""
    min_blend_rate: float = 0.4
    """[-], floor of the leader-progress clock's rate, in [0, 1]: the blend always completes
    (with 0 it can stall in front of the flanking obstacles: chatter and collisions in the paper
    run)."""
    blend_slot_angle: float = math.inf
    """[deg], blend speed limit (issue 15; :func:`carformation_env.control.switching.blend_limit`):
    the blend clock's rate is lowered, per environment and step, so that no slot of the
    formation, placed on the path's heading behind a leader driving at its path speed, moves
    more than this angle off the path's heading; in (0, 90] (90: no slot moves backwards along
    the path). A long formation's rear slots move back along the chain faster than the leader
    moves forward at the quintic's peak (arrowhead -> convoy at N = 12: 101 deg off the path),
    and a car-like robot cannot follow a slot moving backwards (theta 96-114 deg). Blends whose
    slots stay within the angle (every blend of N <= 6 at 65 deg) are not slowed. Derived for a
    straight path; it fades out where the path turns (``blend_limit_turn``). inf: off."""
    blend_limit_turn: float = 30.0
    """[deg], the blend speed limit (``blend_slot_angle``) fades out linearly as the path's
    heading change over one blend (|psi-dot| blend_time, at the leader's reference) grows to
    this: on a curve the held world-frame d_from swings the slots by itself, more the longer the
    blend lasts (with the limit on the 5 m circle, followers stopped and turned round)."""

    def __post_init__(self) -> None:
        th = self.thresholds
        if not isinstance(th, tuple) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in th
        ):
            raise TypeError(f"SwitchingParams.thresholds must be a tuple of numbers, got {th!r}")
        for v in th:
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"SwitchingParams.thresholds must be finite and > 0, got {th!r}")
        if any(b <= a for a, b in zip(th, th[1:], strict=False)):
            raise ValueError(f"SwitchingParams.thresholds must be strictly increasing, got {th!r}")
        check_positive("SwitchingParams", "hysteresis", self.hysteresis)
        if self.hysteresis > 1.0:
            raise ValueError(
                f"SwitchingParams.hysteresis must be in (0, 1], got {self.hysteresis!r}"
            )
        check_nonnegative("SwitchingParams", "dwell_time", self.dwell_time)
        check_nonnegative("SwitchingParams", "release_time", self.release_time)
        check_nonnegative("SwitchingParams", "loosen_lookahead", self.loosen_lookahead)
        check_nonnegative("SwitchingParams", "passage_clearance", self.passage_clearance)
        if not isinstance(self.predict_loosening, bool):
            raise TypeError("SwitchingParams.predict_loosening must be a bool, "
                            f"got {self.predict_loosening!r}")
        check_nonnegative("SwitchingParams", "blend_time", self.blend_time)
        if self.blend_clock not in ("time", "leader_progress"):
            raise ValueError("SwitchingParams.blend_clock must be 'time' or 'leader_progress', "
                             f"got {self.blend_clock!r}")
        check_nonnegative("SwitchingParams", "min_blend_rate", self.min_blend_rate)
        if self.min_blend_rate > 1:
            raise ValueError(f"SwitchingParams.min_blend_rate must be <= 1, "
                             f"got {self.min_blend_rate!r}")
        check_positive("SwitchingParams", "blend_slot_angle", self.blend_slot_angle,
                       allow_inf=True)
        if math.isfinite(self.blend_slot_angle) and self.blend_slot_angle > 90.0:
            raise ValueError("SwitchingParams.blend_slot_angle must be in (0, 90] deg or inf, "
                             f"got {self.blend_slot_angle!r}")
        check_positive("SwitchingParams", "blend_limit_turn", self.blend_limit_turn,
                       allow_inf=True)


@dataclass(frozen=True)
class FormationParams:
    """Distances and bearings of the paper's three formations, Table 1, corrected (errata 18-20).

    Bearings are measured in the predecessor's body frame (erratum 18), counter-clockwise from its
    heading; followers sit behind their predecessor (bearings in (90, 270) deg; erratum 19, 20).
    """

    arrowhead_distance: float = 1.6
    """L^1 [m], arrowhead separation, Table 1."""
    arrowhead_bearing_left: float = 135.0
    """alpha^1 [deg] of the left wing (0-based odd robots 1, 3, 5, ...; the paper's even robots),
    Table 1 (erratum 18: the paper's odd bearings start at robot 2)."""
    arrowhead_bearing_right: float = 225.0
    """alpha^1 [deg] of the right wing (0-based even robots 2, 4, 6, ...), Table 1."""
    double_line_front_distance: float = 1.0
    """L^2_2 = L^2_3 [m], distance of the two column heads from the leader, Table 1."""
    double_line_front_bearing_left: float = 135.0
    """alpha^2_2 [deg], bearing of the left column head from the leader, Table 1."""
    double_line_front_bearing_right: float = 225.0
    """alpha^2_3 [deg], bearing of the right column head from the leader, Table 1."""
    double_line_distance: float = 1.6
    """L^2_i [m], spacing within each column, Table 1."""
    double_line_bearing: float = 180.0
    """alpha^2_i [deg], bearing within each column: 180 (erratum 19; Table 1 prints 0, which puts
    the columns ahead of the leader)."""
    convoy_distance: float = 1.0
    """L^3 [m], convoy spacing, eq (20), Table 1 (erratum 20: behind the predecessor)."""
    slot_frame_path: float = 0.0
    """w [-], in [0, 1]: how far each slot's frame is turned from its predecessor's measured
    body angle theta_p towards the leader path's heading psi_k where the rigid formation puts
    the midpoint between the predecessor and the slot
    (:func:`carformation_env.control.formations.path_frame_heading`; issue 15, deviation 42):
    the slot is p_p + R(theta_p + w wrap(psi_k - theta_p)) mu. 0: R(theta_p) mu, eq (19)/(20)
    (the paper). In the predecessor's frame every heading swing of a robot swings its
    follower's slot by L times the angle (1.6 m in the arrowhead), which the follower's slower
    loop passes on down the chain (eleven robots took 30-36 s to settle after a switch); at w
    each link passes on only 1 - w of it. At 1 the slot moves only with the predecessor's
    position, and followers no longer swing out with a predecessor dodging an obstacle."""

    def __post_init__(self) -> None:
        for name in ("arrowhead_distance", "double_line_front_distance", "double_line_distance",
                     "convoy_distance"):
            check_positive("FormationParams", name, getattr(self, name))
        for name in ("arrowhead_bearing_left", "arrowhead_bearing_right",
                     "double_line_front_bearing_left", "double_line_front_bearing_right",
                     "double_line_bearing"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"FormationParams.{name} must be a finite angle in deg, got {v!r}")
        w = self.slot_frame_path
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 <= w <= 1.0:
            raise ValueError(f"FormationParams.slot_frame_path must be a number in [0, 1], "
                             f"got {w!r}")


@dataclass(frozen=True)
class Preset:
    """A named set of controller, field, switching and formation parameters."""

    name: str
    """The preset's name, as accepted by :func:`get_preset`."""
    controller: ControllerParams = dc_field(default_factory=ControllerParams)
    """Tracking controller, eq (8)-(10)."""
    field: FieldParams = dc_field(default_factory=FieldParams)
    """Potential field, eq (21)."""
    switching: SwitchingParams = dc_field(default_factory=SwitchingParams)
    """Formation switching, section 7."""
    formation: FormationParams = dc_field(default_factory=FormationParams)
    """Formation geometry, Table 1."""


PRESETS: dict[str, Preset] = {
    "paper-calibrated": Preset(
        "paper-calibrated",
        controller=ControllerParams(heading_guard=30.0, heading_guard_width=40.0,
                                    heading_guard_lookahead=1.0, forward_guard=1.0,
                                    path_rate_feedforward=1.0, path_rate_window=15.0,
                                    leader_wait=5.0),
        field=FieldParams(k_p=20.0, obstacle_swirl=1.0, obstacle_lookahead=4.0),
        switching=SwitchingParams(release_time=3.0, predict_loosening=True,
                                  passage_clearance=2.0, blend_slot_angle=65.0),
        formation=FormationParams(slot_frame_path=0.5),
    ),
    "prototype": Preset("prototype"),
    "paper-literal": Preset(
        "paper-literal",
        controller=ControllerParams(position_error_bound=math.inf),
        field=FieldParams(
            k_po=0.04, robot_cutoff=math.inf, obstacle_cutoff=math.inf, delta=0.01
        ),
        switching=SwitchingParams(
            thresholds=(60.0 / 0.04, 150.0 / 0.04), hysteresis=1.0, dwell_time=0.0,
            blend_time=0.0,
        ),
    ),
}
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)
DEFAULT_PRESET = "paper-calibrated"


def get_preset(name: str = DEFAULT_PRESET) -> Preset:
    """The preset called ``name``; raises ``ValueError`` naming the allowed names."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown preset {name!r}; allowed: {list(PRESET_NAMES)}"
        ) from None
