"""``goalrl quickstart``: the end-to-end tour, as a subpackage.

``tour`` runs it (a small dataset, a stability classifier, a stacking agent, the engines' labels,
a recording) and ``report`` writes its HTML page with the figures of ``figures``.
"""

from goalrl.experiments.quickstart.tour import QUICKSTART_OWNED, run

__all__ = ["QUICKSTART_OWNED", "run"]
