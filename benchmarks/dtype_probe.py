"""How fast this machine runs bfloat16 against float32: the measurement behind the policy's
"bfloat16 only where it is native" rule (``lerobot_transporter/policy/precision.py``).

Times a square matmul and a 3x3 convolution of the size the Transporter's FCNs run (64 channels,
one 96 x 96 map) in float32 and in bfloat16, one after the other in one run, and prints GFLOP/s,
the ratio, the CPU model and what ``precision.native_bf16`` decides on this CPU::

    python benchmarks/dtype_probe.py --threads 1 --out benchmarks/results/dtype_probe_<cpu>.md

On CPUs without AMX or AVX512-BF16 the bfloat16 rows run in oneDNN's emulation, many times
slower than float32; that is why ``inference_dtype=bfloat16`` (or ``--policy.use_amp=true``)
falls back to float32 there.
"""

from __future__ import annotations

import argparse
import datetime
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from lerobot_transporter.machine import cpu_model
from lerobot_transporter.policy.precision import native_bf16


def _time(fn, min_seconds: float) -> float:
    """Seconds per call of ``fn``: one warm-up, then repeats until ``min_seconds`` have passed."""
    fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_seconds:
            return elapsed / n


def cases(size: int, channels: int, hw: int) -> dict[str, tuple[float, callable]]:
    """name -> (FLOPs per call, a function of the dtype returning a callable)."""
    def matmul(dtype):
        a, b = torch.randn(size, size).to(dtype), torch.randn(size, size).to(dtype)
        return lambda: a @ b

    def conv(dtype):
        x, w = torch.randn(1, channels, hw, hw).to(dtype), torch.randn(channels, channels, 3, 3).to(dtype)
        return lambda: F.conv2d(x, w, padding=1)

    return {f"matmul {size} x {size}": (2.0 * size**3, matmul),
            f"conv 3x3, {channels} -> {channels} ch, {hw} x {hw}": (2.0 * channels * channels * 9 * hw * hw, conv)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--size", type=int, default=512, help="matmul side (default 512)")
    ap.add_argument("--channels", type=int, default=64, help="convolution channels (default 64)")
    ap.add_argument("--hw", type=int, default=96, help="convolution map side in pixels (default 96)")
    ap.add_argument("--min-seconds", type=float, default=1.0, help="time each case at least this long (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)
    for name, value in (("threads", args.threads), ("size", args.size), ("channels", args.channels), ("hw", args.hw)):
        if value < 1:
            raise SystemExit(f"dtype_probe: --{name} must be >= 1, got {value}")
    torch.set_num_threads(args.threads)
    native, capability = native_bf16("cpu")
    rows = []
    for name, (flops, make) in cases(args.size, args.channels, args.hw).items():
        secs = {dt: _time(make(dt), args.min_seconds) for dt in (torch.float32, torch.bfloat16)}
        f32, bf16 = flops / secs[torch.float32] / 1e9, flops / secs[torch.bfloat16] / 1e9
        rows.append(f"| {name} | {f32:.1f} | {bf16:.2f} | {secs[torch.bfloat16] / secs[torch.float32]:.1f}x |")
    lines = [f"# bfloat16 against float32 on {cpu_model()}", "",
             f"{datetime.date.today().isoformat()}, torch {torch.__version__}, {args.threads} thread(s); "
             f"`precision.native_bf16('cpu')`: {native} ({capability}). Command: "
             f"`python benchmarks/dtype_probe.py --threads {args.threads}`.", "",
             "| case | float32 GFLOP/s | bfloat16 GFLOP/s | bfloat16 time / float32 time |", "|---|---|---|---|",
             *rows]  # fmt: skip
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
