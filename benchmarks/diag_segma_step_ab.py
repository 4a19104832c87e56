"""SeGMA's training step before and after the issue 35 item 6 speed work, alternated in one process.

    git show 93fa271:pecan/baselines/cramer_wold.py > /tmp/old_cramer_wold.py
    SDL_VIDEODRIVER=offscreen taskset -c 0 .venv/bin/python benchmarks/diag_segma_step_ab.py \
        --old /tmp/old_cramer_wold.py [--envs platforms,polynomial-4,polynomial-5] [--blocks 40]

On a shared machine CPU seconds per training move by a third with the load, so the two versions
are timed here side by side: per env (the benchmark's training selection of run 0, SeGMA's default
config), two networks from the same initialisation take blocks of 50 Adam steps in turn, one with
the loss as 93fa271 computed it (its `cramer_wold.py`, loaded from `--old`, and its per-step label
mask; the encoder, decoder and cross-entropy are today's code, unchanged since), one with today's
(`CramerWold` and `labelled_rows` made once). Prints the best and median ms a step of each and
whether the two networks' weights are still equal bit for bit after all blocks.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="pecan/baselines/cramer_wold.py of 93fa271")
    parser.add_argument("--envs", default="platforms,polynomial-4,polynomial-5")
    parser.add_argument("--blocks", type=int, default=40, help="blocks of 50 steps per version")
    args = parser.parse_args()

    import torch
    from torch.nn import functional as F

    from pecan.baselines.cramer_wold import CramerWold
    from pecan.baselines.segma import SegmaConfig, _SegmaNet, cw_minibatch, labelled_rows
    from pecan.codec import TrajectoryCodec
    from pecan.methods import get_method
    from pecan.network import run_mlp
    from pecan.stack import LeanAdam, default_init, descend
    from study.benchmark.envs import get_env
    from study.benchmark.runner import training_selection

    spec = importlib.util.spec_from_file_location("old_cramer_wold", args.old)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {args.old}")
    old_cw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old_cw)
    warnings.simplefilter("ignore")
    torch.set_num_threads(1)

    def old_loss(net: _SegmaNet, x: torch.Tensor, labels: torch.Tensor, cfg: SegmaConfig,
                 cw_rows: torch.Tensor | None) -> torch.Tensor:
        z = run_mlp(net.encoder, x)
        sq = (run_mlp(net.decoder, z) - x) ** 2
        loss = sq.sum(1).mean() if cfg.recon_sum else sq.mean()
        if cfg.cw_weight:
            cw = (old_cw.cramer_wold_sq(z, net.means) if cw_rows is None
                  else old_cw.cramer_wold_sq_sampled(z[cw_rows], net.means, len(z)))
            loss = loss + cfg.cw_weight * torch.log(cw)
        mask = labels >= 0
        if cfg.ce_weight and mask.any():
            loss = loss + cfg.ce_weight * F.cross_entropy(net.logits(z[mask]), labels[mask])
        return loss

    for env_name in args.envs.split(","):
        env = get_env(env_name)
        data = env.load()
        sel = training_selection(env, data, 0, label_mode=get_method("segma").selection)
        trajs, labels = data.trajectories[sel.indices], torch.as_tensor(data.task_ids[sel.indices])
        cfg = SegmaConfig(n_tasks=data.n_tasks, style_dim=data.style_dim)
        codec = TrajectoryCodec.fit(trajs, cfg.n_steps, "states", "dim")
        x = torch.from_numpy(codec.features(trajs))
        full = (CramerWold(len(x), cfg.style_dim), labelled_rows(labels))
        losses = {"old": lambda net, gen: old_loss(net, x, labels, cfg, cw_minibatch(len(x), cfg.cw_batch, gen)),
                  "new": lambda net, gen: net.loss(x, labels, cfg, cw_minibatch(len(x), cfg.cw_batch, gen), *full)}
        state = {}
        for name in losses:
            net, gen = _SegmaNet(cfg, codec.n_features), torch.Generator().manual_seed(0)
            default_init(net, gen)
            state[name] = (net, LeanAdam(net.parameters(), cfg.lr), gen)
        ms: dict[str, list[float]] = {name: [] for name in losses}
        for _ in range(args.blocks):
            for name, loss in losses.items():
                net, opt, gen = state[name]
                started = time.process_time()
                for _ in range(50):
                    value = loss(net, gen)
                    descend(opt, value)
                    float(value)
                ms[name].append((time.process_time() - started) * 1000 / 50)
        same = all(torch.equal(a, b) for a, b in zip(state["old"][0].parameters(), state["new"][0].parameters()))
        best = {name: min(v) for name, v in ms.items()}
        print(f"{env_name} ({len(x)} demos): ms a step, best of {args.blocks} blocks: before {best['old']:.3f}, "
              f"after {best['new']:.3f} ({1 - best['new'] / best['old']:.1%} less); medians "
              f"{statistics.median(ms['old']):.3f} / {statistics.median(ms['new']):.3f}; "
              f"weights equal after {50 * args.blocks} steps: {same}", flush=True)


if __name__ == "__main__":
    main()
