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

from collections.abc import Sequence
from typing import Any, cast

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from agent.rl.config import EXTRACTORS
from agent.rl.threads import inference_threads, shared_pool

__all__ = [
    "SPLIT_MIN_BATCH",
    "CompactExtractor",
    "FireTwinPolicy",
    "LeanExtractor",
    "policy_kwargs",
]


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
        """Concatenated features, ``(batch, features_dim)``.

        With gradients recorded on the CPU with ``n >= 2`` torch threads and a batch of at
        least :data:`SPLIT_MIN_BATCH` (PPO's update), the batch is cut into ``n`` parts (of at
        least half that each) whose forward and backward passes run at once on one-thread
        workers (:class:`_PartsOnThreads`); otherwise in one piece here.
        """
        first = next(iter(observations.values()))
        n = min(torch.get_num_threads(), first.shape[0] // (SPLIT_MIN_BATCH // 2))
        if n > 1 and torch.is_grad_enabled() and first.device.type == "cpu":
            keys = list(observations)
            params = [p for p in self.parameters() if p.requires_grad]
            inputs = (observations[k] for k in keys)
            out = _PartsOnThreads.apply(self, keys, len(params), n, *params, *inputs)  # type: ignore[no-untyped-call]
            return cast(torch.Tensor, out)
        return self._features(observations)

    def _features(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.branches[k](observations[k]) for k in self._image_keys]
        if self._vector_keys:
            vec = torch.cat([observations[k].float() for k in self._vector_keys], dim=1)
            parts.append(self.branches["_vector"](vec))
        return torch.cat(parts, dim=1)


#: Smallest batch whose forward and backward passes are split over the learner's threads.
SPLIT_MIN_BATCH = 64


class _PartsOnThreads(torch.autograd.Function):
    """An extractor's forward and backward over ``n`` parts of the batch, one thread each.

    Forward: each worker builds the graph of its part (rows ``lo:hi``); the outputs are
    concatenated. Backward: each worker takes the gradient of its part's output with respect
    to the parameters, and the parts' gradients are summed here in part order. The result is
    the one-piece gradient up to float rounding, and the same bits on every run. On two cores
    two one-thread halves at once run these small convolutions faster than one piece on two
    OpenMP threads (``benchmarks/train.py`` measures the whole loop).
    """

    @staticmethod
    def forward(
        ctx: Any, module: CompactExtractor, keys: list[str], n_params: int, n: int, *tensors: Any
    ) -> torch.Tensor:
        params, inputs = tensors[:n_params], tensors[n_params:]
        batch = inputs[0].shape[0]
        bounds = [(batch * i // n, batch * (i + 1) // n) for i in range(n)]

        def run(bound: tuple[int, int]) -> torch.Tensor:
            lo, hi = bound
            with torch.enable_grad():
                return module._features({k: x[lo:hi] for k, x in zip(keys, inputs, strict=True)})

        outs = list(shared_pool(n).map(run, bounds))
        ctx.parts = (outs, params, bounds, n)
        return torch.cat([o.detach() for o in outs])

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[Any, ...]:
        outs, params, bounds, n = ctx.parts
        ctx.parts = None

        def run(i: int) -> Sequence[torch.Tensor | None]:
            lo, hi = bounds[i]
            return tuple(torch.autograd.grad(outs[i], params, grad[lo:hi], allow_unused=True))

        per_part = list(shared_pool(n).map(run, range(n)))
        total: list[torch.Tensor | None] = []
        for grads in zip(*per_part, strict=True):
            acc = None
            for g in grads:  # in part order: the same sum on every run
                if g is not None:
                    acc = g if acc is None else acc + g
            total.append(acc)
        n_inputs = len(ctx.needs_input_grad) - 4 - len(params)
        return (None, None, None, None, *total, *([None] * n_inputs))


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


class FireTwinPolicy(MultiInputActorCriticPolicy):
    """``MultiInputActorCriticPolicy`` whose gradient-free calls run on one torch thread.

    The results are SB3's; only the thread count of the rollout's small forward passes
    (``forward``, ``predict_values``, ``_predict`` under ``torch.no_grad``) changes, and
    SB3's default optimiser (Adam, ``eps=1e-5``) steps every parameter tensor in one
    ``foreach`` pass instead of a Python loop over them (torch picks that on CUDA only; on
    the CPU it is the same arithmetic, bit for bit, in a third less time).
    """

    #: Torch threads of the gradient-free calls.
    inference_threads = 1

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if kwargs.get("optimizer_kwargs") is None and (
            kwargs.get("optimizer_class", torch.optim.Adam) is torch.optim.Adam
        ):
            kwargs["optimizer_kwargs"] = {"eps": 1e-5, "foreach": True}
        super().__init__(*args, **kwargs)

    def forward(self, obs: Any, deterministic: bool = False) -> Any:
        """SB3's forward (actions, values, log-probabilities) on ``inference_threads``."""
        with inference_threads(self.inference_threads):
            return super().forward(obs, deterministic)

    def predict_values(self, obs: Any) -> torch.Tensor:
        """SB3's value estimate on ``inference_threads``."""
        with inference_threads(self.inference_threads):
            return super().predict_values(obs)

    def _predict(self, observation: Any, deterministic: bool = False) -> torch.Tensor:
        with inference_threads(self.inference_threads):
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
