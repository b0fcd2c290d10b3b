"""Feature extractors for PPO's ``MultiInputPolicy`` over the tracking env's observation.

The observation is ``Dict(top, angled, state)`` (two ``(H, W, 3)`` uint8 images and a 10-vector).
SB3's default ``CombinedExtractor`` runs one NatureCNN (Mnih et al. 2015: 32-64-64 filters of
8/4/3 px, a 512-wide linear layer) per image and flattens the vector. On a CPU the gradient
update dominates PPO's time, so :class:`CompactExtractor` offers a smaller network with the same
structure: per image a 16-32-32 filter stack with strides 4/2/2 and a 128-wide linear layer, and a
64-wide MLP on ``state``. At 64 x 64 it has about an eighth of the parameters of the default.

:class:`LeanExtractor` (``"lean"``, the default) keeps the same inputs (every camera image at
full resolution and the state vector) and the same three-layer structure, with a first layer
that cuts non-overlapping 4 x 4 patches at stride 4 ("patchify", as vision transformers embed
images) instead of overlapping 8 x 8 windows, then 3 x 3 at stride 2 twice; the 1/255 image
scaling is folded into the first layer's weights, so SB3 is told not to normalise the images
(no extra pass over each minibatch). Its forward and backward pass costs about half the
compact network's (``benchmarks/train.py`` measures the whole loop). One grouped convolution
over both cameras computes the same but was no faster on CPU.

Images arrive from SB3 transposed to ``(C, H, W)``; scaled to [0, 1] for the NatureCNN and the
compact network (SB3's ``preprocess_obs``), raw 0..255 floats for the lean one.

:class:`FireTwinPolicy` is SB3's ``MultiInputActorCriticPolicy`` with one change of schedule,
not of maths: its calls without gradients (the action and value of every rollout step, on a
batch of ``n_envs`` observations) run on one torch thread, because waking a second thread
costs more than it saves on a batch that small; the update keeps the learner's threads.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from agent.rl.config import EXTRACTORS

__all__ = ["CompactExtractor", "FireTwinPolicy", "LeanExtractor", "policy_kwargs"]


class CompactExtractor(BaseFeaturesExtractor):
    """A small CNN per image key and an MLP on the vector keys, concatenated.

    Args:
        observation_space: The env's ``Dict`` space (images ``(C, H, W)`` after SB3's transpose).
        image_features: Width of each image branch's output.
        state_features: Width of the vector branch's output.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        image_features: int = 128,
        state_features: int = 64,
    ) -> None:
        shapes = {k: tuple(s.shape or ()) for k, s in observation_space.spaces.items()}
        image_keys = [k for k, shape in shapes.items() if len(shape) == 3]
        vector_keys = [k for k, shape in shapes.items() if len(shape) == 1]
        total = image_features * len(image_keys) + (state_features if vector_keys else 0)
        super().__init__(observation_space, features_dim=total)
        self._image_keys = image_keys
        self._vector_keys = vector_keys
        branches: dict[str, nn.Module] = {}
        for key in image_keys:
            c, h, w = shapes[key]
            cnn = nn.Sequential(*self._conv_layers(c), nn.Flatten())
            with torch.no_grad():
                n_flat = int(cnn(torch.zeros(1, c, h, w)).shape[1])
            branches[key] = nn.Sequential(cnn, nn.Linear(n_flat, image_features), nn.ReLU())
        if vector_keys:
            n_vec = sum(int(shapes[k][0]) for k in vector_keys)
            branches["_vector"] = nn.Sequential(nn.Linear(n_vec, state_features), nn.ReLU())
        self.branches = nn.ModuleDict(branches)

    def _conv_layers(self, channels: int) -> list[nn.Module]:
        """The convolution stack of one camera: 16-32-32 filters of 8/4/3 px, strides 4/2/2."""
        return [
            nn.Conv2d(channels, 16, kernel_size=8, stride=4),
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=4, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2),
            nn.ReLU(),
        ]

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        """Concatenated features, ``(batch, features_dim)``."""
        parts = [self.branches[k](observations[k]) for k in self._image_keys]
        if self._vector_keys:
            vec = torch.cat([observations[k].float() for k in self._vector_keys], dim=1)
            parts.append(self.branches["_vector"](vec))
        return torch.cat(parts, dim=1)


class LeanExtractor(CompactExtractor):
    """A lean CNN per camera image and an MLP on the state, concatenated.

    Per camera: 16 filters of 4 x 4 at stride 4 (non-overlapping patches), 32 of 3 x 3 at
    stride 2, 32 of 3 x 3 at stride 2 (ReLU after each), a linear layer to
    ``image_features``; the state through a ``state_features``-wide layer. Takes raw 0..255
    images (``normalize_images=False``): the 1/255 scaling is folded into the first layer's
    initial weights, so no pass over the batch is spent on it.

    Args:
        observation_space: The env's ``Dict`` space (images ``(C, H, W)`` after SB3's
            transpose).
        image_features: Width of each camera's output.
        state_features: Width of the vector branch's output.
    """

    def _conv_layers(self, channels: int) -> list[nn.Module]:
        """16 filters of 4 x 4 at stride 4 (1/255 folded in), then 32 and 32 of 3 x 3 at 2."""
        first = nn.Conv2d(channels, 16, kernel_size=4, stride=4)
        with torch.no_grad():  # raw 0..255 input: fold the 1/255 scaling in
            first.weight.mul_(1.0 / 255.0)
        return [
            first,
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2),
            nn.ReLU(),
        ]


@contextlib.contextmanager
def _inference_threads(n: int) -> Iterator[None]:
    """At most ``n`` torch threads inside, when no gradient is being recorded."""
    before = torch.get_num_threads()
    if torch.is_grad_enabled() or before <= n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class FireTwinPolicy(MultiInputActorCriticPolicy):
    """``MultiInputActorCriticPolicy`` whose gradient-free calls run on one torch thread.

    The results are SB3's; only the thread count of the rollout's small forward passes
    (``forward``, ``predict_values``, ``_predict`` under ``torch.no_grad``) changes.
    """

    #: Torch threads of the gradient-free calls.
    inference_threads = 1

    def forward(self, obs: Any, deterministic: bool = False) -> Any:
        """SB3's forward (actions, values, log-probabilities) on ``inference_threads``."""
        with _inference_threads(self.inference_threads):
            return super().forward(obs, deterministic)

    def predict_values(self, obs: Any) -> torch.Tensor:
        """SB3's value estimate on ``inference_threads``."""
        with _inference_threads(self.inference_threads):
            return super().predict_values(obs)

    def _predict(self, observation: Any, deterministic: bool = False) -> torch.Tensor:
        with _inference_threads(self.inference_threads):
            return super()._predict(observation, deterministic)


def policy_kwargs(extractor: str) -> dict[str, Any]:
    """``policy_kwargs`` for SB3's ``MultiInputPolicy`` with the named feature extractor.

    Args:
        extractor: ``"nature"`` (SB3's ``CombinedExtractor`` with NatureCNN), ``"compact"``
            (:class:`CompactExtractor`) or ``"lean"`` (:class:`LeanExtractor`).

    Returns:
        The keyword arguments (empty for ``"nature"``).

    Raises:
        ValueError: For an unknown name.
    """
    if extractor == "nature":
        return {}
    if extractor == "compact":
        return {"features_extractor_class": CompactExtractor}
    if extractor == "lean":
        return {"features_extractor_class": LeanExtractor, "normalize_images": False}
    raise ValueError(f"unknown feature extractor {extractor!r}; choose one of {EXTRACTORS}")
