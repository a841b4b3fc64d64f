"""Formations as data: per robot, a predecessor index, a distance L and a bearing alpha.

Eq (19)/(20), corrected (errata 18-20). Robot 0 is the leader (predecessor -1). Every follower i
keeps the offset ``L_i [cos alpha_i, sin alpha_i]`` expressed in its predecessor's body frame::

    slot_i = p_pred(i) + R(theta_pred(i)) L_i [cos alpha_i, sin alpha_i]

with bearings measured counter-clockwise from the predecessor's heading (180 deg = straight
behind). The desired velocity and acceleration are the predecessor's measured velocity and
acceleration only: the exact slot derivatives would add the predecessor's theta-dot terms, which
make the chain string-unstable (errata 18, 20; spec section 7).

The chain is hierarchical but evaluated in one gather by predecessor index: each follower uses its
predecessor's *current* measured state, so no sequential loop over robots is needed.

Built-in formations (defined for any N >= 2; the paper's controller holds chains of about
15-20 robots, ``docs/model.md`` *Chain length*; 0-based robot indices):

``arrowhead``
    Robots 1 and 2 follow the leader, robot k >= 3 follows k - 2; odd robots on the left wing
    (135 deg), even on the right (225 deg), L = 1.6 m (Table 1; erratum 18).
``double_line``
    Robots 1 and 2 head two columns at 1 m, 135/225 deg from the leader; robot k >= 3 follows
    k - 2 at 1.6 m straight behind (180 deg; erratum 19).
``convoy``
    Robot k follows k - 1 at 1 m straight behind (eq 20, erratum 20).

Register your own with :func:`register_formation`; a builder maps ``(n, FormationParams)`` to
``(predecessor, distance, bearing_rad)`` arrays of length n.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.presets import FormationParams

__all__ = [
    "FormationTable",
    "FormationBuilder",
    "register_formation",
    "formation_names",
    "formation_table",
    "stack_tables",
    "validate_table",
    "body_offsets",
    "world_offset",
    "slot_positions",
    "chain_targets",
    "rigid_offsets",
    "chain_sums",
    "frame_lags",
    "path_frame_heading",
]

FormationBuilder = Callable[[int, FormationParams], tuple]


class FormationTable(NamedTuple):
    """One formation for N robots, as arrays (shapes ``(N,)`` or stacked ``(M, N)``)."""

    predecessor: np.ndarray
    """int, index of each robot's predecessor; -1 for the leader (robot 0)."""
    distance: np.ndarray
    """L [m], distance of each robot's slot from its predecessor (0 for the leader)."""
    bearing: np.ndarray
    """alpha [rad], bearing of the slot in the predecessor's body frame, CCW from its heading."""


def _arrowhead(n: int, p: FormationParams):
    idx = np.arange(n)
    pred = np.where(idx <= 2, 0, idx - 2)
    pred[0] = -1
    dist = np.full(n, p.arrowhead_distance)
    dist[0] = 0.0
    bearing = np.where(idx % 2 == 1, p.arrowhead_bearing_left, p.arrowhead_bearing_right)
    bearing = np.radians(bearing.astype(float))
    bearing[0] = 0.0
    return pred, dist, bearing


def _double_line(n: int, p: FormationParams):
    idx = np.arange(n)
    pred = np.where(idx <= 2, 0, idx - 2)
    pred[0] = -1
    dist = np.where(idx <= 2, p.double_line_front_distance, p.double_line_distance).astype(float)
    dist[0] = 0.0
    front = np.where(idx % 2 == 1, p.double_line_front_bearing_left,
                     p.double_line_front_bearing_right)
    bearing = np.radians(np.where(idx <= 2, front, p.double_line_bearing).astype(float))
    bearing[0] = 0.0
    return pred, dist, bearing


def _convoy(n: int, p: FormationParams):
    idx = np.arange(n)
    pred = idx - 1
    dist = np.full(n, p.convoy_distance)
    dist[0] = 0.0
    bearing = np.full(n, np.pi)
    bearing[0] = 0.0
    return pred, dist, bearing


_REGISTRY: dict[str, FormationBuilder] = {
    "arrowhead": _arrowhead,
    "double_line": _double_line,
    "convoy": _convoy,
}


def register_formation(name: str, builder: FormationBuilder, *, overwrite: bool = False) -> None:
    """Register ``builder(n, FormationParams) -> (predecessor, distance, bearing_rad)``.

    The builder's tables are validated (:func:`validate_table`) whenever they are built.
    Raises ``ValueError`` if ``name`` is taken and ``overwrite`` is false.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"formation name must be a non-empty string, got {name!r}")
    if not callable(builder):
        raise TypeError(f"formation builder for {name!r} must be callable")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"formation {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = builder
    _cache.clear()


def formation_names() -> tuple[str, ...]:
    """Names of the registered formations."""
    return tuple(_REGISTRY)


def validate_table(table: FormationTable, name: str = "formation") -> FormationTable:
    """Check a table: shapes, leader first, predecessors in range, no cycles, finite values."""
    pred = np.asarray(table.predecessor)
    dist = np.asarray(table.distance, dtype=np.float64)
    bearing = np.asarray(table.bearing, dtype=np.float64)
    if pred.ndim != 1 or pred.shape != dist.shape or pred.shape != bearing.shape:
        raise ValueError(f"{name}: predecessor, distance and bearing must be 1-D of equal length")
    if not np.issubdtype(pred.dtype, np.integer):
        raise ValueError(f"{name}: predecessor must be integers, got dtype {pred.dtype}")
    n = pred.shape[0]
    if n < 1 or pred[0] != -1:
        raise ValueError(f"{name}: robot 0 must be the leader (predecessor -1)")
    if n > 1 and (np.any(pred[1:] < 0) or np.any(pred[1:] >= n)):
        raise ValueError(f"{name}: follower predecessors must be in [0, {n - 1}], got {pred}")
    if not (np.isfinite(dist).all() and np.isfinite(bearing).all()) or np.any(dist[1:] <= 0):
        raise ValueError(f"{name}: distances must be finite and > 0, bearings finite")
    # Acyclic: pointer jumping reaches the leader within ceil(log2 n) + 1 doublings.
    anc = np.where(pred < 0, 0, pred)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        anc = anc[anc]
    if np.any(anc != 0):
        raise ValueError(f"{name}: predecessor chain has a cycle (not every robot reaches 0)")
    return FormationTable(pred.astype(np.intp), dist, bearing)


_cache: dict[tuple, FormationTable] = {}


def formation_table(name: str, n: int, params: FormationParams | None = None) -> FormationTable:
    """The validated table of formation ``name`` for ``n >= 2`` robots (cached; read-only)."""
    params = params or FormationParams()
    key = (name, n, params)
    hit = _cache.get(key)
    if hit is not None:
        return hit
    if name not in _REGISTRY:
        raise ValueError(f"unknown formation {name!r}; registered: {list(_REGISTRY)}")
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"number of robots must be an integer >= 2, got {n!r}")
    raw = _REGISTRY[name](int(n), params)
    table = validate_table(FormationTable(*(np.array(a) for a in raw)), name)
    if table.predecessor.shape[0] != n:
        raise ValueError(f"formation {name!r} builder returned {table.predecessor.shape[0]} "
                         f"rows for n={n}")
    for a in table:
        a.setflags(write=False)
    _cache[key] = table
    return table


def stack_tables(names, n: int, params: FormationParams | None = None) -> FormationTable:
    """Tables of several formations stacked to ``(M, N)`` arrays, in the order of ``names``."""
    tables = [formation_table(nm, n, params) for nm in names]
    out = FormationTable(*(np.stack(col) for col in zip(*tables, strict=True)))
    for a in out:
        a.setflags(write=False)
    return out


def body_offsets(table: FormationTable) -> np.ndarray:
    """mu = L [cos alpha, sin alpha] ``([M,] N, 2)`` [m]: each slot's offset from its predecessor
    in the predecessor's body frame (0 for the leader)."""
    L = np.where(table.predecessor < 0, 0.0, table.distance)
    return np.stack((L * np.cos(table.bearing), L * np.sin(table.bearing)), axis=-1)


def world_offset(heading, offset):
    """R(theta) mu ``(..., N, 2)``: body-frame offsets ``mu (..., N, 2)`` turned into the world
    frame by the headings ``theta (..., N)`` (eq (19)/(20), erratum 18)."""
    c, s = np.cos(heading), np.sin(heading)
    mu = np.asarray(offset, dtype=np.float64)
    return np.stack((c * mu[..., 0] - s * mu[..., 1], s * mu[..., 0] + c * mu[..., 1]), axis=-1)


def slot_positions(positions, headings, table: FormationTable) -> np.ndarray:
    """Slots ``(..., [M,] N, 2)`` in the world frame from the predecessors' current poses.

    Args:
        positions: ``(..., N, 2)`` measured centre positions.
        headings: ``(..., N)`` measured body angles.
        table: a formation table with ``(N,)`` or stacked ``(M, N)`` arrays.

    The leader's row (predecessor -1) is the leader's own position (callers replace it with the
    leader's path).
    """
    pred = np.maximum(table.predecessor, 0)
    return positions[..., pred, :] + world_offset(headings[..., pred], body_offsets(table))


def chain_targets(positions, headings, velocities, accelerations, table: FormationTable):
    """Desired (position, velocity, acceleration), each ``(..., [M,] N, 2)``, eq (19)/(20).

    Position: the slot in the predecessor's frame; velocity and acceleration: the predecessor's
    measured values (no theta-dot feed-forward, errata 18 and 20). One gather, no loop.
    """
    pred = np.maximum(table.predecessor, 0)
    return (slot_positions(positions, headings, table), velocities[..., pred, :],
            accelerations[..., pred, :])


def rigid_offsets(table: FormationTable, heading) -> np.ndarray:
    """World offsets ``(..., N, 2)`` of the slots from the leader, all robots heading ``heading``.

    Composes the offsets along each chain by pointer jumping (log2 N vectorised doublings).
    ``heading`` has shape ``(...)``; ``table`` has ``(N,)`` arrays.
    """
    heading = np.asarray(heading, dtype=np.float64)[..., None]
    return chain_sums(world_offset(heading, body_offsets(table)), table.predecessor)


def chain_sums(values, predecessor) -> np.ndarray:
    """``(..., N, k)``: each follower's row of ``values (..., N, k)`` plus those of its
    predecessors up its chain, the leader's excluded (the leader's row is returned as given).

    ``predecessor`` ``(..., N)`` (broadcast against ``values``' leading axes; -1 for the
    leader). By pointer jumping: ceil(log2 N) + 1 vectorised doublings, no loop over robots.
    """
    off = np.asarray(values, dtype=np.float64)
    pred = np.asarray(predecessor)
    anc = np.broadcast_to(np.where(pred < 0, 0, pred), off.shape[:-1])
    for _ in range(int(np.ceil(np.log2(max(anc.shape[-1], 2)))) + 1):
        off = off + np.take_along_axis(off, anc[..., None], axis=-2) * (anc != 0)[..., None]
        anc = np.take_along_axis(anc, anc, axis=-1)
    return off


SPEED_FLOOR = 1e-3
"""[m/s], the path speed below which :func:`path_frame_heading` takes the lag at this speed."""


def frame_lags(table: FormationTable) -> np.ndarray:
    """``([M,] N)`` [m]: how far behind the leader, along its path, the rigid formation puts the
    midpoint between each follower's predecessor and its slot (0 for the leader), for
    :func:`path_frame_heading` (``FormationParams.slot_frame_path``). On a circle the chord
    from the predecessor to the slot is parallel to the tangent at that midpoint, so a convoy
    of such links stays on the path."""
    pred = np.asarray(table.predecessor)
    if pred.ndim == 2:  # stacked levels
        return np.stack([frame_lags(FormationTable(*(np.asarray(a)[m] for a in table)))
                         for m in range(pred.shape[0])])
    x = rigid_offsets(table, 0.0)[:, 0]  # along the path, ahead of the leader
    return np.where(pred < 0, 0.0, -0.5 * (x[np.maximum(pred, 0)] + x))


def path_frame_heading(path: PathSpec, t_ref, lag, velocity=None) -> np.ndarray:
    """``(..., N)`` [rad]: the heading of the leader's ``path`` at ``t_ref - lag / |v(t_ref)|``
    (``t_ref (...)`` the leader reference's time, ``lag (..., N)`` [m] from :func:`frame_lags`,
    ``|v|`` the path's speed there): where a formation moving rigidly along the path has each
    link's midpoint: the heading each slot's frame is turned towards by
    ``FormationParams.slot_frame_path`` (deviation 42); on a straight path the path's one
    heading. ``velocity (..., 2)``: the path's velocity at ``t_ref``, if at hand."""
    t_ref = np.asarray(t_ref, dtype=np.float64)
    v0 = np.asarray(path_eval(path, t_ref)[1] if velocity is None else velocity)
    speed = np.maximum(np.hypot(v0[..., 0], v0[..., 1]), SPEED_FLOOR)
    v = path_eval(path, t_ref[..., None] - np.asarray(lag) / speed[..., None])[1]
    return np.arctan2(v[..., 1], v[..., 0])

