r"""PPO with CAPS, a smoothness penalty on the policy's action map (algorithm ``ppo_caps``).

Direct PPO policies on this package's scenarios tend towards bang-bang steering: the
deterministic action :math:`\mu(s)` becomes so steep a function of the state that the
commanded turn rate flips between its limits from one 0.05 s step to the next
(``results/probes/README.md``: a third of the steps on ``triangle_obstacle``, 10x the
expert's control effort). The reward's smoothness term prices that only weakly. CAPS
(Mysore, Mabsout, Mancuso and Saenko, "Regularizing action policies for smooth control
with reinforcement learning", ICRA 2021) prices it in the policy's loss instead:

.. math::

    L = L_{\text{PPO}}
        + \lambda_T\,\mathbb{E}_t\,\lVert \mu(s_t) - \mu(s_{t+1}) \rVert
        + \lambda_S\,\mathbb{E}_t\,\lVert \mu(s_t) - \mu(\tilde s_t) \rVert,
    \qquad \tilde s_t \sim \mathcal N(s_t, \sigma_S^2 I)

:math:`L_{\text{PPO}}` is stable-baselines3's clipped surrogate with its value and entropy
terms, unchanged. :math:`\mu` is the policy's deterministic action in the space it acts
in (after the tanh of a squashed policy: each component in [-1, 1]), :math:`s` the
observation as the policy sees it (after VecNormalize). The temporal term pairs each
robot's consecutive observations within one episode of the rollout; the spatial term
draws the perturbed observations afresh for every minibatch. :math:`\lambda_T = \lambda_S
= 0` is PPO: the update is SB3's, sample for sample (tests/test_caps_ppo.py).

The hyperparameters (``hyperparams`` of the config, beside PPO's): ``caps_temporal``
(:math:`\lambda_T \ge 0`), ``caps_spatial`` (:math:`\lambda_S \ge 0`), ``caps_sigma``
(:math:`\sigma_S > 0`, in the normalised observation's units).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from formation_envs.validation import nonnegative, positive

#: Added under the square root of each distance, so its gradient is finite at 0.
_DISTANCE_EPS = 1e-12


class CAPSRolloutSamples(NamedTuple):
    """A minibatch of :class:`CAPSRolloutBuffer`: SB3's ``RolloutBufferSamples`` fields, then
    each row's next observation and whether it is one (1: the same robot's next step within
    the episode and the rollout; 0: the episode ended or the rollout did)."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    next_observations: th.Tensor
    next_valid: th.Tensor


class CAPSRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer whose minibatches also carry every row's next observation."""

    next_observations: np.ndarray | None = None
    next_valid: np.ndarray | None = None

    def reset(self) -> None:
        super().reset()
        self.next_observations = None
        self.next_valid = None

    def get(self, batch_size: int | None = None):  # type: ignore[override]
        if not self.generator_ready:  # pair the steps before SB3 flattens the arrays
            obs = self.observations  # (n_steps, n_envs, obs_dim)
            following = np.concatenate([obs[1:], obs[-1:]], axis=0)
            valid = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
            valid[:-1] = 1.0 - self.episode_starts[1:]
            self.next_observations = self.swap_and_flatten(following)
            self.next_valid = self.swap_and_flatten(valid)
        yield from super().get(batch_size)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> CAPSRolloutSamples:
        base = super()._get_samples(batch_inds, env)
        return CAPSRolloutSamples(*base, self.to_torch(self.next_observations[batch_inds]),
                                  self.to_torch(self.next_valid[batch_inds].flatten()))


def _distance(a: th.Tensor, b: th.Tensor) -> th.Tensor:
    """Row-wise Euclidean distance, differentiable at 0."""
    return th.sqrt(((a - b) ** 2).sum(dim=-1) + _DISTANCE_EPS)


class CAPSPPO(PPO):
    """stable-baselines3's PPO with the CAPS terms in its loss (see the module docstring).

    Args:
        caps_temporal: :math:`\\lambda_T`, weight of the temporal term [1 per unit of
            normalised action].
        caps_spatial: :math:`\\lambda_S`, weight of the spatial term [same units].
        caps_sigma: :math:`\\sigma_S`, standard deviation of the observation perturbation
            [normalised observation units].
        *args, **kwargs: PPO's (``rollout_buffer_class`` is this class's own).

    Raises:
        ValueError: a negative or non-finite weight, a ``caps_sigma`` not above 0, or a
            ``rollout_buffer_class`` given.
    """

    def __init__(self, *args: Any, caps_temporal: float = 0.0, caps_spatial: float = 0.0,
                 caps_sigma: float = 0.05, **kwargs: Any) -> None:
        if kwargs.get("rollout_buffer_class") is not None:
            raise ValueError("hyperparams.rollout_buffer_class: ppo_caps uses its own "
                             "(CAPSRolloutBuffer)")
        self.caps_temporal = nonnegative("hyperparams.caps_temporal", caps_temporal)
        self.caps_spatial = nonnegative("hyperparams.caps_spatial", caps_spatial)
        self.caps_sigma = positive("hyperparams.caps_sigma", caps_sigma)
        kwargs["rollout_buffer_class"] = CAPSRolloutBuffer
        super().__init__(*args, **kwargs)

    def _mean_action(self, obs: th.Tensor) -> th.Tensor:
        r""":math:`\mu(s)`: the deterministic action, the distribution's mode (squashed
        policies: the tanh of the Gaussian's mean), from the actor's layers alone."""
        policy = self.policy
        features = policy.extract_features(obs, policy.pi_features_extractor)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        return th.tanh(mean) if getattr(policy.action_dist, "bijector", None) else mean

    def _caps_terms(self, data: CAPSRolloutSamples) -> tuple[th.Tensor, th.Tensor]:
        """``(temporal, spatial)`` distances of a minibatch, each averaged (0 if unweighted).

        One pass of the actor over the observations, their successors and their perturbed
        copies together."""
        zero = th.zeros((), device=self.device)
        obs = data.observations
        parts = [obs]
        if self.caps_temporal > 0:
            parts.append(data.next_observations)
        if self.caps_spatial > 0:
            parts.append(obs + self.caps_sigma * th.randn_like(obs))
        mu, *others = th.split(self._mean_action(th.cat(parts)), len(obs))
        temporal = spatial = zero
        if self.caps_temporal > 0:
            weight = data.next_valid
            temporal = (_distance(mu, others.pop(0)) * weight).sum() / th.clamp(weight.sum(),
                                                                              min=1.0)
        if self.caps_spatial > 0:
            spatial = _distance(mu, others.pop(0)).mean()
        return temporal, spatial

    def train(self) -> None:
        """One PPO update over the rollout buffer, with the CAPS terms in the loss.

        The same passes, minibatches, clipping, early stop (``target_kl``), gradient clip
        and log keys as SB3's ``PPO.train``, plus ``train/caps_temporal`` and
        ``train/caps_spatial`` (the distances before weighting).
        """
        regularised = self.caps_temporal > 0 or self.caps_spatial > 0
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = (None if self.clip_range_vf is None else
                         self.clip_range_vf(self._current_progress_remaining))  # type: ignore[operator]
        logs: dict[str, list[float]] = {k: [] for k in (
            "entropy_loss", "policy_gradient_loss", "value_loss", "clip_fraction",
            "caps_temporal", "caps_spatial")}
        approx_kl_divs: list[float] = []
        loss = th.zeros(())
        continue_training = True
        for _ in range(self.n_epochs):
            approx_kl_divs = []
            for data in self.rollout_buffer.get(self.batch_size):
                actions = data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = actions.long().flatten()
                values, log_prob, entropy = self.policy.evaluate_actions(data.observations,
                                                                         actions)
                values = values.flatten()
                advantages = data.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                # clipped surrogate: ratio r = pi(a|s) / pi_old(a|s)
                ratio = th.exp(log_prob - data.old_log_prob)
                policy_loss = -th.min(advantages * ratio,
                                      advantages * th.clamp(ratio, 1 - clip_range,
                                                            1 + clip_range)).mean()
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = data.old_values + th.clamp(values - data.old_values,
                                                             -clip_range_vf, clip_range_vf)
                value_loss = F.mse_loss(data.returns, values_pred)
                entropy_loss = (-th.mean(-log_prob) if entropy is None else -th.mean(entropy))
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                if regularised:
                    temporal, spatial = self._caps_terms(data)
                    loss = loss + self.caps_temporal * temporal + self.caps_spatial * spatial
                    logs["caps_temporal"].append(temporal.item())
                    logs["caps_spatial"].append(spatial.item())
                logs["policy_gradient_loss"].append(policy_loss.item())
                logs["clip_fraction"].append(
                    th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                logs["value_loss"].append(value_loss.item())
                logs["entropy_loss"].append(entropy_loss.item())
                with th.no_grad():  # KL(pi_old || pi) estimate of Schulman's blog (k3)
                    log_ratio = log_prob - data.old_log_prob
                    approx_kl = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                approx_kl_divs.append(float(approx_kl))
                if self.target_kl is not None and approx_kl > 1.5 * self.target_kl:
                    continue_training = False
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(self.rollout_buffer.values.flatten(),
                                           self.rollout_buffer.returns.flatten())
        for key, values_logged in logs.items():
            if values_logged:
                self.logger.record(f"train/{key}", float(np.mean(values_logged)))
        self.logger.record("train/approx_kl", float(np.mean(approx_kl_divs)))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
