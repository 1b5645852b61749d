"""Every number of the paper that a recipe or report puts beside ours, in one place.

Li, Leonardis, Fritz, "Learning Manipulation under Physics Constraints with Visual Perception"
(the seed text). Stability accuracies are percent, success rates fractions; a tuple indexed by
block count follows ``STABILITY_BLOCKS`` or ``STACKING_BLOCKS``. Kept in ``goalrl.core`` so every
layer (the recipes' kit, the study's report) reads the same numbers.
"""

from __future__ import annotations

from collections.abc import Mapping

STABILITY_BLOCKS = (4, 6, 10, 14)
STACKING_BLOCKS = (2, 3, 4)

# "Prediction Performance": intra-group accuracy (%), VGG fine-tuned on 800 px renders
INTRA = {
    "2D-Uni": (93.0, 88.8, 76.4, 71.2),
    "3D-Uni": (99.2, 91.6, 68.4, 57.0),
    "2D-NonUni": (93.2, 88.0, 69.8, 74.8),
}
# cross-group: trained on one half of the block counts, tested on the other
CROSS = {"simple -> complex": 69.9, "complex -> simple": 86.9}
# generalization: one model trained on all groups, tested per group
GENERALIZATION = {
    "2D-Uni": (93.2, 89.0, 83.4, 82.4),
    "3D-Uni": (99.0, 94.8, 76.0, 67.2),
    "2D-NonUni": (95.4, 87.8, 77.2, 78.4),
    "3D-NonUni": (99.8, 93.0, 74.8, 66.2),
}
# human subjects vs the image-based model, accuracy (%) as (human, model) per row and column
HUMAN_ROWS = ("4B", "6B", "10B", "14B")
HUMAN_COLUMNS = ("Uni-2D", "Uni-3D", "NonUni-2D", "NonUni-3D")
HUMAN_VS_MODEL = {
    "4B": ((79.1, 91.7), (93.8, 100.0), (72.9, 93.8), (92.7, 100.0)),
    "6B": ((78.1, 91.7), (83.3, 93.8), (71.9, 87.5), (89.6, 93.8)),
    "10B": ((67.7, 87.5), (72.9, 72.9), (66.7, 72.9), (71.9, 68.8)),
    "14B": ((71.9, 79.2), (68.8, 66.7), (71.9, 81.3), (59.3, 60.4)),
}

# Table "Results for real world test" (single-block stacking): per scene (H, V) prediction
# accuracy (%) and manipulation success (%)
SINGLE_BLOCK_PREDICTION = ((66.7, 100.0), (66.7, 60.0), (88.9, 100.0), (77.8, 80.0), (100.0, 40.0),
                           (66.7, 60.0))
SINGLE_BLOCK_MANIPULATION = ((80.0, 100.0), (66.7, 100.0), (66.7, 100.0), (66.7, 66.7),
                             (100.0, 25.0), (0.0, 0.0))
SINGLE_BLOCK_OVERALL_PREDICTION = 78.6

# gridworld navigation, best test epoch SR: (grid side, agent) -> SR
GRIDWORLD = {(5, "dqn"): 0.67, (5, "gdqn"): 0.97, (7, "dqn"): 0.67, (7, "gdqn"): 0.95}
# target stacking, best test epoch SR and OR per variant for 2 / 3 / 4 blocks
STACKING_SR = {"dqn": (0.70, 0.43, 0.00), "gdqn": (0.72, 0.67, 0.17),
               "gdqn+or": (0.77, 0.63, 0.55), "gdqn+dt": (0.78, 0.65, 0.56)}
STACKING_OR = {"dqn": (0.70, 0.43, 0.03), "gdqn": (0.82, 0.76, 0.41),
               "gdqn+or": (0.84, 0.86, 0.73), "gdqn+dt": (0.88, 0.83, 0.79)}
MLP_WIDTH = 64  # the paper's Q network: 2 hidden layers of 64 ReLU units


def stability_value(table: Mapping[str, tuple[float, ...]], group: str) -> float | None:
    """The number for ``group`` (e.g. "10B-2D-Uni") in a by-variant stability table, or None."""
    n, variant = group.split("B-", 1)
    if variant not in table:
        return None
    return table[variant][STABILITY_BLOCKS.index(int(n))]


def stacking_value(table: Mapping[str, tuple[float, ...]], variant: str, blocks: int) -> float | None:
    """The number of ``variant`` at ``blocks`` blocks in a target-stacking table, or None."""
    return table[variant][STACKING_BLOCKS.index(blocks)] if variant in table else None


def gdqn_sr(blocks: int) -> float:
    """The paper's GDQN (sparse reward) SR at ``blocks`` blocks (the Baxter recipe's reference)."""
    return STACKING_SR["gdqn"][STACKING_BLOCKS.index(blocks)]
