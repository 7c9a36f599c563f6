r"""The action mapping: normalised actions to physical controls, written once.

Every view decodes actions and every actor maps its actions here (this module sits below
the environment views, which use it, and below :mod:`~formation_envs.actors`). Each
robot's action :math:`a \in [-1, 1]^2` maps onto the control limits:

.. math::

    v = \operatorname{clip}(a_0, -1, 1)\,v_{max}, \qquad
    \omega = \operatorname{clip}(a_1, -1, 1)\,\omega_{max}

(:func:`to_controls`; :func:`to_actions` is its inverse on the box). With
``action_mode="residual"`` (:class:`~formation_envs.config.ScenarioConfig`) the action
is instead a bounded correction of Algorithm III.1's controls
:math:`u_{III.1}(o)`, computed from the robot's own (measured) observation :math:`o`:

.. math::

    u = \operatorname{sat}\big(u_{III.1}(o) + \beta\,\operatorname{clip}(a, -1, 1)
        \odot (v_{max}, \omega_{max})\big),

so :math:`a = 0` is the paper's controller and :math:`\beta` (``residual_scale``)
bounds how far a learned policy may move away from it (docs/method.md §7). With
``action_mode="increment"`` the same bounded correction is applied to the robot's last
commanded controls :math:`u_{t-1}` (the observation's ``last_action``, 0 after a reset)
instead, with no controller in the loop:

.. math::

    u_t = \operatorname{sat}\big(u_{t-1} + \beta\,\operatorname{clip}(a, -1, 1)
        \odot (v_{max}, \omega_{max})\big),

so :math:`a = 0` holds the controls and no policy can switch them by more than
:math:`\beta` of the limits in one step. With ``action_mode="lowpass"`` the action is the
control the robot is steered towards, through a first-order filter of share
:math:`\beta \in (0, 1]`:

.. math::

    u_t = \operatorname{sat}\big(u_{t-1} + \beta\,(\operatorname{clip}(a, -1, 1)
        \odot (v_{max}, \omega_{max}) - u_{t-1})\big),

so :math:`\beta = 1` is the direct mode and a policy that alternates its action every
step moves the controls by :math:`\beta/(2 - \beta)` of that swing only.
:func:`actions_towards` inverts every mode.

With a wheel speed limit (``wheel_speed_limit``, the Robotarium preset) both modes then
scale the controls into the differential drive's diamond
:math:`|v| + (l/2)|\omega| \le r w_{max}`
(:func:`~formation_envs.dynamics.wheel_saturate`), as the simulator does.
"""

from __future__ import annotations

import math

import numpy as np

from .config import ScenarioConfig
from .dynamics import clip, wheel_saturate
from .expert import ExpertParams, expert_controls
from .jit import kernel
from .observations import ObservationLayout


class _Mapping:
    """What the action mapping of one config needs, computed once per config."""

    __slots__ = ("beta", "config", "half_base", "increment", "last", "layout", "lowpass",
                 "params", "residual", "scale", "wheel_limit")

    def __init__(self, config: ScenarioConfig) -> None:
        self.config = config  # keeps the id used as the cache key alive
        self.scale = config.action_scale
        self.residual = config.action_mode == "residual"
        self.increment = config.action_mode == "increment"
        self.lowpass = config.action_mode == "lowpass"
        self.beta = config.residual_scale
        self.wheel_limit, self.half_base = config.wheel_limit, config.half_base
        self.layout = ObservationLayout.from_config(config) if self.needs_observations else None
        self.params = ExpertParams.from_config(config) if self.residual else None
        #: the observation's slice of the last commanded controls (increment, lowpass)
        self.last = self.layout["last_action"] if self.increment or self.lowpass else None

    @property
    def needs_observations(self) -> bool:
        """True where the controls depend on the robots' observations."""
        return self.residual or self.increment or self.lowpass


_MAPPINGS: dict[int, _Mapping] = {}


@kernel
def _scale_actions(a: np.ndarray, v_max: float, omega_max: float, out: np.ndarray) -> int:
    """``out = clip(a, -1, 1) * (v_max, omega_max)`` for ``a (N, 2)``, non-finite entries
    copied unchanged; returns how many there were."""
    bad = 0
    for n in range(a.shape[0]):
        for c in range(2):
            x = a[n, c]
            if math.isfinite(x):
                out[n, c] = clip(x, 1.0) * (v_max if c == 0 else omega_max)
            else:
                out[n, c] = x
                bad += 1
    return bad


@kernel
def _into_diamond(u: np.ndarray, wheel_limit: float, half_base: float) -> None:
    """Rows ``u (N, 2)`` with finite entries scaled into the wheel-speed diamond, in place."""
    for n in range(u.shape[0]):
        if math.isfinite(u[n, 0]) and math.isfinite(u[n, 1]):
            u[n, 0], u[n, 1] = wheel_saturate(u[n, 0], u[n, 1], wheel_limit, half_base)


def _mapping(config: ScenarioConfig) -> _Mapping:
    got = _MAPPINGS.get(id(config))
    if got is None or got.config is not config:
        if len(_MAPPINGS) > 256:
            _MAPPINGS.clear()
        got = _MAPPINGS[id(config)] = _Mapping(config)
    return got


def needs_observations(config: ScenarioConfig) -> bool:
    """True where ``config``'s action mode maps actions from the robots' observations
    (residual, increment, lowpass): :func:`to_controls` then needs them."""
    return _mapping(config).needs_observations


def _observations(observations: np.ndarray | None, shape: tuple[int, ...], mp: _Mapping
                  ) -> np.ndarray:
    """The observations a residual, increment or lowpass mapping reads, float64, checked."""
    if observations is None:
        what = ("compute Algorithm III.1's controls" if mp.residual
                else "read the last commanded controls")
        raise ValueError(f"observations: action_mode={mp.config.action_mode!r} needs the "
                         f"robots' observations to {what}")
    obs = np.asarray(observations, dtype=np.float64)
    if obs.shape[:-1] != shape[:-1] or obs.shape[-1] != mp.layout.size:
        raise ValueError(f"observations: expected shape {(*shape[:-1], mp.layout.size)} "
                         f"(the actions' leading shape, one robot's observation), got "
                         f"{obs.shape}")
    return obs


def to_controls(actions: np.ndarray, config: ScenarioConfig,
                observations: np.ndarray | None = None) -> np.ndarray:
    """Physical controls (v [m/s], omega [rad/s]) ``(..., 2)`` of normalised actions
    ``(..., 2)``: clipped to ``[-1, 1]``, times ``(v_max, omega_max)``; with
    ``config.action_mode="residual"`` that is a correction, scaled by ``residual_scale``,
    added to Algorithm III.1's controls for ``observations`` and saturated, and with
    ``"increment"`` the same correction added to the last commanded controls that
    ``observations`` hold, and with ``"lowpass"`` those controls moved the share
    ``residual_scale`` of the way to the action's (module docstring). Non-finite entries
    stay non-finite (the simulator refuses them, or zeroes and counts them).

    Args:
        actions: ``(..., 2)`` normalised actions.
        config: The scenario (limits, action mode).
        observations: ``(..., D)`` the robots' raw (unnormalised) observations, with the
            same leading shape; needed by the residual, increment and lowpass modes only.

    Raises:
        ValueError: non-numeric actions, unlimited control limits, or a residual,
            increment or lowpass mode without observations.
    """
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action: expected numeric actions, got {actions!r:.80}") from exc
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"action: expected a last axis of 2 (v, omega), got shape {a.shape}")
    mp = _mapping(config)
    a = np.ascontiguousarray(a)
    out = np.empty(a.shape)
    bad = _scale_actions(a.reshape(-1, 2), mp.scale[0], mp.scale[1], out.reshape(-1, 2))
    if mp.needs_observations:
        obs = _observations(observations, a.shape, mp)
        base = (expert_controls(mp.layout.unpack(obs), mp.params) if mp.residual
                else obs[..., mp.last])
        step = out - base if mp.lowpass else out
        out = np.clip(base + mp.beta * step, -mp.scale, mp.scale)
        if bad:  # NaN/inf stay non-finite: the simulator refuses them, or zeroes and counts them
            nonfinite = ~np.isfinite(a)
            out[nonfinite] = a[nonfinite]
    if math.isfinite(mp.wheel_limit):
        out = np.ascontiguousarray(out)
        _into_diamond(out.reshape(-1, 2), mp.wheel_limit, mp.half_base)
    return out


class ControlBuffer:
    """:func:`to_controls` for one config and one batch shape, for a caller that maps
    actions of that shape at every step (the ParallelEnv): the caller writes the
    normalised actions into :attr:`actions` and calls the buffer for the controls.

    In the direct action mode without a wheel speed limit that is one compiled call
    (:func:`to_controls`' own scaling kernel) into a buffer of controls it owns, no
    allocation and no lookup; otherwise it is :func:`to_controls` itself. The returned
    controls are that buffer: valid until the next call.
    """

    def __init__(self, config: ScenarioConfig, shape: tuple[int, ...]) -> None:
        mp = _mapping(config)
        self._config = config
        #: True where a call is the plain scaling (no mode that reads the observations,
        #: no wheel limit).
        self.plain = not mp.needs_observations and not math.isfinite(mp.wheel_limit)
        self._v_max, self._omega_max = float(mp.scale[0]), float(mp.scale[1])
        #: ``(*shape, 2)`` float64: the normalised actions, written by the caller.
        self.actions = np.zeros((*shape, 2))
        self._controls = np.zeros_like(self.actions)
        self._actions_2d, self._controls_2d = self.actions.reshape(-1, 2), self._controls.reshape(-1, 2)

    def __reduce__(self) -> tuple:
        return type(self), (self._config, self.actions.shape[:-1])  # fresh views, fresh buffers

    def __call__(self, observations: np.ndarray | None = None) -> np.ndarray:
        """Physical controls of :attr:`actions` (``observations``: the residual,
        increment and lowpass modes')."""
        if self.plain:
            _scale_actions(self._actions_2d, self._v_max, self._omega_max, self._controls_2d)
            return self._controls
        return to_controls(self.actions, self._config, observations)


def to_actions(controls: np.ndarray, config: ScenarioConfig) -> np.ndarray:
    """Normalised actions ``(..., 2)`` of physical controls: ``u / (v_max, omega_max)``,
    clipped to ``[-1, 1]`` (the inverse of :func:`to_controls` inside the limits, in the
    direct action mode)."""
    return np.clip(np.asarray(controls, dtype=np.float64) / _mapping(config).scale, -1.0, 1.0)


def actions_towards(controls: np.ndarray, config: ScenarioConfig,
                    observations: np.ndarray | None = None) -> np.ndarray:
    """Normalised actions ``(..., 2)`` that steer towards the physical controls
    ``controls`` in ``config``'s action mode: the inverse of :func:`to_controls` wherever
    the controls can be reached in one step, clipped to ``[-1, 1]`` elsewhere,

    .. math::

        a = \\operatorname{clip}\\big((u - c\\,b(o)) / (s\\,(v_{max}, \\omega_{max})), -1, 1\\big)

    with :math:`b = 0, s = 1` in the direct mode (:func:`to_actions`),
    :math:`b = u_{III.1}(o), c = 1, s = \\beta` in the residual mode (so Algorithm III.1's
    own controls give :math:`a = 0`), and :math:`b = u_{t-1}, s = \\beta` with :math:`c = 1`
    (increment) or :math:`c = 1 - \\beta` (lowpass).

    Args:
        controls: ``(..., 2)`` physical controls (v [m/s], omega [rad/s]).
        config: The scenario (limits, action mode).
        observations: ``(..., D)`` the robots' raw observations; needed by the residual,
            increment and lowpass modes only.

    Raises:
        ValueError: a residual, increment or lowpass mode without observations, or
            observations of the wrong shape.
    """
    mp = _mapping(config)
    u = np.asarray(controls, dtype=np.float64)
    if not mp.needs_observations:
        return to_actions(u, config)
    obs = _observations(observations, u.shape, mp)
    if mp.residual:
        base = expert_controls(mp.layout.unpack(obs), mp.params)
    else:
        last = obs[..., mp.last]
        base = (1.0 - mp.beta) * last if mp.lowpass else last
    return np.clip((u - base) / (mp.beta * mp.scale), -1.0, 1.0)


__all__ = ["ControlBuffer", "actions_towards", "needs_observations", "to_actions", "to_controls"]
