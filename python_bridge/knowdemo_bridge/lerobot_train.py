"""Trains a small state-based LeRobot policy (ACT or diffusion) on CPU on a ``knowdemo export lerobot``
folder (v3.0) and saves it as lerobot's training does (``OUT/pretrained_model``: ``config.json``,
``model.safetensors``, the pre-/post-processor files), for ``knowdemo evaluate --policy lerobot:PATH``.
Runs in the train venv (scripts/setup-train); scripts/train-eval calls it.

The loop is lerobot's own pieces: ``LeRobotDataset`` with the policy's ``delta_timestamps``
(``resolve_delta_timestamps``), ``make_pre_post_processors`` with the dataset's statistics, the policy's
``forward`` loss and its optimiser preset (AdamW) at ``--lr``, over the dataset's items read once into memory
and shuffled every epoch; the inputs are ``observation.state`` and
``observation.environment_state`` (plus ``observation.images.front`` with ``--images``), the output
``action``. Features that hardly vary in the data (an object that never moves, a quaternion component that
stays 0) would turn simulation noise into huge normalised inputs, so their spread in the statistics is
raised to at least ``--min-spread`` (std for mean/std normalisation, max - min for min/max).

Seeded (``--seed``: the initial weights, the batch order, the VAE's and diffusion's noise); one JSON line
reports ``checkpoint``, ``policy``, ``steps``, ``train_s``, ``first_loss``, ``final_loss`` and
``frames``. ``OUT/train.json`` holds the same. Exit status 2 for bad input (no dataset, no
environment state), 1 on faults.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path


class InputError(Exception):
    """The dataset or the arguments cannot be trained on."""


def _policy_config(args, input_features, output_features):
    if args.policy == "act":
        from lerobot.policies.act.configuration_act import ACTConfig

        return ACTConfig(
            input_features=input_features,
            output_features=output_features,
            device="cpu",
            chunk_size=args.chunk_size,
            n_action_steps=args.n_action_steps,
            dim_model=args.dim_model,
            n_heads=4,
            dim_feedforward=4 * args.dim_model,
            n_encoder_layers=args.layers,
            n_decoder_layers=1,
            n_vae_encoder_layers=args.layers,
            latent_dim=16,
            dropout=0.1,
            kl_weight=10.0,
            optimizer_lr=args.lr,
            optimizer_lr_backbone=args.lr,
            push_to_hub=False,
        )
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    return DiffusionConfig(
        input_features=input_features,
        output_features=output_features,
        device="cpu",
        n_obs_steps=2,
        horizon=args.chunk_size,
        n_action_steps=args.n_action_steps,
        drop_n_last_frames=max(0, args.chunk_size - args.n_action_steps - 2 + 1),
        down_dims=(args.dim_model, 2 * args.dim_model),
        num_inference_steps=10,
        optimizer_lr=args.lr,
        push_to_hub=False,
    )


def widen_stats(stats: dict, keys, min_spread: float) -> dict:
    """``stats`` with the spread of ``keys`` raised to at least ``min_spread`` per entry (``std``; ``min``
    and ``max`` moved apart about their middle)."""
    import numpy as np

    out = {k: dict(v) for k, v in stats.items()}
    for key in keys:
        s = out.get(key)
        if not s:
            continue
        if "std" in s:
            s["std"] = np.maximum(np.asarray(s["std"], dtype=np.float64), min_spread)
        if "min" in s and "max" in s:
            lo, hi = np.asarray(s["min"], dtype=np.float64), np.asarray(s["max"], dtype=np.float64)
            mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, min_spread / 2)
            s["min"], s["max"] = mid - half, mid + half
    return out


def train(args) -> dict:
    import torch
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset)
    features = dataset_to_policy_features(meta.features)
    if "observation.environment_state" not in features:
        raise InputError(f"{args.dataset}: no observation.environment_state (export it with knowdemo export lerobot)")
    wanted = {"observation.state", "observation.environment_state"}
    if args.images:
        wanted |= {k for k, f in features.items() if f.type is FeatureType.VISUAL}
    input_features = {k: f for k, f in features.items() if k in wanted}
    output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
    config = _policy_config(args, input_features, output_features)
    stats = widen_stats(meta.stats, [k for k in input_features if not k.startswith("observation.images")] + ["action"],
                        args.min_spread)
    policy = get_policy_class(config.type)(config)
    policy.train()
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    dataset = LeRobotDataset(args.repo_id, root=args.dataset, delta_timestamps=resolve_delta_timestamps(config, meta))
    generator = torch.Generator().manual_seed(args.seed)
    # every item read once (the dataset is small; LeRobotDataset's per-item reads dominate a CPU step)
    keys = [*input_features, "action", "action_is_pad", "task"]
    items = [{k: v for k, v in dataset[i].items() if k in keys} for i in range(len(dataset))]
    optimizer = config.get_optimizer_preset().build(policy.parameters())
    losses = []
    step = 0
    t0 = time.perf_counter()
    while step < args.steps:
        order = torch.randperm(len(items), generator=generator).tolist()
        for start in range(0, len(order), args.batch_size):
            item = torch.utils.data.default_collate([items[i] for i in order[start : start + args.batch_size]])
            loss, _ = policy.forward(pre(item))
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
            optimizer.step()
            optimizer.zero_grad()
            losses.append(float(loss.item()))
            step += 1
            if args.log_every and step % args.log_every == 0:
                print(f"step {step}/{args.steps} loss {sum(losses[-args.log_every:]) / args.log_every:.4f}",
                      file=sys.stderr, flush=True)
            if step >= args.steps:
                break
    train_s = time.perf_counter() - t0
    out = Path(args.out) / "pretrained_model"
    out.mkdir(parents=True, exist_ok=True)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    tail = losses[-min(len(losses), 20):]
    report = {
        "checkpoint": str(out),
        "policy": config.type,
        "steps": step,
        "train_s": round(train_s, 2),
        "first_loss": losses[0] if losses else None,
        "final_loss": sum(tail) / len(tail) if tail else None,
        "frames": meta.total_frames,
        "episodes": meta.total_episodes,
    }
    with open(Path(args.out) / "train.json", "w") as f:
        json.dump({**report, "args": vars(args)}, f, indent=2)
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="the export's folder (LeRobotDataset v3.0)")
    p.add_argument("--repo-id", default="knowdemo/dataset")
    p.add_argument("--out", required=True, help="the training folder; the checkpoint is OUT/pretrained_model")
    p.add_argument("--policy", choices=["act", "diffusion"], default="act")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--chunk-size", type=int, default=10, help="actions predicted per inference (ACT) / horizon (diffusion)")
    p.add_argument("--n-action-steps", type=int, default=5, help="actions of a chunk applied before the next inference")
    p.add_argument("--dim-model", type=int, default=128)
    p.add_argument("--layers", type=int, default=2)
    p.add_argument("--min-spread", type=float, default=1e-2)
    p.add_argument("--images", action="store_true", help="also train on observation.images.*")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--log-every", type=int, default=0)
    args = p.parse_args(argv)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if not (Path(args.dataset) / "meta" / "info.json").is_file():
        print(f"error: {args.dataset}: no meta/info.json (a knowdemo export lerobot folder)", file=sys.stderr)
        return 2
    if args.steps < 1 or args.n_action_steps < 1 or args.n_action_steps > args.chunk_size:
        print("error: --steps >= 1 and 1 <= --n-action-steps <= --chunk-size", file=sys.stderr)
        return 2
    try:
        report = train(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
