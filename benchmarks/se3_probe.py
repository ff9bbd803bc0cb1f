"""Regression-only probe of the SE(3) place head: do z, roll and pitch generalise?

Trains only the SE(3) regression -- the separate regression key / query FCNs (``rpz_key``,
``rpz_query``) and the per-DoF MLPs of ``TransportSE3`` -- on the action frames of the first
``--train`` episodes of a ``block-insertion-sixdof`` dataset, with the policy's own SE(2)
augmentation, labels and loss (``TransporterPolicy.regression_losses``), at the *labelled* pick,
place pixel and bin, so errors of the SE(2) part do not enter. The SE(2) pick / place networks
are not trained (with separate networks the regression does not depend on them).

Every ``--eval-every`` steps it reports, on the last ``--heldout`` episodes of the dataset
(never trained on) and on the training frames without augmentation:

* ``head``: mean absolute errors of the head's output (the window-averaged MLP values, as
  ``select_action`` uses them) in the benchmark's terms (``se3_labels.se3_pose_errors``: z [mm],
  Euler roll / pitch [deg], and the yaw-free tilt [deg] = the angle between the swings);
* ``linear``: the same errors for a least-squares line per DoF fitted on the training frames'
  window-averaged correlation values (the MLP inputs): what the learnt features hold, free of
  the MLP's lag;
* ``mean``: predicting the training frames' mean label (the floor a head that learnt nothing
  reaches).

Variants are TransporterConfig fields given as ``--set field=value`` (JSON values), for
example ``--set se3_loss_weight=1.0`` or ``--set se3_tilt_frame='"yaw"'``.

    HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1 .venv/bin/python benchmarks/se3_probe.py \\
        --root outputs/sample_efficiency/block-insertion-sixdof/demos --train 80 --heldout 20 \\
        --steps 2000 --eval-every 500 --width-divisor 8 --out benchmarks/results/se3_probe.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

SCALES = {"z": 1000.0, "roll": 180 / math.pi, "pitch": 180 / math.pi, "tilt": 180 / math.pi}
UNITS = {"z": "mm", "roll": "deg", "pitch": "deg", "tilt": "deg"}


def load_frames(root: Path, episodes: list[int]):
    """-> colour (N, 3, H, W) uint8, height map (N, H, W) float32 as stored, action (N, 14) of the
    action frames (not ``next.done``) of ``episodes``."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_transporter.schema import (
        FEATURE_ACTION as ACTION_KEY,
        FEATURE_COLOR as COLOR_KEY,
        FEATURE_HEIGHTMAP as HEIGHTMAP_KEY,
    )

    ds = LeRobotDataset("local/se3_probe", root=root, episodes=episodes)
    colors, heights, actions = [], [], []
    for i in range(len(ds)):
        item = ds[i]
        if bool(item.get("next.done", torch.tensor(False))):
            continue
        colors.append((item[COLOR_KEY] * 255).round().to(torch.uint8))
        heights.append(item[HEIGHTMAP_KEY].reshape(item[HEIGHTMAP_KEY].shape[-2:]))
        actions.append(item[ACTION_KEY])
    if not actions:
        raise SystemExit(f"se3_probe: no action frames in episodes {episodes} of {root}")
    return torch.stack(colors), torch.stack(heights), torch.stack(actions).double()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, required=True, help="LeRobot dataset of block-insertion-sixdof demos")
    ap.add_argument("--train", type=int, default=80, help="train on episodes 0..train-1")
    ap.add_argument("--heldout", type=int, default=20, help="evaluate on the dataset's last HELDOUT episodes")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument("--batch-size", type=int, default=2)
    ap.add_argument("--lr", type=float, default=1e-4, help="Adam learning rate (the policy's default 1e-4)")
    ap.add_argument("--width-divisor", type=int, default=8, help="FCN widths / this (1 = paper size)")
    ap.add_argument("--no-augment", action="store_true", help="train without the SE(2) augmentation")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=JSON",
                    help="TransporterConfig field for the variant, e.g. se3_loss_weight=1.0 (repeatable)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--label", default=None, help="row label (default: the --set fields and lr)")
    ap.add_argument("--out", type=Path, default=None, help="markdown table; rows are appended")
    args = ap.parse_args(argv)
    threads = f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""
    command = f"HF_HUB_OFFLINE=1 {threads}python benchmarks/se3_probe.py " + " ".join(
        argv if argv is not None else sys.argv[1:])

    import numpy as np
    import torch
    from tqdm import tqdm

    from lerobot_transporter.policy import TransporterConfig, TransporterPolicy
    from lerobot_transporter.policy.augmentation import perturb, transform_yaw
    from lerobot_transporter.policy.networks import SE3_DOFS
    from lerobot_transporter.policy.se3_labels import se3_labels, se3_labels_to_action, se3_pose_errors

    torch.manual_seed(args.seed)
    fields = {}
    for item in args.set:
        if "=" not in item:
            raise SystemExit(f"se3_probe: --set expects FIELD=JSON, got {item!r}")
        k, v = item.split("=", 1)
        fields[k] = json.loads(v)
    cfg = TransporterConfig(place_head="se3", width_divisor=args.width_divisor, device="cpu", **fields)
    if not cfg.se3_separate_networks:
        raise SystemExit("se3_probe: needs se3_separate_networks=true (the regression's own networks)")
    policy = TransporterPolicy(cfg)
    head = policy.transport
    params = [*head.rpz_key.parameters(), *head.rpz_query.parameters(), *head.mlps.parameters()]
    opt = torch.optim.Adam(params, lr=args.lr)

    info = json.loads((args.root / "meta/info.json").read_text())
    n_eps = info["total_episodes"]
    if args.train + args.heldout > n_eps:
        raise SystemExit(f"se3_probe: --train {args.train} + --heldout {args.heldout} > {n_eps} episodes in {args.root}")
    train = load_frames(args.root, list(range(args.train)))
    test = load_frames(args.root, list(range(n_eps - args.heldout, n_eps)))

    def prepare(frames):
        color, height, action = frames
        raw, hm = policy.inputs({cfg.color_key: color, cfg.height_key: height})
        p0, p1, _ = policy.labels(action.float(), action.shape[0])
        return raw, hm, p0, p1, action

    tr, te = prepare(train), prepare(test)

    # the MLP inputs (window correlation values), captured by hooks
    captured = {}
    for dof in SE3_DOFS:
        head.mlps[dof].register_forward_pre_hook(lambda m, inp, dof=dof: captured.__setitem__(dof, inp[0].detach()))

    @torch.no_grad()
    def predict(data, chunk=4):
        raw, hm, p0, p1, action = data
        t = se3_labels(action, cfg.n_rotations, None, cfg.se3_tilt_frame)
        outs, vals = {d: [] for d in SE3_DOFS}, {d: [] for d in SE3_DOFS}
        for s in range(0, raw.shape[0], chunk):
            sl = slice(s, s + chunk)
            preds, valid = head.regress(raw[sl], p0[sl], p1[sl], t["bin"][sl])
            vf = valid.float()
            n = vf.flatten(1).sum(1).clamp_min(1.0)
            for d in SE3_DOFS:
                outs[d].append((preds[d] * vf).flatten(1).sum(1) / n)
                v = captured[d]  # (B, m, w, w) or, with se3_values="per_channel", (B, m, w, w, C)
                if v.ndim == vf.ndim:
                    v = v.unsqueeze(-1)
                vals[d].append((v * vf.unsqueeze(-1)).flatten(1, 3).sum(1) / n.unsqueeze(-1))  # (B, C)
        return t, {d: torch.cat(v).double() for d, v in outs.items()}, {d: torch.cat(v).double() for d, v in vals.items()}

    def errors(data, t, pred):
        raw, hm, p0, p1, action = data
        act = se3_labels_to_action(p0, p1, t["bin"], pred["z"], pred["roll"], pred["pitch"], hm.double(),
                                   cfg.bounds_array, cfg.pixel_size, cfg.n_rotations, cfg.se3_tilt_frame)
        e = se3_pose_errors(act.double(), action)
        return {k: float(e[k].mean()) * SCALES[k] for k in SCALES}

    def evaluate(step):
        head.eval()
        t_tr, out_tr, val_tr = predict(tr)
        t_te, out_te, val_te = predict(te)
        head.train()
        res = {"step": step}
        res["head_train"] = errors(tr, t_tr, out_tr)
        res["head_test"] = errors(te, t_te, out_te)
        lin, mean = {}, {}
        for d in SE3_DOFS:
            x, y = val_tr[d].numpy(), t_tr[d].double().numpy()  # (N, C) values, (N,) labels
            coef = np.linalg.lstsq(np.c_[x, np.ones(len(x))], y, rcond=None)[0]
            fit_te = np.c_[val_te[d].numpy(), np.ones(len(val_te[d]))] @ coef
            lin[d] = torch.from_numpy(fit_te)
            mean[d] = torch.full_like(t_te[d].double(), float(y.mean()))
            yt = t_te[d].double().numpy()
            # r: of the linear readout with the label on held-out frames (one value: of the value itself, up to sign)
            res[f"r_{d}"] = float(np.corrcoef(fit_te, yt)[0, 1]) if fit_te.std() > 0 else float("nan")
        res["linear_test"] = errors(te, t_te, lin)
        res["mean_test"] = errors(te, t_te, mean)
        return res

    history = []
    n_train = tr[0].shape[0]
    g = torch.Generator().manual_seed(args.seed)
    t0 = time.perf_counter()
    history.append(evaluate(0))
    bar = tqdm(range(1, args.steps + 1), desc="se3 probe", unit="step")
    for step in bar:
        idx = torch.randint(n_train, (args.batch_size,), generator=g)
        raw, p0, p1, action = tr[0][idx], tr[2][idx], tr[3][idx], tr[4][idx]
        aug_yaw = None
        if cfg.augment and not args.no_augment:
            raw, p0, p1, m = perturb(raw, p0, p1, rot_sigma=math.radians(cfg.aug_rotation_std_deg), return_transform=True)
            aug_yaw = transform_yaw(m)
        targets = se3_labels(action, cfg.n_rotations, aug_yaw, cfg.se3_tilt_frame)
        losses = policy.regression_losses(raw, p0, p1, targets)
        loss = sum(v.mean() for v in losses.values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        bar.set_postfix(loss=f"{loss.item():.4f}")
        if step % args.eval_every == 0 or step == args.steps:
            history.append(evaluate(step))
            h = history[-1]
            tqdm.write(f"step {step}: test head " + ", ".join(f"{k} {v:.1f}" for k, v in h["head_test"].items())
                       + " | linear " + ", ".join(f"{k} {v:.1f}" for k, v in h["linear_test"].items())
                       + " | r " + ", ".join(f"{d} {h['r_' + d]:.2f}" for d in SE3_DOFS))
    wall = time.perf_counter() - t0

    label = args.label or (", ".join(args.set) or "paper head") + f", lr {args.lr:g}" + (
        ", no augmentation" if args.no_augment else "")
    lines = []
    if args.out is None or not args.out.exists():
        lines += ["# SE(3) regression probe (benchmarks/se3_probe.py)", "",
                  "Regression-only training at the labelled pick / place / bin; errors on held-out demos "
                  "(train-frame errors in brackets): z [mm], Euler roll / pitch [deg], yaw-free tilt [deg]. "
                  "'linear' = a least-squares line on the window-averaged correlation values (the features "
                  "without the MLP), 'mean' = the training mean (what a head that learnt nothing reaches); "
                  "r = held-out correlation of the linear readout with the label.", ""]
    lines += [f"## {label}", "", f"Command: `{command}`", "",
              f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, torch threads {torch.get_num_threads()}; "
              f"{n_train} training frames (episodes 0-{args.train - 1}), {te[0].shape[0]} held-out frames; batch "
              f"{args.batch_size}, width divisor {args.width_divisor}; {wall / 60:.1f} min.", "",
              "| step | head z | head roll | head pitch | head tilt | linear z | linear roll | linear pitch | linear tilt | r z / roll / pitch |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for h in history:
        ht, hr, lt = h["head_test"], h["head_train"], h["linear_test"]
        cells = [f"{ht[k]:.1f} ({hr[k]:.1f})" for k in SCALES] + [f"{lt[k]:.1f}" for k in SCALES]
        rs = " / ".join(f"{h['r_' + d]:.2f}" for d in SE3_DOFS)
        lines.append(f"| {h['step']} | " + " | ".join(cells) + f" | {rs} |")
    m = history[-1]["mean_test"]
    lines += ["", "Mean-label baseline (held-out): " + ", ".join(f"{k} {m[k]:.1f} {UNITS[k]}" for k in SCALES), ""]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
