"""Data-parallel training: the process group, each process's rank, device and share of the batch.

``etn train`` runs in one process unless ``etn.train_ddp`` started it: ``torchrun
--nproc_per_node N -m etn.train_ddp <etn train's arguments>`` (or ``etn train --ddp N``, which
runs exactly that) calls :func:`enable`, then ``etn train``'s own command. ``etn.train`` then
calls :func:`start` with the run's device, which joins the process group that torchrun's
environment describes (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``/``PORT``):
gloo on the CPU, NCCL on CUDA (one GPU per process, ``cuda:LOCAL_RANK``). In that group

* the agent is wrapped in ``DistributedDataParallel`` (:func:`wrap`): gradients are averaged
  over the processes after every backward pass, so every rank takes the same Adam step;
* the batch of ``--batch-size`` samples of a step is split into equal parts, one per process,
  all drawn from the same generator state (``DemoDataset.batch(part=)``), each rank augmenting
  its own samples: a run's samples, and up to float rounding its parameters, do not depend on
  the number of processes (N processes x batch B/N == one process x batch B);
* rank 0 alone holds the run folder's lock, writes the config, checkpoints (atomically),
  metrics and TensorBoard events, and runs the periodic evaluations while the others wait;
  every rank resumes from the checkpoint rank 0 picks (:func:`broadcast`).

A rank that dies ends the run: torchrun stops the other ranks and exits non-zero, and
``etn train --ddp`` says so in one ``error:`` line (:func:`launch`). Re-running the same
command resumes from the last checkpoint, with any number of processes.
"""

from __future__ import annotations

import datetime
import os
import subprocess
import sys
from dataclasses import dataclass

#: How long a rank waits for the others in one collective operation: rank 0 evaluates on
#: validation seeds (minutes to hours on a CPU) while the others wait in their next all-reduce.
#: A rank that dies is noticed by torchrun at once, not after this.
TIMEOUT = datetime.timedelta(hours=6)

_enabled = False  # set by etn.train_ddp: training joins torchrun's process group
_started = False  # this module created the process group (and so destroys it)


@dataclass(frozen=True)
class Ranks:
    """Where this process stands in the group: ``rank`` of ``world`` (0 of 1 without a group)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """True for the process that writes (rank 0)."""
        return self.rank == 0


def enable() -> None:
    """Make the next ``etn.train.train`` join torchrun's process group (``etn.train_ddp`` calls this)."""
    global _enabled
    _enabled = True


def enabled() -> bool:
    """True when training runs (or is to run) in a process group."""
    if _enabled:
        return True
    if "torch" not in sys.modules:  # no process group without torch (and no need to import it)
        return False
    import torch.distributed as dist

    return dist.is_available() and dist.is_initialized()


def backend(device: str) -> str:
    """The collective backend for ``device``: NCCL on CUDA, gloo on the CPU."""
    return "nccl" if str(device).startswith("cuda") else "gloo"


def start(device: str) -> tuple[Ranks, str]:
    """Join the process group (when :func:`enabled`); returns this process's ranks and device.

    ``device`` is the run's resolved device (``"cpu"`` or ``"cuda"``); with CUDA each process
    takes the GPU of its local rank. Without a group: ``(Ranks(), device)``.

    Raises:
        RuntimeError: data-parallel training was asked for outside torchrun (no ``RANK`` /
            ``WORLD_SIZE`` in the environment), or more processes than GPUs on a CUDA node.
    """
    global _started
    import torch
    import torch.distributed as dist

    if not enabled():
        return Ranks(), device
    if not dist.is_initialized():
        missing = [k for k in ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT") if k not in os.environ]
        if missing:
            raise RuntimeError(f"data-parallel training runs under torchrun (`torchrun --nproc_per_node N -m "
                               f"etn.train_ddp ...` or `etn train --ddp N`); {', '.join(missing)} not set")
        dist.init_process_group(backend(device), timeout=TIMEOUT)
        _started = True
    ranks = Ranks(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", dist.get_rank())))
    if str(device).startswith("cuda"):
        if ranks.local_rank >= torch.cuda.device_count():
            raise RuntimeError(f"rank {ranks.rank} has local rank {ranks.local_rank} but this node has "
                               f"{torch.cuda.device_count()} GPU(s): start at most one process per GPU")
        device = f"cuda:{ranks.local_rank}"
        torch.cuda.set_device(device)
    return ranks, device


def finish() -> None:
    """Wait for every rank, then leave the process group if :func:`start` created it."""
    global _started
    import torch.distributed as dist

    if _started and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
        _started = False


def broadcast(value, ranks: Ranks):
    """Rank 0's ``value`` (any picklable object) on every rank."""
    if ranks.world == 1:
        return value
    import torch.distributed as dist

    box = [value if ranks.main else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def mean(values: dict, ranks: Ranks) -> dict:
    """The mean over the ranks of scalar tensors or floats, as floats (every rank must call it)."""
    if ranks.world == 1:
        return {k: float(v) for k, v in values.items()}
    import torch
    import torch.distributed as dist

    keys = sorted(values)
    device = "cuda" if dist.get_backend() == "nccl" else "cpu"
    stacked = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(stacked)
    return {k: float(v) / ranks.world for k, v in zip(keys, stacked.tolist())}


def wrap(agent, ranks: Ranks, device: str):
    """A module whose ``forward(obs, labels)`` is ``agent.loss(obs, labels)``, data-parallel over the group.

    Without a group the agent's own ``loss``. ``DistributedDataParallel`` hooks the gradient
    averaging onto ``forward``, which ``Agent`` does not have, hence the wrapper; it holds the
    agent's very parameters (checkpoints are written from ``agent`` itself). Buffers are
    synchronised once, not at every step: they are e2cnn's fixed bases.
    """
    if ranks.world == 1:
        return agent.loss
    import warnings

    from torch import nn
    from torch.nn.parallel import DistributedDataParallel

    class AgentLoss(nn.Module):
        def __init__(self, agent):
            super().__init__()
            self.agent = agent

        def forward(self, obs, labels):
            return self.agent.loss(obs, labels)

    # A few e2cnn parameters get gradients whose strides differ from the parameter's only along
    # dimensions of size 1: DDP copies them into its buckets and warns about speed, harmlessly.
    warnings.filterwarnings("ignore", message="Grad strides do not match bucket view strides")
    device_ids = [device] if str(device).startswith("cuda") else None
    return DistributedDataParallel(AgentLoss(agent), device_ids=device_ids, forward_sync_buffers=False)


def launch(args: list[str], nproc: int) -> None:
    """Run ``torchrun --standalone --nproc_per_node nproc -m etn.train_ddp *args`` on this machine.

    Its output goes to this process's. Raises ``RuntimeError`` (one line) when it fails:
    a rank refused the run, failed or was killed (torchrun has then stopped the others).
    """
    if nproc < 1:
        raise ValueError(f"--ddp needs at least 1 process, got {nproc}")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}",
           "-m", "etn.train_ddp", *args]
    code = subprocess.run(cmd).returncode
    if code:
        raise RuntimeError(f"data-parallel training failed (torchrun exit code {code}): a process refused the run, "
                           f"failed or was killed (its message is above); re-running the same command resumes "
                           f"from the last checkpoint")
