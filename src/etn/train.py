"""The training loop: demonstrations -> agent, with checkpoints, resume, logging and evaluation.

Read top to bottom: set up (config, data, agent, optimiser), resume from the
last checkpoint if the run folder has one, then loop over SGD steps. Each step
draws a batch of augmented samples, turns it into the agent's inputs and labels
(``BaseAgent.training_batch``: images or the ground-truth state), computes the agent's
loss (the pick / angle / place cross-entropies for the Transporter family) and takes an
Adam step. Every ``save_every`` steps a checkpoint
is written atomically; every ``eval_every`` steps the policy is rolled out on
seeds and the score is logged, so the learning curve is recorded. Those are
*validation* seeds (odd seeds from ``eval_seed_start``), so choosing the best
checkpoint never peeks at the test seeds (1, 3, 5, ...) that ``etn evaluate``
reports on.

The run folder's layout and its metrics records are ``etn.run``'s.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from etn import distributed, threads
from etn.agents.registry import build_agent, inputs_of, unused_settings
from etn.checkpoint import checkpoint_name, latest_valid_checkpoint, load_checkpoint, save_checkpoint
from etn.config import TrainConfig, resolve_device
from etn.data.dataset import DemoDataset
from etn.io import clean_temp_files, folder_lock, warn
from etn.precision import check_precision
from etn.run import append_metrics, config_path, eval_curve, score, tensorboard_writer, train_seconds, truncate_metrics


def make_optimizer(params, lr: float, device) -> torch.optim.Adam:
    """The optimiser ``etn train`` steps: Adam at learning rate ``lr``, with torch's fused kernel on
    CPU and CUDA (one pass over all parameters: a default equivariant agent's step, 150 tensors of
    12.8 M values, 39 -> 10 ms on 2 CPU threads; the same update up to float32 rounding), torch's
    multi-tensor one elsewhere. ``etn bench model`` times the same optimiser."""
    fused = True if torch.device(device).type in ("cpu", "cuda") else None  # None: torch's default choice
    return torch.optim.Adam(params, lr=lr, fused=fused)


def check_same_run(config: TrainConfig, out: str | Path) -> None:
    """``ValueError`` naming the fields unless run folder ``out`` is new or holds ``config``'s run.

    A run may be resumed with other ``TrainConfig.RESUMABLE_CHANGES``; the settings that the
    agent's networks never see (``unused_settings``) are taken from the saved config into ``config``.
    """
    config_file = config_path(Path(out))
    if not config_file.exists():
        return
    saved = TrainConfig.load(config_file)
    for name in unused_settings(config.agent):  # settings this agent's networks never see
        setattr(config, name, getattr(saved, name))
    diff = saved.differences(config)
    if diff:
        saved_values, asked = saved.to_dict(), config.to_dict()
        what = ", ".join(f"{k} (saved {saved_values[k]!r}, now {asked[k]!r})" for k in diff)
        raise ValueError(f"{out} holds a different run (differs in: {what}); use another --out, "
                         "or the saved values to resume it")


def check_same_networks(out: str | Path, agent: str, model_fields: dict) -> None:
    """``ValueError`` naming the fields when run folder ``out`` holds a run whose networks differ from
    ``model_fields`` (``TrainConfig.model_fields``) in a setting agent ``agent`` uses; nothing for a new folder.

    For the benchmarks, which reuse a folder's stored results without training: a run saved before
    a default changed must not pass for one of the new networks."""
    config_file = config_path(Path(out))
    if not config_file.exists():
        return
    saved = TrainConfig.load(config_file)
    diff = [k for k, v in model_fields.items() if k not in unused_settings(agent) and getattr(saved, k) != v]
    if diff:
        what = ", ".join(f"{k} (saved {getattr(saved, k)!r}, now {model_fields[k]!r})" for k in diff)
        raise ValueError(f"{out} holds a run with other networks (differs in: {what}); use another --root, "
                         "or the saved values")


def warn_if_validation_elsewhere(dataset: DemoDataset, config: TrainConfig) -> bool:
    """Warn (``etn.io.warn``) when periodic validation would score data from elsewhere in etn's simulator.

    ``eval_every`` rolls checkpoints out on validation seeds of ``config.task`` in etn's
    simulator, and ``checkpoint="best"`` picks by that curve. For demonstrations made elsewhere
    (``dataset.from_simulator`` is False: a real robot, another simulator) that is not the world
    the data came from, so "best" means best in etn's simulation. Returns True if it warned.
    """
    if not config.eval_every or dataset.from_simulator:
        return False
    warn(f"{config.data} holds {', '.join(dataset.sources)} demonstrations, not etn's simulator's: --eval-every "
         f"validates checkpoints by rolling them out in etn's simulator ({config.task}), not where the data came "
         f"from, so the 'best' checkpoint is the best in simulation")
    return True


def _check_workspace(dataset: DemoDataset, coder, config: TrainConfig) -> None:
    """The dataset's heightmap grid (x, y bounds and cell size) must be the one the agent's coder decodes to."""
    if not (np.allclose(dataset.bounds[:2], np.asarray(coder.bounds)[:2], rtol=0, atol=1e-6)
            and abs(dataset.pixel_size - coder.pixel_size) < 1e-9):
        raise ValueError(f"{config.data} covers the workspace {dataset.bounds.tolist()} at {dataset.pixel_size} m "
                         f"per cell; the agent acts on {np.asarray(coder.bounds).tolist()} at {coder.pixel_size} m")


def _check_goal(dataset, agent, config, goal_task: bool) -> None:
    """A goal-conditioned agent needs goal images (a goal task's demos), and only it can use them."""
    if agent.goal_conditioned and not (goal_task and dataset.has_goal):
        raise ValueError(f"agent {config.agent!r} is goal-conditioned: it needs a goal-conditioned task "
                         f"(goal-*) and its demos, got {config.task} with {'' if dataset.has_goal else 'no '}goal images")
    if not agent.goal_conditioned and (goal_task or dataset.has_goal):
        raise ValueError(f"{config.task} is goal-conditioned: train a goal agent on it "
                         "(equivariant-goal-stack, transporter-goal-stack, transporter-goal-split)")


def _check_state(dataset, agent, config) -> None:
    """A GT-state agent needs the task's state layout and demos that store the state in it."""
    if agent.inputs != "state":
        return
    if not dataset.has_state:
        raise ValueError(f"{config.data}: {dataset.episodes_without_state} of the {dataset.n_episodes} episodes store no "
                         f"ground-truth state, which agent {config.agent!r} trains on; regenerate the demonstrations "
                         f"with this etn (etn demos {config.task} --out NEW_FOLDER)")
    slots = dataset.state.shape[1]
    if slots != config.state_slots:
        raise ValueError(f"{config.data}: its ground-truth states have {slots} slots, {config.task}'s layout has "
                         f"{config.state_slots}; regenerate the demonstrations with this etn (etn demos "
                         f"{config.task} --out NEW_FOLDER)")


def train(config: TrainConfig, progress: bool = True) -> dict:
    """Train (or resume) the run described by ``config``; returns a summary dict.

    Everything is checked (task, data, agent, device, an existing run's config) before
    anything is written, so a refused command leaves the folder as it was. While it runs,
    the run folder is locked: a second writer gets a ``FolderLocked`` error naming this
    process. Resuming skips (and reports) newest checkpoints that fail verification.

    Started by ``etn.train_ddp`` (torchrun), every process of the group runs this: the
    agent is data-parallel, each step's ``batch_size`` samples are split among the
    processes and rank 0 alone writes (``etn.distributed``).
    """
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"run folder {out} exists and is not a folder")
    from etn.tasks.registry import make_task

    task = make_task(config.task)
    config.gripper = task.effector == "gripper"
    ranks, device = distributed.start(resolve_device(config.device))
    if config.batch_size % ranks.world:
        raise ValueError(f"--batch-size {config.batch_size} does not split into {ranks.world} processes: "
                         f"it is the batch of one SGD step over all of them, use a multiple of {ranks.world}")
    dataset = DemoDataset(config.data, config.demos, augment=config.augment)
    if dataset.metadata.get("task") not in (None, config.task):
        raise ValueError(f"{config.data} holds {dataset.metadata.get('task')} demos, not {config.task}")
    if ranks.main:
        warn_if_validation_elsewhere(dataset, config)
    if inputs_of(config.agent) == "state":
        if not task.state_slots:
            raise ValueError(f"{config.task} has no ground-truth state layout (Task.state_slots), which agent "
                             f"{config.agent!r} needs")
        config.state_slots = task.state_size()
    check_same_run(config, out)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    agent, coder = build_agent(config)
    _check_workspace(dataset, coder, config)
    _check_goal(dataset, agent, config, bool(task.goal_conditioned))
    _check_state(dataset, agent, config)
    agent.to(device)
    if ranks.main:
        check_precision(config.precision, device)  # warns where bf16 is emulated (slow)
    optimizer = make_optimizer(agent.parameters(), config.lr, device)

    if not ranks.main:  # rank 0 holds the lock and writes; the others follow its checkpoint
        result = _run(config, out, agent, coder, optimizer, dataset, rng, device, False, ranks)
    else:
        out.mkdir(parents=True, exist_ok=True)
        with folder_lock(out, "`etn train`"):
            for stale in clean_temp_files(out):
                warn(f"removed {stale.name}, left by a killed writer")
            config.save(config_path(out))
            result = _run(config, out, agent, coder, optimizer, dataset, rng, device, progress, ranks)
    distributed.finish()
    return result


def _save_and_evaluate(config, out, agent, coder, optimizer, rng, device, step, save_every, bar, writer,
                       clock) -> bool:
    """Rank 0's checkpoint and periodic evaluation after SGD step ``step``; whether it reached ``stop_at``."""
    saved = step % save_every == 0 or step == config.steps
    if saved:
        save_checkpoint(out / checkpoint_name(step), agent, optimizer, step, config.to_dict(), rng)
    if not _evaluates_at(config, step):
        return False
    reached = _evaluate(config, out, agent, coder, device, step, bar, writer, clock)
    if reached and not saved:  # the run ends here: its last checkpoint is this step's
        save_checkpoint(out / checkpoint_name(step), agent, optimizer, step, config.to_dict(), rng)
    return reached


def _evaluate(config, out, agent, coder, device, step, bar, writer, clock) -> bool:
    """Rank 0's periodic evaluation of the agent as it is after step ``step`` (validation seeds),
    logged to the metrics; whether it reached ``stop_at``."""
    from etn.evaluate import evaluate_agent

    agent.eval()
    result = evaluate_agent(agent, coder, config.task, config.eval_episodes, device, progress=False,
                            seed_start=config.eval_seed_start, workers=config.eval_workers, config=config)
    agent.train()
    record = {"step": step, "eval/mean_reward": result["mean_reward"], "eval/solved": result["solved"],
              "time": round(clock(), 3)}
    append_metrics(out, record)
    if writer:
        writer.add_scalar("eval/mean_reward", result["mean_reward"], step)
    bar.write(f"step {step}: eval mean reward {result['mean_reward']:.3f} solved {result['solved']:.2f}")
    return config.stop_at is not None and score(result["mean_reward"]) >= score(config.stop_at)


def _evaluates_at(config: TrainConfig, step: int) -> bool:
    """Whether SGD step ``step`` ends with a periodic evaluation (every ``eval_every`` and the last)."""
    return bool(config.eval_every) and (step % config.eval_every == 0 or step == config.steps)


def _reached_stop(out: Path, config: TrainConfig) -> int | None:
    """The first evaluated step of ``out`` whose mean reward reached ``config.stop_at`` (None: none did)."""
    if config.stop_at is None:
        return None
    return next((step for step, reward in eval_curve(out) if score(reward) >= score(config.stop_at)), None)


def _resume(out, agent, optimizer, rng, ranks) -> int:
    """Load the newest valid checkpoint of ``out`` (rank 0's pick on every rank); its step, or 0."""
    path = None
    if ranks.main:
        latest = latest_valid_checkpoint(out)
        if latest is not None:
            _, path, skipped = latest
            for bad, reason in skipped:
                warn(f"skipped checkpoint {bad.name}: {reason}")
            if skipped:
                warn(f"resuming from {path.name} (step {latest[0]})")
    path = distributed.broadcast(None if path is None else str(path), ranks)
    if path is None:
        return 0
    return load_checkpoint(path, agent, optimizer, rng)["step"]


def _run(config, out, agent, coder, optimizer, dataset, rng, device, progress, ranks) -> dict:
    start = _resume(out, agent, optimizer, rng, ranks)
    if ranks.main and start:
        truncate_metrics(out, start)
    loss_of = distributed.wrap(agent, ranks, device)  # after the resume: DDP starts from rank 0's parameters

    save_every = config.save_every or (config.eval_every or max(1, min(1000, config.steps // 5)))
    writer = tensorboard_writer(out) if ranks.main else None
    bar = tqdm(total=config.steps, initial=start, disable=not progress, desc="train", unit="step", dynamic_ncols=True)
    agent.train()
    last_loss = float("nan")
    images = agent.inputs != "state"  # the GT-state agents never look at the (costly to warp) images
    t0 = time.perf_counter()
    offset = train_seconds(out, start) if ranks.main and start else 0.0

    def clock() -> float:  # the run's training time: the earlier processes' (from the metrics), then this one's
        return offset + time.perf_counter() - t0

    if ranks.main and start and _evaluates_at(config, start) and start not in dict(eval_curve(out)):
        # killed during the evaluation that follows this checkpoint: the curve must not lack that step
        _evaluate(config, out, agent, coder, device, start, bar, writer, clock)
    # a resumed run that had already stopped (rank 0 reads the metrics)
    stopped = distributed.broadcast(_reached_stop(out, config) if start and ranks.main else None, ranks)
    first = config.steps + 1 if stopped else start + 1
    for step in range(first, config.steps + 1):
        threads.adapt()  # the torch threads follow the cores other processes leave free (etn.threads)
        batch = dataset.batch(config.batch_size, rng, part=(ranks.rank, ranks.world), images=images)
        inputs, labels = agent.training_batch(batch, coder, device)
        with agent.autocast():  # the run's precision (etn.precision); backward runs outside it
            loss, metrics = loss_of(inputs, labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        for group in optimizer.param_groups:
            group["lr"] = config.lr_at(step)
        optimizer.step()
        last_loss = float(loss.detach())
        bar.update(1)
        bar.set_postfix(loss=f"{last_loss:.3f}")
        if step % 10 == 0 or step == config.steps or step == start + 1:
            losses = distributed.mean(metrics, ranks)  # the whole batch's losses
            last_loss = losses["loss"]
            if ranks.main:
                append_metrics(out, {"step": step, **losses, "time": round(clock(), 3)})
            if writer:
                for k, v in losses.items():
                    writer.add_scalar(k, v, step)
        reached = False
        if ranks.main:
            reached = _save_and_evaluate(config, out, agent, coder, optimizer, rng, device, step, save_every,
                                         bar, writer, clock)
        if config.stop_at is not None and _evaluates_at(config, step) and distributed.broadcast(reached, ranks):
            bar.write(f"step {step}: validation reached stop_at {config.stop_at:g}; training stops here")
            stopped = step
            break
    bar.close()
    if writer:
        writer.close()
    elapsed = time.perf_counter() - t0
    done_steps = max((stopped or config.steps) - start, 0)
    return {
        "steps": config.steps,
        "resumed_from": start,
        "stopped_at": stopped,
        "loss": last_loss,
        "seconds": elapsed,
        "train_seconds": clock(),  # from step 0, all the processes that trained the run together
        "steps_per_s": done_steps / elapsed if elapsed > 0 and done_steps else 0.0,
        "samples_per_s": done_steps * config.batch_size / elapsed if elapsed > 0 and done_steps else 0.0,
        "processes": ranks.world,
        "out": str(out),
    }
