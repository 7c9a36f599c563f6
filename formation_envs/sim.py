"""The batched closed-loop simulator: one compiled implementation behind every view.

:class:`FormationSim` holds ``B`` independent copies of a scenario as arrays
with a leading batch axis (poses ``(B, m, 3)``, references ``(B, m, 2)``, leader
parameter ``(B,)``, ...) and advances them with one call of a compiled kernel
per step: per env, the controls are saturated, the leader and the references are
integrated over the robots' exact arcs (:mod:`~formation_envs.coordination`,
:mod:`~formation_envs.dynamics`), then everything the next step and the
observations need is derived (reference velocity and acceleration, pairwise
gaps), and the rewards (:mod:`~formation_envs.rewards`) and episode flags are
written. Observations are a second kernel
(:func:`~formation_envs.observations.observe_robot` per robot). The kernels loop
over envs and robots as the paper writes its laws; from
:data:`~formation_envs.jit.PARALLEL_MIN_ENVS` envs on, the loop over envs runs on
numba's threads.

Python keeps what is not arithmetic: validation, configuration, the per-env
random generators (reset and noise draws), resets by mask and the read-outs.
Any subset of the batch can be reset, each index with its own generator, so a
batch of ``B`` equals ``B`` single simulators seeded alike.

The scenario reaches the kernels as one parameter record (:data:`MODEL`) and two
packed tables (path, formation, obstacle and reward parameters), built once by
:func:`pack`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import namedtuple
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from . import jit
from . import procedural as pr
from .config import ScenarioConfig
from .coordination import (
    Coordination,
    KinematicsScratch,
    StepScratch,
    StepStart,
    Task,
    advance,
    rates,
    reference_kinematics,
)
from .dynamics import saturate_controls, wrap, wrap_angle
from .formations import PYTHON_CALLABLE as PYTHON_FORMATION
from .formations import RIGID, value_gradient
from .jit import kernel, standard_normal, uniform
from .observations import Geometry, ObservationLayout, nearest_gaps, observe_robot, pairwise_geometry
from .paths import PYTHON_CALLABLE as PYTHON_PATH
from .procedural import TaskParams, check_template
from .rewards import REWARD_TERMS, W, effort_scale, packed_weights, robot_terms
from .safety import (
    N_PARAMS as N_BARRIER_PARAMS,
)
from .safety import (
    P_DISTURBANCE,
    P_GAIN,
    P_MAGNITUDE,
    P_OBSTACLE_CLEARANCE,
    P_OMEGA_LIMIT,
    P_PROJECTION,
    P_SAFETY_RADIUS,
    P_X_MAX,
    P_X_MIN,
    P_Y_MAX,
    P_Y_MIN,
    barrier_kernel,
    barrier_scratch_size,
)

#: The scenario's scalar parameters as the kernels read them (``p.<field>``).
MODEL = np.dtype([
    # Section II gains, time, path end, descent tolerance, drift
    ("dt", "f8"), ("c", "f8"), ("alpha", "f8"), ("c0", "f8"), ("alpha0", "f8"),
    ("length", "f8"), ("rtol", "f8"), ("drift_x", "f8"), ("drift_y", "f8"),
    # control limits, reward normalisation, bodies
    ("v_max", "f8"), ("omega_max", "f8"), ("effort_v", "f8"), ("effort_w", "f8"),
    ("formation_unit", "f8"), ("robot_radius", "f8"),
    # the wheel-speed diamond (r w_max [m/s], l / 2 [m]) and the arena's walls [m]
    ("wheel_limit", "f8"), ("half_base", "f8"), ("arena_x0", "f8"), ("arena_x1", "f8"),
    ("arena_y0", "f8"), ("arena_y1", "f8"),
    # the barrier certificate (safety = "barrier"): gain, safety radius, projection
    # distance [m], magnitude limit [m/s], how far a robot's centre keeps off an obstacle's
    # edge [m], the bound on unmodelled motion [m/s] (formation_envs.safety)
    ("barrier_gain", "f8"), ("barrier_radius", "f8"), ("barrier_projection", "f8"),
    ("barrier_magnitude", "f8"), ("barrier_clearance", "f8"), ("barrier_disturbance", "f8"),
    # observation clips and the last action's bounds
    ("position_clip", "f8"), ("velocity_clip", "f8"), ("acceleration_clip", "f8"),
    ("v_bound", "f8"), ("omega_bound", "f8"),
    # sizes and switches
    ("m", "i8"), ("substeps", "i8"), ("n_nb", "i8"), ("n_ob", "i8"), ("n_flags", "i8"),
    ("terminate_on_collision", "i8"), ("terminate_outside_arena", "i8"), ("barrier", "i8"),
    ("barrier_obstacles", "i8"),
    # where the path, formation, obstacles and reward weights sit in the packed tables
    ("path_kind", "i8"), ("path_f0", "i8"), ("path_f1", "i8"), ("path_i0", "i8"),
    ("path_i1", "i8"), ("form_kind", "i8"), ("form_f0", "i8"), ("form_f1", "i8"),
    ("form_i0", "i8"), ("form_i1", "i8"), ("obst_f0", "i8"), ("obst_f1", "i8"),
    ("reward_f0", "i8"),
    # observation layout offsets (ObservationLayout.slices)
    ("o_ref", "i8"), ("o_vel", "i8"), ("o_acc", "i8"), ("o_lead", "i8"), ("o_nb", "i8"),
    ("o_ob", "i8"), ("o_rad", "i8"), ("o_pres", "i8"), ("o_nbp", "i8"), ("o_act", "i8"),
    ("o_prog", "i8"),
])

def _offsets(name: str, fields: tuple[tuple[str, int], ...]) -> tuple[Any, int]:
    """``(offsets by name, total width)`` of a row laid out as ``fields`` (name, width)."""
    names, offsets, at = [], [], 0
    for field, width in fields:
        names.append(field)
        offsets.append(at)
        at += width
    return namedtuple(name, names)(*offsets), at


#: Per-env derived quantities, ``env_d[b, ENV.<name>]`` (two entries for the vectors):
#: leader position [m] and path derivatives at ``s0``, :math:`\dot s_0`, the leader's
#: speed [m/s], F of the references and of the robots.
ENV, ENV_FIELDS = _offsets("EnvFields", (
    ("p0", 2), ("dp0", 2), ("ddp0", 2), ("s0_dot", 1), ("arc_dot", 1), ("f_refs", 1),
    ("f_robots", 1)))
#: Per-robot derived quantities, ``robot_d[b, i, ROBOT.<name>]``: tracking error [m],
#: :math:`c e^{-\alpha\rho_i}`, :math:`\nabla_i F` of the references, the reference's world
#: velocity [m/s] and acceleration [m/s²], nearest obstacle clearance and robot separation
#: [m], cos and sin of the heading.
ROBOT, ROBOT_FIELDS = _offsets("RobotFields", (
    ("rho", 1), ("wait", 1), ("grad", 2), ("vel", 2), ("acc", 2), ("clearance", 1),
    ("separation", 1), ("cos", 1), ("sin", 1)))
#: Rows of the step's output: the reward terms (REWARD_TERMS order), then their sum.
N_TERMS = len(REWARD_TERMS)

#: The kernels' tables (:class:`TaskTables`): every env's parameter record and packed rows.
Tables = namedtuple("Tables", ("record", "floats", "ints"))
#: The simulator's state arrays as the step kernel reads and writes them (``(B, ...)``).
SimState = namedtuple("SimState", ("pose", "xt", "s0", "arc", "controls", "applied",
                                   "previous", "steps"))
#: The derived quantities of the current state: ``robot (B, m, ROBOT_FIELDS)``,
#: ``env (B, ENV_FIELDS)``.
DerivedState = namedtuple("DerivedState", ("robot", "env"))
#: What a step is given: ``controls (B, m, 2)`` commanded and ``actuation_noise (B, m, 2)``.
StepInputs = namedtuple("StepInputs", ("controls", "actuation_noise"))
#: What a step writes: ``terms (N_TERMS + 1, B, m)`` (the reward terms, then the reward),
#: ``means (N_TERMS + 1, B)`` over the robots, ``done (2, B)`` (terminated, truncated) and
#: ``refinements (B,)``.
StepOutputs = namedtuple("StepOutputs", ("terms", "means", "done", "refinements"))

#: The ``(m, 2)`` scratch arrays of one chunk of envs, by name (:func:`_workspace`): the
#: step's references before and after (``x0``, ``x_new``), :math:`\dot{\tilde x}_d` at the
#: start, the applied controls ``u``, :data:`~formation_envs.coordination.StepScratch`'s
#: planar arrays, and those of :func:`_derive_env` (``refs``, ``robot_vel``, ``vel``, ``acc``,
#: ``rel``) and :data:`~formation_envs.coordination.KinematicsScratch`.
PLANAR_SLOTS: tuple[str, ...] = (
    "x0", "x_new", "k1_xt_dot", "u", "xy", "stage", "k", "acc1", "acc23", "grad", "turn1",
    "turn", "refs", "robot_vel", "vel", "acc", "rel", "xt_dot", "hv", "shifted", "g_plus")
#: The ``(m,)`` scratch arrays of one chunk, by name.
PER_ROBOT_SLOTS: tuple[str, ...] = ("rho", "wait", "rho_dot", "clearance", "separation",
                                     "intervention")
PLANAR = namedtuple("PlanarSlots", PLANAR_SLOTS)(*range(len(PLANAR_SLOTS)))
PER_ROBOT = namedtuple("PerRobotSlots", PER_ROBOT_SLOTS)(*range(len(PER_ROBOT_SLOTS)))
N_PLANAR, N_PER_ROBOT = len(PLANAR_SLOTS), len(PER_ROBOT_SLOTS)
#: One chunk's scratch: the step's and the coordination's named arrays, ``pose (m, 4)``
#: (x, y, cos phi, sin phi of the robots now).
Workspace = namedtuple("Workspace", (
    "step", "kin", "x0", "x_new", "k1_xt_dot", "u", "refs", "robot_vel", "vel", "acc", "rel",
    "clearance", "separation", "intervention", "pose", "barrier_params", "barrier_scratch"))
#: The barrier's boundary where a task has no arena [m] (finite: the certificate refuses
#: infinite parameters; far enough that its wall rows never bind).
OPEN_BOUNDARY = 1e6


def pack(config: ScenarioConfig, layout: ObservationLayout,
         formation_unit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scenario for the kernels: ``(record (1,) of MODEL, float table, int table)``."""
    g, oc = config.gains, config.observation
    path_kind, path_f, path_i = config.path.kernel_args
    form_kind, form_f, form_i = config.formation.kernel_args
    obstacles = np.asarray(config.obstacles, dtype=np.float64).reshape(-1)
    weights = packed_weights(config.rewards)
    floats = [path_f, form_f, obstacles, weights]
    starts = np.cumsum([0] + [a.size for a in floats])
    ints = [path_i, form_i]
    istarts = np.cumsum([0] + [a.size for a in ints])
    rec = np.zeros(1, dtype=MODEL)
    sl = layout.slices
    effort = effort_scale(config)
    values = {
        "dt": config.dt, "c": g.c, "alpha": g.alpha, "c0": g.c0, "alpha0": g.alpha0,
        "length": config.path.length,
        "rtol": Coordination(config.path, config.formation, g, config.precision).descent_rtol,
        "drift_x": config.disturbance[0], "drift_y": config.disturbance[1],
        "v_max": config.v_max, "omega_max": config.omega_max,
        "effort_v": effort[0], "effort_w": effort[1], "formation_unit": formation_unit,
        "robot_radius": config.robot_radius,
        "wheel_limit": config.wheel_limit, "half_base": config.half_base,
        **dict(zip(("arena_x0", "arena_x1", "arena_y0", "arena_y1"),
                   config.arena or (-np.inf, np.inf, -np.inf, np.inf), strict=True)),
        "position_clip": oc.position_clip, "velocity_clip": oc.velocity_clip,
        "acceleration_clip": oc.acceleration_clip,
        "v_bound": layout.high[sl["last_action"].start],
        "omega_bound": layout.high[sl["last_action"].start + 1],
        "m": config.m, "substeps": config.substeps, "n_nb": config.n_neighbors,
        "n_ob": config.n_observed_obstacles, "n_flags": config.n_neighbor_flags,
        "terminate_on_collision": int(config.terminate_on_collision),
        "terminate_outside_arena": int(config.terminate_outside_arena),
        "barrier": int(config.safety == "barrier"), "barrier_gain": config.barrier.gain,
        "barrier_radius": config.barrier.safety_radius,
        "barrier_projection": config.barrier.projection_distance,
        "barrier_magnitude": config.barrier.magnitude_limit,
        "barrier_obstacles": int(config.barrier.obstacles),
        "barrier_clearance": config.robot_radius + config.barrier.obstacle_margin,
        "barrier_disturbance": config.barrier.disturbance_bound,
        "path_kind": path_kind, "path_f0": starts[0], "path_f1": starts[1],
        "path_i0": istarts[0], "path_i1": istarts[1],
        "form_kind": form_kind, "form_f0": starts[1], "form_f1": starts[2],
        "form_i0": istarts[1], "form_i1": istarts[2],
        "obst_f0": starts[2], "obst_f1": starts[3], "reward_f0": starts[3],
        "o_ref": sl["ref_pos"].start, "o_vel": sl["ref_vel"].start, "o_acc": sl["ref_acc"].start,
        "o_lead": sl["leader_pos"].start, "o_nb": sl["neighbors"].start,
        "o_ob": sl["obstacles"].start, "o_rad": sl["obstacle_radius"].start,
        "o_pres": sl["obstacle_present"].start, "o_nbp": sl["neighbor_present"].start,
        "o_act": sl["last_action"].start,
        "o_prog": sl["progress"].start,
    }
    for name, value in values.items():
        rec[0][name] = value
    table_f = np.concatenate([np.asarray(a, dtype=np.float64) for a in floats])
    table_i = np.concatenate([np.asarray(a, dtype=np.int64) for a in ints])
    return rec, table_f, table_i


# ----------------------------------------------------------------------------------------------
# Kernels: one env
# ----------------------------------------------------------------------------------------------


@kernel(inline=True)
def _task(tables: Tables, b: int) -> Task:
    """Env ``b``'s task (:data:`~formation_envs.coordination.Task`): its parameter record and
    views of its rows of the tables (path and formation parameters, obstacles ``(K, 3)``,
    reward weights laid out as :data:`~formation_envs.rewards.W`)."""
    p = tables.record[b]
    floats, ints = tables.floats[b], tables.ints[b]
    obstacles = floats[p.obst_f0:p.obst_f1].reshape(((p.obst_f1 - p.obst_f0) // 3, 3))
    return Task(p, floats[p.path_f0:p.path_f1], ints[p.path_i0:p.path_i1],
                floats[p.form_f0:p.form_f1], ints[p.form_i0:p.form_i1], obstacles,
                floats[p.reward_f0:p.reward_f0 + len(W)])


def workspace_size(m: int, k: int = 0) -> int:
    """Floats of scratch one chunk of envs needs (:func:`_workspace`) with ``m`` robots and
    up to ``k`` obstacles per env."""
    return N_PLANAR * 2 * m + N_PER_ROBOT * m + 4 * m + 6 + N_BARRIER_PARAMS \
        + barrier_scratch_size(m, k)


@kernel(inline=True)
def _workspace(row: np.ndarray, m: int) -> Workspace:
    """One chunk's scratch as named views of ``row`` (:func:`workspace_size` floats): the
    :data:`PLANAR_SLOTS` ``(m, 2)``, the :data:`PER_ROBOT_SLOTS` ``(m,)``, a pose ``(m, 4)``
    a ``(6,)`` buffer, then the barrier certificate's parameters and scratch (the rest)."""
    end_planar = N_PLANAR * 2 * m
    end_robot = end_planar + N_PER_ROBOT * m
    planar = row[:end_planar].reshape((N_PLANAR, m, 2))
    per = row[end_planar:end_robot].reshape((N_PER_ROBOT, m))
    step = StepScratch(
        xy=planar[PLANAR.xy], stage=planar[PLANAR.stage], k=planar[PLANAR.k],
        acc1=planar[PLANAR.acc1], acc23=planar[PLANAR.acc23], grad=planar[PLANAR.grad],
        turn1=planar[PLANAR.turn1], turn=planar[PLANAR.turn], rho=per[PER_ROBOT.rho],
        wait=per[PER_ROBOT.wait], buf=row[end_robot + 4 * m:end_robot + 4 * m + 6])
    kin = KinematicsScratch(
        xt_dot=planar[PLANAR.xt_dot], hv=planar[PLANAR.hv], shifted=planar[PLANAR.shifted],
        g_plus=planar[PLANAR.g_plus], rho_dot=per[PER_ROBOT.rho_dot])
    return Workspace(
        step=step, kin=kin, x0=planar[PLANAR.x0], x_new=planar[PLANAR.x_new],
        k1_xt_dot=planar[PLANAR.k1_xt_dot], u=planar[PLANAR.u], refs=planar[PLANAR.refs],
        robot_vel=planar[PLANAR.robot_vel], vel=planar[PLANAR.vel], acc=planar[PLANAR.acc],
        rel=planar[PLANAR.rel], clearance=per[PER_ROBOT.clearance],
        separation=per[PER_ROBOT.separation], intervention=per[PER_ROBOT.intervention],
        pose=row[end_robot:end_robot + 4 * m].reshape((m, 4)),
        barrier_params=row[end_robot + 4 * m + 6:end_robot + 4 * m + 6 + N_BARRIER_PARAMS],
        barrier_scratch=row[end_robot + 4 * m + 6 + N_BARRIER_PARAMS:])


@kernel(inline=True)
def _derive_env(task: Task, b: int, ws: Workspace, xt: np.ndarray, s0: np.ndarray,
                applied: np.ndarray, derived: DerivedState, known_f: float) -> None:
    """Everything the next step and the observations need at env ``b``'s current state
    (``ws.pose``: its poses as x, y, cos phi, sin phi): the coordination rates, the
    references' velocity and acceleration under the last applied controls, F of the robots,
    and each robot's nearest gaps; into ``derived.robot[b]``, ``derived.env[b]``. ``xt``,
    ``s0``, ``applied``: the batch's references, leader parameters and applied controls.
    ``known_f``: F of the references when ``ws.step.grad`` already holds their ∇F (the
    descent safeguard's last evaluation; NaN: evaluate)."""
    p, pose_w = task.p, ws.pose
    refs, xy, grad = ws.refs, ws.step.xy, ws.step.grad
    robot_d, env_d = derived.robot, derived.env
    m = pose_w.shape[0]
    for i in range(m):
        refs[i, 0], refs[i, 1] = xt[b, i, 0], xt[b, i, 1]
        xy[i, 0], xy[i, 1] = pose_w[i, 0], pose_w[i, 1]
        ws.robot_vel[i, 0] = applied[b, i, 0] * pose_w[i, 2] + p.drift_x
        ws.robot_vel[i, 1] = applied[b, i, 0] * pose_w[i, 3] + p.drift_y
    lead = rates(task, s0[b], refs, xy, ws.step.rho, ws.step.wait, grad, ws.kin.xt_dot,
                 False, ws.step.buf, known_f)
    reference_kinematics(task, lead, refs, xy, ws.step.rho, ws.step.wait, grad, ws.robot_vel,
                         ws.vel, ws.acc, ws.kin)
    for i in range(m):
        ws.rel[i, 0], ws.rel[i, 1] = xy[i, 0] - lead.p0x, xy[i, 1] - lead.p0y
    env_d[b, ENV.f_robots] = value_gradient(p.form_kind, task.form_f, task.form_i, ws.rel,
                                            ws.kin.hv)
    nearest_gaps(xy, task.obstacles, p.robot_radius, ws.clearance, ws.separation)
    env_d[b, ENV.s0_dot], env_d[b, ENV.arc_dot], env_d[b, ENV.f_refs] = (lead.s0_dot,
                                                                         lead.arc_dot, lead.f_refs)
    env_d[b, ENV.p0], env_d[b, ENV.p0 + 1] = lead.p0x, lead.p0y
    env_d[b, ENV.dp0], env_d[b, ENV.dp0 + 1] = lead.dp0x, lead.dp0y
    env_d[b, ENV.ddp0], env_d[b, ENV.ddp0 + 1] = lead.ddp0x, lead.ddp0y
    for i in range(m):
        robot_d[b, i, ROBOT.rho], robot_d[b, i, ROBOT.wait] = ws.step.rho[i], ws.step.wait[i]
        for c in range(2):
            robot_d[b, i, ROBOT.grad + c] = grad[i, c]
            robot_d[b, i, ROBOT.vel + c] = ws.vel[i, c]
            robot_d[b, i, ROBOT.acc + c] = ws.acc[i, c]
        robot_d[b, i, ROBOT.clearance] = ws.clearance[i]
        robot_d[b, i, ROBOT.separation] = ws.separation[i]
        robot_d[b, i, ROBOT.cos], robot_d[b, i, ROBOT.sin] = pose_w[i, 2], pose_w[i, 3]


@kernel(inline=True)
def _barrier(task: Task, pose: np.ndarray, controls: np.ndarray, ws: Workspace) -> None:
    """The env's saturated ``controls (m, 2)`` through the unicycle barrier certificate at
    ``pose (m, 3)``, with the arena's walls as its boundary (and the task's obstacles when
    ``barrier.obstacles`` is on), then saturated again; ``ws.intervention``: how far that
    moved each robot's controls, ``|u_cmd - u|`` over the
    effort scales (the ``intervention`` reward term). ``ws.u`` holds the commands meanwhile
    (the step fills it with the applied controls after)."""
    p = task.p
    bp = ws.barrier_params
    bp[P_GAIN], bp[P_SAFETY_RADIUS] = p.barrier_gain, p.barrier_radius
    bp[P_PROJECTION], bp[P_MAGNITUDE] = p.barrier_projection, p.barrier_magnitude
    bp[P_X_MIN] = max(p.arena_x0, -OPEN_BOUNDARY)
    bp[P_X_MAX] = min(p.arena_x1, OPEN_BOUNDARY)
    bp[P_Y_MIN] = max(p.arena_y0, -OPEN_BOUNDARY)
    bp[P_Y_MAX] = min(p.arena_y1, OPEN_BOUNDARY)
    bp[P_OMEGA_LIMIT] = math.pi  # rps's si-to-unicycle map clamps omega to pi
    bp[P_OBSTACLE_CLEARANCE] = p.barrier_clearance
    bp[P_DISTURBANCE] = p.barrier_disturbance
    obstacles = task.obstacles if p.barrier_obstacles != 0 else task.obstacles[:0]
    command = ws.u
    for i in range(controls.shape[0]):
        command[i, 0], command[i, 1] = controls[i, 0], controls[i, 1]
    barrier_kernel(pose, controls, bp, obstacles, ws.barrier_scratch)
    for i in range(controls.shape[0]):
        controls[i, 0], controls[i, 1] = saturate_controls(
            controls[i, 0], controls[i, 1], p.v_max, p.omega_max, p.wheel_limit, p.half_base)
        d0 = (command[i, 0] - controls[i, 0]) / p.effort_v
        d1 = (command[i, 1] - controls[i, 1]) / p.effort_w
        ws.intervention[i] = math.sqrt(d0 * d0 + d1 * d1)


@kernel
def _step_chunk(lo: int, hi: int, tables: Tables, state: SimState, inputs: StepInputs,
                derived: DerivedState, outputs: StepOutputs, max_cycles: int,
                scratch: np.ndarray) -> int:
    """Step the envs ``lo .. hi - 1`` (see the module docstring; ``scratch``: this chunk's
    :func:`workspace_size` floats); returns how many of them have a state or a reward
    that is not finite. ``outputs.means``: the rows of ``outputs.terms`` averaged over the
    robots, summed in robot order (the centralised views' joint reward and terms)."""
    pose, xt, s0, arc = state.pose, state.xt, state.s0, state.arc
    controls, applied, previous = state.controls, state.applied, state.previous
    robot_d, env_d = derived.robot, derived.env
    out, means, done = outputs.terms, outputs.means, outputs.done
    m = pose.shape[1]
    ws = _workspace(scratch, m)
    pose_w, x0, x_new, u, xy, turn = ws.pose, ws.x0, ws.x_new, ws.u, ws.step.xy, ws.step.turn
    bad = 0
    for b in range(lo, hi):
        task = _task(tables, b)  # env b's task: its parameters and its rows of the tables
        p = task.p
        for i in range(m):
            pose_w[i, 0], pose_w[i, 1] = pose[b, i, 0], pose[b, i, 1]
            pose_w[i, 2], pose_w[i, 3] = robot_d[b, i, ROBOT.cos], robot_d[b, i, ROBOT.sin]
            x0[i, 0], x0[i, 1] = xt[b, i, 0], xt[b, i, 1]
            # saturated commanded controls; the applied ones carry the actuation noise
            previous[b, i, 0], previous[b, i, 1] = controls[b, i, 0], controls[b, i, 1]
            controls[b, i, 0], controls[b, i, 1] = saturate_controls(
                inputs.controls[b, i, 0], inputs.controls[b, i, 1], p.v_max, p.omega_max,
                p.wheel_limit, p.half_base)
        if p.barrier != 0:  # the certificate's controls, saturated again (safety.py)
            _barrier(task, pose[b], controls[b], ws)
        for i in range(m):
            applied[b, i, 0] = controls[b, i, 0] + inputs.actuation_noise[b, i, 0]
            applied[b, i, 1] = controls[b, i, 1] + inputs.actuation_noise[b, i, 1]
            u[i, 0], u[i, 1] = applied[b, i, 0], applied[b, i, 1]
            ws.k1_xt_dot[i, 0] = robot_d[b, i, ROBOT.grad] * -robot_d[b, i, ROBOT.wait]
            ws.k1_xt_dot[i, 1] = robot_d[b, i, ROBOT.grad + 1] * -robot_d[b, i, ROBOT.wait]
        arc_before = arc[b]
        start = StepStart(s0[b], arc_before, x0, env_d[b, ENV.s0_dot], env_d[b, ENV.arc_dot],
                          ws.k1_xt_dot)
        s_new, a_new, level, f_new = advance(task, pose_w, u, start, env_d[b, ENV.f_refs],
                                             x_new, ws.step)
        for i in range(m):  # xy, turn: the robots at the step's end, their half-turns (advance)
            pose[b, i, 0], pose[b, i, 1] = xy[i, 0], xy[i, 1]
            pose[b, i, 2] = wrap(pose[b, i, 2] + u[i, 1] * p.dt)
            xt[b, i, 0], xt[b, i, 1] = x_new[i, 0], x_new[i, 1]
            # the new heading: e^{i phi} turned twice by e^{i omega dt / 2}
            c2 = turn[i, 0] * turn[i, 0] - turn[i, 1] * turn[i, 1]
            s2 = 2.0 * turn[i, 0] * turn[i, 1]
            c, sn = pose_w[i, 2], pose_w[i, 3]
            c, sn = c * c2 - sn * s2, sn * c2 + c * s2
            norm = math.sqrt(c * c + sn * sn)  # kept a unit vector over any episode length
            pose_w[i, 0], pose_w[i, 1] = pose[b, i, 0], pose[b, i, 1]
            pose_w[i, 2], pose_w[i, 3] = c / norm, sn / norm
        s0[b], arc[b] = s_new, a_new
        state.steps[b] += 1
        outputs.refinements[b] = level
        for i in range(m):  # F, ∇F of the safeguard's check hold for the stored references,
            for c in range(2):  # unless storing rounded them (float32)
                if xt[b, i, c] != x_new[i, c]:
                    f_new = np.nan
        _derive_env(task, b, ws, xt, s0, applied, derived, f_new)
        # rewards and episode flags
        formation_error = math.sqrt(max(env_d[b, ENV.f_robots], 0.0) * (1.0 / p.formation_unit))
        progress = (arc[b] - arc_before) / (p.c0 * p.dt)
        collided = outside = False
        walled = math.isfinite(p.arena_x0)  # an arena (its walls are all finite or all not)
        finite = True
        for i in range(m):
            obstacle_gap = robot_d[b, i, ROBOT.clearance] if task.obstacles.shape[0] > 0 else np.nan
            robot_gap = robot_d[b, i, ROBOT.separation] - 2.0 * p.robot_radius if m > 1 else np.nan
            collided = collided or obstacle_gap < 0.0 or robot_gap <= 0.0
            if walled:  # the centre's distance to the nearest wall joins the obstacle
                # terms: negative outside the arena
                wall_gap = min(pose[b, i, 0] - p.arena_x0, p.arena_x1 - pose[b, i, 0],
                               pose[b, i, 1] - p.arena_y0, p.arena_y1 - pose[b, i, 1])
                outside = outside or wall_gap < 0.0
                obstacle_gap = wall_gap if math.isnan(obstacle_gap) else min(obstacle_gap,
                                                                             wall_gap)
            intervention = ws.intervention[i] if p.barrier != 0 else 0.0  # (_barrier)
            terms = robot_terms(task.weights, robot_d[b, i, ROBOT.rho], formation_error, progress,
                                controls[b, i, 0] / p.effort_v, controls[b, i, 1] / p.effort_w,
                                previous[b, i, 0] / p.effort_v, previous[b, i, 1] / p.effort_w,
                                obstacle_gap, robot_gap, intervention)
            total = 0.0
            for t in range(N_TERMS):
                out[t, b, i] = terms[t]
                total += out[t, b, i]
            out[N_TERMS, b, i] = total
            finite = (finite and math.isfinite(total) and math.isfinite(pose[b, i, 0])
                      and math.isfinite(pose[b, i, 1]) and math.isfinite(xt[b, i, 0])
                      and math.isfinite(xt[b, i, 1]))
        for t in range(N_TERMS + 1):
            total = 0.0
            for i in range(m):
                total += out[t, b, i]
            means[t, b] = total / m
        terminated = (s0[b] >= p.length or (p.terminate_on_collision != 0 and collided)
                      or (p.terminate_outside_arena != 0 and outside))
        done[0, b] = terminated
        done[1, b] = state.steps[b] >= max_cycles and not terminated
        if not finite:
            bad += 1
    return bad


@kernel
def step_serial(record, floats, ints, pose, xt, s0, arc, controls, applied, previous, steps,
                u_in, act_noise, robot_d, env_d, out, means, done, refinements, max_cycles,
                chunks, scratch, scratch_i) -> int:
    """Step every env (one thread; ``chunks`` is ignored); returns the number of envs whose
    state is not finite. The arguments are the fields of :data:`Tables`, :data:`SimState`,
    :data:`StepInputs`, :data:`DerivedState` and :data:`StepOutputs`, flat (numba types flat
    arguments fastest at the Python boundary), then ``max_cycles``, ``chunks``,
    ``scratch (chunks, workspace_size(m, k))`` and ``scratch_i`` (unused here)."""
    return _step_chunk(0, pose.shape[0], Tables(record, floats, ints),
                       SimState(pose, xt, s0, arc, controls, applied, previous, steps),
                       StepInputs(u_in, act_noise), DerivedState(robot_d, env_d),
                       StepOutputs(out, means, done, refinements), max_cycles, scratch[0])


@kernel(parallel=True)
def _step_parallel(record, floats, ints, pose, xt, s0, arc, controls, applied, previous, steps,
                   u_in, act_noise, robot_d, env_d, out, means, done, refinements, max_cycles,
                   chunks, scratch, scratch_i) -> None:
    n = pose.shape[0]
    tables = Tables(record, floats, ints)
    state = SimState(pose, xt, s0, arc, controls, applied, previous, steps)
    inputs, derived = StepInputs(u_in, act_noise), DerivedState(robot_d, env_d)
    outputs = StepOutputs(out, means, done, refinements)
    for c in numba.prange(chunks):  # per chunk: its count of non-finite envs in scratch_i[c, 0]
        scratch_i[c, 0] = _step_chunk(c * n // chunks, (c + 1) * n // chunks, tables, state,
                                      inputs, derived, outputs, max_cycles, scratch[c])


def step_parallel(*args: Any) -> int:
    """:func:`step_serial` with the envs split into ``chunks`` over numba's threads."""
    _step_parallel(*args)
    return int(args[-1][: args[-3], 0].sum())


@kernel
def _observe_chunk(lo: int, hi: int, tables: Tables, pose: np.ndarray, xt: np.ndarray,
                   s0: np.ndarray, controls: np.ndarray, noise: np.ndarray,
                   derived: DerivedState, out: np.ndarray, scratch: np.ndarray,
                   scratch_i: np.ndarray) -> None:
    """Every robot's observation of the envs ``lo .. hi - 1``, from measured positions and
    headings (true ones plus ``noise``, zero without measurement noise). ``scratch``,
    ``scratch_i``: this chunk's float and int scratch (``>= max(m, K)`` each beyond ``2 m``)."""
    robot_d, env_d = derived.robot, derived.env
    m = pose.shape[1]
    xy, keys, order = scratch[:2 * m].reshape((m, 2)), scratch[2 * m:], scratch_i
    for b in range(lo, hi):
        task = _task(tables, b)
        p0x, p0y = env_d[b, ENV.p0], env_d[b, ENV.p0 + 1]
        for i in range(m):
            xy[i, 0] = pose[b, i, 0] + noise[b, i, 0]
            xy[i, 1] = pose[b, i, 1] + noise[b, i, 1]
        for i in range(m):
            ref_x = (xt[b, i, 0] - pose[b, i, 0]) + p0x - noise[b, i, 0]
            ref_y = (xt[b, i, 1] - pose[b, i, 1]) + p0y - noise[b, i, 1]
            if noise[b, i, 2] == 0.0:
                c, sn = robot_d[b, i, ROBOT.cos], robot_d[b, i, ROBOT.sin]
            else:
                c, sn = math.cos(pose[b, i, 2] + noise[b, i, 2]), math.sin(pose[b, i, 2] + noise[b, i, 2])
            observe_robot(task.p, task.obstacles, xy, i, c, sn, s0[b], p0x, p0y,
                          ref_x, ref_y, robot_d[b, i, ROBOT.vel], robot_d[b, i, ROBOT.vel + 1],
                          robot_d[b, i, ROBOT.acc], robot_d[b, i, ROBOT.acc + 1],
                          controls[b, i, 0], controls[b, i, 1], out, b, keys, order)


@kernel
def observe_serial(record, floats, ints, pose, xt, s0, controls, noise, robot_d, env_d, out,
                   chunks, scratch, scratch_i) -> None:
    """Every env's observations into ``out (B, m, D)`` (one thread; ``chunks`` is ignored)."""
    _observe_chunk(0, pose.shape[0], Tables(record, floats, ints), pose, xt, s0, controls,
                   noise, DerivedState(robot_d, env_d), out, scratch[0], scratch_i[0])


@kernel(parallel=True)
def observe_parallel(record, floats, ints, pose, xt, s0, controls, noise, robot_d, env_d, out,
                     chunks, scratch, scratch_i) -> None:
    """:func:`observe_serial` with the envs split into ``chunks`` over numba's threads."""
    n = pose.shape[0]
    tables, derived = Tables(record, floats, ints), DerivedState(robot_d, env_d)
    for c in numba.prange(chunks):
        _observe_chunk(c * n // chunks, (c + 1) * n // chunks, tables, pose, xt, s0, controls,
                       noise, derived, out, scratch[c], scratch_i[c])


@kernel
def derive(record, floats, ints, pose, xt, s0, applied, mask, robot_d, env_d, scratch) -> None:
    """Recompute the derived quantities of the envs selected by ``mask`` (reset, set_state)."""
    m = pose.shape[1]
    tables, derived = Tables(record, floats, ints), DerivedState(robot_d, env_d)
    ws = _workspace(scratch[0], m)
    unknown = math.nan  # F and ∇F of the references: not known yet
    for b in range(pose.shape[0]):
        if mask[b]:
            for i in range(m):
                ws.pose[i, 0], ws.pose[i, 1] = pose[b, i, 0], pose[b, i, 1]
                ws.pose[i, 2], ws.pose[i, 3] = math.cos(pose[b, i, 2]), math.sin(pose[b, i, 2])
            _derive_env(_task(tables, b), b, ws, xt, s0, applied, derived, unknown)


@kernel
def _uniforms(addresses: np.ndarray, out: np.ndarray) -> None:
    """``out[r] = rng_r.uniform(-1, 1, out.shape[1:])`` for the generator of each bit
    generator ``addresses[r]`` (:func:`~formation_envs.jit.bitgen_address`), in turn (the
    same stream, envs sharing a generator included)."""
    for r in range(out.shape[0]):
        for i in range(out.shape[1]):
            for c in range(out.shape[2]):
                out[r, i, c] = uniform(addresses[r], -1.0, 1.0)


@kernel
def _normals(addresses: np.ndarray, sigma: np.ndarray, out: np.ndarray) -> None:
    """``out[r, :, :C] = rng_r.standard_normal((out.shape[1], C)) * sigma`` (``C =
    sigma.size``) for the generator of each bit generator ``addresses[r]``
    (:func:`~formation_envs.jit.bitgen_address`), in turn: the same streams and products
    as numpy's, envs sharing a generator included."""
    for r in range(out.shape[0]):
        for i in range(out.shape[1]):
            for c in range(sigma.shape[0]):
                out[r, i, c] = standard_normal(addresses[r]) * sigma[c]


@kernel
def _count_nonfinite(x: np.ndarray) -> int:
    """Number of NaN/inf entries of ``x``."""
    n = 0
    for k in range(x.shape[0]):
        if not math.isfinite(x[k]):
            n += 1
    return n


# ----------------------------------------------------------------------------------------------
# The simulator
# ----------------------------------------------------------------------------------------------


@dataclass
class Derived:
    """Quantities derived from the current state (copies; built on access).

    Attributes:
        p0, dp0, ddp0: ``(B, 2)`` leader position [m] and path derivatives at ``s0``.
        s0_dot: ``(B,)`` :math:`\\dot s_0`; ``arc_dot``: the leader's speed [m/s].
        F_refs: ``(B,)`` F of the references; ``F_robots``: F of ``x - x0``.
        rho: ``(B, m)`` tracking errors [m]; ``wait``: :math:`c\\,e^{-\\alpha\\rho_i}`.
        grad: ``(B, m, 2)`` :math:`\\nabla F` of the references.
        ref_vel, ref_acc: ``(B, m, 2)`` world velocity [m/s] / acceleration [m/s²] of the
            references.
        clearance: ``(B, m)`` clearance to the nearest obstacle surface [m] (``inf``: none).
        separation: ``(B, m)`` distance to the nearest other robot [m] (``inf``: none).
        geometry: Pairwise geometry of the robot positions.
    """

    p0: np.ndarray
    dp0: np.ndarray
    ddp0: np.ndarray
    s0_dot: np.ndarray
    arc_dot: np.ndarray
    F_refs: np.ndarray
    F_robots: np.ndarray
    rho: np.ndarray
    wait: np.ndarray
    grad: np.ndarray
    ref_vel: np.ndarray
    ref_acc: np.ndarray
    clearance: np.ndarray
    separation: np.ndarray
    geometry: Geometry


@dataclass
class StepResult:
    """What one batched step produced.

    Attributes:
        reward: ``(B, m)`` total reward per robot.
        terms: Reward terms by name, each ``(B, m)``.
        terminated: ``(B,)`` episode ended (leader at the path's end, or a
            collision when ``terminate_on_collision``).
        truncated: ``(B,)`` time limit ``max_cycles`` reached (and not terminated).
        refinements: ``(B,)`` substep doublings used by the descent safeguard
            (``-1``: references held).
        table: ``(N_TERMS + 1, B, m)`` the step kernel's output that :attr:`terms` and
            :attr:`reward` are rows of (the terms in ``REWARD_TERMS`` order, then the reward).
        means: ``(N_TERMS + 1, B)`` the terms and then the reward averaged over the robots,
            summed in robot order (:func:`~formation_envs.rewards.robot_mean`'s order) by the
            step kernel.
    """

    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    refinements: np.ndarray
    means: np.ndarray
    table: np.ndarray

    @functools.cached_property
    def terms(self) -> dict[str, np.ndarray]:
        """Reward terms by name, each ``(B, m)``: rows of :attr:`table` (built on first
        read: the ParallelEnv's step reads the table itself)."""
        return dict(zip(REWARD_TERMS, self.table, strict=False))

    def robot_means(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(reward (B,), terms by name (B,))``: the rows of :attr:`means` (the centralised
        views' joint reward and its terms)."""
        return self.means[N_TERMS], dict(zip(REWARD_TERMS, self.means, strict=False))


class TaskTables:
    """Every env's task as rows of the kernels' tables (the kernels read env ``b``'s task
    from row ``b`` of each).

    Attributes:
        record: ``(B,)`` of :data:`MODEL`: each env's scalar parameters and where its path,
            formation, obstacles and reward weights sit in its rows of the tables.
        floats: ``(B, W_f)`` each env's float parameters (zero-padded).
        ints: ``(B, W_i)`` each env's integer parameters (zero-padded).
    """

    def __init__(self, num_envs: int, packed: tuple[np.ndarray, np.ndarray, np.ndarray],
                 widths: tuple[int, int] = (0, 0)) -> None:
        """Every row holds ``packed`` (:func:`pack`); the rows are at least ``widths``
        (floats, ints) wide (zero-padded)."""
        rec, floats, ints = packed
        self.record = np.repeat(rec, num_envs)
        self.floats = np.zeros((num_envs, max(floats.size, widths[0])))
        self.floats[:, :floats.size] = floats
        self.ints = np.zeros((num_envs, max(ints.size, widths[1])), dtype=np.int64)
        self.ints[:, :ints.size] = ints

    def put(self, b: int, packed: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Make ``packed`` (:func:`pack`) env ``b``'s task; the tables widen as needed."""
        rec, floats, ints = packed
        for name, row in (("floats", floats), ("ints", ints)):
            table = getattr(self, name)
            if row.size > table.shape[1]:
                wider = np.zeros((table.shape[0], row.size), dtype=table.dtype)
                wider[:, :table.shape[1]] = table
                setattr(self, name, wider)
                table = wider
            table[b, :row.size] = row
            table[b, row.size:] = 0
        self.record[b] = rec[0]

    def put_drawn(self, idx: np.ndarray, drawn_f: np.ndarray, drawn_i: np.ndarray) -> None:
        """Complete the records of the envs ``idx`` whose rows
        :func:`~formation_envs.procedural.draw_into` wrote (``drawn_f``, ``drawn_i``: its
        records of those envs): the path's kind and end, the formation's error unit, and
        where path, formation, obstacles and reward weights sit in the rows."""
        rec = self.record
        path_f1, form_f1, obst_f1 = (drawn_i[:, pr.I_PATH_F1], drawn_i[:, pr.I_FORM_F1],
                                     drawn_i[:, pr.I_OBST_F1])
        for name, value in (
            ("length", drawn_f[:, pr.F_END]), ("formation_unit", drawn_f[:, pr.F_UNIT]),
            ("path_kind", drawn_i[:, pr.I_PATH_CODE]), ("form_kind", RIGID),
            ("path_f0", 0), ("path_f1", path_f1), ("path_i0", 0), ("path_i1", 1),
            ("form_f0", path_f1), ("form_f1", form_f1), ("form_i0", 1),
            ("form_i1", drawn_i[:, pr.I_FORM_I1]), ("obst_f0", form_f1), ("obst_f1", obst_f1),
            ("reward_f0", obst_f1),
        ):
            rec[name][idx] = value

    def args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(record, floats, ints)``: the kernels' first three arguments."""
        return self.record, self.floats, self.ints


class _Draws:
    """A procedural simulator's draws: what :func:`~formation_envs.procedural.draw_into`
    draws from and writes besides the tables (per env: the record the task is rebuilt
    from, its obstacles), its scratch, and the configs and parameters built from the draws
    (``None`` until read)."""

    def __init__(self, config: ScenarioConfig, num_envs: int, chunks: int,
                 weights: np.ndarray) -> None:
        spec = config.procedural
        m, k = spec.m, spec.max_obstacles
        self.parameters = (*pr.draw_parameters(config), m, k, spec.max_tries, weights)
        self.floats = np.zeros((num_envs, pr.F_POINTS + 2 * m))
        self.ints = np.zeros((num_envs, pr.DRAWN_INTS), dtype=np.int64)
        self.obstacles = np.zeros((num_envs, k, 3))
        self.chunks = chunks
        if chunks > 1:
            pr.resolve_lapack()
        self.scratch = np.zeros((chunks, pr.draw_workspace_size(m, k)))
        self.scratch_i = np.zeros((chunks, 1), dtype=np.int64)
        self.tasks: list[ScenarioConfig | None] = [config] * num_envs
        self.params: list[TaskParams | None] = [None] * num_envs


class FormationSim:
    """``B`` envs of one scenario, stepped together by one compiled kernel call.

    Each env's task (path, formation, obstacles, start poses and the scalars derived from
    them) is a row of the kernels' tables (:class:`TaskTables`), so the envs of a batch may
    hold different tasks: for a ``procedural`` config (``config.procedural`` set) every
    reset of an env draws a new task for it from its own generator, compiled, straight into
    its rows (:func:`~formation_envs.procedural.draw_into`, one call for all the envs
    reset); a fixed scenario has the same task in every row.

    Args:
        config: The validated scenario.
        num_envs: Batch size ``B``.
        seed: Seed of env 0; env ``i`` is seeded ``seed + i`` (``None``: fresh entropy).

    Attributes:
        pose: ``(B, m, 3)`` robot poses (x [m], y [m], phi [rad] in ``[-pi, pi)``).
        xt: ``(B, m, 2)`` virtual references in the leader frame [m].
        s0: ``(B,)`` leader path parameter.
        arc: ``(B,)`` distance the leader has travelled along its path [m].
        controls: ``(B, m, 2)`` controls commanded over the last step, after saturation
            (v [m/s], omega [rad/s]): what the robots observe as their last action.
        applied: ``(B, m, 2)`` controls the robots actually executed over the last step:
            ``controls`` plus actuation noise (equal without ``noise.speed/turn_rate``).
        previous_controls: ``(B, m, 2)`` ``controls`` of the step before.
        measurement_noise: ``(B, m, 3)`` the current measurement errors of every robot's
            position [m] and heading [rad] (zeros without ``noise.position/heading``).
        steps: ``(B,)`` steps since the last reset.
        invalid_actions: ``(B,)`` non-finite action entries replaced this episode
            (``invalid_actions="zero"`` only).
        path_length: ``(B,)`` each env's path end ``L`` (path parameter).
        obstacles: ``(K, 3)`` the scenario's obstacles (x [m], y [m], radius [m]);
            procedural: ``(B, K, 3)`` each env's, padded with zero rows to
            ``K = procedural.max_obstacles``.
        tasks: Procedural: the ``B`` drawn tasks (ordinary configs, built when first read);
            else ``None``.
        task_params: Procedural: the ``B`` :class:`~formation_envs.procedural.TaskParams`
            (what was drawn, built when first read); else ``None``.

    The state arrays are updated in place by every step (copy what you keep); any of
    them may be replaced by an array of the same shape and dtype.
    """

    def __init__(self, config: ScenarioConfig, num_envs: int = 1, seed: int | None = None):
        if not isinstance(config, ScenarioConfig):
            raise ValueError("config: expected a ScenarioConfig (see formation_envs.scenarios.get)")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        spec = config.procedural
        if spec is not None:
            check_template(config)
        self.config = config
        self.num_envs = b = int(num_envs)
        self.m = m = config.m
        self.dtype = dt = np.dtype(config.precision)
        self.layout = ObservationLayout.from_config(config)
        #: Procedural: the generator's spec (each reset draws a task); else ``None``.
        self.procedural = spec
        self.coordination = Coordination(config.path, config.formation, config.gains, dt)
        k_max = config.n_obstacles if spec is None else spec.max_obstacles
        self._obstacles = np.zeros((b, k_max, 3), dtype=dt)
        #: ``obstacle_jitter`` [m] where it moves something (0 without obstacles; the config
        #: refuses it for procedural).
        self._jitter = config.obstacle_jitter if k_max else 0.0
        #: The envs hold different tasks or obstacles (procedural, or obstacle jitter).
        self._tasks_vary = spec is not None or self._jitter > 0
        self._jittered: list[ScenarioConfig | None] = [None] * b
        self._start_poses = np.zeros((b, m, 3))
        self._start_leader = np.zeros((b, 2), dtype=dt)
        self._formation_unit = np.zeros(b)
        self.path_length = np.zeros(b)
        weights = packed_weights(config.rewards)
        widths = (0, 0) if spec is None else pr.table_widths(m, k_max, weights.size)
        self._tables = TaskTables(b, self._pack(config), widths)
        self._set_task(np.arange(b), config)
        self.pose = np.zeros((b, m, 3), dtype=dt)
        self.xt = np.zeros((b, m, 2), dtype=dt)
        self.s0 = np.zeros(b, dtype=dt)
        self.arc = np.zeros(b, dtype=dt)
        self.controls = np.zeros((b, m, 2), dtype=dt)
        self.applied = np.zeros((b, m, 2), dtype=dt)
        self.previous_controls = np.zeros((b, m, 2), dtype=dt)
        self.measurement_noise = np.zeros((b, m, 3), dtype=dt)
        self.steps = np.zeros(b, dtype=np.int64)
        self.invalid_actions = np.zeros(b, dtype=np.int64)
        self._robot_d = np.zeros((b, m, ROBOT_FIELDS))
        self._env_d = np.zeros((b, ENV_FIELDS))
        self._act_noise = np.zeros((b, m, 2), dtype=dt)
        # per-chunk scratch of the kernels (they allocate nothing)
        self._max_chunks = min(b, 4 * numba.config.NUMBA_NUM_THREADS)
        n_keys = max(m, k_max, 1)
        self._scratch = np.zeros((self._max_chunks, max(workspace_size(m, k_max), 2 * m + n_keys)))
        self._scratch_i = np.zeros((self._max_chunks, n_keys), dtype=np.int64)
        nc = config.noise
        #: Per-robot noise standard deviations: measured x, y, heading; applied v, omega.
        self._noise_sigma = np.array([nc.position, nc.position, nc.heading, nc.speed,
                                      nc.turn_rate])
        self._noisy = bool(np.any(self._noise_sigma > 0))
        #: Episode length before truncation [steps] (starts at ``config.max_cycles``).
        self.max_cycles = config.max_cycles
        python_callable = (config.path.kernel_args[0] == PYTHON_PATH
                           or config.formation.kernel_args[0] == PYTHON_FORMATION)
        # the ctypes callbacks of Python user functions need the interpreter: one thread
        parallel = b >= jit.PARALLEL_MIN_ENVS and not python_callable
        self._parallel = parallel
        if spec is not None:
            self._draw = _Draws(config, b, self._max_chunks if parallel else 1, weights)
        self._step_kernel = step_parallel if parallel else step_serial
        self._step_dispatcher = _step_parallel if parallel else step_serial
        self._observe_kernel = observe_parallel if parallel else observe_serial
        self._observe_ready: set[np.dtype] = set()
        self._obs_shape = (b, m, self.layout.size)
        self._derived: Derived | None = None
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(b)]
        jit.ensure_compiled(derive, self._derive_args(np.ones(b, dtype=bool)))
        jit.ensure_compiled(self._step_dispatcher, self._step_args(self.controls,
                                                                  self._new_outputs()))
        self.reset(seeds=None if seed is None else [seed + i for i in range(b)])

    # -- tasks -----------------------------------------------------------------------------

    def _pack(self, task: ScenarioConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``task`` for the kernels (:func:`pack`), with its formation-error unit."""
        #: F of the shape grown by ``rewards.formation_scale``: formation error 1 (reward).
        unit = max(task.formation.scaled_value(task.rewards.formation_scale), 1e-12)
        return pack(task, self.layout, unit)

    def _set_task(self, idx: np.ndarray, task: ScenarioConfig,
                  packed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        """Make ``task`` the task of the envs ``idx``: their rows of the tables and the
        Python-side read-outs (start poses, leader start, path end, obstacles)."""
        packed = self._pack(task) if packed is None else packed
        for i in idx:
            self._tables.put(int(i), packed)
        self._formation_unit[idx] = packed[0][0]["formation_unit"]
        self._start_poses[idx] = np.asarray(task.initial_poses, dtype=np.float64)
        self._start_leader[idx] = task.path.evaluate(np.zeros(1, dtype=self.dtype), order=0)[0][0]
        self.path_length[idx] = task.path.length
        k = task.n_obstacles
        self._obstacles[idx] = 0.0
        self._obstacles[idx, :k] = np.asarray(task.obstacles, dtype=self.dtype).reshape(-1, 3)

    def _jitter_obstacles(self, idx: np.ndarray) -> None:
        """Move the obstacles of the envs ``idx``: each centre ``(x, y) + U(-j, j)`` per
        axis (``j = obstacle_jitter``) from the env's own generator (after its start
        noise), into its rows of the tables and its read-outs."""
        nominal = np.asarray(self.config.obstacles, dtype=np.float64)
        shift = np.zeros((idx.size, nominal.shape[0], 2))
        _uniforms(self._addresses(idx), shift)  # each env's rng.uniform(-1, 1, (K, 2))
        moved = np.repeat(nominal[None], idx.size, axis=0)
        moved[..., :2] += self._jitter * shift
        rec = self._tables.record
        for row, b in enumerate(idx.tolist()):
            self._tables.floats[b, rec["obst_f0"][b]:rec["obst_f1"][b]] = moved[row].reshape(-1)
            self._jittered[b] = None
        self._obstacles[idx] = moved

    def _addresses(self, idx: np.ndarray) -> np.ndarray:
        """The bit generators of the envs ``idx`` (:func:`~formation_envs.jit.bitgen_address`)."""
        rngs = self._rngs
        return np.fromiter((jit.bitgen_address(rngs[i]) for i in idx.tolist()), dtype=np.int64,
                           count=idx.size)

    def _draw_tasks(self, idx: np.ndarray) -> None:
        """Procedural: draw a new task for each env of ``idx`` from its own generator, into
        its rows of the tables and its read-outs (one compiled call for all of them:
        :func:`~formation_envs.procedural.draw_parallel` over numba's threads, or
        :func:`~formation_envs.procedural.draw_serial` for a small batch or envs that share
        a generator)."""
        draw = self._draw
        addresses = self._addresses(idx)
        results = np.empty(idx.size, dtype=np.int64)
        shared = np.unique(addresses).size < addresses.size
        kernel = pr.draw_serial if draw.chunks == 1 or shared else pr.draw_parallel
        kernel(addresses, idx, *draw.parameters, *self._tables.args()[1:], draw.floats,
               draw.ints, self._start_poses, draw.obstacles, results,
               min(draw.chunks, idx.size), draw.scratch, draw.scratch_i)
        done = idx[results >= 0]
        self._tables.put_drawn(done, draw.floats[done], draw.ints[done])
        self._formation_unit[done] = draw.floats[done, pr.F_UNIT]
        self.path_length[done] = draw.floats[done, pr.F_END]
        self._start_leader[done] = draw.floats[done, pr.F_LEADER:pr.F_LEADER + 2]
        self._obstacles[done] = draw.obstacles[done]
        for i in done.tolist():
            draw.tasks[i] = draw.params[i] = None
        if done.size < idx.size:
            first = int(np.flatnonzero(results < 0)[0])
            raise pr.rejection_error(self.config, int(results[first]),
                                     float(draw.floats[idx[first], pr.F_REASON]))

    @property
    def tasks(self) -> list[ScenarioConfig] | None:
        """The ``B`` tasks as ordinary configs where the envs hold different ones, else
        ``None``. Procedural: the drawn tasks (built on first read of each draw, through the
        public classes: :func:`~formation_envs.procedural.task_config`). With
        ``obstacle_jitter``: the scenario with each env's moved obstacles (and no jitter)."""
        if not self._tasks_vary:
            return None
        if self.procedural is None:
            for b, task in enumerate(self._jittered):
                if task is None:
                    self._jittered[b] = dataclasses.replace(
                        self.config, obstacle_jitter=0.0,
                        obstacles=tuple(map(tuple, self._obstacles[b].astype(np.float64).tolist())))
            return list(self._jittered)
        draw = self._draw
        for b, task in enumerate(draw.tasks):
            if task is None:
                draw.tasks[b] = pr.task_config(self.config, draw.floats[b], draw.ints[b],
                                               self._start_poses[b], draw.obstacles[b])
        return list(draw.tasks)

    @property
    def task_params(self) -> list[TaskParams] | None:
        """Procedural: the ``B`` :class:`~formation_envs.procedural.TaskParams` (what was
        drawn; built on first read); else ``None``."""
        if self.procedural is None:
            return None
        draw = self._draw
        for b, params in enumerate(draw.params):
            if params is None:
                draw.params[b] = pr.task_params(self.config, draw.floats[b], draw.ints[b],
                                                draw.obstacles[b])
        return list(draw.params)

    @property
    def obstacles(self) -> np.ndarray:
        """Obstacles (x [m], y [m], radius [m]): ``(K, 3)``; where the envs hold different ones
        ``(B, K, 3)`` (procedural: padded with zero rows; ``obstacle_jitter``: moved)."""
        return self._obstacles if self._tasks_vary else self._obstacles[0]

    @property
    def initial_poses(self) -> np.ndarray:
        """Nominal start poses before the start noise: ``(m, 3)``, procedural ``(B, m, 3)``
        (each env's drawn ones)."""
        return self._start_poses.copy() if self.procedural is not None else self._start_poses[0]

    @property
    def formation_unit(self) -> float | np.ndarray:
        """F of the shape grown by ``rewards.formation_scale`` (formation error 1 in the
        reward); procedural: ``(B,)``, each task's."""
        return self._formation_unit.copy() if self.procedural is not None else float(
            self._formation_unit[0])

    # -- kernel arguments ------------------------------------------------------------------

    def _derive_args(self, mask: np.ndarray) -> tuple:
        return (*self._tables.args(), self.pose, self.xt, self.s0, self.applied, mask,
                self._robot_d, self._env_d, self._scratch)

    def _new_outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b = self.num_envs
        return (np.empty((N_TERMS + 1, b, self.m), dtype=self.dtype),
                np.empty((N_TERMS + 1, b), dtype=self.dtype), np.empty((2, b), dtype=bool),
                np.empty(b, dtype=np.int64))

    def _step_args(self, u: np.ndarray, outputs: tuple) -> tuple:
        return (*self._tables.args(), self.pose, self.xt, self.s0, self.arc, self.controls,
                self.applied, self.previous_controls, self.steps, u, self._act_noise,
                self._robot_d, self._env_d, *outputs, int(self.max_cycles), self._chunks(),
                self._scratch, self._scratch_i)

    def _chunks(self) -> int:
        """Pieces the parallel kernels split the batch into (4 per numba thread)."""
        return min(self._max_chunks, 4 * numba.get_num_threads()) if self._parallel else 1

    def _refresh(self, mask: np.ndarray) -> None:
        derive(*self._derive_args(mask))
        jit.raise_callback_error()
        self._derived = None

    # -- reset -----------------------------------------------------------------------------

    def seed(self, seeds: Sequence[int | None], idx: np.ndarray | None = None) -> None:
        """Reseed the generators of envs ``idx`` (default: all) with ``seeds``."""
        idx = np.arange(self.num_envs) if idx is None else np.asarray(idx)
        if len(seeds) != len(idx):
            raise ValueError(f"seeds: expected {len(idx)} seeds, got {len(seeds)}")
        for i, s in zip(idx, seeds, strict=False):
            if s is not None:
                if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                    raise ValueError(f"seed: expected a non-negative integer or None, got {s!r}")
                self._rngs[int(i)] = np.random.default_rng(int(s))

    def reset(
        self, mask: np.ndarray | None = None, seeds: Sequence[int | None] | None = None
    ) -> None:
        """Start new episodes in the envs selected by ``mask`` (``(B,)`` bool; default all).

        Each selected env draws its start from its own generator: positions
        ``initial_poses + U(-n_p, n_p)`` per axis, headings ``+ U(-n_h, n_h)``;
        its references start on the robots (``rho = 0``) and its leader at ``s0 = 0``.

        Args:
            mask: Which envs to reset.
            seeds: Optional seeds, one per selected env (``None`` entries keep the
                env's generator running).
        """
        if mask is None:
            selected = np.ones(self.num_envs, dtype=bool)
        else:
            selected = np.asarray(mask, dtype=bool)
            if selected.shape != (self.num_envs,):
                raise ValueError(f"mask: expected shape ({self.num_envs},), got {selected.shape}")
        idx = np.flatnonzero(selected)
        if seeds is not None:
            self.seed(seeds, idx)
        if idx.size == 0:
            return
        if self.procedural is not None:
            self._draw_tasks(idx)
        cfg = self.config
        noise = np.zeros((idx.size, self.m, 3))
        if cfg.init_position_noise > 0 or cfg.init_heading_noise > 0:
            bound = np.array([cfg.init_position_noise] * 2 + [cfg.init_heading_noise])
            _uniforms(self._addresses(idx), noise)  # each env's rng.uniform(-1, 1, (m, 3))
            noise *= bound
        if self._jitter > 0:
            self._jitter_obstacles(idx)
        pose = (self._start_poses[idx] + noise).astype(self.dtype)
        pose[..., 2] = wrap_angle(pose[..., 2])
        self.pose[idx] = pose
        self.xt[idx] = pose[..., :2] - self._start_leader[idx][:, None, :]
        for name in ("s0", "arc", "controls", "applied", "previous_controls",
                     "measurement_noise", "steps", "invalid_actions"):
            getattr(self, name)[idx] = 0
        if self._noisy and self.config.noise.measurement:
            self._draw_noise(idx, columns=3)
        self._refresh(selected)

    def set_state(
        self,
        pose: np.ndarray,
        xt: np.ndarray,
        s0: np.ndarray,
        controls: np.ndarray | None = None,
    ) -> None:
        """Place every env in a given state (for tests, oracles and analysis).

        Derived quantities (rates, reference velocity and acceleration, gaps) are
        recomputed; the step counter and the leader's travelled distance restart at 0.

        Args:
            pose: ``(B, m, 3)`` robot poses (x [m], y [m], phi [rad]).
            xt: ``(B, m, 2)`` references in the leader frame [m].
            s0: ``(B,)`` leader path parameters (in ``[0, L]``).
            controls: ``(B, m, 2)`` controls of the last step (v [m/s], omega [rad/s]),
                used by the reference acceleration; default zeros.
        """
        b, m = self.num_envs, self.m
        arrays = {
            "pose": (pose, (b, m, 3)), "xt": (xt, (b, m, 2)), "s0": (s0, (b,)),
            "controls": (np.zeros((b, m, 2)) if controls is None else controls, (b, m, 2)),
        }
        checked = {}
        for name, (value, shape) in arrays.items():
            a = np.asarray(value, dtype=self.dtype)
            if a.shape != shape or not np.isfinite(a).all():
                raise ValueError(f"{name}: expected a finite array of shape {shape}, got "
                                 f"{a.shape}")
            checked[name] = a
        s0 = checked["s0"]
        if np.any(s0 < 0) or np.any(s0 > self.path_length):
            raise ValueError(f"s0: must lie in [0, L] (each env's path end L: "
                             f"{np.unique(self.path_length)})")
        pose = checked["pose"].copy()
        pose[..., 2] = wrap_angle(pose[..., 2])
        self.pose[...], self.xt[...], self.s0[...] = pose, checked["xt"], s0
        self.controls[...] = checked["controls"]
        self.applied[...] = self.controls
        self.previous_controls[...] = 0.0
        self.arc[...] = 0.0
        self.steps[...] = 0
        self._refresh(np.ones(b, dtype=bool))

    # -- step ------------------------------------------------------------------------------

    def check_controls(self, controls: np.ndarray) -> np.ndarray:
        """Validate a ``(B, m, 2)`` control array; handle non-finite entries per config.

        Returns a C-contiguous array of the simulation's dtype.

        Raises:
            ValueError: wrong shape, or NaN/inf with ``invalid_actions="raise"``.
        """
        try:
            u = np.ascontiguousarray(controls, dtype=self.dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"controls: expected a numeric array, got {controls!r:.80}") from exc
        want = (self.num_envs, self.m, 2)
        if u.shape != want:
            raise ValueError(f"controls: expected shape {want}, got {u.shape}")
        if _count_nonfinite(u.reshape(-1)):
            finite = np.isfinite(u)
            if not finite.all():
                if self.config.invalid_actions == "raise":
                    b, i, k = np.argwhere(~finite)[0]
                    raise ValueError(
                        f"action: non-finite value {u[b, i, k]} for robot_{i} (env {b}, "
                        f"component {'v' if k == 0 else 'omega'}); set invalid_actions='zero' "
                        "to replace such entries by 0 instead"
                    )
                self.invalid_actions += (~finite).sum(axis=(1, 2))
                u = np.where(finite, u, 0.0).astype(self.dtype)
        return u

    def _draw_noise(self, idx: np.ndarray, columns: int = 5) -> np.ndarray:
        """Draw standard-normal noise ``(len(idx), m, 5)`` times the σ's from each env's own
        generator (``columns = 3``: measurement noise only, at reset) and store the
        measurement part. Returns the scaled draws."""
        out = np.zeros((idx.size, self.m, 5))
        _normals(self._addresses(idx), self._noise_sigma[:columns], out)
        self.measurement_noise[idx] = out[..., :3]
        return out

    def step(self, controls: np.ndarray, skip_noise: np.ndarray | None = None) -> StepResult:
        """Advance every env by one step of ``dt`` with zero-order-hold controls.

        Args:
            controls: ``(B, m, 2)`` physical controls (v [m/s], omega [rad/s]);
                they are saturated to the control limits.
            skip_noise: ``(B,)`` bool, envs that are reset right after this step (a
                vector env's autoreset): they draw no noise, so their generators stay
                in step with a single env's.
        """
        u = self.check_controls(controls)
        if self._noisy:
            idx = (np.arange(self.num_envs) if skip_noise is None
                   else np.flatnonzero(~np.asarray(skip_noise, dtype=bool)))
            draws = self._draw_noise(idx)
            if self.config.noise.actuation:
                self._act_noise[...] = 0.0
                self._act_noise[idx] = draws[..., 3:]
        outputs = self._new_outputs()
        bad = self._step_kernel(*self._step_args(u, outputs))
        self._derived = None
        if jit._ERRORS:
            jit.raise_callback_error()
        out, means, done, refinements = outputs
        if bad:
            self._refuse_nonfinite(out[N_TERMS])
        return StepResult(out[N_TERMS], done[0], done[1], refinements, means, out)

    def _refuse_nonfinite(self, reward: np.ndarray) -> None:
        """Refuse to go on from a non-finite state (instead of spreading NaN/inf)."""
        ok = (np.isfinite(self.pose).all(axis=(1, 2)) & np.isfinite(self.xt).all(axis=(1, 2))
              & np.isfinite(reward).all(axis=1))
        b = int(np.flatnonzero(~ok)[0]) if not ok.all() else 0
        raise FloatingPointError(
            f"env {b}: the state overflowed (poses, references or rewards are no longer finite; "
            "reset the env). Controls are probably unbounded: set finite v_max/omega_max or "
            "smaller gains."
        )

    # -- read-outs -------------------------------------------------------------------------

    def observe(self, dtype: np.dtype | str = np.float64) -> np.ndarray:
        """``(B, m, D)`` observations of the current state (layout: :attr:`layout`).

        Args:
            dtype: Returned dtype (float64 by default; the env views ask for the
                config's ``observation.dtype``).
        """
        out = np.empty(self._obs_shape, dtype=dtype)
        args = (*self._tables.args(), self.pose, self.xt, self.s0, self.controls, self.measurement_noise,
                self._robot_d, self._env_d, out, self._chunks(), self._scratch, self._scratch_i)
        if out.dtype not in self._observe_ready:
            jit.ensure_compiled(self._observe_kernel, args)
            self._observe_ready.add(out.dtype)
        self._observe_kernel(*args)
        if jit._ERRORS:
            jit.raise_callback_error()
        return out

    @property
    def derived(self) -> Derived:
        """The derived quantities of the current state (:class:`Derived`, copies)."""
        if self._derived is None:
            e, r = self._env_d, self._robot_d
            self._derived = Derived(
                p0=e[:, ENV.p0:ENV.p0 + 2].copy(), dp0=e[:, ENV.dp0:ENV.dp0 + 2].copy(),
                ddp0=e[:, ENV.ddp0:ENV.ddp0 + 2].copy(), s0_dot=e[:, ENV.s0_dot].copy(),
                arc_dot=e[:, ENV.arc_dot].copy(), F_refs=e[:, ENV.f_refs].copy(),
                F_robots=e[:, ENV.f_robots].copy(), rho=r[..., ROBOT.rho].copy(),
                wait=r[..., ROBOT.wait].copy(), grad=r[..., ROBOT.grad:ROBOT.grad + 2].copy(),
                ref_vel=r[..., ROBOT.vel:ROBOT.vel + 2].copy(),
                ref_acc=r[..., ROBOT.acc:ROBOT.acc + 2].copy(),
                clearance=r[..., ROBOT.clearance].copy(), separation=r[..., ROBOT.separation].copy(),
                geometry=self._geometry(),
            )
        return self._derived

    def _geometry(self) -> Geometry:
        """:func:`~formation_envs.observations.pairwise_geometry` of every env with its own
        obstacles; obstacle axes padded to ``K`` (clearance ``inf``, offsets 0) where an env
        has fewer (procedural)."""
        xy, r = self.pose[..., :2], self.config.robot_radius
        if not self._tasks_vary:
            return pairwise_geometry(xy, self.obstacles, r)
        k_max, parts = self._obstacles.shape[1], []
        counts = ([k_max] * self.num_envs if self.procedural is None
                  else self._draw.ints[:, pr.I_OBSTACLES].tolist())
        for b, k in enumerate(counts):
            g = pairwise_geometry(xy[b:b + 1], self._obstacles[b, :k], r)
            pad = k_max - k
            parts.append(dataclasses.replace(
                g, obstacle_diff=np.pad(g.obstacle_diff, ((0, 0), (0, 0), (0, pad), (0, 0))),
                obstacle_clearance=np.pad(g.obstacle_clearance, ((0, 0), (0, 0), (0, pad)),
                                          constant_values=np.inf)))
        return Geometry(*(np.concatenate([getattr(g, f.name) for g in parts])
                          for f in dataclasses.fields(Geometry)))

    @property
    def robot_fields(self) -> np.ndarray:
        """``(B, m, ROBOT_FIELDS)`` the derived per-robot quantities as the kernels store
        them (laid out as :data:`ROBOT`; the array itself: read, never write)."""
        return self._robot_d

    @property
    def env_fields(self) -> np.ndarray:
        """``(B, ENV_FIELDS)`` the derived per-env quantities (laid out as :data:`ENV`; the
        array itself: read, never write)."""
        return self._env_d

    @property
    def leader_xy(self) -> np.ndarray:
        """``(B, 2)`` leader positions [m]."""
        return self._env_d[:, ENV.p0:ENV.p0 + 2].astype(self.dtype)

    @property
    def refs_world(self) -> np.ndarray:
        """``(B, m, 2)`` virtual references in the world frame [m]."""
        return (self._env_d[:, None, ENV.p0:ENV.p0 + 2] + self.xt).astype(self.dtype)

    def metrics(self, full: bool = True) -> dict[str, np.ndarray]:
        """Per-env read-outs of the current state.

        Returns a dict with ``rho (B, m)`` [m], ``F_refs (B,)``, ``F_robots (B,)``,
        ``leader_s (B,)``, when defined ``clearance (B, m)`` (nearest obstacle
        surface minus robot radius [m]) and ``separation (B, m)`` (distance to the
        nearest other robot [m]), and with ``full`` also ``grad_norm (B,)`` and
        ``heading_error (B, m)`` [rad] (bearing of the reference minus heading, wrapped).
        """
        e, r = self._env_d, self._robot_d
        out = {"rho": r[..., ROBOT.rho].copy(), "F_refs": e[:, ENV.f_refs].copy(),
               "F_robots": e[:, ENV.f_robots].copy(), "leader_s": self.s0.copy()}
        if self._obstacles.shape[1]:  # inf in an env without obstacles (procedural)
            out["clearance"] = r[..., ROBOT.clearance].copy()
        if self.m > 1:
            out["separation"] = r[..., ROBOT.separation].copy()
        if full:
            grad = r[..., ROBOT.grad:ROBOT.grad + 2]
            out["grad_norm"] = np.sqrt((grad * grad).reshape(self.num_envs, -1).sum(axis=1))
            delta = (self.xt - self.pose[..., :2]) + e[:, None, ENV.p0:ENV.p0 + 2]
            bearing = np.arctan2(delta[..., 1], delta[..., 0])
            out["heading_error"] = wrap_angle(bearing - self.pose[..., 2])
        return out

    @property
    def rngs(self) -> list[np.random.Generator]:
        """The per-env generators the reset noise is drawn from (env ``i``: ``rngs[i]``).

        The list itself, not a copy: ``sim.rngs[i] = generator`` makes env ``i`` draw
        its next starts from ``generator`` (the Gymnasium view installs its ``np_random``).
        """
        return self._rngs


def make_sim(
    config: ScenarioConfig, num_envs: int = 1, seed: int | None = None
) -> FormationSim:
    """The simulator of ``config`` (every view builds its simulator here)."""
    return FormationSim(config, num_envs=num_envs, seed=seed)
