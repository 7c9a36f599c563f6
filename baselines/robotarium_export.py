r"""``--format robotarium``: a policy as one standalone ``rps`` script for the Robotarium.

:func:`export_robotarium` writes a Python script that imports only ``rps``, ``numpy``,
``math``, ``argparse`` and ``sys``, with everything it needs inlined as ``numpy.array``
literals (every float as its shortest exact ``repr``; network weights as float32):

* the task of a ``preset="robotarium"`` config: the leader's path (the natural cubic
  spline of :class:`~formation_envs.paths.WaypointPath`, its knots and per-segment
  coefficients as :func:`~formation_envs.paths.path_at` reads them), the formation
  (rigid edges or offsets, with :math:`F`, :math:`\nabla F` and the Hessian-vector
  product of :mod:`formation_envs.formations`), the gains, the obstacles, the limits;
* the coordination of :mod:`formation_envs.coordination`: per iteration RK4 of the
  leader :math:`s_0` and the references :math:`\tilde x` over one ``dt`` with the robots
  on the exact arcs of the held controls from the pose ``get_poses()`` returned, the
  descent safeguard, and the references' velocity and acceleration
  (``reference_kinematics``) for the observation;
* the policy: Algorithm III.1 with the obstacle term and the bearing-rate feed-forward
  (:func:`formation_envs.expert.expert_robot`), or an SB3 PPO / A2C ``MlpPolicy`` actor
  (its layers' weights, the activation, ``VecNormalize``'s observation statistics) fed
  the observation of :func:`formation_envs.observations.observe_robot`, its action
  clipped and mapped as :func:`formation_envs.actions.to_controls` maps it (direct,
  residual, increment or lowpass mode);
* the step order of :func:`formation_envs.sim._step_chunk`: the box, the wheel-speed
  diamond, ``rps``'s own ``create_unicycle_barrier_certificate_with_boundary`` when the
  config has ``safety="barrier"``, the box and the diamond again, then
  ``set_velocities`` and ``step``.

The script stops when the leader reaches the path's end (or after ``max_cycles``
iterations), prints one summary line and calls ``call_at_scripts_end()``. Without
arguments it is what the Robotarium runs (figure, real time); ``--no-figure`` runs
headless as fast as it can; ``--trajectory PATH.npz`` saves what it did.

``procedural`` draws a task at every reset: ``task_seed`` (``--task-seed``) picks the task
that every view draws at ``reset(seed=task_seed)`` (:attr:`~formation_envs.sim.FormationSim.
tasks`), and its path is written as the natural cubic spline through
:data:`~formation_envs.presets.PATH_SAMPLES` of its points, as the preset refits a fixed
scenario's path (within a fraction of a millimetre of the drawn curve for the preset's
1.2-2.4 m paths; the leader's parameter becomes the chord length).

What it leaves out: start noise (the preset's nominal starts), measurement and actuation
noise and the drift (the robots bring their own). ``rps`` integrates with forward Euler
at 0.033 s where the package follows exact arcs, so the two trajectories differ by
millimetres (tests/robotarium/test_export_rps.py measures it).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_envs import formations as fm
from formation_envs import paths, presets
from formation_envs.config import ScenarioConfig
from formation_envs.dynamics import wrap_angle
from formation_envs.expert import ExpertParams
from formation_envs.observations import ObservationLayout
from formation_envs.sim import make_sim
from formation_envs.validation import as_tuple

from .policies import is_named, load_actor, policy_config

#: What ``--policy`` may name for this format.
SUPPORTED = "'expert' or an SB3 PPO/A2C MlpPolicy run (a run directory, model .zip or checkpoint)"
#: The modules the written script imports.
SCRIPT_IMPORTS = ("argparse", "math", "sys", "numpy", "rps")


def _float(x: float) -> str:
    x = float(x)
    if math.isnan(x):
        return "math.nan"
    if math.isinf(x):
        return "math.inf" if x > 0 else "-math.inf"
    return repr(x)


def _array(a: Any, dtype: str = "float64", per_line: int = 4) -> str:
    """``np.array([...])`` literal of ``a``: float64 entries as their shortest exact repr,
    float32 as the shortest text that reads back as the same float32."""
    a = np.asarray(a)
    if a.size and not np.all(np.isfinite(a)):
        raise ValueError("robotarium export: non-finite entries in an exported array")
    if dtype == "int64":
        def fmt(x: Any) -> str:
            return repr(int(x))
    elif dtype == "float32":
        def fmt(x: Any) -> str:
            return np.format_float_scientific(np.float32(x), unique=True, trim="-")
    else:
        def fmt(x: Any) -> str:
            return repr(float(x))

    def body(b: np.ndarray, indent: int) -> str:
        if b.ndim == 1:
            return "[" + ", ".join(fmt(x) for x in b) + "]"
        pad = " " * (indent + 1)
        return "[" + (",\n" + pad).join(body(r, indent + 1) for r in b) + "]"

    if a.ndim == 0:
        return f"np.array({fmt(a)}, dtype=np.{dtype})"
    return f"np.array({body(a, 9)}, dtype=np.{dtype}).reshape({a.shape!r})"


def _formation_constants(formation: fm.Formation) -> list[str]:
    kind, ff, fi = formation.kernel_args
    if kind == fm.RIGID:
        n_e = int(fi[0])
        edges = np.asarray(fi[1:1 + 2 * n_e], dtype=np.int64).reshape(n_e, 2)
        return ['FORMATION = "rigid"',
                f"EDGE_I = {_array(edges[:, 0], 'int64')}",
                f"EDGE_J = {_array(edges[:, 1], 'int64')}  # -1: the leader",
                f"EDGE_D2 = {_array(ff[:n_e])}",
                f"EDGE_W = {_array(ff[n_e:2 * n_e])}",
                "OFFSETS = OFFSET_W = None"]
    if kind == fm.OFFSET:
        m = formation.m
        return ['FORMATION = "offset"',
                "EDGE_I = EDGE_J = EDGE_D2 = EDGE_W = None",
                f"OFFSETS = {_array(np.asarray(ff[:2 * m]).reshape(m, 2))}",
                f"OFFSET_W = {_array(ff[2 * m:3 * m])}"]
    raise ValueError(f"formation: --format robotarium exports rigid and offset formations, "
                     f"not {type(formation).__name__}")


def _layout_check(config: ScenarioConfig) -> ObservationLayout:
    """The config's observation layout, checked against the order the script writes."""
    if config.observation.neighbor_mask:
        raise ValueError("observation.neighbor_mask: --format robotarium does not write the "
                         "neighbour mask's padded slots yet; export a policy trained with "
                         "observation.neighbor_mask = False")
    layout = ObservationLayout.from_config(config)
    n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
    expect = [("ref_pos", 2), ("ref_vel", 2), ("ref_acc", 2), ("leader_pos", 2),
              ("neighbors", 2 * n_nb), ("obstacles", 2 * n_ob), ("obstacle_radius", n_ob),
              ("obstacle_present", n_ob), ("neighbor_present", 0), ("last_action", 2),
              ("progress", 1)]
    at = 0
    for name, size in expect:
        sl = layout[name]
        if (sl.start, sl.stop) != (at, at + size):
            raise AssertionError(f"observation layout changed at {name!r}: update the "
                                 "robotarium export template")
        at += size
    if layout.size != at:
        raise AssertionError("observation layout changed: update the robotarium export template")
    return layout


def _network_constants(model: Any, vecnormalize: Any) -> tuple[list[str], dict[str, Any]]:
    """The actor of an SB3 ``ActorCriticPolicy`` with a flat MLP, as constants."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if not isinstance(policy, ActorCriticPolicy):
        raise ValueError(f"policy: --format robotarium exports actor-critic MlpPolicy models "
                         f"(PPO, A2C), not {type(policy).__name__}; supported: {SUPPORTED}")
    if not isinstance(policy.pi_features_extractor, FlattenExtractor):
        raise ValueError(f"policy: --format robotarium needs a flat observation (FlattenExtractor), "
                         f"not {type(policy.pi_features_extractor).__name__}")
    space = model.action_space
    if not isinstance(space, spaces.Box) or space.shape != (2,):
        raise ValueError(f"policy: --format robotarium needs a Box(2,) action space, not {space}")
    layers, activation = [], None
    for module in policy.mlp_extractor.policy_net:
        if isinstance(module, torch.nn.Linear):
            layers.append((module.weight.detach().cpu().numpy(), module.bias.detach().cpu().numpy()))
        elif isinstance(module, (torch.nn.Tanh, torch.nn.ReLU)):
            name = "tanh" if isinstance(module, torch.nn.Tanh) else "relu"
            if activation not in (None, name):
                raise ValueError("policy: --format robotarium needs one activation for every layer")
            activation = name
        else:
            raise ValueError(f"policy: --format robotarium exports MLPs of Linear, Tanh and ReLU "
                             f"layers, not {type(module).__name__}")
    head = policy.action_net
    if not isinstance(head, torch.nn.Linear):
        raise ValueError(f"policy: unexpected action head {type(head).__name__}")
    layers.append((head.weight.detach().cpu().numpy(), head.bias.detach().cpu().numpy()))
    lines = [f"ACTIVATION = {activation or 'tanh'!r}",
             f"SQUASH = {bool(policy.squash_output)!r}",
             f"ACTION_LOW = {_array(np.asarray(space.low, np.float64))}",
             f"ACTION_HIGH = {_array(np.asarray(space.high, np.float64))}",
             "LAYERS = ["]
    for w, b in layers:
        lines.append(f"    ({_array(np.asarray(w, np.float32), 'float32')},")
        lines.append(f"     {_array(np.asarray(b, np.float32), 'float32')}),")
    lines.append("]")
    norm = vecnormalize is not None and bool(getattr(vecnormalize, "norm_obs", False))
    if norm:
        rms = vecnormalize.obs_rms
        std = np.sqrt(np.asarray(rms.var, np.float64) + float(vecnormalize.epsilon))
        lines += [f"OBS_MEAN = {_array(np.asarray(rms.mean, np.float64))}",
                  f"OBS_STD = {_array(std)}",
                  f"OBS_CLIP = {_float(vecnormalize.clip_obs)}"]
    else:
        lines += ["OBS_MEAN = OBS_STD = OBS_CLIP = None"]
    obs_dim = int(model.observation_space.shape[0])
    return lines, {"normalised": norm, "obs_dim": obs_dim, "act_dim": 2,
                   "activation": activation or "tanh",
                   "layers": [list(w.shape) for w, _ in layers]}


def script_text(config: ScenarioConfig, policy_lines: Sequence[str] | None,
                title: str) -> str:
    """The script for ``config`` (``preset="robotarium"``), the expert when
    ``policy_lines`` is ``None``."""
    kind, pf, pi = config.path.kernel_args
    if not isinstance(config.path, paths.WaypointPath) or kind != paths.WAYPOINTS:
        raise ValueError("path: --format robotarium exports the preset's WaypointPath only")
    n = int(pi[0])
    knots, coef = np.asarray(pf[:n]), np.asarray(pf[n:n + 8 * (n - 1)]).reshape(n - 1, 4, 2)
    _layout_check(config)
    q = ExpertParams.from_config(config)
    g = config.gains
    obstacles = np.asarray(config.obstacles, dtype=np.float64).reshape(-1, 3)
    oc = config.observation
    v_bound = config.v_max if math.isfinite(config.v_max) else oc.velocity_clip
    w_bound = config.omega_max if math.isfinite(config.omega_max) else oc.velocity_clip
    poses = np.asarray(config.initial_poses, dtype=np.float64)
    b = config.barrier
    consts = [
        f"SCENARIO = {config.name!r}",
        f"M = {config.m}",
        f"DT = {_float(config.dt)}",
        f"MAX_CYCLES = {int(config.max_cycles)}",
        f"SUBSTEPS = {int(config.substeps)}",
        "# initial poses (x, y, phi) as rps wants them: 3 x M",
        f"INITIAL_CONDITIONS = {_array(poses.T)}",
        "# the leader's path: natural cubic spline by chord length; per segment c0..c3 (x, y)",
        f"PATH_LENGTH = {_float(config.path.length)}",
        f"PATH_KNOTS = {_array(knots)}",
        f"PATH_COEF = {_array(coef)}",
        "# the formation function F",
        *_formation_constants(config.formation),
        "# gains of the coordination (Section II) and of Algorithm III.1",
        f"C, ALPHA, C0, ALPHA0 = {_float(g.c)}, {_float(g.alpha)}, {_float(g.c0)}, "
        f"{_float(g.alpha0)}",
        f"GAMMA, K_GAIN, EPS = {_float(q.gamma)}, {_float(q.k)}, {_float(q.eps)}",
        f"OBSTACLE_ACTIVATION, OBSTACLE_GAIN = {_float(q.obstacle_activation)}, "
        f"{_float(q.obstacle_gain)}",
        f"OBSTACLES = {_array(obstacles)}  # (x, y, radius)",
        f"ROBOT_RADIUS = {_float(config.robot_radius)}",
        "# control limits: the box and the wheel-speed diamond |v| + HALF_BASE |omega| <= WHEEL_LIMIT",
        f"V_MAX, OMEGA_MAX = {_float(config.v_max)}, {_float(config.omega_max)}",
        f"WHEEL_LIMIT, HALF_BASE = {_float(config.wheel_limit)}, {_float(config.half_base)}",
        "# the observation (formation_envs.observations)",
        f"N_NB, N_OB = {config.n_neighbors}, {config.n_observed_obstacles}",
        f"POSITION_CLIP, VELOCITY_CLIP, ACCELERATION_CLIP = {_float(oc.position_clip)}, "
        f"{_float(oc.velocity_clip)}, {_float(oc.acceleration_clip)}",
        f"V_BOUND, OMEGA_BOUND = {_float(v_bound)}, {_float(w_bound)}",
        f"OBS_DTYPE = np.{np.dtype(oc.dtype).name}  # what a learned policy is fed",
        "# safety: rps's unicycle barrier certificate with the arena as boundary",
        f"BARRIER = {config.safety == 'barrier'!r}",
        f"BARRIER_GAIN, SAFETY_RADIUS = {_float(b.gain)}, {_float(b.safety_radius)}",
        f"PROJECTION_DISTANCE, MAGNITUDE_LIMIT = {_float(b.projection_distance)}, "
        f"{_float(b.magnitude_limit)}",
        f"ARENA = {_array(np.asarray(config.arena, np.float64))}",
        "# the policy",
        f"POLICY = {'expert' if policy_lines is None else 'network'!r}",
        f"ACTION_MODE, RESIDUAL_SCALE = {config.action_mode!r}, {_float(config.residual_scale)}",
        *(policy_lines if policy_lines is not None else ["LAYERS = None"]),
    ]
    header = _HEADER.replace("@TITLE@", title)
    return header + "\n".join(consts) + "\n" + _BODY


def drawn_task(config: ScenarioConfig, task_seed: int) -> ScenarioConfig:
    """The task a ``procedural`` config draws at ``reset(seed=task_seed)`` (in every view),
    with its path as the spline through :data:`~formation_envs.presets.PATH_SAMPLES` of its
    points (what the script carries)."""
    sim = make_sim(config, num_envs=1)
    sim.reset(seeds=[int(task_seed)])
    task = sim.tasks[0]
    spline = paths.WaypointPath(waypoints=as_tuple(task.path.sample(presets.PATH_SAMPLES)))
    starts = np.asarray(task.initial_poses, dtype=np.float64)
    starts[:, 2] = wrap_angle(starts[:, 2])  # the generator's headings, as the reset wraps them
    return dataclasses.replace(task, path=spline, initial_poses=as_tuple(starts),
                               description=f"{task.description} The task of seed {task_seed}.")


def export_robotarium(policy: str, config: ScenarioConfig, out: str | os.PathLike[str],
                      algo: str | None = None, task_seed: int | None = None) -> dict[str, Any]:
    """Write the standalone ``rps`` script of ``policy`` on ``config`` (module docstring).

    Args:
        policy: ``"expert"``, or an SB3 run directory, model ``.zip`` or checkpoint.
        config: The scenario, with ``preset="robotarium"``.
        out: The ``.py`` file to write (replaced atomically).
        algo: Algorithm of a model without ``run.json``.
        task_seed: ``procedural`` only (and required there): whose drawn task to write
            (:func:`drawn_task`).

    Returns:
        What was written: ``{"path", "policy", "scenario", "m", "obs_dim", "act_dim",
        "normalised", "action_mode", "safety"}``.

    Raises:
        ValueError: a config without the preset, a policy other than the expert or an SB3
            actor-critic MLP, a formation or path the script cannot carry, or a barrier rps
            does not have (obstacle rows, a magnitude limit other than 0.2 m/s).
    """
    if getattr(config, "preset", None) != "robotarium":
        raise ValueError("config: --format robotarium needs the Robotarium preset "
                         "(use --set preset=robotarium, or scenarios.get(name, "
                         "preset='robotarium'))")
    barrier = config.barrier
    if config.safety == "barrier" and (barrier.obstacles or barrier.magnitude_limit != 0.2
                                       or barrier.disturbance_bound != 0.0):
        raise ValueError("barrier: the script filters through rps's own certificate, which "
                         "has no obstacle rows, no disturbance bound and clamps at 0.2 m/s; "
                         "export with barrier.obstacles=false, barrier.disturbance_bound=0 "
                         "and barrier.magnitude_limit=0.2")
    if config.procedural is not None:
        if task_seed is None:
            raise ValueError("--task-seed: procedural draws a task at every reset; pass the "
                             "seed whose task to export (an integer >= 0)")
        config = drawn_task(config, task_seed)
    elif task_seed is not None:
        raise ValueError(f"--task-seed: only procedural draws its task; {config.name!r} has one")
    layout = _layout_check(config)
    summary: dict[str, Any] = {"normalised": False, "obs_dim": layout.size, "act_dim": 2}
    if is_named(policy):
        if policy != "expert":
            raise ValueError(f"policy: --format robotarium exports {SUPPORTED}, not {policy!r}")
        lines, label = None, "expert (Algorithm III.1)"
    else:
        actor, info = load_actor(policy, config, algo=algo, deterministic=True)
        if info.framework is not None:
            raise ValueError(f"policy: --format robotarium exports {SUPPORTED}; {policy} is an "
                             f"{info.framework} model")
        config = policy_config(config, info)
        lines, net = _network_constants(actor.model, actor.vecnormalize)
        if net["obs_dim"] != layout.size:
            raise ValueError(f"policy: the model observes {net['obs_dim']} entries, the scenario "
                             f"{layout.size}: export it with the scenario it was trained on")
        summary.update(net)
        name = os.path.basename(os.path.normpath(os.fspath(policy)))
        label = f"{name} ({info.to_json().get('algo', 'sb3')}, {config.action_mode})"
    title = (f"{config.name} on the Robotarium: {label}, {config.m} robots, safety "
             f"{config.safety}. Written by python -m baselines.export --format robotarium "
             f"({datetime.date.today().isoformat()}).")
    text = script_text(config, lines, title)
    compile(text, os.fspath(out), "exec")  # a template error surfaces here, not on the robots
    out = os.fspath(out)
    folder = os.path.dirname(os.path.abspath(out))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(out)}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    summary.update({"path": out, "policy": policy, "scenario": config.name, "m": config.m,
                    "action_mode": config.action_mode, "safety": config.safety})
    return summary


_HEADER = '''"""@TITLE@

Run on the Robotarium as it is (no arguments: figure, real time). Locally, with rps
(pip install robotarium-python-simulator cvxopt):

    python THIS_FILE.py [--no-figure] [--trajectory out.npz] [--max-iterations N]

Each iteration: poses from get_poses(); the virtual leader s0 and the references
integrated over one time step (RK4, the robots on exact arcs of the held controls, as
formation_envs.coordination does); the policy's controls from each robot's observation;
the box, the wheel-speed diamond, rps's barrier certificate when enabled, the box and
the diamond again; set_velocities; step. It stops when the leader reaches the end of its
path (or after MAX_CYCLES iterations) and calls call_at_scripts_end().
"""

import argparse
import math
import sys

import numpy as np
from rps.robotarium import Robotarium

'''

_BODY = r'''
TWO_PI = 2.0 * math.pi
MIN_PATH_SPEED = 1e-9  # formation_envs.paths
REF_SPEED_EPS = 1e-3  # formation_envs.expert
OBSTACLE_D_MIN = 1e-3
DIAMOND_MARGIN = 1e-9  # formation_envs.dynamics
DESCENT_RTOL = 1e-12  # formation_envs.coordination
MAX_REFINEMENTS = 6
O_NB = 8
O_OB = O_NB + 2 * N_NB
O_RAD = O_OB + 2 * N_OB
O_PRES = O_RAD + N_OB
O_ACT = O_PRES + N_OB
O_PROG = O_ACT + 2
OBS_SIZE = O_PROG + 1
SCALE = np.array([V_MAX, OMEGA_MAX])


def wrap(angle):
    return angle - TWO_PI * math.floor((angle + math.pi) * (1.0 / TWO_PI))


def clip(u, limit):
    return max(min(u, limit), -limit)


def wheel_saturate(v, omega):
    """(v, omega) scaled into the diamond, keeping the curvature."""
    load = abs(v) + HALF_BASE * abs(omega)
    if load > WHEEL_LIMIT:
        f = WHEEL_LIMIT / load * (1.0 - DIAMOND_MARGIN)
        return v * f, omega * f
    return v, omega


def saturate(u):
    """Controls (M, 2): the box, then the diamond."""
    out = np.empty((len(u), 2))
    for i in range(len(u)):
        out[i] = wheel_saturate(clip(float(u[i, 0]), V_MAX), clip(float(u[i, 1]), OMEGA_MAX))
    return out


# ---- the leader's path and the formation function -----------------------------------------

def path_at(s):
    """p0(s), p0'(s), p0''(s): the spline's segment of s (its end polynomials outside)."""
    seg = min(max(int(np.searchsorted(PATH_KNOTS, s, side="right")) - 1, 0), len(PATH_KNOTS) - 2)
    u = s - PATH_KNOTS[seg]
    c0, c1, c2, c3 = PATH_COEF[seg]
    return (c0 + u * (c1 + u * (c2 + u * c3)), c1 + u * (2.0 * c2 + 3.0 * u * c3),
            2.0 * c2 + 6.0 * u * c3)


def _edge_vectors(x):
    r = x[EDGE_I].copy()
    pair = EDGE_J >= 0
    r[pair] -= x[EDGE_J[pair]]
    return r, pair


def value_gradient(x):
    """F(x) and its gradient (M, 2) (formation_envs.formations.value_gradient)."""
    if FORMATION == "rigid":
        r, pair = _edge_vectors(x)
        err = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1] - EDGE_D2
        g = (4.0 * EDGE_W * err)[:, None] * r
        grad = np.zeros((M, 2))
        np.add.at(grad, EDGE_I, g)
        np.add.at(grad, EDGE_J[pair], -g[pair])
        return float(np.sum(EDGE_W * (err * err))), grad
    r = x - OFFSETS
    return float(np.sum(OFFSET_W * (r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]))), 2.0 * OFFSET_W[:, None] * r


def hvp(x, v):
    """The Hessian of F at x times v (M, 2)."""
    if FORMATION == "rigid":
        r, pair = _edge_vectors(x)
        d, _ = _edge_vectors(v)
        err = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1] - EDGE_D2
        err_dot = 2.0 * (r[:, 0] * d[:, 0] + r[:, 1] * d[:, 1])
        h = (4.0 * EDGE_W)[:, None] * (err_dot[:, None] * r + err[:, None] * d)
        out = np.zeros((M, 2))
        np.add.at(out, EDGE_I, h)
        np.add.at(out, EDGE_J[pair], -h[pair])
        return out
    return 2.0 * OFFSET_W[:, None] * v


# ---- coordination (formation_envs.coordination) --------------------------------------------

def rates(s0, xt, xy, hold=False):
    """The right-hand side of Section II: s0', the references' rates and what they need."""
    p, dp, ddp = path_at(s0)
    delta = (xt - xy) + p
    rho = np.sqrt(delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1])
    arc_dot = C0 * math.exp(-ALPHA0 * float(np.sum(rho))) if s0 < PATH_LENGTH else 0.0
    s0_dot = arc_dot / max(math.sqrt(dp[0] * dp[0] + dp[1] * dp[1]), MIN_PATH_SPEED)
    wait = C * np.exp(-ALPHA * rho)
    if hold:
        return s0_dot, np.zeros((M, 2)), dict(f=0.0)
    f, grad = value_gradient(xt)
    return s0_dot, grad * -wait[:, None], dict(f=f, grad=grad, rho=rho, wait=wait, p=p, dp=dp,
                                               ddp=ddp)


def arc_positions(pose, u, t):
    """Robot positions t into the step: exact arcs of the controls u from pose (M, 3)."""
    h = 0.5 * u[:, 1] * t
    safe = np.where(h == 0.0, 1.0, h)
    chord = u[:, 0] * t * np.where(h == 0.0, 1.0, np.sin(safe) / safe)
    heading = pose[:, 2] + h
    return pose[:, :2] + chord[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])


def rk4(pose, u, s0, xt, sd1, k1, substeps, hold):
    """Classical RK4 of (s0, references) over DT in `substeps` substeps."""
    h = DT / substeps
    s, y = s0, xt.copy()
    for j in range(substeps):
        if j > 0:
            sd1, k1, _ = rates(s, y, arc_positions(pose, u, j * h), hold)
        if hold:
            k1 = np.zeros((M, 2))
        mid = arc_positions(pose, u, (j + 0.5) * h)
        sd2, k2, _ = rates(s + 0.5 * h * sd1, y + 0.5 * h * k1, mid, hold)
        sd3, k3, _ = rates(s + 0.5 * h * sd2, y + 0.5 * h * k2, mid, hold)
        sd4, k4, _ = rates(s + h * sd3, y + h * k3, arc_positions(pose, u, (j + 1) * h), hold)
        w = h / 6.0
        s = s + w * (sd1 + 2.0 * (sd2 + sd3) + sd4)
        y = y + w * (k1 + 2.0 * (k2 + k3) + k4)
    return min(s, PATH_LENGTH), y


def advance(pose, u, s0, xt, sd1, k1, f_old):
    """One step with the descent safeguard: refine while F of the references would rise,
    then hold them."""
    tol = f_old + DESCENT_RTOL * (1.0 + f_old)
    for level in range(MAX_REFINEMENTS + 1):
        s, y = rk4(pose, u, s0, xt, sd1, k1, SUBSTEPS << level, False)
        if tol >= value_gradient(y)[0]:
            return s, y
    return rk4(pose, u, s0, xt, sd1, k1, SUBSTEPS, True)


def reference_kinematics(s0_dot, k1, at, xt, xy, robot_vel):
    """World-frame velocity and acceleration of every reference."""
    p, dp, ddp, rho, wait, grad = at["p"], at["dp"], at["ddp"], at["rho"], at["wait"], at["grad"]
    vel = k1 + dp * s0_dot
    delta = (xt - xy) + p
    num = delta[:, 0] * (vel[:, 0] - robot_vel[:, 0]) + delta[:, 1] * (vel[:, 1] - robot_vel[:, 1])
    rho_dot = np.where(rho > 0.0, num / np.where(rho > 0.0, rho, 1.0), 0.0)
    speed2 = max(dp[0] * dp[0] + dp[1] * dp[1], MIN_PATH_SPEED ** 2)
    s0_ddot = s0_dot * (-ALPHA0 * float(np.sum(rho_dot))
                        - (dp[0] * ddp[0] + dp[1] * ddp[1]) * s0_dot / speed2)
    lead_acc = ddp * (s0_dot * s0_dot) + dp * s0_ddot
    acc = grad * (wait * rho_dot * ALPHA)[:, None] - hvp(xt, k1) * wait[:, None] + lead_acc
    return vel, acc


# ---- observation and policy ----------------------------------------------------------------

def body(vec, c, s, bound):
    """World vectors (..., 2) into the body frame of heading (cos, sin), clipped."""
    return np.clip(np.stack([vec[..., 0] * c + vec[..., 1] * s,
                             vec[..., 1] * c - vec[..., 0] * s], axis=-1), -bound, bound)


def observe(pose, xt, s0, p0, vel, acc, last_controls):
    """Every robot's observation (M, OBS_SIZE) (formation_envs.observations.observe_robot)."""
    xy = pose[:, :2]
    obs = np.zeros((M, OBS_SIZE))
    for i in range(M):
        c, s = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        obs[i, 0:2] = body((xt[i] - xy[i]) + p0, c, s, POSITION_CLIP)
        obs[i, 2:4] = body(vel[i], c, s, VELOCITY_CLIP)
        obs[i, 4:6] = body(acc[i], c, s, ACCELERATION_CLIP)
        obs[i, 6:8] = body(p0 - xy[i], c, s, POSITION_CLIP)
        ring = [(i + 1 + k) % M for k in range(M - 1)]
        diff = xy[ring] - xy[i]
        if N_NB < M - 1:  # the N_NB nearest, nearest first (ties: ring order)
            dist = np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1])
            diff = diff[np.argsort(dist, kind="stable")[:N_NB]]
        if N_NB > 0:
            obs[i, O_NB:O_OB] = body(diff, c, s, POSITION_CLIP).reshape(-1)
        if N_OB > 0 and len(OBSTACLES):
            order = np.arange(len(OBSTACLES))
            rel = OBSTACLES[:, :2] - xy[i]
            if len(OBSTACLES) > N_OB:  # the N_OB nearest by clearance, nearest first
                clearance = np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1]) - (
                    OBSTACLES[:, 2] + ROBOT_RADIUS)
                order = np.argsort(clearance, kind="stable")[:N_OB]
            k = len(order)
            obs[i, O_OB:O_OB + 2 * k] = body(rel[order], c, s, POSITION_CLIP).reshape(-1)
            obs[i, O_RAD:O_RAD + k] = OBSTACLES[order, 2]
            obs[i, O_PRES:O_PRES + k] = 1.0
        obs[i, O_ACT] = clip(float(last_controls[i, 0]), V_BOUND)
        obs[i, O_ACT + 1] = clip(float(last_controls[i, 1]), OMEGA_BOUND)
        obs[i, O_PROG] = min(s0 * (1.0 / PATH_LENGTH), 1.0)
    return obs


def smoothstep(x):
    x = min(x, 1.0)
    return x * x * (3.0 - 2.0 * x)


def bearing_rate(rx, ry, dx, dy, ux, uy, ax, ay):
    """The blended bearing rate (docs/method.md 7.4)."""
    rho = math.sqrt(rx * rx + ry * ry)
    x = rho / EPS
    coef = (3.0 - 2.0 * x) / EPS ** 2 if x < 1.0 else 1.0 / max(rho, EPS) ** 2
    speed2 = max(ux * ux + uy * uy, REF_SPEED_EPS ** 2)
    return (rx * dy - ry * dx) * coef + (1.0 - smoothstep(x)) * (ux * ay - uy * ax) / speed2


def expert(o):
    """Algorithm III.1 with the obstacle term, from one robot's observation."""
    rx, ry, ux, uy, ax, ay = (float(z) for z in o[:6])
    v = clip(GAMMA * rx, V_MAX)
    omega = K_GAIN * math.atan2(ry + 0.0, rx + 0.0) + bearing_rate(rx, ry, ux - v, uy, ux, uy,
                                                                   ax, ay)
    avoid = 0.0
    if OBSTACLE_GAIN != 0.0:
        for j in range(N_OB):
            ox, oy = float(o[O_OB + 2 * j]) + 0.0, float(o[O_OB + 2 * j + 1]) + 0.0
            d = max(math.sqrt(ox * ox + oy * oy), OBSTACLE_D_MIN)
            if o[O_PRES + j] > 0.5 and d < o[O_RAD + j] + OBSTACLE_ACTIVATION:
                avoid += OBSTACLE_GAIN / (d * d) * wrap(math.pi + math.atan2(oy, ox))
    return wheel_saturate(v, clip(omega + avoid, OMEGA_MAX))


def network(obs):
    """The learned actor's deterministic actions (M, 2) for the observations (M, D)."""
    x = obs.astype(OBS_DTYPE).astype(np.float32)
    if OBS_MEAN is not None:  # VecNormalize.normalize_obs, as the package feeds it
        x = np.clip((x - OBS_MEAN) / OBS_STD, -OBS_CLIP, OBS_CLIP).astype(np.float32)
    h = x  # float32 throughout, as torch runs it
    for n, (w, b) in enumerate(LAYERS):
        h = h @ w.T + b
        if n < len(LAYERS) - 1:
            h = np.tanh(h) if ACTIVATION == "tanh" else np.maximum(h, np.float32(0.0))
    h = h.astype(np.float64)
    if SQUASH:
        return ACTION_LOW + 0.5 * (np.tanh(h) + 1.0) * (ACTION_HIGH - ACTION_LOW)
    return np.clip(h, ACTION_LOW, ACTION_HIGH)


def policy_controls(obs):
    """The policy's controls (M, 2) (formation_envs.actions.to_controls)."""
    if POLICY == "expert":
        return np.array([expert(o) for o in obs])
    u = np.clip(network(obs), -1.0, 1.0) * SCALE
    if ACTION_MODE == "residual":  # Algorithm III.1 of the observation the network saw
        base = np.array([expert(o) for o in obs.astype(OBS_DTYPE).astype(np.float64)])
        u = np.clip(base + RESIDUAL_SCALE * u, -SCALE, SCALE)
    elif ACTION_MODE in ("increment", "lowpass"):  # from the last command the network saw
        base = obs.astype(OBS_DTYPE).astype(np.float64)[:, O_ACT:O_ACT + 2]
        step = u - base if ACTION_MODE == "lowpass" else u
        u = np.clip(base + RESIDUAL_SCALE * step, -SCALE, SCALE)
    return np.array([wheel_saturate(float(a), float(b)) for a, b in u])


# ---- the experiment ------------------------------------------------------------------------

def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-figure", action="store_true",
                        help="headless, as fast as it can (no figure, not in real time)")
    parser.add_argument("--trajectory", help="save poses, controls, s0, rho to this .npz")
    parser.add_argument("--max-iterations", type=int, default=MAX_CYCLES)
    parser.add_argument("--random-start", type=int, metavar="SEED",
                        help="start from rps's own random initial conditions "
                             "(misc.generate_initial_conditions, numpy seeded with SEED) "
                             "instead of the task's")
    args, _ = parser.parse_known_args(argv)
    start = INITIAL_CONDITIONS.copy()
    if args.random_start is not None:
        from rps.utilities.misc import generate_initial_conditions
        np.random.seed(args.random_start)
        start = generate_initial_conditions(M, spacing=0.3, width=2.5, height=1.5)
    r = Robotarium(number_of_robots=M, show_figure=not args.no_figure,
                   sim_in_real_time=not args.no_figure, initial_conditions=start)
    certificate = None
    if BARRIER:
        from rps.utilities.barrier_certificates import (
            create_unicycle_barrier_certificate_with_boundary)
        certificate = create_unicycle_barrier_certificate_with_boundary(
            barrier_gain=BARRIER_GAIN, safety_radius=SAFETY_RADIUS,
            projection_distance=PROJECTION_DISTANCE, magnitude_limit=MAGNITUDE_LIMIT,
            boundary_points=ARENA.copy())
    ids = np.arange(M)
    x = np.array(r.get_poses(), dtype=np.float64).T.copy()
    s0 = 0.0
    xt = x[:, :2] - path_at(0.0)[0]  # the references start on the robots
    last = np.zeros((M, 2))  # the controls of the last step
    record = dict(poses=[x.copy()], controls=[], leader_s=[s0], rho=[], refs=[], F_robots=[])
    for _ in range(min(args.max_iterations, MAX_CYCLES)):
        xy = x[:, :2]
        s0_dot, k1, at = rates(s0, xt, xy)
        robot_vel = last[:, :1] * np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2])])
        vel, acc = reference_kinematics(s0_dot, k1, at, xt, xy, robot_vel)
        record["rho"].append(at["rho"])
        record["refs"].append(xt + at["p"])
        record["F_robots"].append(value_gradient(xy - at["p"])[0])
        u = saturate(policy_controls(observe(x, xt, s0, at["p"], vel, acc, last)))
        if certificate is not None:  # rps's certificate, then the limits again
            u = saturate(np.asarray(certificate(u.T.copy(), x.T.copy()), dtype=np.float64).T)
        r.set_velocities(ids, u.T.copy())
        s0, xt = advance(x, u, s0, xt, s0_dot, k1, at["f"])
        r.step()
        last = u
        record["controls"].append(u)
        x = np.array(r.get_poses(), dtype=np.float64).T.copy()
        record["poses"].append(x.copy())
        record["leader_s"].append(s0)
        if s0 >= PATH_LENGTH:
            break
    s0_dot, k1, at = rates(s0, xt, x[:, :2])
    record["rho"].append(at["rho"])
    record["refs"].append(xt + at["p"])
    record["F_robots"].append(value_gradient(x[:, :2] - at["p"])[0])
    arrays = {k: np.asarray(v) for k, v in record.items()}
    steps = len(arrays["controls"])
    tail = float(arrays["rho"][len(arrays["rho"]) // 2:].max())
    print(f"{SCENARIO}: {steps} iterations ({steps * DT:.1f} s), leader at "
          f"{min(s0 / PATH_LENGTH, 1.0):.3f} of its path, final formation error "
          f"F = {arrays['F_robots'][-1]:.3g}, tail tracking error {tail:.4f} m")
    if args.trajectory:
        np.savez(args.trajectory, **arrays)
    r.call_at_scripts_end()
    return 0


if __name__ == "__main__":
    sys.exit(main())
'''
