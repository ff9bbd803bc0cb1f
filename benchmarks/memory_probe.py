"""Where a training step's peak resident memory goes: live tensors or memory the allocator keeps.

Builds the Transporter (paper size unless ``--width-divisor``) and runs a few training steps at
one batch size. A probe thread samples glibc's ``mallinfo2`` every 0.5 ms: its in-use bytes
(heap blocks in use + mmapped blocks) are what the process's allocations hold at that moment.
Beside it, after each step, the process's peak resident set (``ru_maxrss``), which also counts
imported libraries' code and freed memory that ``malloc`` has not returned to the kernel::

    python benchmarks/memory_probe.py --steps 3
    python benchmarks/memory_probe.py --steps 3 --activation-checkpointing
    THP_MEM_ALLOC_ENABLE=1 python benchmarks/memory_probe.py --steps 3 --activation-checkpointing

glibc only (``mallinfo2``, glibc >= 2.33); the main arena only, which holds everything with one
torch thread (``--threads 1``, the default).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy_speed import peak_rss_gb, synthetic_case  # noqa: E402


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]


def in_use_reader():
    """A function returning glibc's in-use bytes (``uordblks + hblkhd``), or None off glibc."""
    from lerobot_transporter.policy.allocator import _libc

    fn = getattr(_libc(), "mallinfo2", None)
    if fn is None:
        return None
    fn.restype = _Mallinfo2

    def read() -> int:
        m = fn()
        return m.uordblks + m.hblkhd

    return read


def run(args) -> dict:
    import torch

    torch.set_num_threads(args.threads)
    import lerobot_transporter.policy.modeling_transporter  # noqa: F401  (counted in the after-import figure)

    read = in_use_reader()
    if read is None:
        raise SystemExit("memory_probe: needs glibc's mallinfo2 (Linux, glibc >= 2.33)")
    rss_import = peak_rss_gb()
    b = args.batch_size
    cfg, policy, batch = synthetic_case(b, width_divisor=args.width_divisor,
                                        activation_checkpointing=args.activation_checkpointing,
                                        keep_freed_memory=not args.no_keep_freed_memory)
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    policy.train()
    in_use_built = read()
    phase = ["-"]
    peaks: dict[str, int] = {}
    stop = threading.Event()

    def poll() -> None:
        while not stop.is_set():
            v, p = read(), phase[0]
            if v > peaks.get(p, 0):
                peaks[p] = v
            time.sleep(0.0005)

    thread = threading.Thread(target=poll, daemon=True)
    thread.start()
    steps = []
    try:
        for i in range(args.steps):
            t = time.perf_counter()
            phase[0] = f"{i}:forward"
            loss, _ = policy(batch)
            phase[0] = f"{i}:backward"
            opt.zero_grad()
            loss.backward()
            phase[0] = f"{i}:optimizer"
            opt.step()
            phase[0] = "-"
            steps.append({"step": i, "seconds": time.perf_counter() - t, "peak_rss_gb": peak_rss_gb()})
    finally:
        stop.set()
        thread.join()
    for s in steps:
        s["peak_in_use_gb"] = max(peaks.get(f"{s['step']}:{p}", 0) for p in ("forward", "backward", "optimizer")) / 1e9
    return {"width_divisor": args.width_divisor, "batch_size": b, "threads": args.threads,
            "activation_checkpointing": args.activation_checkpointing,
            "keep_freed_memory": not args.no_keep_freed_memory,
            "thp_alloc": os.environ.get("THP_MEM_ALLOC_ENABLE") == "1",
            "peak_rss_after_import_gb": rss_import, "in_use_after_build_gb": in_use_built / 1e9, "steps": steps}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=1)
    ap.add_argument("--width-divisor", type=int, default=1, help="1 = paper-size networks")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--activation-checkpointing", action="store_true")
    ap.add_argument("--no-keep-freed-memory", action="store_true", help="--policy.keep_freed_memory=false")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error(f"--steps: expected at least 1, got {args.steps}")
    print(json.dumps(run(args), indent=1))


if __name__ == "__main__":
    main()
