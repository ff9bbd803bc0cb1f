"""The training-speed changes keep the paper model's numbers, and the fast variant's options do
what they say: the policy's losses and gradients against a straightforward reference forward,
fused Adam against the per-parameter loop, the rotated query features against rotated input
crops, the unpadded pick FCN, and bfloat16 only where the hardware has it."""

from __future__ import annotations

import ctypes
import os
import warnings

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from lerobot_transporter.policy import precision
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.networks import correlate_reference, query_window, rotated_crops
from lerobot_transporter.policy.optim import TransporterAdamConfig
from lerobot_transporter.policy.preprocessing import pad_and_normalize

from test_policy import random_batch, tiny_config

torch.set_num_threads(1)


def reference_losses(policy: TransporterPolicy, batch: dict) -> torch.Tensor:
    """The paper model's loss written out plainly: the pick FCN on the input padded to a square,
    the query FCN on the n rotated input crops, the key FCN on the padded input, the loop
    correlation, and the two cross-entropies summed (mean over the batch)."""
    cfg = policy.config
    raw, _ = policy.inputs(batch)
    p0, p1, rot = policy.labels(batch["action"], raw.shape[0])
    H, W = cfg.image_shape
    side = max(H, W)
    pr, pc = (side - H) // 2, (side - W) // 2
    pick = policy.attention.net(pad_and_normalize(raw, pr, pc))[:, 0, pr:pr + H, pc:pc + W].flatten(1)
    t = policy.transport
    x = pad_and_normalize(raw, t.pad, t.pad)
    crops = rotated_crops(x, p0, cfg.n_rotations, cfg.crop_size, t.pad)
    B, n = crops.shape[:2]
    q = t.query(crops.reshape(B * n, *crops.shape[2:]))
    q = F.pad(q, (0, 1, 0, 1)).view(B, n, q.shape[1], cfg.crop_size + 1, cfg.crop_size + 1)
    place = correlate_reference(t.key(x), q).flatten(1)
    loss = F.cross_entropy(pick, p0[:, 0] * W + p0[:, 1], reduction="none")
    loss = loss + F.cross_entropy(place, (rot * H + p1[:, 0]) * W + p1[:, 1], reduction="none")
    return loss.mean()


def _grads(policy, loss) -> list[torch.Tensor]:
    policy.zero_grad()
    loss.backward()
    return [p.grad.clone() for p in policy.parameters()]


def test_paper_model_losses_and_gradients_match_the_reference_forward():
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    batch = random_batch(cfg, 3, seed=4)
    loss, _ = policy(batch)
    ref = reference_losses(policy, batch)
    assert loss.item() == pytest.approx(ref.item(), rel=1e-5)
    # float32 FFT correlation against the direct loop: per tensor within 1e-3 of its largest
    # gradient (the worst tensor, the key head's last conv with gradients ~1e-3, was 3.0e-4 off on
    # an AMD EPYC with AVX-512 and under 1e-4 on an Intel Xeon); a wrong gradient is off by O(1)
    for g, r in zip(_grads(policy, loss), _grads(policy, reference_losses(policy, batch)), strict=True):
        assert (g - r).abs().max() <= 1e-3 * r.abs().max().clamp_min(1e-8)


def test_paper_model_select_action_matches_the_reference_correlation():
    cfg = tiny_config()
    torch.manual_seed(1)
    fast = TransporterPolicy(cfg).eval()
    slow = TransporterPolicy(tiny_config(correlation="reference")).eval()
    slow.load_state_dict(fast.state_dict())
    batch = random_batch(cfg, 3, seed=2)
    del batch["action"]
    assert torch.equal(fast.select_action(batch), slow.select_action(batch))


def test_fused_adam_is_the_same_update_and_is_the_preset():
    """Same gradients in, same parameters out (to float rounding), over a few steps. (Comparing
    whole training runs would not work: the pick head's bias gets a gradient of pure rounding
    noise, the softmax being shift-invariant, which Adam scales up to full-size steps.)"""
    cfg = tiny_config()
    preset = cfg.get_optimizer_preset()
    assert isinstance(preset, TransporterAdamConfig) and preset.type == "transporter_adam" and preset.fused
    torch.manual_seed(0)
    a = TransporterPolicy(cfg)
    b = TransporterPolicy(tiny_config(adam_fused=False))
    b.load_state_dict(a.state_dict())
    opt_a = preset.build(a.get_optim_params())
    opt_b = tiny_config(adam_fused=False).get_optimizer_preset().build(b.get_optim_params())
    assert opt_a.defaults["fused"] and not opt_b.defaults["fused"]
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
            pa.grad = torch.randn(pa.shape, generator=g)
            pb.grad = pa.grad.clone()
        opt_a.step()
        opt_b.step()
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.allclose(pa, pb, rtol=1e-5, atol=1e-7)
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.parameters(), TransporterPolicy(cfg).parameters()))


def test_fused_adam_falls_back_off_cpu_and_cuda():
    p = torch.nn.Parameter(torch.zeros(3, device="meta"))
    opt = TransporterAdamConfig(lr=1e-3).build([p])
    assert not opt.defaults["fused"]


# --------------------------------------------------------------------------------------
# The fast variant
# --------------------------------------------------------------------------------------


def test_query_window_holds_every_rotation_of_the_crop():
    assert query_window(64) == 96 and query_window(16) == 32
    for c in (16, 32, 64):
        assert query_window(c) % 8 == 0 and query_window(c) / 2 >= c / 2 * 2 ** 0.5 + 1


class Pointwise(nn.Module):
    """A 1x1 convolution: commutes with any pixel permutation, so rotating its output equals
    running it on the rotated input wherever both see the image."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 1)

    def forward(self, x):
        return self.conv(x)


def test_rotated_query_features_equal_rotated_crops_for_a_pointwise_query():
    """With ``transport_query="features"`` bin k's kernel is the query output rotated by the crops'
    own map: for a pointwise query it equals the paper's crops-then-network kernel (a pick far
    enough inside the image that no crop leaves it), pinning the window's centring and the
    rotation's direction."""
    torch.manual_seed(0)
    crops = TransporterPolicy(tiny_config()).transport
    feats = TransporterPolicy(tiny_config(transport_query="features")).transport
    feats.query = crops.query = Pointwise(6, 3)
    raw = torch.rand(2, 6, 80, 40)
    p0 = torch.tensor([[40, 20], [30, 25]])
    x = pad_and_normalize(raw, crops.pad, crops.pad)
    a = crops.query_kernels(raw, x, p0, crops.query)
    b = feats.query_kernels(raw, x, p0, feats.query)
    assert a.shape == b.shape == (2, 12, 3, 17, 17)
    assert (a - b).abs().max() <= 1e-6 * a.abs().max()
    bins = torch.tensor([[0, 3], [5, 11]])
    assert torch.allclose(feats.query_kernels(raw, x, p0, feats.query, bins),
                          torch.stack([b[0, [0, 3]], b[1, [5, 11]]]), rtol=1e-5, atol=1e-4)


def test_features_query_runs_the_fcn_once_per_sample_on_the_window():
    cfg = tiny_config(transport_query="features")
    policy = TransporterPolicy(cfg)
    seen = []
    policy.transport.query.register_forward_hook(lambda m, i, o: seen.append(tuple(i[0].shape)))
    raw, _ = policy.inputs(random_batch(cfg, 2))
    key, kernel = policy.transport.features(raw, torch.tensor([[0, 0], [79, 39]]))  # corners: the window pads
    assert seen == [(2, 6, query_window(cfg.crop_size), query_window(cfg.crop_size))]
    assert kernel.shape == (2, cfg.n_rotations, 3, cfg.crop_size + 1, cfg.crop_size + 1)
    assert torch.isfinite(kernel).all()


def test_unpadded_attention_sees_the_image_as_it_is():
    torch.manual_seed(0)
    square = TransporterPolicy(tiny_config()).attention
    none = TransporterPolicy(tiny_config(attention_padding="none")).attention
    seen = []
    none.net.register_forward_hook(lambda m, i, o: seen.append(tuple(i[0].shape)))
    raw = torch.rand(2, 6, 80, 40)
    assert none(raw).shape == square(raw).shape == (2, 80, 40)
    assert seen == [(2, 6, 80, 40)]
    square.net = none.net = Pointwise(6, 1)  # no receptive field: padding cannot matter
    assert torch.allclose(square(raw), none(raw), atol=1e-6)


def test_fast_variant_trains_every_part():
    cfg = tiny_config(attention_padding="none", transport_query="features", augment=True, lr=1e-3)
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    batch = random_batch(cfg, 1, seed=3)
    torch.manual_seed(1)
    first = None
    for _ in range(30):
        loss, _ = policy(batch)
        opt.zero_grad()
        loss.backward()
        if first is None:  # each FCN gets a gradient (through its stem: the whole network)
            first = loss.item()
            for net in (policy.attention.net, policy.transport.key, policy.transport.query):
                assert net.stem.weight.grad.abs().sum() > 0
        opt.step()
    assert loss.item() < 0.7 * first


@pytest.mark.parametrize("field, value", [("attention_padding", "circle"), ("transport_query", "crop")])
def test_fast_variant_fields_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        tiny_config(**{field: value})


def test_fast_variant_se3_head_runs():
    cfg = tiny_config(place_head="se3", transport_query="features", attention_padding="none")
    policy = TransporterPolicy(cfg).eval()
    batch = random_batch(cfg, 2)
    del batch["action"]
    a = policy.select_action(batch)
    assert a.shape == (2, 14) and torch.isfinite(a).all()


# --------------------------------------------------------------------------------------
# bfloat16 only where the hardware has it
# --------------------------------------------------------------------------------------


@pytest.fixture
def no_native_bf16(monkeypatch):
    monkeypatch.setattr(precision, "cpu_bf16_capability", lambda: (False, "AVX2 (no AMX-BF16 or AVX512-BF16)"))
    monkeypatch.setattr(precision, "_warned", set())


@pytest.fixture
def native_bf16(monkeypatch):
    monkeypatch.setattr(precision, "cpu_bf16_capability", lambda: (True, "AMX-BF16"))
    monkeypatch.setattr(precision, "_warned", set())


def test_real_cpu_capability_is_described():
    ok, what = precision.cpu_bf16_capability()
    assert isinstance(ok, bool) and what


def test_explicit_bfloat16_without_native_support_warns_and_runs_float32(no_native_bf16):
    with pytest.warns(RuntimeWarning, match=r"no native bfloat16 \(AVX2.*float32"):
        assert precision.fcn_dtype("bfloat16", "cpu") == torch.float32
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once only, and "auto" never warns
        assert precision.fcn_dtype("bfloat16", "cpu") == torch.float32
        assert precision.fcn_dtype("auto", "cpu") == torch.float32
        assert precision.fcn_dtype("float32", "cpu") == torch.float32


def test_auto_picks_bfloat16_where_native(native_bf16):
    assert precision.fcn_dtype("auto", "cpu") == torch.bfloat16
    assert precision.fcn_dtype("bfloat16", "cpu") == torch.bfloat16
    assert precision.fcn_dtype("float32", "cpu") == torch.float32


def _fcn_dtypes(policy):
    seen = []
    policy.attention.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    return seen


def test_select_action_falls_back_to_float32(no_native_bf16):
    cfg = tiny_config(inference_dtype="bfloat16")
    policy = TransporterPolicy(cfg).eval()
    seen = _fcn_dtypes(policy)
    batch = random_batch(cfg, 1)
    del batch["action"]
    with pytest.warns(RuntimeWarning, match="inference_dtype='bfloat16'"):
        a = policy.select_action(batch)
    assert seen == [torch.float32] and a.dtype == torch.float32


@pytest.mark.parametrize("native", [False, True])
def test_use_amp_autocast_is_switched_off_without_native_bfloat16(native, monkeypatch):
    """LeRobot's ``use_amp`` wraps training and the eval loop in ``torch.autocast`` (bfloat16 on
    CPU): the FCNs then run bfloat16 where it is native and float32 (with a warning) elsewhere."""
    what = "AMX-BF16" if native else "AVX2 (no AMX-BF16 or AVX512-BF16)"
    monkeypatch.setattr(precision, "cpu_bf16_capability", lambda: (native, what))
    monkeypatch.setattr(precision, "_warned", set())
    cfg = tiny_config()
    policy = TransporterPolicy(cfg).train()
    seen = _fcn_dtypes(policy)
    batch = random_batch(cfg, 1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss, _ = policy(batch)
            policy.eval()
            obs = {k: v for k, v in batch.items() if k != "action"}
            a = policy.select_action(obs)
    expected = torch.bfloat16 if native else torch.float32
    assert seen == [expected, expected]
    assert torch.isfinite(loss) and a.dtype == torch.float32
    assert any("use_amp" in str(w.message) for w in caught) == (not native)


def test_activation_checkpointing_gives_the_same_losses_and_gradients():
    torch.manual_seed(0)
    plain = TransporterPolicy(tiny_config()).train()
    ckpt = TransporterPolicy(tiny_config(activation_checkpointing=True)).train()
    ckpt.load_state_dict(plain.state_dict())
    assert ckpt.transport.query.checkpoint and not plain.transport.query.checkpoint
    batch = random_batch(plain.config, 3, seed=5)
    la, lb = plain(batch)[0], ckpt(batch)[0]
    assert la.item() == pytest.approx(lb.item(), rel=1e-6)
    for g, r in zip(_grads(ckpt, lb), _grads(plain, la), strict=True):
        assert (g - r).abs().max() <= 1e-5 * r.abs().max().clamp_min(1e-8)


def test_activation_checkpointing_recomputes_in_chunks():
    from lerobot_transporter.policy.networks import ResNet43_8s, scaled_widths

    net = ResNet43_8s(6, 3, scaled_widths(16))
    net.checkpoint = True
    net.CHECKPOINT_PIXELS = 2 * 16 * 16  # two 16x16 images a chunk
    calls = []
    net.stem.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    x = torch.rand(5, 6, 16, 16, requires_grad=True)
    net(x).sum().backward()
    # the forward, then the recomputation in the backward (last chunk first)
    assert calls[:3] == [2, 2, 1] and sorted(calls[3:]) == [1, 2, 2]
    with torch.no_grad():
        calls.clear()
        net(x)
        assert calls == [5]


_FLUSH_CHECK = """
import sys, torch
sys.path.insert(0, sys.argv[1])
from test_policy import tiny_config
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
if not torch.set_flush_denormal(False):
    print("unsupported"); raise SystemExit(0)
subnormal = lambda: (torch.tensor([1e-20]) * 1e-20).item()  # 1e-40: below float32's 1.2e-38
assert subnormal() != 0
TransporterPolicy(tiny_config(flush_denormal=False))
assert subnormal() != 0
TransporterPolicy(tiny_config())
assert subnormal() == 0
print("ok")
"""


def test_flush_denormal_is_switched_on_by_the_policy():
    """The process-wide flush-to-zero mode: left alone with flush_denormal=False, switched on by
    default (in a fresh interpreter, so no other test's setting leaks in)."""
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", _FLUSH_CHECK, str(Path(__file__).parent)], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if proc.stdout.strip() == "unsupported":
        pytest.skip("this CPU has no flush-to-zero mode")
    assert proc.stdout.strip().endswith("ok")


class _FakeLibc:
    """A stand-in C library recording its mallopt calls; ``accept`` is what mallopt returns."""

    def __init__(self, accept=1):
        self.calls, self.accept = [], accept

    def mallopt(self, param, value):
        self.calls.append((param.value, value.value))
        return self.accept


def test_keep_freed_memory_sets_the_three_malloc_parameters_once(monkeypatch):
    from lerobot_transporter.policy import allocator

    monkeypatch.setattr(allocator, "_applied", False)
    libc = _FakeLibc()
    assert allocator.keep_freed_memory(libc) is True
    assert libc.calls == [(-3, 32 * 2**20), (-1, 2**31 - 1), (-2, 256 * 2**20)]
    assert allocator.keep_freed_memory(libc) is True and len(libc.calls) == 3  # once per process
    # a C library that rejects a value, or has no mallopt: reported, not raised
    monkeypatch.setattr(allocator, "_applied", False)
    assert allocator.keep_freed_memory(_FakeLibc(accept=0)) is False
    assert allocator.keep_freed_memory(object()) is False


def test_the_policy_applies_keep_freed_memory_only_when_asked(monkeypatch):
    from lerobot_transporter.policy import modeling_transporter

    called = []
    monkeypatch.setattr(modeling_transporter, "keep_freed_memory", lambda: called.append(1) or True)
    TransporterPolicy(tiny_config(keep_freed_memory=False))
    assert called == []
    TransporterPolicy(tiny_config())
    assert called == [1]


def test_the_c_library_accepts_the_settings_or_is_left_alone(monkeypatch):
    import platform

    from lerobot_transporter.policy import allocator

    libc = allocator._libc()
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert libc is not None
        assert all(libc.mallopt(ctypes.c_int(p), ctypes.c_int(v)) == 1 for p, v in allocator.SETTINGS)
    else:  # another C library: nothing is called, and the policy says so
        assert libc is None
        monkeypatch.setattr(allocator, "_applied", False)
        assert allocator.keep_freed_memory() is False
