"""The diffusion policy: observation encoder + FiLM U-Net + action normaliser + schedules.

    policy = Policy.load("out/policy/<run>/policy_ema.safetensors")
    chunk = policy.act(env.policy_observation())  # (Ta, 10) actions relative to the current pose

Training: `loss(obs, action)` is the MSE between the noise added by DDPM (`diffusion.train_steps`
steps, squared-cosine betas) at a uniformly drawn step and the U-Net's prediction. Acting:
DDIM with `diffusion.inference_steps` steps (eta 0) from Gaussian noise, or another sampler
(`use_sampler`: DDPM's ancestral steps). The observation is the
one `touchwild.formats.observation` specifies (the dataset reader and the env both produce it):
image (B, To, 3, H, W), tactile (B, To, 1, 24, 32), pose (B, To, 9), gripper_width (B, To, 1).
Actions (B, Ta, 10) are UMI's relative form (`touchwild.formats.actions`), each relative to the
pose of the last observed step.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from touchwild.formats.actions import ACTION_DIM, RELATIVE_POSE_DIM
from touchwild.formats.observation import observation_spec
from touchwild.models.checkpoint import load_into, offline, save_finite
from touchwild.models.policy.config import FORMAT, PolicyConfig, read_policy_config
from touchwild.models.policy.normalizer import RangeNormalizer
from touchwild.models.policy.obs_encoder import STATE_KEY, build_obs_encoder
from touchwild.models.policy.unet import ConditionalUnet1D

PROPRIO_DIM = RELATIVE_POSE_DIM + 1  # pose in the current frame (9) + gripper width
Observation = Mapping[str, torch.Tensor]


class Policy(nn.Module):
    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.config = config
        self.obs_encoder = build_obs_encoder(config)
        cond_dim = config.obs_horizon * (self.obs_encoder.feature_dim + PROPRIO_DIM)
        self.unet = ConditionalUnet1D(ACTION_DIM, cond_dim, config.unet)
        per_step = config.action_norm == "per_step"
        self.action_norm = RangeNormalizer((config.action_horizon, ACTION_DIM) if per_step else ACTION_DIM)
        self.proprio_norm = RangeNormalizer(PROPRIO_DIM)
        self.noise_schedule = DDPMScheduler(**_schedule(config.diffusion))
        self.use_sampler("ddim", config.diffusion.inference_steps)

    def use_sampler(self, kind: str, steps: int) -> None:
        """Act with DDIM (eta 0, deterministic given the start noise) or DDPM (ancestral: fresh noise
        at every step) over `steps` of the training schedule's `diffusion.train_steps`."""
        if not 1 <= steps <= self.config.diffusion.train_steps:
            raise ValueError(f"{steps} sampling steps: give 1..{self.config.diffusion.train_steps}")
        schedule = _schedule(self.config.diffusion)
        if kind == "ddim":
            self.sampler = DDIMScheduler(**schedule, set_alpha_to_one=True, steps_offset=0)
        elif kind == "ddpm":
            self.sampler = DDPMScheduler(**schedule)
        else:
            raise ValueError(f"unknown sampler {kind!r}: ddim or ddpm")
        self.sampler.set_timesteps(steps)

    @torch.no_grad()
    def fit_normalizers(
        self, actions: torch.Tensor, proprio: torch.Tensor, state: torch.Tensor | None = None
    ) -> None:
        """Set the statistics from the training set: actions (N, Ta, 10), proprio (N, To, 10) and,
        for the `state` oracle, its privileged state (N, To, S)."""
        self.action_norm.fit(actions, output=True)
        self.proprio_norm.fit(proprio)
        if (STATE_KEY in self.obs_encoder.reads) != (state is not None):
            given = "given" if state is not None else "not given"
            raise ValueError(
                f"the privileged state's statistics ({given}) are fitted for the `state` oracle and no other "
                f"encoder; this policy's is {self.config.encoder}"
            )
        if state is not None:
            self.obs_encoder.norm.fit(state)

    def _refuse_privileged(self, obs: Mapping) -> None:
        """A ValueError when `obs` carries the oracle's privileged state and this encoder is not it."""
        if STATE_KEY in obs and STATE_KEY not in self.obs_encoder.reads:
            raise ValueError(
                f"the observation carries the privileged {STATE_KEY!r}, which only the `state` oracle may "
                f"read; this policy's encoder is {self.config.encoder}"
            )

    def condition(self, obs: Observation) -> torch.Tensor:
        """The observation -> the U-Net's condition (B, To * (F + 10)). The observation has "image"
        and "tactile", or "features" (B, To, F): the encoder's, computed before (`FeatureWindows`)."""
        pose = obs["pose"]  # (B, To, 9)
        b, to = pose.shape[:2]
        if to != self.config.obs_horizon:
            raise ValueError(
                f"the observation has {to} steps; this policy takes obs_horizon {self.config.obs_horizon}"
            )
        self._refuse_privileged(obs)
        if STATE_KEY in self.obs_encoder.reads:
            features = self.obs_encoder(obs[STATE_KEY].flatten(0, 1)).view(b, to, -1)  # (B, To, S)
        elif "features" in obs:
            features = obs["features"]  # (B, To, F)
            if features.shape[-1] != self.obs_encoder.feature_dim:
                raise ValueError(
                    f"the observation's features have {features.shape[-1]} values a step; this policy's "
                    f"{self.config.encoder} encoder gives {self.obs_encoder.feature_dim}"
                )
        else:
            image, tactile = obs["image"], obs["tactile"]  # (B, To, 3, H, W), (B, To, 1, 24, 32)
            features = self.obs_encoder(image.flatten(0, 1), tactile.flatten(0, 1)).view(b, to, -1)
        proprio = self.proprio_norm(torch.cat([pose, obs["gripper_width"]], dim=-1))  # (B, To, 10)
        return torch.cat([features, proprio], dim=-1).flatten(1)

    def loss(
        self, obs: Observation, action: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Denoising MSE of actions (B, Ta, 10); noise and steps from `generator` (CPU) when given."""
        target = self.action_norm(action)  # (B, Ta, 10) in [-1, 1]
        noise = torch.randn(target.shape, generator=generator).to(target)
        steps = torch.randint(0, self.config.diffusion.train_steps, (len(target),), generator=generator)
        steps = steps.to(target.device)
        noisy = self.noise_schedule.add_noise(target, noise, steps)
        return F.mse_loss(self.unet(noisy, steps, self.condition(obs)), noise)

    def forward(
        self, obs: Observation, action: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """The training loss (`loss`), as DDP calls a module."""
        return self.loss(obs, action, generator)

    @torch.no_grad()
    def predict(self, obs: Observation, generator: torch.Generator | None = None) -> torch.Tensor:
        """Action chunks (B, Ta, 10) by DDIM from noise drawn with `generator` (CPU) when given."""
        cond = self.condition(obs)  # (B, C)
        shape = (len(cond), self.config.action_horizon, ACTION_DIM)
        x = torch.randn(shape, generator=generator).to(cond)
        for t in self.sampler.timesteps:
            eps = self.unet(x, t.to(cond.device).expand(len(cond)), cond)
            x = self.sampler.step(eps, t, x, generator=generator).prev_sample  # DDPM's noise from it
        return self.action_norm.inverse(x)

    def act(
        self, observation: Mapping[str, np.ndarray], generator: torch.Generator | None = None
    ) -> np.ndarray:
        """One observation as the env gives it (`env.policy_observation()`: each key (To, ...)) ->
        the action chunk (Ta, 10) float32, relative to the last observed pose."""
        device = next(self.parameters()).device
        self._refuse_privileged(observation)
        keys = (*_PROPRIO_KEYS, *self.obs_encoder.reads)
        batch = {key: torch.from_numpy(_checked(observation, key, self)).to(device)[None] for key in keys}
        was_training = self.training
        self.eval()
        chunk = self.predict(batch, generator)[0]
        self.train(was_training)
        return chunk.float().cpu().numpy()

    def save(self, path: Path) -> None:
        """Weights, normalisers and config in one safetensors file (atomic; refuses NaN/inf)."""
        save_finite(path, self.state_dict(), {"format": FORMAT, "config": self.config.model_dump_json()})

    @classmethod
    def load(cls, path: Path, device: str | torch.device = "cpu") -> Policy:
        """A policy rebuilt from its file alone (config, weights, normalisers), in eval mode."""
        from safetensors.torch import load_file

        config = read_policy_config(path)
        policy = cls(config.replace(vision_tactile=offline(config.vision_tactile)))
        load_into(policy, load_file(str(path)), str(path))
        return policy.to(device).eval()


_PROPRIO_KEYS = ("pose", "gripper_width")


def _schedule(d) -> dict:
    """The diffusers arguments of the training schedule `d` (a `DiffusionConfig`), which every
    sampler shares."""
    return {
        "num_train_timesteps": d.train_steps,
        "beta_schedule": d.beta_schedule,
        "prediction_type": d.prediction_type,
        "clip_sample": d.clip_sample,
    }


def _checked(observation: Mapping[str, np.ndarray], key: str, policy: Policy) -> np.ndarray:
    """`observation[key]` as float32 (To, ...) in the spec's step shape, or a ValueError saying how not."""
    config = policy.config
    if key == STATE_KEY:
        shape, meaning = (len(config.state_keys),), f"privileged {', '.join(config.state_keys)}"
    else:
        spec = observation_spec(config.vision_tactile.vision.image_size_px)[key]
        shape, meaning = spec.shape, spec.meaning
    if key not in observation:
        needs = ", ".join((*_PROPRIO_KEYS, *policy.obs_encoder.reads))
        raise ValueError(f"the observation lacks {key!r}; it needs {needs} (formats.observation)")
    value = np.asarray(observation[key], dtype=np.float32)
    expected = (config.obs_horizon, *shape)
    if value.shape != expected:
        raise ValueError(
            f"observation {key!r} has shape {value.shape}, this policy takes {expected} ({meaning})"
        )
    return value
