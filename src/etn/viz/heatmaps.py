"""What a policy attends to: its pick and place distributions drawn on an observation.

``render_policy(policy, obs)`` makes one figure with three panels in the heightmap
frame (rows along world +y, columns along world +x, as ``etn show``), after a first panel
with the goal image for a goal-conditioned observation:

1. the colour image with the policy's action (and the demonstrated one, if given);
2. the pick distribution: softmax over pixels (and, for a gripper whose pick
   network has angle channels, the maximum over angles), over the colour image;
3. the place distribution given the policy's pick: softmax over (rotation,
   pixel), maximum over rotations, over the colour image.

Probabilities are shown on a log scale (a confident model puts nearly all mass
on a few pixels, and the rest is what shows where else it looks).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from etn.viz.show import draw_action, world_ticks

#: Log10 of the smallest probability drawn (the colour scale's bottom).
LOG_FLOOR = -12.0


def _log_probs(logits: torch.Tensor) -> np.ndarray:
    """log10 of the softmax over all entries of ``logits``, maximum over leading axes -> (H, W)."""
    flat = torch.log_softmax(logits.reshape(-1).float(), dim=0).reshape(logits.shape)
    while flat.dim() > 2:
        flat = flat.max(dim=0).values
    return (flat / math.log(10.0)).cpu().numpy()


def render_policy(policy, obs: dict, demo: tuple | None = None, title: str = ""):
    """A matplotlib Figure of ``policy``'s pick and place distributions on one observation.

    Args:
        policy: an :class:`etn.policy.Policy`.
        obs: the observation as the policy takes it (``Episode.obs``): ``color`` uint8 (H, W, 3),
            ``depth`` float32 (H, W) heights in metres, ``pixel_size``, ``bounds``, and ``goal``
            (``{"color", "depth"}``) for a goal-conditioned policy; the goal image, when given,
            is drawn first.
        demo: optional ``(pick, place)`` of a demonstration, each (x, y, theta), drawn dashed grey.
        title: figure title.
    """
    from matplotlib.figure import Figure

    coder = policy.coder
    color, depth = obs["color"], obs["depth"]
    goal = obs.get("goal")
    if policy.agent.inputs == "state":
        raise ValueError("a GT-state policy sees object poses, not images: it has no pick and place maps to draw")
    plan = policy.plan(obs)
    if "pick_logits" not in plan:
        raise ValueError("this policy regresses its poses (Conv-MLP): it has no pick and place maps to draw")
    action = plan["action"]
    pick_map = _log_probs(plan["pick_logits"])
    place_map = _log_probs(plan["place_logits"])
    bounds, ps = np.asarray(coder.bounds), coder.pixel_size
    h, w = depth.shape
    panels = [("colour, policy action", color, None), ("pick log10 p", color, pick_map),
              ("place log10 p (max over rotations)", color, place_map)]
    if goal is not None:
        panels.insert(0, ("goal image", goal["color"], None))
    fig = Figure(figsize=(2.53 * len(panels), 4.6), dpi=120, facecolor="white")
    axes = fig.subplots(1, len(panels))
    image = None
    for k, (ax, (name, back, heat)) in enumerate(zip(axes, panels)):
        ax.imshow(back, interpolation="nearest")
        if heat is not None:
            image = ax.imshow(np.maximum(heat, LOG_FLOOR), cmap="inferno", vmin=LOG_FLOOR, vmax=0.0,
                              interpolation="nearest", alpha=0.8)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_title(name, fontsize=8)
        world_ticks(ax, bounds, ps, show_y=(k == 0))
        draw_action(ax, action["pick"], action["place"], bounds, ps)
    px, py, pth = action["pick"]
    qx, qy, qth = action["place"]
    fig.text(0.5, 0.04, f"policy: pick ({px:.3f}, {py:+.3f}) θ {math.degrees(pth):+.0f}°   "
             f"place ({qx:.3f}, {qy:+.3f}) θ {math.degrees(qth):+.0f}°", ha="center", fontsize=8)
    if demo is not None:
        (dx, dy, _), (ex, ey, eth) = demo
        fig.text(0.5, 0.01, f"demonstration: pick ({dx:.3f}, {dy:+.3f})   place ({ex:.3f}, {ey:+.3f}) "
                 f"θ {math.degrees(eth):+.0f}°", ha="center", fontsize=8, color="0.35")
        for ax in axes:
            for xy in ((dx, dy), (ex, ey)):
                u, v = coder.pixel(xy)
                ax.plot([v], [u], marker="x", ms=7, mew=1.6, color="white")
    cbar = fig.colorbar(image, ax=list(axes), shrink=0.7, pad=0.02)
    cbar.set_label("log10 probability", fontsize=7)
    cbar.ax.tick_params(labelsize=6)
    fig.suptitle(title or "policy heatmaps", fontsize=10, fontweight="bold")
    return fig, plan


def show_policy(run, data, index: int = 0, step: int = 0, out_png="policy.png", checkpoint: str = "last",
                device: str = "auto") -> dict:
    """Draw the policy of run ``run`` on observation ``step`` of episode ``index`` of ``data``.

    Returns a flat dict: task, index, step, the policy's pick/place cells and the
    probability it gives the demonstrated pick cell (``p_demo_pick``).
    """
    from pathlib import Path

    from etn.viz.show import load_episode_at, save_figure
    from etn.policy import load_policy

    policy = load_policy(run, device=device, checkpoint=checkpoint)
    ep = load_episode_at(data, index)
    if not 0 <= step < ep.n_obs:
        raise IndexError(f"step {step} out of range: episode {index} has observations 0..{ep.n_obs - 1}")
    if ep.task != policy.config.task:
        raise ValueError(f"episode is from task {ep.task!r} but the policy was trained on {policy.config.task!r}")
    demo = (ep.pick[step], ep.place[step]) if step < ep.n_steps else None
    title = f"{ep.task}  episode {index} (seed {ep.seed})  observation {step}  checkpoint step {policy.step}"
    fig, plan = render_policy(policy, ep.obs(step), demo=demo, title=title)
    path = Path(data)
    width, height = save_figure(fig, out_png, path.parent if path.is_file() else path)
    result = {"task": ep.task, "index": int(index), "step": int(step), "checkpoint_step": policy.step,
              "pick_uv": "%d,%d" % plan["pick_uv"], "place_uv": "%d,%d" % plan["place_uv"],
              "place_bin": plan["place_bin"], "width": int(width), "height": int(height)}
    if demo is not None:
        u, v = policy.coder.pixel(demo[0][:2])
        result["p_demo_pick"] = float(f"{10.0 ** float(_log_probs(plan['pick_logits'])[u, v]):.3g}")
    return result
