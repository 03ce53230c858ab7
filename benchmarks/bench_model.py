"""Speed of the curve model: one training step (forward, losses, backward, AdamW) and the forward
pass alone, on one synthetic sample of V views (default 8 at 256 x 256), with the default
architecture (``ModelConfig()``: 64 queries, 6 decoder layers). Prints one JSON object.

    .venv/bin/python benchmarks/bench_model.py [--device cuda] [--views 8] [--size 256] [--repeat 3]

Times are medians over ``--repeat`` runs after one warm-up run, in milliseconds.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numpy as np
import torch

from wireframe100k.data import collate
from wireframe100k.model.config import LossConfig, ModelConfig
from wireframe100k.model.losses import CurveCriterion
from wireframe100k.model.network import build_model
from wireframe100k.model.synthetic import synthetic_sample
from wireframe100k.model.train import to_device


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--curves", type=int, default=12)
    ap.add_argument("--queries", type=int, default=64)
    ap.add_argument("--encoder", default="conv", choices=("conv", "vit"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads (default torch's)")
    ap.add_argument("--amp", action="store_true", help="bf16 autocast (CUDA)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    batch = to_device(collate([synthetic_sample(np.random.default_rng(0), args.views, args.size, args.curves)]), dev)
    cfg = ModelConfig(encoder=args.encoder, queries=args.queries)
    model = build_model(cfg, seed=0).to(dev)
    crit = CurveCriterion(LossConfig())
    gen = torch.Generator().manual_seed(0)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    amp = args.amp and dev.type == "cuda"

    def train_step():
        with torch.autocast("cuda", dtype=torch.bfloat16, enabled=amp):
            out = model(batch["images"], batch["depth"], batch["view_valid"])
            loss, _ = crit(model, out, batch, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    @torch.no_grad()
    def forward():
        with torch.autocast("cuda", dtype=torch.bfloat16, enabled=amp):
            out = model(batch["images"], batch["depth"], batch["view_valid"])
            model.pixel_embedding(out)

    def timed(fn):
        fn()
        sync()
        ts = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            fn()
            sync()
            ts.append((time.perf_counter() - t) * 1e3)
        return round(statistics.median(ts), 1)

    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    model.train()
    step_ms = timed(train_step)
    model.eval()
    fwd_ms = timed(forward)
    result = {
        "device": str(dev),
        "device_name": torch.cuda.get_device_name(dev) if dev.type == "cuda" else platform.processor(),
        "threads": torch.get_num_threads(), "views": args.views, "size": args.size, "curves": args.curves,
        "queries": args.queries, "encoder": args.encoder, "amp": amp,
        "params": sum(p.numel() for p in model.parameters()),
        "train_step_ms": step_ms, "forward_ms": fwd_ms,
    }
    if dev.type == "cuda":
        result["peak_memory_mb"] = round(torch.cuda.max_memory_allocated(dev) / 2**20, 1)
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
