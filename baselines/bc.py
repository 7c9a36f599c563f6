"""Behaviour cloning of the expert (Algorithm III.1) into an SB3 policy, and DAgger.

1. **Dataset** — batched expert episodes through the rollout loop
   (:func:`baselines.rollout.run_episodes`): every robot's float32 observation
   at every step, labelled with the expert's normalised action
   ``clip(u / (v_max, omega_max), -1, 1)``. Optionally Gaussian noise (in
   normalised units) is added to the *executed* actions, so the data covers
   states slightly off the expert's path; labels stay the clean expert actions.
2. **Normalisation** — observation mean/variance of the dataset (variance
   floored at ``var_floor``) and the variance of the discounted running returns
   (what ``VecNormalize`` divides rewards by) are written into a
   ``VecNormalize``, saved beside the model, so the policy works with SB3's
   usual ``VecNormalize`` pipeline and PPO fine-tuning starts from them.
3. **Training** — Adam on the policy's negative log-likelihood of the expert
   actions under its action distribution (minus a small entropy bonus); for
   actor-critic policies also a mean-squared error of the value head against
   the normalised discounted returns-to-go, so PPO fine-tuning starts with a
   critic that matches the actor. Deterministic actors (TD3) use the
   mean-squared error of the action instead; SAC/TQC/CrossQ actors use the
   mean-squared error of their deterministic (squashed mean) action.
4. **DAgger** (optional, ``dagger.rounds > 0``) — run the current policy,
   label the states it visits with the expert, add them to the dataset and
   train again.

The ``imitation`` package is not used (it pins gymnasium 0.29); this is SB3 and torch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_envs.actors import ExpertPolicy, ModelPolicy
from formation_envs.config import ScenarioConfig
from formation_envs.sim import FormationSim

from .rollout import run_episodes

#: Offset of the executed-action noise generators' seeds from the episode seeds.
NOISE_SEED_OFFSET = 2_000_003

#: Defaults of the ``bc`` config section.
BC_DEFAULTS: dict[str, dict[str, Any]] = {
    "dataset": {"episodes": 64, "seed": 100_000, "action_noise": 0.1, "batch_size": 64},
    "training": {"epochs": 30, "batch_size": 512, "learning_rate": 1e-3, "ent_weight": 1e-3,
                 "vf_coef": 0.5, "holdout": 0.1, "var_floor": 1e-4, "gamma": 0.99},
    "dagger": {"rounds": 0, "episodes": 16, "epochs": 10},
    "finetune": {"log_std": None},  # applied only when RL fine-tuning follows
}


def bc_settings(section: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
    """The ``bc`` config section with defaults filled in.

    Raises:
        ValueError: unknown keys.
    """
    out = {k: dict(v) for k, v in BC_DEFAULTS.items()}
    for group, values in (section or {}).items():
        if group not in out:
            raise ValueError(f"bc.{group}: unknown section (allowed: {', '.join(out)})")
        if not isinstance(values, Mapping):
            raise ValueError(f"bc.{group}: expected a mapping")
        bad = sorted(set(values) - set(out[group]))
        if bad:
            raise ValueError(f"bc.{group}.{bad[0]}: unknown key "
                             f"(allowed: {', '.join(out[group])})")
        out[group].update(values)
    return out


@dataclass
class Dataset:
    """Per-robot supervision rows.

    Attributes:
        obs: ``(R, D)`` float32 raw observations.
        actions: ``(R, 2)`` float32 expert actions in ``[-1, 1]``.
        returns: ``(R,)`` discounted returns-to-go of the robot's own reward (raw).
        running_returns: ``(R,)`` the discounted *running* returns at those rows
            (what ``VecNormalize`` estimates the reward scale from).
    """

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    running_returns: np.ndarray

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def extend(self, other: Dataset) -> Dataset:
        """Both datasets, concatenated."""
        return Dataset(*(np.concatenate([getattr(self, k), getattr(other, k)])
                         for k in ("obs", "actions", "returns", "running_returns")))


class NoisyExpertPolicy:
    """The expert with Gaussian noise of std ``sigma`` (normalised units) on its actions.

    Each episode draws its noise from ``default_rng(seed + NOISE_SEED_OFFSET)``.
    With ``sigma = 0`` it acts like :class:`formation_envs.ExpertPolicy` (its normalised
    actions).

    Args:
        config: The scenario.
        sigma: Noise standard deviation, in units of the normalised action.
    """

    def __init__(self, config: ScenarioConfig, sigma: float) -> None:
        if not isinstance(sigma, (int, float)) or not math.isfinite(sigma) or sigma < 0:
            raise ValueError(f"bc.dataset.action_noise: expected a number >= 0, got {sigma!r}")
        self.sigma = float(sigma)
        self.expert = ExpertPolicy(config)
        self._rngs: list[np.random.Generator] = []

    def reset(self, seeds: Sequence[int]) -> None:
        self._rngs = [np.random.default_rng(int(s) + NOISE_SEED_OFFSET) for s in seeds]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        action = self.expert.predict(np.asarray(observation, dtype=np.float64))[0]
        for i, rng in enumerate(self._rngs[: action.shape[0]]):
            action[i] += rng.normal(0.0, self.sigma, size=action.shape[1:])
        return np.clip(action, -1.0, 1.0), state


@dataclass
class _Recorder:
    """Rollout hook: observations and expert labels of active episodes, with their indices."""

    obs: list[np.ndarray] = field(default_factory=list)
    labels: list[np.ndarray] = field(default_factory=list)
    index: list[np.ndarray] = field(default_factory=list)  # (rows, 2): episode, sample
    k: int = 0

    expert: ExpertPolicy | None = None

    def __call__(self, sim: FormationSim, obs: np.ndarray, controls: np.ndarray,
                 active: np.ndarray) -> None:
        idx = np.flatnonzero(active)
        if self.expert is None:
            self.expert = ExpertPolicy(sim.config)
        self.obs.append(obs[idx].astype(np.float32))
        self.labels.append(self.expert.predict(obs[idx])[0].astype(np.float32))
        self.index.append(np.column_stack([idx, np.full(idx.size, self.k)]))
        self.k += 1


def collect(config: ScenarioConfig, actor: Any, episodes: int, seed: int, gamma: float,
            batch_size: int = 64) -> Dataset:
    """Run ``actor`` for ``episodes`` episodes and label every visited state with the expert.

    Samples after which no step follows (each episode's last state) are left out.

    Args:
        config: The scenario.
        actor: What is executed (the noisy expert, or the learner for DAgger).
        episodes: Number of episodes (seeds ``seed ...``).
        seed: Seed of the first episode.
        gamma: Discount of the returns.
        batch_size: Episodes simulated together.
    """
    parts = []
    for start in range(0, episodes, batch_size):
        n = min(batch_size, episodes - start)
        rec = _Recorder()
        ro = run_episodes(config, actor, n, seed=seed + start, batch_size=n, hook=rec)
        index = np.concatenate(rec.index)
        keep = index[:, 1] < ro.lengths[index[:, 0]] - 1
        rewards = np.nan_to_num(ro.arrays["rewards"])  # (n, T, m), row k: reward on arrival
        t_max = rewards.shape[1]
        to_go = np.zeros_like(rewards)
        for k in range(t_max - 2, -1, -1):
            to_go[:, k] = rewards[:, k + 1] + gamma * to_go[:, k + 1]
        running = np.zeros_like(rewards)
        for k in range(1, t_max):
            running[:, k] = gamma * running[:, k - 1] + rewards[:, k]
        ep, k = index[keep, 0], index[keep, 1]
        obs = np.concatenate(rec.obs)[keep]  # (rows, m, D)
        parts.append(Dataset(
            obs=obs.reshape(-1, obs.shape[-1]),
            actions=np.concatenate(rec.labels)[keep].reshape(-1, 2),
            returns=to_go[ep, k].reshape(-1).astype(np.float32),
            running_returns=running[ep, k + 1].reshape(-1).astype(np.float32),
        ))
    out = parts[0]
    for p in parts[1:]:
        out = out.extend(p)
    return out


def set_normalization(vecnormalize: Any, data: Dataset, var_floor: float) -> None:
    """Write the dataset's observation and return statistics into a ``VecNormalize``."""
    obs = data.obs.astype(np.float64)
    vecnormalize.obs_rms.mean = obs.mean(axis=0)
    vecnormalize.obs_rms.var = np.maximum(obs.var(axis=0), var_floor)
    vecnormalize.obs_rms.count = float(len(data))
    ret = data.running_returns.astype(np.float64)
    vecnormalize.ret_rms.mean = np.array(ret.mean())
    vecnormalize.ret_rms.var = np.array(max(ret.var(), 1e-8))
    vecnormalize.ret_rms.count = float(len(data))


def _value_targets(vecnormalize: Any, data: Dataset) -> np.ndarray:
    """Returns-to-go in the units the critic sees (divided by the reward scale)."""
    if vecnormalize is not None and vecnormalize.norm_reward:
        return data.returns / math.sqrt(float(vecnormalize.ret_rms.var) + vecnormalize.epsilon)
    return data.returns


def train_policy(model: Any, vecnormalize: Any, data: Dataset, settings: Mapping[str, Any],
                 epochs: int, seed: int) -> list[dict[str, float]]:
    """Supervised training of ``model.policy`` on ``data``; one history row per epoch.

    Rows: ``epoch``, ``loss`` (training objective), ``nll`` (mean negative
    log-likelihood of the expert actions, stochastic policies), ``mse`` (mean
    squared error of the deterministic action), ``value_mse`` (critic), and the
    same on the held-out rows as ``holdout_*`` (when ``holdout > 0``).
    """
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    policy = model.policy
    device = policy.device
    obs = data.obs
    if vecnormalize is not None:
        obs = vecnormalize.normalize_obs(obs.astype(np.float64))
    obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=device)
    act_t = torch.as_tensor(data.actions, device=device)
    ret_t = torch.as_tensor(_value_targets(vecnormalize, data).astype(np.float32), device=device)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(data))
    n_hold = round(float(settings["holdout"]) * len(data))
    hold, train = perm[:n_hold], perm[n_hold:]
    actor_critic = isinstance(policy, ActorCriticPolicy)
    actor = policy if actor_critic else policy.actor
    params = list(policy.parameters()) if actor_critic else list(actor.parameters())
    optimizer = torch.optim.Adam(params, lr=float(settings["learning_rate"]))
    batch = int(settings["batch_size"])
    ent_w, vf_coef = float(settings["ent_weight"]), float(settings["vf_coef"])

    def losses(idx: np.ndarray) -> dict[str, torch.Tensor]:
        o, a = obs_t[idx], act_t[idx]
        if actor_critic:
            values, log_prob, entropy = policy.evaluate_actions(o, a)
            mean = policy.get_distribution(o).mode()
            nll = -log_prob.mean()
            ent = entropy.mean() if entropy is not None else torch.zeros((), device=device)
            value_mse = ((values.flatten() - ret_t[idx]) ** 2).mean()
            mse = ((mean - a) ** 2).sum(-1).mean()
            return {"loss": nll - ent_w * ent + vf_coef * value_mse, "nll": nll, "mse": mse,
                    "value_mse": value_mse}
        mean = actor(o, deterministic=True) if "deterministic" in _params(actor.forward) \
            else actor(o)
        mse = ((mean - a) ** 2).sum(-1).mean()
        return {"loss": mse, "mse": mse}

    history = []
    policy.set_training_mode(True)
    for _epoch in range(epochs):
        order = train[rng.permutation(train.size)]
        sums: dict[str, float] = {}
        for start in range(0, order.size, batch):
            out = losses(order[start:start + batch])
            optimizer.zero_grad()
            out["loss"].backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            optimizer.step()
            w = min(batch, order.size - start)
            for k, v in out.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach()) * w
        row = {"epoch": float(len(history) + 1)}
        row.update({k: v / max(1, order.size) for k, v in sums.items()})
        if hold.size:
            with torch.no_grad():
                row.update({f"holdout_{k}": float(v) for k, v in losses(hold).items()})
        history.append(row)
    policy.set_training_mode(False)
    if not actor_critic and hasattr(policy, "actor_target"):
        policy.actor_target.load_state_dict(actor.state_dict())
    return history


def _params(fn: Any) -> tuple[str, ...]:
    import inspect

    return tuple(inspect.signature(fn).parameters)


def clone_expert(model: Any, vecnormalize: Any, config: ScenarioConfig,
                 section: Mapping[str, Any] | None, seed: int,
                 log: Any = None, finetune: bool = False) -> dict[str, Any]:
    """Behaviour-clone the expert into ``model.policy`` (and DAgger if configured).

    Sets ``vecnormalize``'s statistics from the dataset and trains the policy in
    place; with ``finetune`` and ``finetune.log_std`` set, afterwards resets a
    Gaussian policy's log standard deviation to it (exploration for RL fine-tuning).

    Args:
        model: An SB3 model whose policy fits ``config``'s spaces.
        vecnormalize: Its ``VecNormalize`` (or ``None`` for raw observations).
        config: The scenario.
        section: The config's ``bc`` section.
        seed: Seed of the training shuffles.
        log: Optional ``log(message)`` for progress lines.
        finetune: RL training follows (apply the ``finetune`` settings).

    Returns:
        ``{"dataset_rows", "history": [...], "dagger": [...]}`` (history rows as
        in :func:`train_policy`).
    """
    s = bc_settings(section)
    ds, tr, dagger = s["dataset"], s["training"], s["dagger"]
    say = log or (lambda message: None)
    gamma = float(tr["gamma"])
    data = collect(config, NoisyExpertPolicy(config, ds["action_noise"]), int(ds["episodes"]),
                   int(ds["seed"]), gamma, int(ds["batch_size"]))
    say(f"bc: {len(data)} rows from {ds['episodes']} expert episodes "
        f"(action noise {ds['action_noise']})")
    if vecnormalize is not None:
        set_normalization(vecnormalize, data, float(tr["var_floor"]))
    history = train_policy(model, vecnormalize, data, tr, int(tr["epochs"]), seed)
    say(f"bc: {len(history)} epochs, final " + ", ".join(
        f"{k} {v:.4g}" for k, v in history[-1].items() if k != "epoch"))
    rounds = []
    for r in range(int(dagger["rounds"])):
        student = ModelPolicy(model, vecnormalize, deterministic=True)
        seed_r = int(ds["seed"]) + int(ds["episodes"]) + r * int(dagger["episodes"])
        new = collect(config, student, int(dagger["episodes"]), seed_r, gamma,
                      int(ds["batch_size"]))
        data = data.extend(new)
        hist = train_policy(model, vecnormalize, data, tr, int(dagger["epochs"]), seed + r + 1)
        history.extend(hist)
        rounds.append({"round": r + 1, "new_rows": len(new), "rows": len(data), **hist[-1]})
        say(f"dagger round {r + 1}: +{len(new)} rows, final mse {hist[-1].get('mse', 0):.4g}")
    log_std = s["finetune"]["log_std"]
    if finetune and log_std is not None and hasattr(model.policy, "log_std"):
        import torch

        with torch.no_grad():
            model.policy.log_std.fill_(float(log_std))
    return {"dataset_rows": len(data), "history": history, "dagger": rounds}
