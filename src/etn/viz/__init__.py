"""Drawing: every figure etn makes, each module owning one kind of picture.

* ``show``: one stored episode, step by step (colour | height, the actions drawn on
  them), and the shared drawing helpers (``draw_action``, ``world_ticks``, ``save_figure``).
* ``heatmaps``: what a trained policy attends to: its pick and place distributions
  over an observation (``etn show --policy``).
* ``plots``: learning curves of runs, validation reward vs SGD steps (``etn plot``).

Nothing is imported here: matplotlib (and torch, for ``heatmaps``) load only when a
module is imported, so ``import etn.viz`` stays cheap.
"""
