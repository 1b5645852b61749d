"""Figures of the quickstart report that no other module draws: a target-stacking episode strip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from goalrl.core.figures import pyplot, save_png

TARGET_RGB = np.array([120, 170, 230], dtype=np.float64)  # light blue: target cells
STATE_RGB = np.array([196, 148, 92], dtype=np.float64)  # wood: occupied cells
MAX_FRAMES = 24  # at most this many panels in the strip


def grid_frame(state: np.ndarray, goal: np.ndarray, cell_px: int = 12) -> np.ndarray:
    """RGB uint8 ``[H*cell_px, W*cell_px, 3]``: target cells tinted, occupied cells in wood."""
    img = np.full((*state.shape, 3), 245.0)
    img[goal > 0] = 0.5 * img[goal > 0] + 0.5 * TARGET_RGB
    img[state > 0] = STATE_RGB
    big = np.kron(img, np.ones((cell_px, cell_px, 1)))
    big[::cell_px, :, :] *= 0.85  # faint cell lines
    big[:, ::cell_px, :] *= 0.85
    return big.round().astype(np.uint8)


def greedy_episode(run_dir: Path, seed: int) -> tuple[list[np.ndarray], np.ndarray, bool]:
    """Roll out the run's best policy for one episode of its stacking task.

    Returns the state grids (first state to the last), the target grid and whether it succeeded.
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from goalrl.agents.evaluate import checkpoint_config
    from goalrl.agents.policy import load_policy
    from goalrl.envs.registry import make_env_from_config

    actor = load_policy(run_dir, "best")
    cfg = checkpoint_config(run_dir, "best")
    env = make_env_from_config(cfg, batch_size=[1], seed=seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        roll = env.rollout(env.max_steps, actor, break_when_any_done=True)
    states = [roll["observation"][0, t].numpy() for t in range(roll.shape[-1])]
    states.append(roll["next", "achieved_goal"][0, -1].numpy())
    success = bool(roll["next", "is_success"][0, -1].item())
    return states, roll["desired_goal"][0, 0].numpy(), success


def episode_strip(run_dir: Path, out_png: Path, seed: int = 0) -> bool:
    """Draw one greedy episode of ``run_dir``'s policy as a row of frames; return its success."""
    plt = pyplot()

    states, goal, success = greedy_episode(Path(run_dir), seed)
    keep = np.unique(np.linspace(0, len(states) - 1, min(len(states), MAX_FRAMES)).round().astype(int))
    fig, axes = plt.subplots(1, len(keep) + 1, figsize=(1.3 * (len(keep) + 1), 1.6), squeeze=False)
    axes[0][0].imshow(grid_frame(goal, goal))
    axes[0][0].set_title("target", fontsize=7)
    for ax, t in zip(axes[0][1:], keep, strict=True):
        ax.imshow(grid_frame(states[t], goal))
        ax.set_title(f"t={t}", fontsize=7)
    for ax in axes[0]:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("success" if success else "not built", fontsize=8)
    save_png(fig, out_png, dpi=100, bbox_inches="tight")
    return success
