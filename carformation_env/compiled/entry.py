"""The Python entry of the compiled env step: one call of ``compiled.pipeline``'s drivers per
step, and what an environment carries between its steps.

:func:`env_step` (what ``envs.pipeline.step`` calls for ``backend="compiled"``) gets the world
step's arrays (``core.StepArrays``) and the pipeline's own (:class:`PipelineArrays`), runs the
pipeline driver once (``pipeline.run_pipeline``: serial, threads over the environments of a
batch, or over robot chunks of one large environment) and returns the world's NamedTuples
(``core.results``) and the pipeline's rows as views into the arrays that call allocated. With
the environment's :class:`Workspace`, a step that continues from the state the previous one
returned copies its inputs from that step's output arrays (``core.carry_step``) instead of
packing them from the NamedTuples (``core.pack_step``); both give the same arrays bit for bit
(``tests/compiled/test_entry.py``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carformation_env.compiled import core
from carformation_env.compiled.kernel import I_COMMAND, R_APPLIED
from carformation_env.compiled.pipeline import (
    L_SIZE,
    N_PB,
    N_PF,
    N_PIN,
    PB_PRE_SAT,
    PB_SATURATED,
    PF_BASE_USED,
    PIN_APPLIED,
    PIN_BASE_USED,
    PIN_PRE_SAT,
    CompiledPipeline,
    run_pipeline,
    selection_scratch,
)

__all__ = ["env_step", "action_index", "Workspace", "PipelineArrays", "carry_pipeline_inputs"]

_NO_HISTORY = np.zeros((1, 1, 0, 4))


def action_index(n: int, rows) -> np.ndarray:
    """``(N,)`` int64: each robot's row in the actions array (-1: no action, the scripted
    command), from the agents' robot ``rows`` (an index array or a slice)."""
    idx = np.full(n, -1, dtype=np.int64)
    r = np.arange(n)[rows]
    idx[r] = np.arange(r.size)
    return idx


class PipelineArrays(NamedTuple):
    """The env pipeline's own per-step arrays besides the world step's
    (``core.StepArrays``), ``(B, ...)``, in the drivers' argument order."""

    pin: np.ndarray
    """``(B, N, N_PIN)`` inputs: the residual base, its eq (13) flag, the applied input."""
    hist_in: np.ndarray
    hist_out: np.ndarray
    """``(B, N, H, 4)`` the actuator history before and after (``(1, 1, 0, 4)`` without)."""
    pf: np.ndarray
    pb: np.ndarray
    obs: np.ndarray
    nclip: np.ndarray
    """(outputs: the reward terms and the new base ``PF_*``, the flags ``PB_*``, the
    observations ``(B, N, D)`` float32, the clipped entries per robot)"""
    sel: np.ndarray
    """The nearest-K selection's scratch (``pipeline.selection_scratch``)."""


class Workspace:
    """What an environment (or a batch) carries from one compiled step to the next: the
    kernel arrays of the last :func:`env_step` and the objects it returned (``kept``: world,
    ControlInfo, scripted command, residual base, its flags, history). When the next step
    starts from exactly those objects (the ``StepState`` that step built), its inputs are
    copied from the kept arrays (``core.carry_step``) instead of re-packed from the
    NamedTuples; any other state (a reset, a state assembled or replaced by hand) is packed.
    Each step's outputs are fresh arrays: nothing a step returned is written by a later one.
    Also the agents' action index (:func:`action_index`) for the last ``rows`` object."""

    __slots__ = ("kept", "world", "pipe", "rows", "act_idx")

    def __init__(self) -> None:
        self.kept: tuple | None = None
        self.world: core.StepArrays | None = None
        self.pipe: PipelineArrays | None = None
        self.rows = None
        self.act_idx: np.ndarray | None = None

    def action_index(self, n: int, rows) -> np.ndarray:
        """:func:`action_index` of ``rows``, computed again only for another ``rows`` object."""
        if rows is not self.rows:
            self.rows, self.act_idx = rows, action_index(n, rows)
        return self.act_idx

    def fits(self, state) -> bool:
        """True if ``state`` (an ``envs.pipeline.StepState``) is made of the objects the last
        step returned."""
        kept = self.kept
        return kept is not None and kept[0] is state.world and kept[1] is state.ctl and \
            kept[2] is state.base and kept[3] is state.base_used and \
            kept[4] is state.pre_sat and kept[5] is state.history


def _pack_pipeline(cp: CompiledPipeline, state, B: int, n: int) -> PipelineArrays:
    """The pipeline's inputs packed from ``state``'s arrays, fresh outputs."""
    pin = np.empty((B, n, N_PIN))
    pin[..., PIN_BASE_USED:PIN_BASE_USED + 2] = state.base_used
    pin[..., PIN_PRE_SAT] = 0.0 if state.pre_sat is None else state.pre_sat
    pin[..., PIN_APPLIED:PIN_APPLIED + 2] = state.world.applied
    if cp.history:
        hist_in = core.kernel_array(np.reshape(state.history, (B, n, cp.history, 4)))
    else:
        hist_in = _NO_HISTORY
    return _pipeline_outputs(cp, pin, hist_in, B, n)


@njit(cache=True, error_model="numpy")
def carry_pipeline_inputs(pf, pb, rf, raw_base, pin):
    """The next step's ``pin`` from a step's outputs, as :func:`_pack_pipeline` packs it from
    the state made of them: the new residual base, its eq (13) flag (0 for the raw base) and
    the applied input."""
    for b in range(pf.shape[0]):
        for i in range(pf.shape[1]):
            pin[b, i, PIN_BASE_USED] = pf[b, i, PF_BASE_USED]
            pin[b, i, PIN_BASE_USED + 1] = pf[b, i, PF_BASE_USED + 1]
            pin[b, i, PIN_PRE_SAT] = 0.0 if raw_base or not pb[b, i, PB_PRE_SAT] else 1.0
            pin[b, i, PIN_APPLIED] = rf[b, i, R_APPLIED]
            pin[b, i, PIN_APPLIED + 1] = rf[b, i, R_APPLIED + 1]


def _carry_pipeline(cp: CompiledPipeline, prev: PipelineArrays, prev_world: core.StepArrays
                    ) -> PipelineArrays:
    """The pipeline's inputs copied from the previous step's outputs (as :func:`_pack_pipeline`
    of the state it returned; :func:`carry_pipeline_inputs`) into ``prev``'s own ``pin`` (the
    kernel only reads it and nothing a step returns views it), ``prev``'s selection scratch,
    fresh outputs."""
    carry_pipeline_inputs(prev.pf, prev.pb, prev_world.rf, cp.raw_base, prev.pin)
    return _pipeline_outputs(cp, prev.pin, prev.hist_out, *prev.pf.shape[:2], prev.sel)


def _pipeline_outputs(cp: CompiledPipeline, pin, hist_in, B: int, n: int, sel=None
                      ) -> PipelineArrays:
    hist_out = np.empty_like(hist_in) if cp.history else _NO_HISTORY
    return PipelineArrays(pin, hist_in, hist_out, np.empty((B, n, N_PF)),
                          np.empty((B, n, N_PB), dtype=np.bool_),
                          np.empty((B, n, int(cp.lay[L_SIZE])), dtype=np.float32),
                          np.empty((B, n), dtype=np.int64),
                          selection_scratch(cp.lay, B, n) if sel is None else sel)


def env_step(cp: CompiledPipeline, state, actions, act_idx, rng,
             workspace: Workspace | None = None):
    """One env step of every environment in one kernel call (see the module docstring).

    Args:
        cp: :func:`prepare_pipeline`'s constants.
        state: ``envs.pipeline.StepState`` (single or batched world).
        actions: ``(..., A, 2)`` finite float actions (unclipped) of the agents.
        act_idx: :func:`action_index` of the agents' rows.
        rng: the generator (a sequence of B for a batch) the sensor noise is drawn from.
        workspace: the environment's :class:`Workspace` (optional): if ``state`` is the one
            the previous call through it returned, the inputs are carried over from that
            call's arrays instead of packed; it then keeps this call's.

    Returns ``(world, sinfo, base, ctl, base_used, pre_sat, history, obs, n_clipped, pf, pb)``:
    the world's NamedTuples (as ``core.step_and_command``'s, ``sinfo.saturated`` merged with
    the base's eq (13) flag), the new residual base, its flags (None for the raw base), the
    history buffer (None without), the observations ``(..., N, D)`` float32, the clipped counts
    per environment, and the ``pf``/``pb`` rows (reward terms, flags; columns ``PF_*``, ``PB_*``).
    Every array is a view into arrays this call allocated (what the kernel only reads, and
    the scratch, a workspace carries over from the previous call: nothing returned views it).
    """
    prep = cp.prep
    W = state.world
    if workspace is not None and workspace.fits(state):
        batched = W.robots.ndim == 3
        arrays = core.carry_step(workspace.world, prep, rng, batched)
        pipe = _carry_pipeline(cp, workspace.pipe, workspace.world)
    else:
        batched, _, arrays = core.pack_step(W, state.base, prep, state.ctl, rng)
        pipe = _pack_pipeline(cp, state, *arrays.robots.shape[:2])
    a = core.kernel_array(actions)
    if not batched:
        a = a[None]
    full = (cp.q, cp.lay, cp.low, cp.high, act_idx, a, *pipe, *core.kernel_args(prep, arrays))
    run_pipeline(full)
    rin = arrays.rin
    cmd = rin[..., I_COMMAND:I_COMMAND + 2] if batched else rin[0, :, I_COMMAND:I_COMMAND + 2]
    pf, pb, obs, nclip = pipe.pf, pipe.pb, pipe.obs, pipe.nclip
    if batched:
        n_clipped = nclip.sum(axis=-1)
    else:
        pf, pb, obs = pf[0], pb[0], obs[0]
        n_clipped = sum(nclip[0].tolist())  # (a Python int; for a few robots, cheaper)
    W2, sinfo, base, ctl = core.results(W, cmd, prep, arrays, batched, pb[..., PB_SATURATED])
    history = None
    if cp.history:
        history = pipe.hist_out if batched else pipe.hist_out[0]
    pre_sat = None if cp.raw_base else pb[..., PB_PRE_SAT]
    base_used = pf[..., PF_BASE_USED:PF_BASE_USED + 2]
    if workspace is not None:
        workspace.kept = (W2, ctl, base, base_used, pre_sat, history)
        workspace.world, workspace.pipe = arrays, pipe
    return W2, sinfo, base, ctl, base_used, pre_sat, history, obs, n_clipped, pf, pb
