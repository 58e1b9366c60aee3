"""etn: Equivariant Transporter Networks for learning pick-and-place from a few demonstrations.

Importing the package registers the gymnasium environments ``etn/<TaskName>-v0``.
Heavy modules (torch, pybullet) are imported lazily, so ``import etn`` stays cheap.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "make_env", "load_policy"]


def make_env(task: str, **kwargs):
    """Create the gymnasium environment of ``task`` (see ``etn tasks`` for the names)."""
    from etn.env import make_env as _make_env

    return _make_env(task, **kwargs)


def load_policy(path, device: str = "auto", checkpoint="last", precision=None):
    """Load a trained policy from a run folder or checkpoint file (no simulator import).

    ``checkpoint``: ``"last"`` (default), ``"best"`` (best validation step) or a step number;
    ``precision``: "fp32" or "bf16" (``etn.precision``; default: the run's); see
    ``etn.policy.load_policy``.
    """
    from etn.policy import load_policy as _load_policy

    return _load_policy(path, device=device, checkpoint=checkpoint, precision=precision)


def _register() -> None:
    try:
        from etn.env import register_envs
    except ImportError:  # the simulator stack is optional for the policy API
        return
    register_envs()


_register()
