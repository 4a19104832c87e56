"""The PECAN networks (SPEC §2) as one torch module: task encoder, style encoder, decoder, classifier.

- task encoder psi_tau: features -> task logits; during training the latent is a straight-through
  Gumbel-softmax sample (hard one-hot forward, soft gradient backward); at inference the argmax.
- style encoder psi_theta: features -> tanh -> z_style in [-1, 1]^d (the canonical space).
- decoder phi: concat(one-hot task, z_style) -> features.
- classifier Delta: one linear layer z_style -> label-class logits (softmax inside the CE loss).

Weights are initialised from an explicit `torch.Generator` (never torch's global RNG).
"""

from __future__ import annotations

import math

import numpy as np

import torch
from torch import nn
from torch.nn import functional as F

_ACT = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


def mlp(sizes: list[int], activation: "str | tuple[str, ...]") -> nn.Sequential:
    """Fully connected layers with `activation` between them and none after the last; a tuple
    gives each hidden layer its own (one entry per hidden layer)."""
    layers: list[nn.Module] = []
    acts = (activation,) * (len(sizes) - 2) if isinstance(activation, str) else tuple(activation)
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(_ACT[acts[i]]())
    return nn.Sequential(*layers)


def run_mlp(seq: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """`seq(x)`: each layer's operation in turn, without the module-call machinery (hooks, ~30 µs
    a call, a tenth of a training step of these tiny networks) and, for the layer types `mlp`
    builds, without their Python `forward` and attribute lookups (a few µs a layer, ~3 % of a
    step). The same ATen operations on the same tensors, so the same numbers; forward hooks
    registered on the layers are not run."""
    for layer in seq._modules.values():
        kind = type(layer)
        if kind is nn.Linear:
            params = layer._parameters
            x = F.linear(x, params["weight"], params["bias"])
        elif kind is nn.ReLU and not layer.inplace:
            x = torch.relu(x)
        elif kind is nn.Tanh:
            x = torch.tanh(x)
        else:
            x = layer.forward(x)
    return x


def init_linear_layers(module: nn.Module, generator: torch.Generator) -> None:
    """Xavier-uniform weights, zero biases, drawn from `generator` (deterministic, no global RNG)."""
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Linear):
                fan_out, fan_in = layer.weight.shape
                bound = math.sqrt(6.0 / (fan_in + fan_out))
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.zero_()


def init_classifier(
    classifier: nn.Linear, mode: str, generator: torch.Generator, scale: float = 1.0,
    corners: np.ndarray | None = None,
) -> None:
    """Initialise the label classifier: "corners" (class c's weights = its declared corner
    `corners[c]`, (n_classes, d) entries ±1; without declared corners, "random" as in the paper),
    "zero", "random" (Xavier-uniform); the weights are then multiplied by `scale`."""
    n_classes, d = classifier.weight.shape
    if mode == "corners" and corners is None:
        mode = "random"
    with torch.no_grad():
        classifier.bias.zero_()
        if mode == "corners":
            classifier.weight.copy_(torch.as_tensor(np.asarray(corners), dtype=classifier.weight.dtype))
        elif mode == "zero":
            classifier.weight.zero_()
        elif mode == "random":
            bound = math.sqrt(6.0 / (n_classes + d))
            classifier.weight.uniform_(-bound, bound, generator=generator)
        else:
            raise ValueError(f"unknown classifier init {mode!r}")
        classifier.weight.mul_(scale)


_EYES: dict[tuple[int, torch.dtype], torch.Tensor] = {}


def one_hot(index: torch.Tensor, n: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Rows of the n x n identity picked by `index`: `F.one_hot(index, n).to(dtype)` in one
    indexing operation instead of two (a training step makes several; the values are exact 0/1)."""
    eye = _EYES.get((n, dtype))
    if eye is None:
        eye = _EYES[(n, dtype)] = torch.eye(n, dtype=dtype)
    if index.dim() == 1:
        return eye.index_select(0, index)
    return eye.index_select(0, index.reshape(-1)).reshape(*index.shape, n)  # a copy, never a view of the cache


def gumbel_straight_through(
    logits: torch.Tensor, temperature: float, generator: torch.Generator
) -> torch.Tensor:
    """Hard one-hot sample of softmax((logits + Gumbel noise) / temperature), soft gradient.
    A temperature of 1 skips the division (the same numbers, one operation less each way)."""
    u = torch.rand(logits.shape, generator=generator, dtype=logits.dtype).clamp_(1e-10, 1.0 - 1e-7)
    noisy = logits - torch.log(-torch.log(u))
    soft = torch.softmax(noisy if temperature == 1.0 else noisy / temperature, dim=-1)
    hard = one_hot(soft.argmax(dim=-1), logits.shape[-1], soft.dtype)
    return hard - soft.detach() + soft


class PecanNet(nn.Module):
    """The four PECAN networks; sizes come from the config and the data."""

    def __init__(
        self,
        n_features: int,
        n_tasks: int,
        style_dim: int,
        n_classes: int,
        encoder_hidden: tuple[int, ...],
        decoder_hidden: tuple[int, ...],
        activation: str,
        n_encoder_inputs: int | None = None,
        n_style_inputs: int | None = None,
        task_activations: tuple[str, ...] | None = None,
    ) -> None:
        super().__init__()
        self.n_tasks = n_tasks
        n_in = n_features if n_encoder_inputs is None else n_encoder_inputs
        # Fixed (not trained) projection of the features the encoders see; identity if absent.
        if n_encoder_inputs is not None:
            self.register_buffer("input_projection", torch.zeros(n_features, n_in))
        else:
            self.input_projection = None
        self.task_encoder = mlp([n_in, *encoder_hidden, n_tasks], task_activations or activation)
        # the style encoder may see a wider input (pooled and cluster-standardised features)
        self.style_encoder = mlp([n_in if n_style_inputs is None else n_style_inputs, *encoder_hidden, style_dim],
                                 activation)
        self.style_input_width = n_style_inputs
        self.decoder = mlp([n_tasks + style_dim, *decoder_hidden, n_features], activation)
        self.classifier = nn.Linear(style_dim, n_classes)

    def encoder_input(self, x: torch.Tensor) -> torch.Tensor:
        return x if self.input_projection is None else x @ self.input_projection

    def task_logits(self, x: torch.Tensor) -> torch.Tensor:
        return run_mlp(self.task_encoder, self.encoder_input(x))

    def style(self, x: torch.Tensor) -> torch.Tensor:
        if self.style_input_width is not None:  # already the style encoder's own input
            return torch.tanh(run_mlp(self.style_encoder, x))
        return torch.tanh(run_mlp(self.style_encoder, self.encoder_input(x)))

    def task_onehot(self, x: torch.Tensor) -> torch.Tensor:
        """Deterministic hard one-hot of the most likely task (inference)."""
        idx = self.task_logits(x).argmax(dim=-1)
        return one_hot(idx, self.n_tasks, x.dtype)

    def decode(self, z_task: torch.Tensor, z_style: torch.Tensor) -> torch.Tensor:
        return run_mlp(self.decoder, torch.cat([z_task, z_style], dim=-1))
