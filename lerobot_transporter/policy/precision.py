"""Where bfloat16 pays: native bfloat16 detection and the policy's autocast choice.

bfloat16 matmuls and convolutions are fast only on hardware that has them: CUDA GPUs, and CPUs
with AMX (``amx_bf16``) or AVX512-BF16 (``avx512_bf16``). On other CPUs (AVX2 only, e.g. many
AMD EPYC machines) oneDNN emulates them and a bfloat16 FCN runs about 15x slower than float32
(docs/benchmarks/policy_speed.md). So the policy runs its FCNs in bfloat16 only where the
hardware has it: ``inference_dtype="auto"`` picks it there, and an explicit ``"bfloat16"`` (or
LeRobot's ``--policy.use_amp=true``, whose CPU autocast is bfloat16) on a CPU without it warns
once, naming the CPU capability, and runs float32 instead.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import warnings

import torch

from ..machine import cpu_flags

_log = logging.getLogger(__name__)

#: /proc/cpuinfo flags that mean native bfloat16 arithmetic on x86.
NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")


@functools.cache
def cpu_bf16_capability() -> tuple[bool, str]:
    """(native bfloat16 on this CPU, a short description of the capability) -- e.g.
    ``(True, "AMX-BF16")`` or ``(False, "AVX2 (no AMX-BF16 or AVX512-BF16)")``."""
    flags = cpu_flags()
    cpu = getattr(torch._C, "_cpu", None)  # torch's own probes (cpuinfo), where present
    amx = "amx_bf16" in flags or bool(cpu and getattr(cpu, "_is_amx_tile_supported", lambda: False)())
    avx512bf16 = "avx512_bf16" in flags or bool(cpu and getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())
    if amx:
        return True, "AMX-BF16"
    if avx512bf16:
        return True, "AVX512-BF16"
    isa = torch.backends.cpu.get_cpu_capability()  # "AVX512", "AVX2", "DEFAULT", ...
    return False, f"{isa} (no AMX-BF16 or AVX512-BF16)"


def native_bf16(device: torch.device | str) -> tuple[bool, str]:
    """(bfloat16 is native on ``device``, capability description)."""
    device = torch.device(device)
    if device.type == "cuda":
        ok = torch.cuda.is_available() and torch.cuda.is_bf16_supported()
        return ok, "CUDA" + ("" if ok else " without bfloat16 support")
    if device.type == "cpu":
        return cpu_bf16_capability()
    return False, f"{device.type} (bfloat16 autocast not used by this policy)"


_warned: set[tuple[str, str]] = set()


def _warn_once(what: str, device: torch.device, capability: str) -> None:
    key = (what, capability)
    if key in _warned:
        return
    _warned.add(key)
    msg = (f"transporter: {what} asks for bfloat16, but this {device.type.upper()} has no native bfloat16 "
           f"({capability}); emulated bfloat16 is ~15x slower than float32 here, so the FCNs run in float32.")
    warnings.warn(msg, RuntimeWarning, stacklevel=3)
    _log.warning(msg)


def fcn_dtype(inference_dtype: str, device: torch.device | str) -> torch.dtype:
    """The dtype the FCNs run in for ``inference_dtype`` ("float32", "bfloat16", "auto") on
    ``device``: bfloat16 only where it is native (``native_bf16``); an explicit "bfloat16"
    without it warns once and gives float32."""
    device = torch.device(device)
    if inference_dtype == "float32":
        return torch.float32
    ok, capability = native_bf16(device)
    if ok:
        return torch.bfloat16
    if inference_dtype == "bfloat16":
        _warn_once("inference_dtype='bfloat16'", device, capability)
    return torch.float32


def ambient_bf16_autocast(device: torch.device | str) -> bool:
    """Whether an enclosing ``torch.autocast`` (e.g. LeRobot's ``use_amp``) would run this
    device's ops in bfloat16."""
    device = torch.device(device)
    if device.type not in ("cpu", "cuda") or not torch.is_autocast_enabled(device.type):
        return False
    return torch.get_autocast_dtype(device.type) == torch.bfloat16


def guard_ambient_autocast(device: torch.device | str):
    """A context that switches off an enclosing bfloat16 autocast (LeRobot's ``use_amp``) on a
    device without native bfloat16, with a one-time warning; a no-op everywhere else."""
    device = torch.device(device)
    if ambient_bf16_autocast(device):
        ok, capability = native_bf16(device)
        if not ok:
            _warn_once("an enclosing bfloat16 autocast (LeRobot's --policy.use_amp=true)", device, capability)
            return torch.autocast(device.type, enabled=False)
    return contextlib.nullcontext()
