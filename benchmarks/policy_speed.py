"""Transporter policy speed on CPU or CUDA, with a machine-normalised unit.

Seconds per training step (forward + backward + Adam) at each batch size, seconds per
``select_action`` (batch 1), and the peak memory (resident set; on CUDA also the peak GPU
memory), for each implementation. Each case runs in its own subprocess so that its peak memory
is its own.

Machine-normalised units: the same run times one ResNet43_8s (6 -> 3 channels, the width under
test) forward + backward on the transport key's 384 x 224 input at batch 1 (``unit:train``),
and its forward alone without autograd (``unit:select``); every training step is also given in
the first unit and every ``select_action`` in the second, so figures from different machines
can be compared.

    python benchmarks/policy_speed.py                       # batch 1 and 8, fft + reference
    python benchmarks/policy_speed.py --batch-sizes 1 --repeats 1 --impls fft fft-fast
    python benchmarks/policy_speed.py --width-divisor 8 --batch-sizes 2 --impls fft fft-fast
    python benchmarks/policy_speed.py --device cuda --batch-sizes 1 8 --impls fft fft-fast

``--impls`` names a correlation ("fft", "grouped", "reference"), optionally with options:
``-fast`` (the fast variant: ``attention_padding=none``, ``transport_query=features``),
``-ckpt`` (``activation_checkpointing=true``: less memory, recomputed forwards),
``-equi`` (``backbone=equivariant``, C_4 group CNNs, docs/equivariant.md),
``-se3`` (``place_head=se3``, the SE(3) head with its regression networks; with ``-equi`` their
equivariant version),
``-bf16`` for ``inference_dtype=bfloat16`` and ``-ttr<K>`` for ``test_time_rotations=K``
(both ``select_action`` only; training always runs float32, one view), e.g. ``fft-bf16-ttr6``;
``-thp`` runs the case's process with ``THP_MEM_ALLOC_ENABLE=1`` (torch's CPU allocator asks
for transparent huge pages for its large tensors; an environment variable torch reads once, at
start-up, so it cannot be a policy option), e.g. ``fft-ckpt-thp``.
``--clock cpu`` times the CPU seconds of each case's process instead of wall time (a machine shared
with other jobs). ``--reference-batch-sizes`` limits the slow reference's training steps to those batch sizes
(default: all). ``--compare-tree DIR`` runs every case a second time with the package imported
from another checkout (e.g. ``git worktree add /tmp/before <commit>``), side by side in the
same run: rows "before" and "now".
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

from lerobot_transporter.machine import cpu_model

OPTIONS = ("fast", "bf16", "ckpt", "equi", "se3", "thp")

#: ``--clock``: "wall" (time.perf_counter) or "cpu" (time.process_time: the CPU seconds of the case's own
#: process, all its threads; far less sensitive than wall time to other jobs on a shared machine).
CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}
_CLOCK = ["wall"]


def _clock() -> float:
    return CLOCK[_CLOCK[0]]()


def parse_impl(impl: str) -> dict:
    """``fft-fast-bf16-ttr6`` -> TransporterConfig overrides (only the non-default ones, so an
    older checkout that lacks a field still runs the cases that do not need it)."""
    correlation, options = impl.split("-")[0], impl.split("-")[1:]
    unknown = [o for o in options if o not in OPTIONS and not (o.startswith("ttr") and o[3:].isdigit())]
    if unknown:
        raise SystemExit(f"--impls: unknown option(s) {unknown} in {impl!r}; expected -fast, -ckpt, -equi, -se3, "
                         "-bf16, -thp and/or -ttr<K>")
    kw = {"correlation": correlation}
    if "fast" in options:
        kw.update(attention_padding="none", transport_query="features")
    if "bf16" in options:
        kw["inference_dtype"] = "bfloat16"
    if "ckpt" in options:
        kw["activation_checkpointing"] = True
    if "equi" in options:
        kw["backbone"] = "equivariant"
    if "se3" in options:
        kw["place_head"] = "se3"
    views = next((int(o[3:]) for o in options if o.startswith("ttr")), 1)
    if views > 1:
        kw["test_time_rotations"] = views
    return kw


def _sync(device: str) -> None:
    if device == "cuda":
        import torch

        torch.cuda.synchronize()


def run_unit(what: str, repeats: int, width_divisor: int, device: str) -> list[float]:
    """``what`` = "train": ResNet43_8s(6, 3) forward + backward on (1, 6, 384, 224); "select": its
    forward under no_grad."""
    import torch

    from lerobot_transporter.policy.networks import ResNet43_8s, scaled_widths

    net = ResNet43_8s(6, 3, scaled_widths(width_divisor)).to(device)
    x = torch.randn(1, 6, 384, 224, device=device)
    times = []
    for _ in range(repeats + 1):
        _sync(device)
        t = _clock()
        if what == "train":
            net.zero_grad()
            net(x).sum().backward()
        else:
            with torch.no_grad():
                net(x)
        _sync(device)
        times.append(_clock() - t)
    return times


def peak_rss_gb() -> float:
    """This process's peak resident set so far [GB] (``ru_maxrss``, KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def synthetic_case(batch_size: int, device: str = "cpu", **overrides):
    """-> (config, policy, batch): a TransporterPolicy (seed 0, augmentation on, ``overrides`` as
    TransporterConfig fields) and a random batch of ``batch_size`` scenes with one fixed action."""
    import torch

    from lerobot_transporter.policy.configuration_transporter import TransporterConfig
    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    torch.manual_seed(0)
    cfg = TransporterConfig(device=device, augment=True, **overrides)
    policy = TransporterPolicy(cfg).to(device)
    H, W = cfg.image_shape
    action = torch.tensor([0.5, 0.0, 0.01, 0, 0, 0, 1, 0.6, 0.1, 0.02, 0, 0, 0.3826834, 0.9238795])
    batch = {
        "observation.images.color": torch.rand(batch_size, 3, H, W, device=device),
        "observation.heightmap": torch.rand(batch_size, 1, H, W, device=device) * 30.0,
        "action": action.expand(batch_size, 14).clone().to(device),
    }
    return cfg, policy, batch


def run_case(impl: str, batch_size: int, repeats: int, threads: int, what: str, width_divisor: int = 1,
             device: str = "cpu") -> dict:
    import torch

    torch.set_num_threads(threads)
    import lerobot_transporter

    if impl == "unit":
        times = run_unit(what, repeats, width_divisor, device)
    else:
        cfg, policy, batch = synthetic_case(batch_size, device, width_divisor=width_divisor, **parse_impl(impl))
        times = []
        if what == "train":
            opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
            policy.train()
            for _ in range(repeats + 1):  # first step is warm-up
                _sync(device)
                t = _clock()
                loss, _ = policy(batch)
                opt.zero_grad()
                loss.backward()
                opt.step()
                _sync(device)
                times.append(_clock() - t)
        else:
            for _ in range(repeats + 1):
                _sync(device)
                t = _clock()
                policy.select_action(batch)
                _sync(device)
                times.append(_clock() - t)
    times = times[1:] if len(times) > 1 else times
    return {
        "impl": impl, "what": what, "batch_size": batch_size, "threads": threads, "device": device,
        "width_divisor": width_divisor, "seconds": min(times), "seconds_all": times,
        "peak_rss_gb": peak_rss_gb(),
        "peak_gpu_gb": torch.cuda.max_memory_allocated() / 1e9 if device == "cuda" else None,
        "thp_alloc": os.environ.get("THP_MEM_ALLOC_ENABLE") == "1",
        "package": str(Path(lerobot_transporter.__file__).resolve().parent.parent),
    }


def device_name(device: str) -> str:
    if device == "cuda":
        import torch

        return torch.cuda.get_device_name(0)
    return cpu_model()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--impls", nargs="+", default=["fft", "fft-fast", "fft-bf16", "reference"])
    ap.add_argument("--reference-batch-sizes", type=int, nargs="+", default=None)
    ap.add_argument("--width-divisor", type=int, default=1, help="1 = paper-size networks; 8 = the CPU recipe")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--compare-tree", type=Path, default=None,
                    help="another checkout whose package runs every case too (rows 'before'), side by side")
    ap.add_argument("--out", type=Path, default=None, help="markdown file, rewritten after every case")
    ap.add_argument("--json", type=Path, default=None, help="also write every case's result as JSON here")
    ap.add_argument("--repeats", type=int, default=2, help="timed repetitions after one warm-up")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--clock", choices=sorted(CLOCK), default="wall",
                    help="wall time, or the case process's CPU time (cpu: for a machine shared with other jobs)")
    ap.add_argument("--no-select", action="store_true", help="skip the select_action timing")
    ap.add_argument("--no-train", action="store_true", help="skip the training-step timings")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    _CLOCK[0] = args.clock
    if args.case:
        impl, bs, what = args.case.split(":")
        print(json.dumps(run_case(impl, int(bs), args.repeats, args.threads, what, args.width_divisor, args.device)))
        return
    for impl in args.impls:
        parse_impl(impl)  # fail before the first case
    if args.compare_tree is not None and not (args.compare_tree / "lerobot_transporter").is_dir():
        ap.error(f"--compare-tree: {args.compare_tree} has no lerobot_transporter package")

    ref_bs = args.reference_batch_sizes or args.batch_sizes
    train_impls = [i for i in args.impls if not ({"bf16"} & set(i.split("-")[1:]) or "ttr" in i)]
    cases = [] if args.no_select else [("unit", 1, "select")] + [(i, 1, "select") for i in args.impls]
    if not args.no_train:
        cases += [("unit", 1, "train")]
        cases += [(i, b, "train") for b in args.batch_sizes for i in train_impls if i != "reference" or b in ref_bs]
    trees = [("now", None)] if args.compare_tree is None else [("before", args.compare_tree), ("now", None)]
    results = []
    for impl, bs, what in cases:
        for label, tree in trees:  # interleaved, so drift in the machine's speed hits both
            env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), MKL_NUM_THREADS=str(args.threads))
            if "thp" in impl.split("-")[1:]:
                env["THP_MEM_ALLOC_ENABLE"] = "1"
            if tree is not None:
                env["PYTHONPATH"] = os.pathsep.join([str(tree.resolve()), env.get("PYTHONPATH", "")])
            cmd = [sys.executable, __file__, "--case", f"{impl}:{bs}:{what}", "--repeats", str(args.repeats),
                   "--threads", str(args.threads), "--clock", args.clock, "--width-divisor", str(args.width_divisor), "--device", args.device]
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if proc.returncode != 0:
                print(f"{what} batch {bs} {impl} ({label}) failed:\n{proc.stderr[-2000:]}", file=sys.stderr, flush=True)
                continue
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            res["tree"] = label
            results.append(res)
            print(f"{what:6s} batch {bs:2d} {impl:14s} {label:6s} {res['seconds']:8.3f} s  peak RSS "
                  f"{res['peak_rss_gb']:.2f} GB", flush=True)
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(render(results, args, argv))
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(results, indent=1) + "\n")
    print(render(results, args, argv))


def render(results: list[dict], args, argv=None) -> str:
    """Markdown: the command, the machine, and one row per case with seconds, seconds per sample,
    machine-normalised units, the ratio against the baseline implementation (or against
    'before' with --compare-tree) and peak memory."""
    argv = sys.argv[1:] if argv is None else argv
    unit = {(r["tree"], r["what"]): r["seconds"] for r in results if r["impl"] == "unit"}
    compare = any(r["tree"] == "before" for r in results)
    if compare:
        base = {(r["impl"], r["what"], r["batch_size"]): r["seconds"] for r in results if r["tree"] == "before"}
        key, vs = (lambda r: (r["impl"], r["what"], r["batch_size"])), "before"
    else:
        baseline = "reference" if any(r["impl"] == "reference" for r in results) else "fft"
        base = {(r["what"], r["batch_size"]): r["seconds"] for r in results if r["impl"] == baseline}
        key, vs = (lambda r: (r["what"], r["batch_size"])), baseline
    gpu = any(r.get("peak_gpu_gb") is not None for r in results)
    lines = [f"Command: `python benchmarks/policy_speed.py {' '.join(argv)}`", "",
             f"TransporterPolicy (width divisor {args.width_divisor}) on {args.device} ({device_name(args.device)}), "
             f"{args.threads} threads, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d')}; best of {args.repeats} timed "
             f"({'CPU time of the process' if args.clock == 'cpu' else 'wall time'}) "
             "repetition(s) after a warm-up; each case in its own process. Units: seconds / one ResNet43_8s "
             "forward+backward (train) or forward (select) on the 384x224 key input, same run.", "",
             f"| what | batch | impl | code | s | s/sample | units | vs {vs} | peak RSS GB |"
             + (" peak GPU GB |" if gpu else ""),
             "|---|---|---|---|---|---|---|---|---|" + ("---|" if gpu else "")]
    for r in results:
        ref = base.get(key(r))
        shown = ref and r["impl"] != "unit" and not (compare and r["tree"] == "before")
        ratio = f"{ref / r['seconds']:.2f}x" if shown else "-"
        u = unit.get((r["tree"], r["what"]))
        units = "1.00" if r["impl"] == "unit" else (f"{r['seconds'] / u:.2f}" if u else "-")
        name = "ResNet43_8s unit" if r["impl"] == "unit" else r["impl"]
        row = (f"| {r['what']} | {r['batch_size']} | {name} | {r['tree']} | {r['seconds']:.3f} | "
               f"{r['seconds'] / r['batch_size']:.3f} | {units} | {ratio} | {r['peak_rss_gb']:.2f} |")
        if gpu:
            row += f" {r['peak_gpu_gb']:.2f} |" if r.get("peak_gpu_gb") is not None else " - |"
        lines.append(row)
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
