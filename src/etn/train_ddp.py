"""``etn train``, data-parallel: ``torchrun --nproc_per_node N -m etn.train_ddp TASK --data D --out RUN ...``.

Takes exactly ``etn train``'s arguments and runs its command (the same option parsing,
checks and training loop) in a process group (``etn.distributed``): ``--batch-size`` is the
batch of one SGD step over all processes, split equally among them. ``etn train --ddp N``
starts this with torchrun on the local machine; for several machines, run torchrun on each
(``--nnodes``, ``--rdzv-endpoint``) with a run folder they all see. Only rank 0 prints the
summary line; every rank prints its errors.
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str] | None = None) -> None:
    from etn import distributed

    argv = sys.argv[1:] if argv is None else list(argv)
    distributed.enable()
    if os.environ.get("RANK", "0") != "0":
        sys.stdout = open(os.devnull, "w")  # one summary line (rank 0's); errors still reach stderr
    from etn.cli import main as cli_main

    cli_main(["train", *argv])


if __name__ == "__main__":
    main()
