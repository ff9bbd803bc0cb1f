"""Transporter policy speed at full (paper) size on CPU.

Seconds per training step (forward + backward + Adam) at each batch size, seconds per
``select_action`` (batch 1), and the peak resident memory, for each correlation
implementation; the reference implementation (loop over samples and rotations) is the
baseline of the printed ratios. Each case runs in its own subprocess so that its peak memory
is its own.

    python benchmarks/policy_speed.py                       # batch 1 and 8, fft + reference
    python benchmarks/policy_speed.py --batch-sizes 1 --repeats 1 --impls fft reference

``--impls`` names a correlation, optionally with ``-bf16`` for ``inference_dtype=bfloat16``
and ``-ttr<K>`` for ``test_time_rotations=K`` (both ``select_action`` only; training always
runs float32, one view), e.g. ``fft-bf16-ttr6``. ``--reference-batch-sizes`` limits
the slow reference's training steps to those batch sizes (default: all).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path


def run_case(impl: str, batch_size: int, repeats: int, threads: int, what: str) -> dict:
    import torch

    torch.set_num_threads(threads)
    from lerobot_transporter.policy.configuration_transporter import TransporterConfig
    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    torch.manual_seed(0)
    correlation, options = impl.split("-")[0], impl.split("-")[1:]
    dtype = "bfloat16" if "bf16" in options else "float32"
    views = next((int(o[3:]) for o in options if o.startswith("ttr")), 1)
    unknown = [o for o in options if o != "bf16" and not (o.startswith("ttr") and o[3:].isdigit())]
    if unknown:
        raise SystemExit(f"--impls: unknown option(s) {unknown} in {impl!r}; expected -bf16 and/or -ttr<K>")
    cfg = TransporterConfig(device="cpu", correlation=correlation, augment=True, inference_dtype=dtype,
                            test_time_rotations=views)
    policy = TransporterPolicy(cfg)
    H, W = cfg.image_shape
    action = torch.tensor([0.5, 0.0, 0.01, 0, 0, 0, 1, 0.6, 0.1, 0.02, 0, 0, 0.3826834, 0.9238795])
    batch = {
        "observation.images.color": torch.rand(batch_size, 3, H, W),
        "observation.heightmap": torch.rand(batch_size, 1, H, W) * 30.0,
        "action": action.expand(batch_size, 14).clone(),
    }
    times = []
    if what == "train":
        opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
        policy.train()
        for _ in range(repeats + 1):  # first step is warm-up
            t = time.perf_counter()
            loss, _ = policy(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
            times.append(time.perf_counter() - t)
    else:
        for _ in range(repeats + 1):
            t = time.perf_counter()
            policy.select_action(batch)
            times.append(time.perf_counter() - t)
    times = times[1:] if len(times) > 1 else times
    return {
        "impl": impl, "what": what, "batch_size": batch_size, "threads": threads,
        "seconds": min(times), "seconds_all": times,
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--impls", nargs="+", default=["fft", "fft-bf16", "reference"])
    ap.add_argument("--reference-batch-sizes", type=int, nargs="+", default=None)
    ap.add_argument("--out", type=Path, default=None, help="markdown file, rewritten after every case")
    ap.add_argument("--repeats", type=int, default=2, help="timed repetitions after one warm-up")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-select", action="store_true", help="skip the select_action timing")
    ap.add_argument("--no-train", action="store_true", help="skip the training-step timings")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        impl, bs, what = args.case.split(":")
        print(json.dumps(run_case(impl, int(bs), args.repeats, args.threads, what)))
        return

    ref_bs = args.reference_batch_sizes or args.batch_sizes
    train_impls = [i for i in args.impls if "-" not in i]  # -bf16 / -ttr<K> change select_action only
    cases = [] if args.no_select else [(i, 1, "select") for i in args.impls]
    if not args.no_train:
        cases += [(i, b, "train") for b in args.batch_sizes for i in train_impls if i != "reference" or b in ref_bs]
    results = []
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), MKL_NUM_THREADS=str(args.threads))
    for impl, bs, what in cases:
        cmd = [sys.executable, __file__, "--case", f"{impl}:{bs}:{what}", "--repeats", str(args.repeats),
               "--threads", str(args.threads)]
        out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
        res = json.loads(out.strip().splitlines()[-1])
        results.append(res)
        print(f"{what:6s} batch {bs:2d} {impl:9s} {res['seconds']:8.2f} s  peak RSS {res['peak_rss_gb']:.2f} GB",
              flush=True)
        table = render(results, args)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(table)
    print(render(results, args))


def render(results: list[dict], args) -> str:
    # ratios against the reference implementation, or against plain fft in a run without it
    baseline = "reference" if any(r["impl"] == "reference" for r in results) else "fft"
    base = {(r["what"], r["batch_size"]): r["seconds"] for r in results if r["impl"] == baseline}
    lines = [f"Command: `python benchmarks/policy_speed.py {' '.join(sys.argv[1:])}`", "",
             f"Paper-size TransporterPolicy on CPU, {args.threads} threads, {os.cpu_count()} CPUs; best of "
             f"{args.repeats} timed repetition(s) after a warm-up; each case in its own process.", "",
             f"| what | batch | impl | s | s/sample | vs {baseline} | peak RSS GB |", "|---|---|---|---|---|---|---|"]
    for r in results:
        ref = base.get((r["what"], r["batch_size"]))
        ratio = f"{ref / r['seconds']:.2f}x" if ref else "-"
        lines.append(f"| {r['what']} | {r['batch_size']} | {r['impl']} | {r['seconds']:.2f} | "
                     f"{r['seconds'] / r['batch_size']:.2f} | {ratio} | {r['peak_rss_gb']:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
