"""PECAN's first restarts trained side by side as one stacked model, with hand-written gradients.

Why: PECAN's networks are tiny (SPEC §2: 64- and 16-wide layers, 16 training demos in the paper's
protocol), so a training step is not arithmetic but the fixed cost of each tensor operation, and
autograd adds a graph node, a saved tensor and a dispatch for each. Here the `n_restarts`
initialisations live in stacked tensors (restart r's layer weights are `weight[r]`), one batched
matrix product serves every restart, and the gradients are written out layer by layer (the
chain rule of these fixed networks) instead of being recorded and replayed. A step of two
restarts costs under half of two autograd steps: the default's training on 16 driving demos took
2.2 s CPU through autograd and takes 0.94 s here (`benchmarks/bench_train_speed.py`, one core).

What it computes is what `pecan.training` computes for a full-batch step of the default loop:
the reconstruction, label cross-entropy and latent-interpolation terms with their weights, the
straight-through Gumbel task latent, and Adam with its plateau schedule (`pecan.stack.Plateau`)
run for each restart on its own (its own learning-rate cuts and stop). Each restart draws its
randomness from its own generator in the order the per-restart loop draws it (Gumbel noise,
interpolation pairs, mixing weights), so a restart starts from the same weights and sees the
same draws as there; only the float rounding of batched products differs, so the weights agree
to rounding at first and drift apart over training like any two float orders. `supports(...)`
says which configurations this path covers; `train_pecan` uses the per-restart loop otherwise
(minibatches, the measured-style term, a whitened input, other activations).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
from torch import nn

from .network import PecanNet, one_hot
from .stack import Plateau, PlateauSchedule

_ACTIVATIONS = (nn.ReLU, nn.Tanh)


def _linears(seq: nn.Sequential) -> tuple[list[nn.Linear], list[type]]:
    """The Linear layers of an `mlp` and the activation type after each hidden one."""
    layers = list(seq)
    return [m for m in layers if isinstance(m, nn.Linear)], [type(m) for m in layers if not isinstance(m, nn.Linear)]


def supports(net: PecanNet) -> bool:
    """Whether `net`'s layout is one this path differentiates: plain encoders and decoder of
    Linear layers with ReLU or Tanh between them (no input projection)."""
    if net.input_projection is not None:
        return False
    for seq in (net.task_encoder, net.style_encoder, net.decoder):
        linears, acts = _linears(seq)
        if len(linears) != len(acts) + 1 or any(a not in _ACTIVATIONS for a in acts):
            return False
        if any(isinstance(m, nn.ReLU) and m.inplace for m in seq):
            return False
    return True


class _StackedMLP:
    """One `mlp` of every restart: weights (R, in, out) and biases (R, 1, out), with each
    restart's gradient buffers alongside (written in place every step, so the per-restart views
    the optimisers hold stay valid)."""

    def __init__(self, seqs: Sequence[nn.Sequential]) -> None:
        per_restart = [_linears(seq) for seq in seqs]
        self.relu = [a is nn.ReLU for a in per_restart[0][1]]
        with torch.no_grad():
            self.weights = [torch.stack([lin[k].weight.t() for lin, _ in per_restart]).contiguous()
                            for k in range(len(per_restart[0][0]))]
            self.biases = [torch.stack([lin[k].bias for lin, _ in per_restart])[:, None, :].contiguous()
                           for k in range(len(per_restart[0][0]))]
        self.weight_grads = [torch.zeros_like(w) for w in self.weights]
        self.bias_grads = [torch.zeros_like(b) for b in self.biases]

    def params(self) -> list[torch.Tensor]:
        return [t for pair in zip(self.weights, self.biases) for t in pair]

    def grads(self) -> list[torch.Tensor]:
        return [t for pair in zip(self.weight_grads, self.bias_grads) for t in pair]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Output (R, N, out) and the input of every layer (for the backward pass); x is (R, N, in)."""
        inputs = []
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            inputs.append(x)
            x = torch.baddbmm(b, x, w)
            if k < last:
                x = torch.relu(x) if self.relu[k] else torch.tanh(x)
        return x, inputs

    def backward(self, grad: torch.Tensor, inputs: list[torch.Tensor], need_input_grad: bool) -> torch.Tensor | None:
        """Write the weight and bias gradients of d(loss)/d(output) = grad; return the gradient
        with respect to the input if asked."""
        for k in range(len(self.weights) - 1, -1, -1):
            a = inputs[k]
            torch.bmm(a.transpose(1, 2), grad, out=self.weight_grads[k])
            torch.sum(grad, dim=1, keepdim=True, out=self.bias_grads[k])
            if k == 0 and not need_input_grad:
                return None
            grad = torch.bmm(grad, self.weights[k].transpose(1, 2))
            if k > 0:  # through the activation that made this layer's input
                grad = (torch.ops.aten.threshold_backward(grad, a, 0) if self.relu[k - 1]
                        else torch.ops.aten.tanh_backward(grad, a))
        return grad

    def write_back(self, seqs: Sequence[nn.Sequential]) -> None:
        """Copy restart r's trained weights into seqs[r]."""
        with torch.no_grad():
            for r, seq in enumerate(seqs):
                for k, lin in enumerate(_linears(seq)[0]):
                    lin.weight.copy_(self.weights[k][r].t())
                    lin.bias.copy_(self.biases[k][r, 0])


class StackedPecan:
    """The restarts' four networks as stacked tensors (`_StackedMLP`; the classifier as a
    one-layer one)."""

    def __init__(self, nets: Sequence[PecanNet]) -> None:
        self.n = len(nets)
        self.n_tasks = nets[0].n_tasks
        self.task = _StackedMLP([net.task_encoder for net in nets])
        self.style = _StackedMLP([net.style_encoder for net in nets])
        self.decoder = _StackedMLP([net.decoder for net in nets])
        self.classifier = _StackedMLP([nn.Sequential(net.classifier) for net in nets])
        self.parts = (self.task, self.style, self.decoder, self.classifier)

    def restart_params(self, r: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Restart r's parameters and gradient buffers (views into the stacks), in one order."""
        params = [p[r] for part in self.parts for p in part.params()]
        grads = [g[r] for part in self.parts for g in part.grads()]
        return params, grads

    def write_back(self, nets: Sequence[PecanNet]) -> None:
        self.task.write_back([net.task_encoder for net in nets])
        self.style.write_back([net.style_encoder for net in nets])
        self.decoder.write_back([net.decoder for net in nets])
        self.classifier.write_back([nn.Sequential(net.classifier) for net in nets])


class FullBatchObjective:
    """PECAN's full-batch training loss for stacked restarts, with its gradient.

    x: (N, F) features; x_style: (N, F') the style encoder's input; labels: (N,) -1 or the class;
    weights: (N, F) reconstruction weights or None; pairs: the interpolation term's candidate
    (i, j) pairs or None (term off). recon/ce/interp weights, the Gumbel temperature and the
    interpolation samples per step as in `PecanConfig`."""

    def __init__(self, x: torch.Tensor, x_style: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor | None,
                 pairs: tuple[torch.Tensor, torch.Tensor] | None, n_classes: int, recon_weight: float,
                 ce_weight: float, interp_weight: float, interp_samples: int, temperature: float,
                 use_labels: bool) -> None:
        self.x, self.x_style, self.weights = x, x_style, weights
        self.n = x.shape[0]
        self.recon_weight, self.ce_weight, self.interp_weight = recon_weight, ce_weight, interp_weight
        self.temperature = temperature
        self.pairs = pairs if interp_weight > 0 and pairs is not None and len(pairs[0]) > 0 else None
        self.samples = interp_samples if self.pairs is not None else 0
        self.lab_rows = torch.nonzero(labels >= 0).flatten()
        self.use_ce = bool(len(self.lab_rows)) and use_labels and ce_weight > 0
        n_lab = max(len(self.lab_rows), 1)
        self.lab_targets = torch.nn.functional.one_hot(labels[self.lab_rows], n_classes).to(x.dtype)
        self.lab_scale = 1.0 / n_lab
        n_feat = x.numel()
        self.recon_scale = 2.0 * recon_weight / n_feat
        self.mean_recon = 1.0 / n_feat
        self.mean_interp = 1.0 / max(self.samples * x.shape[1], 1)
        self.interp_scale = 2.0 * interp_weight * self.mean_interp
        self._stacked_for = 0

    def __call__(self, model: StackedPecan, generators: Sequence[torch.Generator],
                 train_task: bool = True) -> torch.Tensor:
        """One step's per-restart loss (R,), the gradients written into `model`'s buffers (the
        task encoder's only if `train_task`)."""
        r_count, n, n_tasks = model.n, self.n, model.n_tasks
        x, xs = self.x, self.x_style
        if self._stacked_for != r_count:  # the inputs seen by every restart, and row offsets
            self._stacked_for = r_count
            self._x_r, self._xs_r = x.expand(r_count, *x.shape), xs.expand(r_count, *xs.shape)
            self._offsets = torch.arange(r_count).repeat_interleave(self.samples) * n
        x_r, xs_r = self._x_r, self._xs_r
        logits, task_inputs = model.task.forward(x_r)
        z_pre, style_inputs = model.style.forward(xs_r)
        z = torch.tanh(z_pre)
        # straight-through Gumbel-softmax; each restart draws from its own generator, in the
        # per-restart loop's order: the noise, then the interpolation pairs and mixing weights
        draws_u, picks, lams = [], [], []
        for g in generators:
            draws_u.append(torch.rand((n, n_tasks), generator=g, dtype=x.dtype))
            if self.samples:
                picks.append(torch.randint(len(self.pairs[0]), (self.samples,), generator=g))
                lams.append(torch.rand((self.samples, 1), generator=g))
        u = torch.stack(draws_u).clamp_(1e-10, 1.0 - 1e-7)
        noisy = logits - torch.log(-torch.log(u))
        soft = torch.softmax(noisy if self.temperature == 1.0 else noisy / self.temperature, dim=-1)
        hard = one_hot(soft.argmax(dim=-1), n_tasks, x.dtype)
        dec_in = torch.cat([hard, z], dim=-1)
        if self.samples:
            # rows gathered by index_select on flat (restart, row) indices: the same rows as
            # advanced indexing, in a fraction of its time on these sizes
            first, second = self.pairs
            pick = torch.cat(picks)  # (R * S,): restart r's draws at r * S
            shape = (r_count, self.samples, -1)
            lam = torch.cat(lams).view(shape)
            i, j = first.index_select(0, pick), second.index_select(0, pick)
            i_all, j_all = i + self._offsets, j + self._offsets  # rows of the (R * N) stack
            keep = 1 - lam
            z_flat = z.reshape(r_count * n, -1)
            zmix = keep * z_flat.index_select(0, i_all).view(shape) + lam * z_flat.index_select(0, j_all).view(shape)
            onehot_i = one_hot(logits.argmax(dim=-1).reshape(-1).index_select(0, i_all), n_tasks, x.dtype).view(shape)
            target = keep * x.index_select(0, i).view(shape) + lam * x.index_select(0, j).view(shape)
            dec_in = torch.cat([dec_in, torch.cat([onehot_i, zmix], dim=-1)], dim=1)
        out, dec_inputs = model.decoder.forward(dec_in)

        diff = out[:, :n] - x
        wdiff = diff if self.weights is None else diff * self.weights
        recon = (wdiff * diff).sum(dim=(1, 2)) * self.mean_recon
        loss = recon if self.recon_weight == 1.0 else self.recon_weight * recon
        grad_out = wdiff * self.recon_scale
        if self.samples:
            diff_mix = out[:, n:] - target
            wmix = diff_mix if self.weights is None else diff_mix * self.weights.index_select(0, i).view_as(diff_mix)
            interp = (wmix * diff_mix).sum(dim=(1, 2)) * self.mean_interp
            loss = loss + (interp if self.interp_weight == 1.0 else self.interp_weight * interp)
            grad_out = torch.cat([grad_out, wmix * self.interp_scale], dim=1)
        grad_in = model.decoder.backward(grad_out, dec_inputs, need_input_grad=True)
        grad_z = grad_in[:, :n, n_tasks:]
        grad_hard = grad_in[:, :n, :n_tasks]

        if self.use_ce:
            z_lab = z[:, self.lab_rows]
            class_logits, class_inputs = model.classifier.forward(z_lab)
            log_p = torch.log_softmax(class_logits, dim=-1)
            ce = -(log_p * self.lab_targets).sum(dim=(1, 2)) * self.lab_scale
            loss = loss + (ce if self.ce_weight == 1.0 else self.ce_weight * ce)
            grad_logits = (log_p.exp() - self.lab_targets) * (self.lab_scale * self.ce_weight)
            grad_z_lab = model.classifier.backward(grad_logits, class_inputs, need_input_grad=True)
            grad_z = grad_z.index_add(1, self.lab_rows, grad_z_lab)
        else:
            for g in model.classifier.grads():
                g.zero_()
        model.style.backward(torch.ops.aten.tanh_backward(grad_z, z), style_inputs, need_input_grad=False)
        if train_task:
            grad_noisy = torch.ops.aten._softmax_backward_data(grad_hard, soft, -1, soft.dtype)
            if self.temperature != 1.0:
                grad_noisy = grad_noisy / self.temperature
            model.task.backward(grad_noisy, task_inputs, need_input_grad=False)
        return loss


class _SideBySideAdam:
    """Adam (torch's defaults, torch's fused CPU kernel as `pecan.stack.LeanAdam` calls it) for
    every restart's parameters: while every restart runs at one learning rate, one kernel call
    on the stacked tensors; once their rates or stops differ, one call per running restart on
    its views. Adam is elementwise, so the two give each restart the same update."""

    def __init__(self, model: StackedPecan, lr: float, train_task: bool = True) -> None:
        parts = model.parts if train_task else [part for part in model.parts if part is not model.task]
        self.params = [p for part in parts for p in part.params()]
        self.grads = [g for part in parts for g in part.grads()]
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]
        self.counts = torch.zeros((model.n, len(self.params)))  # steps taken, per restart and tensor
        self.lrs = [float(lr)] * model.n
        self.n = model.n
        self.together = True

    def _call(self, params: list, grads: list, avg: list, avg_sq: list, steps: list, lr: float) -> None:
        torch._fused_adam_(params, grads, avg, avg_sq, [], steps, amsgrad=False, lr=lr, beta1=0.9, beta2=0.999,
                           weight_decay=0.0, eps=1e-8, maximize=False, grad_scale=None, found_inf=None)

    def step(self, running: Sequence[int]) -> None:
        """One update of the running restarts (the others keep their weights and step counts)."""
        if self.together and len(running) == self.n and len(set(self.lrs)) == 1:
            self.counts.add_(1)
            self._call(self.params, self.grads, self.exp_avg, self.exp_avg_sq, list(self.counts[0].unbind()),
                       self.lrs[0])
            return
        if self.together:  # from now on restart by restart, on views made once
            self.together = False
            self.views = [([p[r] for p in self.params], [g[r] for g in self.grads], [m[r] for m in self.exp_avg],
                           [v[r] for v in self.exp_avg_sq], list(self.counts[r].unbind())) for r in range(self.n)]
        for r in running:
            self.counts[r].add_(1)
            self._call(*self.views[r], self.lrs[r])


def fit_side_by_side(
    nets: Sequence[PecanNet],
    generators: Sequence[torch.Generator],
    objective: FullBatchObjective,
    schedule: PlateauSchedule,
    report: Callable[[float], None] | None = None,
    train_task: bool = True,
) -> list[int]:
    """Train `nets` (restart r with generators[r]) side by side until each one's plateau stops
    it, then write the trained weights back into them; returns each restart's epoch count.
    A restart that stops (its plateau, or a non-finite loss) is frozen while the others go on.
    `report(loss)` is called once per running restart per epoch. `train_task=False` holds the
    task encoders where they are (the group challenger of `pecan.training`)."""
    model = StackedPecan(nets)
    adam = _SideBySideAdam(model, schedule.lr, train_task)
    plateaus = [Plateau(schedule) for _ in nets]
    steps = [0] * model.n
    running = list(range(model.n))
    with torch.no_grad():
        for step in range(1, schedule.max_steps + 1):
            losses = objective(model, generators, train_task).tolist()
            adam.step(running)  # as `plateau_descent`: the step is taken, then the verdict heard
            still = []
            for r in running:
                steps[r] = step
                if report is not None and math.isfinite(losses[r]):
                    report(losses[r])
                verdict = plateaus[r].update(step, losses[r])
                if verdict == Plateau.DROP:
                    adam.lrs[r] *= schedule.lr_decay
                if verdict != Plateau.STOP:
                    still.append(r)
            running = still
            if not running:
                break
    model.write_back(nets)
    return steps
