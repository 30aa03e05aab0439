"""Are two run directories' checkpoints bit-identical? (The main job's repeatability check.)

    .venv/bin/python benchmarks/compare_checkpoints.py runs/oirl_ant_default_A runs/oirl_ant_default_B

Every ``*.pt`` under the first directory is loaded with its counterpart under the second, and every tensor in them
(weights, optimiser state, normaliser statistics, RNG states) is compared with ``torch.equal``; prints the number of
tensors and of those that differ (with their paths) and exits 1 if any differs or a counterpart is missing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch


def compare(a, b, path: str, out: list[str]) -> int:
    """Count the tensors in ``a``; append to ``out`` the paths where ``b`` differs."""
    if isinstance(a, torch.Tensor):
        if not (isinstance(b, torch.Tensor) and a.shape == b.shape and a.dtype == b.dtype and torch.equal(a, b)):
            out.append(path)
        return 1
    if isinstance(a, dict):
        if not isinstance(b, dict) or a.keys() != b.keys():
            out.append(f"{path} (keys)")
            return 0
        return sum(compare(a[k], b[k], f"{path}/{k}", out) for k in a)
    if isinstance(a, (list, tuple)):
        if not isinstance(b, (list, tuple)) or len(a) != len(b):
            out.append(f"{path} (length)")
            return 0
        return sum(compare(x, y, f"{path}[{i}]", out) for i, (x, y) in enumerate(zip(a, b)))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    args = p.parse_args(argv)
    files = sorted(args.a.rglob("*.pt"))
    if not files:
        raise SystemExit(f"no *.pt file under {args.a}: pass a run directory with checkpoints")
    count, differing = 0, []
    for f in files:
        g = args.b / f.relative_to(args.a)
        if not g.is_file():
            differing.append(f"{g} (missing)")
            continue
        count += compare(torch.load(f, weights_only=False), torch.load(g, weights_only=False),
                         str(f.relative_to(args.a)), differing)
    for d in differing:
        print("differs:", d)
    print(f"{len(files)} checkpoint file(s), {count} tensors, {len(differing)} differing")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
