"""The reference code's training loop (`PecanConfig(loop="reference")`, the `PecanConfig.paper`
preset): PECAN trained as VT-Collab/PECAN's `carlo_study/train_model.py` trains it.

Facts of that code this loop follows (SPEC §2 states them too):
- `torch.manual_seed(0)` right before the model is built; the model's `nn.Linear` constructors draw
  torch's default initialisation, then `apply(weights_init_)` redraws every weight Xavier-uniform
  (gain 1) and zeroes every bias, layer by layer in the order task encoder, style encoder,
  decoder, classifier;
- a `DataLoader(batch_size=8, shuffle=True)` over the demos: every epoch one new permutation,
  cut into batches of 8 (the last one shorter);
- every batch: loss = MSELoss(batch, decoder(task_encode(batch), style_encode(batch))), the task
  latent a hard `F.gumbel_softmax(tau=1)` sample, plus CrossEntropyLoss(classifier(
  style_encode(all labelled demos)), their labels); `torch.optim.Adam(lr=8e-4)`; 6000 epochs,
  no schedule, no early stopping.

Seed: `seed` plays the part of the 0 in `torch.manual_seed(0)`. Everything random is drawn from
one `torch.Generator` seeded with it, in the order the reference draws from torch's global
generator (on torch 2.x, whose `DataLoader` draws two 64-bit integers from it per epoch: the
iterator's base seed, then the `RandomSampler`'s seed of that epoch's permutation), so a given seed
gives the weights the reference code gives after `torch.manual_seed(seed)` on the same demos, in
the same order, on the same CPU (`tests/pecan/test_pecan_reference.py` checks it against a
transcription of the reference loop). Torch's global generator is neither used nor changed.
The labelled demos are taken in the order they appear in `trajectories`.
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .checkpoint import build_net
from .codec import ActionCodec
from .config import PecanConfig
from .model import PecanModel
from .network import PecanNet, one_hot
from .stack import PROGRESS_CALLS, ProgressFn, TrainingInfo, torch_threads


def reference_linears(net: PecanNet) -> list[nn.Linear]:
    """The network's linear layers in the reference model's construction order (task encoder,
    style encoder, decoder, classifier)."""
    return [m for part in (net.task_encoder, net.style_encoder, net.decoder, net.classifier)
            for m in part.modules() if isinstance(m, nn.Linear)]


def reference_init(net: PecanNet, generator: torch.Generator) -> PecanNet:
    """Initialise `net` as the reference's constructor does after `torch.manual_seed`: torch's
    default `nn.Linear` draws first (their values are overwritten, their draws move the stream),
    then Xavier-uniform weights (gain 1) and zero biases, from `generator`."""
    layers = reference_linears(net)
    with torch.no_grad():
        for layer in layers:  # what nn.Linear.reset_parameters draws
            nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
            bound = 1.0 / math.sqrt(layer.weight.shape[1]) if layer.weight.shape[1] > 0 else 0.0
            nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
        for layer in layers:  # the reference's weights_init_
            nn.init.xavier_uniform_(layer.weight, gain=1, generator=generator)
            nn.init.constant_(layer.bias, 0)
    return net


def gumbel_hard(logits: torch.Tensor, temperature: float, generator: torch.Generator) -> torch.Tensor:
    """`F.gumbel_softmax(logits, tau=temperature, hard=True)` with its noise drawn from `generator`
    (the same operations: exponential draws, -log, softmax, one-hot of the argmax, straight-through)."""
    gumbels = -torch.empty_like(logits).exponential_(generator=generator).log()
    soft = ((logits + gumbels) / temperature).softmax(-1)
    hard = one_hot(soft.argmax(-1), logits.shape[-1], soft.dtype)
    return hard - soft.detach() + soft


def epoch_permutation(n: int, generator: torch.Generator) -> torch.Tensor:
    """One epoch's order of the demos as torch 2.x's shuffling `DataLoader` draws it: the iterator's
    base seed, then the sampler's seed, both 64-bit integers from the global stream, and the
    permutation from a fresh generator seeded with the second."""
    torch.empty((), dtype=torch.int64).random_(generator=generator)  # _BaseDataLoaderIter._base_seed
    seed = int(torch.empty((), dtype=torch.int64).random_(generator=generator).item())
    return torch.randperm(n, generator=torch.Generator().manual_seed(seed))


def train_reference(
    trajectories: object,
    labels: np.ndarray,
    n_classes: int,
    cfg: PecanConfig,
    seed: int,
    progress: ProgressFn | None = None,
    method: str = "pecan",
) -> PecanModel:
    """Train with the reference loop (module docstring); `labels` checked by `train_pecan`
    (-1 = unlabelled). `cfg.max_steps` is the number of epochs."""
    started = time.perf_counter()
    codec = ActionCodec.fit(trajectories, int(cfg.seq_len or 31))
    x = torch.from_numpy(codec.features(trajectories))
    n = x.shape[0]
    y = torch.as_tensor(labels, dtype=torch.int64)
    lab_rows = torch.nonzero(y >= 0).flatten()
    x_lab, y_lab = x[lab_rows], y[lab_rows]
    use_ce = cfg.use_labels and cfg.ce_weight > 0 and len(lab_rows) > 0
    gen = torch.Generator().manual_seed(int(seed))
    net = reference_init(build_net(cfg, codec.n_features, n_classes), gen)
    every = max(1, cfg.max_steps // PROGRESS_CALLS)
    with torch_threads(cfg.num_threads):
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        loss = torch.zeros(())
        for epoch in range(1, cfg.max_steps + 1):
            for rows in epoch_permutation(n, gen).split(int(cfg.batch_size)):
                xb = x[rows]
                z_task = gumbel_hard(net.task_logits(xb), cfg.gumbel_temperature, gen)
                loss = cfg.recon_weight * F.mse_loss(net.decode(z_task, net.style(xb)), xb)
                if use_ce:
                    loss = loss + cfg.ce_weight * F.cross_entropy(net.classifier(net.style(x_lab)), y_lab)
                opt.zero_grad()
                loss.backward()
                opt.step()
            if progress is not None and epoch % every == 0:
                progress(epoch, cfg.max_steps, float(loss.detach()))
        with torch.no_grad():  # the final training loss without noise (argmax task latent)
            onehot = net.task_onehot(x)
            recon = F.mse_loss(net.decode(onehot, net.style(x)), x)
            ce = F.cross_entropy(net.classifier(net.style(x_lab)), y_lab) if use_ce else torch.zeros(())
            tasks = onehot.argmax(-1).numpy()
    net.zero_grad(set_to_none=True)
    if not math.isfinite(float(recon + ce)):  # the reference runs on; a NaN model is no result
        raise RuntimeError(f"the reference loop diverged (final loss {float(recon + ce)}); lower the learning rate")
    firsts = codec.first_states(trajectories)
    starts = np.stack([firsts[tasks == k].mean(axis=0) if np.any(tasks == k) else codec.start
                       for k in range(cfg.n_tasks)])
    final = float(cfg.recon_weight * recon + cfg.ce_weight * ce)
    if progress is not None:
        progress(cfg.max_steps, cfg.max_steps, final)
    info = TrainingInfo(steps=cfg.max_steps, final_loss=final, recon_loss=float(recon), ce_loss=float(ce),
                        restart=0, restart_losses=[final], seconds=time.perf_counter() - started)
    return PecanModel(net, cfg, codec, n_classes, method=method, info=info, task_starts=starts)
