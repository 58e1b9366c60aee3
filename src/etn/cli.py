"""The ``etn`` command line: tasks, demos, import, show, train, evaluate, plot, doctor, bench.

Every subcommand ends by printing one line of ``key=value`` pairs (for scripts).
Heavy imports happen inside the commands so ``etn --help`` is instant.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

import typer

from etn.config import TrainConfig
from etn.precision import check_precision

app = typer.Typer(
    help="Equivariant Transporter Networks: learn pick-and-place from a few demonstrations.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks (not tests): simulator, models, learning.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")
import_app = typer.Typer(help="Convert demonstrations made elsewhere into etn datasets (docs/DATA.md).",
                         no_args_is_help=True)
app.add_typer(import_app, name="import")


def _emit(**fields) -> None:
    from etn.io import summary_line

    typer.echo(summary_line(fields))


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", err=True, fg="red")
    raise typer.Exit(code=2)


@app.command()
def tasks() -> None:
    """List the benchmark tasks with their step limits and end effectors."""
    from etn.tasks.registry import make_task, task_names

    names = task_names()
    for name in names:
        task = make_task(name)
        typer.echo(f"{name:28s} max_steps={task.max_steps:<3d} effector={task.effector}")
    _emit(command="tasks", n_tasks=len(names))


@app.command()
def demos(
    task: str = typer.Argument(..., help="task name, see `etn tasks`"),
    split: str = typer.Option("train", help="train (even seeds) or test (odd seeds)"),
    episodes: int = typer.Option(10, min=1, help="number of successful episodes to store"),
    out: Path = typer.Option(..., help="dataset folder (created; re-running resumes)"),
    workers: int = typer.Option(1, min=1, help="worker processes (with --ray: Ray actors)"),
    ray: Optional[str] = typer.Option(None, "--ray", metavar="ADDRESS",
                                      help="run the episodes as Ray actors: 'local' starts Ray here, else a "
                                           "cluster address (auto, HOST:6379, ray://HOST:10001); the files are "
                                           "those of a local run; needs Ray, the optional 'ray' extra"),
) -> None:
    """Generate oracle demonstrations and store one lossless file per episode."""
    from etn.demos import generate

    if split not in ("train", "test"):
        _fail(f"--split must be 'train' or 'test', got {split!r}")
    try:
        result = generate(task, split, episodes, out, workers=workers, ray=ray)
    except ValueError as err:
        _fail(str(err))
    _emit(command="demos", task=task, split=split, **result)


@import_app.command("npz")
def import_npz(
    src: Path = typer.Argument(..., help="folder of per-episode .npz files (color, depth, pick, place, reward?)"),
    dst: Path = typer.Argument(..., help="dataset folder to create (new or empty)"),
    task: str = typer.Option(..., help="task name stored with the episodes (`etn train` needs one of `etn tasks`)"),
    split: str = typer.Option("train", help="split name stored with the episodes"),
    source: str = typer.Option("imported", help="where the demonstrations come from (stored as meta source)"),
) -> None:
    """Convert a folder of per-episode .npz files into an etn dataset (every step checked)."""
    from etn.data.npz_import import import_npz as run_import
    from etn.io import warn
    from etn.tasks.registry import task_names

    if task not in task_names():
        warn(f"{task!r} is not one of etn's tasks (`etn tasks`): `etn train` needs one, as the task decides "
             f"the end effector and the validation scenes")
    try:
        result = run_import(src, dst, task, split, source=source)
    except ValueError as err:
        _fail(str(err))
    _emit(command="import", format="npz", task=task, split=split, **result)


@app.command()
def show(
    path: Path = typer.Argument(..., help="dataset folder (or one episode file)"),
    episode: int = typer.Option(0, help="episode index in the folder"),
    out: Path = typer.Option(Path("episode.png"), help="PNG to write"),
    policy: Path = typer.Option(None, help="a run folder: draw its pick and place heatmaps instead"),
    step: int = typer.Option(0, min=0, help="with --policy: which observation of the episode"),
    checkpoint: str = typer.Option("last", help="with --policy: last, best or a step number"),
) -> None:
    """Draw an episode's observations with its actions, or (--policy) what a policy attends to."""
    try:
        if policy is None:
            from etn.viz.show import show_episode

            result = show_episode(path, episode, out)
        else:
            from etn.viz.heatmaps import show_policy

            result = show_policy(policy, path, episode, step, out, checkpoint=checkpoint)
    except (ValueError, IndexError, FileNotFoundError) as err:
        _fail(str(err))
    _emit(command="show", out=str(out), **(result or {}))


@app.command()
def train(
    ctx: typer.Context,
    task: str = typer.Argument(..., help="task name, see `etn tasks`"),
    data: Path = typer.Option(..., help="folder of training demonstrations (`etn demos`)"),
    out: Path = typer.Option(..., help="run folder (re-running the same command resumes)"),
    agent: str = typer.Option("equivariant", help="agent, see `etn agents`"),
    demos: int = typer.Option(1, min=1, help="use the first N episodes of --data"),
    steps: int = typer.Option(1000, min=1, help="SGD steps in total"),
    batch_size: int = typer.Option(1, min=1, help="samples per SGD step (the paper uses 1)"),
    lr: Optional[float] = typer.Option(None, help="Adam learning rate (default: the agent's, `etn agents`; paper: "
                                                  "1e-4; see docs/CONVERGENCE.md)"),
    lr_schedule: str = typer.Option("constant", help="constant, or cosine (decays over --steps)"),
    size: str = typer.Option("lite", help="network size: lite (CPU) or default (paper)"),
    eval_every: int = typer.Option(0, min=0,
                                   help="evaluate on validation seeds (odd, from 10001) every K steps (0: never)"),
    eval_episodes: int = typer.Option(10, min=1, help="validation episodes per periodic evaluation"),
    eval_workers: int = typer.Option(1, min=1, help="processes per periodic evaluation (same rewards as 1; "
                                                    "worth it on spare cores, not beside other runs)"),
    save_every: int = typer.Option(0, min=0, help="checkpoint every K steps (0: automatic)"),
    stop_at: Optional[float] = typer.Option(None, help="stop at the first periodic evaluation whose mean reward "
                                                       "is >= this (0-1; default: train all --steps)"),
    seed: int = typer.Option(0, help="seed for sampling, augmentation and initialisation"),
    augment: bool = typer.Option(True, help="random SE(2) augmentation"),
    padding: str = typer.Option(TrainConfig.padding, help="what the equivariant nets' convs see past the image edge: "
                                                  "replicate (the edge repeated) or zeros (Ravens')"),
    place_border: str = typer.Option(TrainConfig.place_border, help="where the equivariant place pads the scene by "
                                     "the crop radius: input (phi on the padded scene, the authors') or features "
                                     "(phi on the scene, its features padded: faster)"),
    unet_head_input: str = typer.Option(TrainConfig.unet_head_input, help="what the equivariant U-Nets' last conv "
                                        "reads: leaky (the last block's leaky ReLU, so a net cannot go constant), "
                                        "sum (before its ReLU) or relu (as runs before this option)"),
    precision: str = typer.Option(TrainConfig.precision, help="the networks' arithmetic: fp32 (exact symmetry) or "
                                  "bf16 (autocast; ~2x faster where the CPU or GPU has bfloat16, README \"Speed\")"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    threads: Optional[int] = typer.Option(None, min=1, help="torch intra-op threads, fixed (default: one per core "
                                          "while the machine is otherwise idle, fewer while other processes are "
                                          "busy; README \"Threads\")"),
    ddp: int = typer.Option(0, min=0, help="data-parallel training in N processes on this machine (torchrun; gloo "
                                           "on CPU, NCCL on CUDA, one GPU each); --batch-size is split among them"),
) -> None:
    """Train an agent on demonstrations; checkpoints, TensorBoard and metrics.jsonl go to --out."""
    if ddp:
        from etn import distributed

        if distributed.enabled():
            _fail("--ddp starts the processes itself: leave it out under torchrun (etn.train_ddp)")
        distributed.launch(_command_args(ctx, leave_out=("ddp",)), ddp)
        return
    from etn.train import train as run_training

    _threads(threads)
    try:
        config = TrainConfig(
            task=task, data=str(data), out=str(out), agent=agent, size=size, demos=demos, steps=steps,
            batch_size=batch_size, lr=lr, lr_schedule=lr_schedule, augment=augment, seed=seed, device=device,
            eval_every=eval_every, eval_episodes=eval_episodes, save_every=save_every, eval_workers=eval_workers,
            stop_at=stop_at, padding=padding, place_border=place_border, unet_head_input=unet_head_input,
            precision=precision,
        )
        result = run_training(config)
    except ValueError as err:
        _fail(str(err))
    _emit(command="train", task=task, agent=agent, demos=demos, **result)


@app.command()
def evaluate(
    run: Path = typer.Argument(..., help="run folder (or a checkpoint file)"),
    episodes: int = typer.Option(10, min=1, help="test episodes (odd seeds 1, 3, 5, ...)"),
    checkpoint: str = typer.Option("last", help="last, best, a step number, or all"),
    video: Optional[Path] = typer.Option(None, help="write the rollouts as a .gif"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    workers: int = typer.Option(1, min=1, help="processes playing the episodes (each its own simulator and "
                                               "policy copy, one torch thread); same rewards as 1"),
    precision: Optional[str] = typer.Option(None, help="fp32 or bf16 (default: the run's, `etn train --precision`)"),
) -> None:
    """Roll the policy out on unseen test seeds; report mean reward, the share solved and the wall time."""
    from etn.checkpoint import CheckpointError, list_checkpoints
    from etn.evaluate import evaluate_agent, write_video
    from etn.policy import load_agent

    _threads(None)
    try:
        which = [str(s) for s, _ in list_checkpoints(run)] if checkpoint == "all" else [checkpoint]
        if not which:
            _fail(f"{run} holds no checkpoints")
        result = None
        for w in which:
            agent, coder, config, step = load_agent(run, w, device)
            if precision is not None:  # the workers (--workers) rebuild the agent from the config
                config = dataclasses.replace(config, precision=precision)
                agent.precision = check_precision(precision, next(agent.parameters()).device)
            frames = [] if video else None
            result = evaluate_agent(agent, coder, config.task, episodes, next(agent.parameters()).device.type,
                                    progress=True, frames=frames, workers=workers, config=config)
            typer.echo(f"step={step} mean_reward={result['mean_reward']:.4f} solved={result['solved']:.3f} "
                       f"seconds={result['seconds']:.1f}")
            if video:
                write_video(frames, video)
    except (ValueError, CheckpointError) as err:
        _fail(str(err))
    _emit(command="evaluate", task=config.task, agent=config.agent, step=step, episodes=result["episodes"],
          mean_reward=result["mean_reward"], solved=result["solved"], workers=result["workers"],
          seconds=round(result["seconds"], 2))


@app.command()
def plot(
    runs: list[Path] = typer.Argument(..., help="run folders"),
    out: Path = typer.Option(Path("curves.png"), help="PNG to write"),
) -> None:
    """Success (mean reward on test seeds) vs SGD steps of one or several runs."""
    from etn.viz.plots import plot_curves

    try:
        n = plot_curves(runs, out)
    except ValueError as err:
        _fail(str(err))
    _emit(command="plot", out=str(out), runs=len(runs), points=n)


@app.command()
def doctor(
    path: Path = typer.Argument(..., help="a run folder (etn train --out) or a dataset folder (etn demos --out)"),
) -> None:
    """Verify a run or dataset (checksums, shapes, config consistency, leftover temp files): one-line verdict."""
    from etn.doctor import diagnose

    try:
        diag = diagnose(path)
    except ValueError as err:
        _fail(str(err))
    typer.echo(diag.line())
    if not diag.ok:
        raise typer.Exit(code=1)


@app.command()
def agents() -> None:
    """List the agents (models and ablations) that `etn train --agent` accepts."""
    from etn.agents.registry import AGENTS

    for name, spec in AGENTS.items():
        typer.echo(f"{name:24s} lr {spec.lr:<7g} {spec.description}")
    _emit(command="agents", n_agents=len(AGENTS))


@bench_app.command("sim")
def bench_sim(
    task: str = typer.Option("block-insertion", help="task name"),
    episodes: int = typer.Option(20, min=1, help="oracle episodes on test seeds"),
) -> None:
    """Oracle episodes per second, seconds per episode and the oracle's mean reward."""
    from etn.bench.sim import print_result, run

    try:
        result = run(task, episodes)
    except ValueError as err:
        _fail(str(err))
    print_result(result)
    _emit(command="bench-sim", **{k: v for k, v in result.items() if not isinstance(v, (list, dict))})


@bench_app.command("model")
def bench_model(
    sizes: str = typer.Option("lite,default", help="comma-separated model sizes"),
    agents: Optional[str] = typer.Option(None, help="comma-separated agents (default: all)"),
    batches: str = typer.Option("1,8", help="comma-separated batch sizes for the training step"),
    repeats: int = typer.Option(3, min=1, help="timed repeats (median) after a warm-up"),
    warmup: int = typer.Option(1, min=0, help="untimed calls first (training: at least 1)"),
    budget: Optional[float] = typer.Option(None, help="max seconds of timed calls per agent and phase (>= 1 call)"),
    threads: Optional[int] = typer.Option(None, min=1, help="torch intra-op threads (default: torch's)"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="also write the rows to this JSON file"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    precision: str = typer.Option("fp32", help="comma-separated precisions, timed side by side: fp32, bf16"),
    profile: Optional[Path] = typer.Option(
        None, help="also profile one step and one act per agent (time by op group and network) into this folder"
    ),
) -> None:
    """Parameters, step time, act time and memory of every agent, side by side."""
    from etn.bench import model as bench

    try:
        rows = bench.main(
            sizes=tuple(sizes.split(",")),
            agents=tuple(agents.split(",")) if agents else None,
            batches=tuple(_ints(batches, "batches")),
            repeats=repeats,
            warmup=warmup,
            json_out=json_out,
            budget_s=budget,
            threads=threads,
            device=device,
            precisions=tuple(precision.split(",")),
            profile_dir=profile,
        )
    except ValueError as err:
        _fail(str(err))
    ratios = ",".join(f"{r['size']}/b{r['batch']}{'' if r['precision'] == 'fp32' else '/' + r['precision']}:"
                      f"{r['vs_transporter']:.2f}" for r in rows
                      if r["agent"] == "equivariant" and r.get("vs_transporter") is not None)
    _emit(command="bench-model", rows=len(rows), **({"ratio": ratios} if ratios else {}))


@bench_app.command("learn")
def bench_learn(
    tasks: str = typer.Option("block-insertion", help="comma-separated tasks"),
    demos: str = typer.Option("1,10", help="comma-separated numbers of demonstrations"),
    agents: str = typer.Option("equivariant,transporter", help="comma-separated agents"),
    steps: int = typer.Option(200, min=1, help="SGD steps per run"),
    eval_every: int = typer.Option(50, min=1, help="evaluate on validation seeds every K steps"),
    eval_episodes: int = typer.Option(20, min=1, help="validation episodes per periodic evaluation"),
    test_episodes: int = typer.Option(100, min=1, help="test episodes for the best checkpoint"),
    batch_size: int = typer.Option(1, min=1),
    lr: Optional[float] = typer.Option(None, help="Adam learning rate (default: each agent's, `etn agents`)"),
    lr_schedule: str = typer.Option("constant", help="constant, or cosine (decays over --steps)"),
    size: str = typer.Option("lite", help="network size"),
    root: Path = typer.Option(Path("bench-learn"), help="folder for demos and runs"),
    seed: int = typer.Option(0),
    device: str = typer.Option("auto"),
    workers: int = typer.Option(1, min=1, help="processes for demo generation"),
    eval_workers: int = typer.Option(1, min=1, help="processes per validation and test evaluation (same rewards "
                                                    "as 1); 1 by default as cells usually run side by side, "
                                                    "one per core"),
    ray: Optional[str] = typer.Option(None, "--ray", metavar="ADDRESS",
                                      help="run every cell as a Ray task: 'local' starts Ray on this machine, "
                                           "else a cluster address (auto, HOST:6379, ray://HOST:10001; --root "
                                           "on a file system all nodes see); needs Ray, the optional 'ray' extra"),
    place_border: str = typer.Option(TrainConfig.place_border, help="the equivariant place's border (etn train "
                                     "--place-border); other than the default, cells get their own run folders"),
    unet_head_input: str = typer.Option(TrainConfig.unet_head_input, help="what the equivariant U-Nets' last conv "
                                        "reads (etn train --unet-head-input); other than the default, cells get "
                                        "their own run folders"),
    record: Optional[Path] = typer.Option(None, help="append each finished cell (settings, test score, validation "
                                                     "curve, commit) as a JSON line to this file; "
                                                     "`etn bench report` reads it"),
    early_stop: bool = typer.Option(True, help="stop a cell at its first 100% validation score: the checkpoint "
                                               "it picks is the same (ties go to the earliest), sooner"),
) -> None:
    """Train and evaluate agents side by side on the same data and budget (Table 1 layout)."""
    from etn.bench import learn

    _threads(None)  # its training runs follow the cores other jobs leave free, as `etn train`'s
    failures = []
    try:
        grid = dict(tasks=tasks.split(","), demos=_ints(demos, "demos"), agents=agents.split(","), steps=steps,
                    eval_every=eval_every, eval_episodes=eval_episodes, root=root, batch_size=batch_size, size=size,
                    seed=seed, device=device, lr=lr, lr_schedule=lr_schedule, eval_workers=eval_workers,
                    stop_at=1.0 if early_stop else None, place_border=place_border,
                    unet_head_input=unet_head_input)
        if ray is None:
            cells = learn.run(**grid, test_episodes=test_episodes, workers=workers, record=record)
        else:
            from etn.bench import ray_grid

            cells, failures = ray_grid.run(learn.grid(**grid), test_episodes, root, address=ray, workers=workers,
                                           echo=typer.echo, record=record)
    except ValueError as err:
        _fail(str(err))
    for failure in failures:
        typer.secho(f"failed: {failure.line()}", err=True, fg="red")
    _emit(command="bench-learn", cells=len(cells), **({"failed": len(failures)} if ray is not None else {}),
          **{f"{c.task}/{c.agent}/{c.demos}": round(100 * c.test_reward, 1) for c in cells})
    if failures:
        raise typer.Exit(code=1)


@bench_app.command("report")
def bench_report(
    records: Path = typer.Argument(..., help="a JSON-lines file of learn records (`etn bench learn --record`)"),
    tasks: Optional[str] = typer.Option(None, help="comma-separated tasks (default: all in the file)"),
    agents: Optional[str] = typer.Option(None, help="comma-separated agents, in the order of the bars"),
    demos: Optional[str] = typer.Option(None, help="comma-separated numbers of demonstrations"),
    plot: Optional[Path] = typer.Option(None, help="write the bar chart (PNG) here"),
    curves: Optional[Path] = typer.Option(None, help="write the validation curves (PNG, success vs SGD steps, "
                                                     "one panel per task and demos) here"),
) -> None:
    """Measured cells beside the published numbers (markdown table, optional bar chart and curves)."""
    from etn.bench import report

    names = agents.split(",") if agents else None
    try:
        chosen = report.select(report.load_records(records), tasks=tasks.split(",") if tasks else None,
                               agents=names, demos=_ints(demos, "demos") if demos else None)
        if not chosen:
            raise ValueError(f"{records}: no records match the given tasks, agents and demos")
        typer.echo(report.markdown(chosen))
        if plot is not None:
            report.plot(chosen, plot, agents=names)
        if curves is not None:
            report.plot_curves(chosen, curves, agents=names)
    except ValueError as err:
        _fail(str(err))
    _emit(command="bench-report", records=len(chosen), **({"plot": str(plot)} if plot is not None else {}),
          **({"curves": str(curves)} if curves is not None else {}))


@bench_app.command("converge")
def bench_converge(
    tasks: str = typer.Option("block-insertion", help="comma-separated tasks"),
    demos: str = typer.Option("1", help="comma-separated numbers of demonstrations"),
    agents: str = typer.Option("equivariant,transporter", help="comma-separated agents"),
    steps: str = typer.Option("10,20,50,100,200", help="comma-separated SGD steps to evaluate at"),
    seeds: str = typer.Option("0,1,2", help="comma-separated training seeds"),
    test_episodes: int = typer.Option(100, min=1, help="unseen test episodes per checkpoint"),
    size: str = typer.Option("lite", help="network size"),
    lr: Optional[float] = typer.Option(None, help="Adam learning rate (default: each agent's, `etn agents`)"),
    root: Path = typer.Option(Path("bench-converge"), help="folder for demos and runs"),
    place_border: str = typer.Option(TrainConfig.place_border, help="the equivariant place's border (etn train "
                                     "--place-border; a root holds one setting: a resume with the other is refused)"),
    unet_head_input: Optional[str] = typer.Option(None, help="what the equivariant U-Nets' last conv reads (etn "
                                                  f"train --unet-head-input, default {TrainConfig.unet_head_input}; "
                                                  "a root holds one setting; with --from: only its points, "
                                                  "default any)"),
    plot: Optional[Path] = typer.Option(None, help="write the figure (PNG) here"),
    best: bool = typer.Option(False, "--best", help="also print each curve's best step and its score at --at-step "
                                                    "(the paper's group-size table layout)"),
    at_step: Optional[int] = typer.Option(None, min=1, help="the fixed step of --best (default: the largest)"),
    up_to: Optional[int] = typer.Option(None, min=1, help="with --from or --stored: only the checkpoints up to this "
                                        "step (one budget for every curve of the table)"),
    stored: bool = typer.Option(False, "--stored", help="only print (and plot) the points already under --root"),
    record: Optional[Path] = typer.Option(None, help="append the points (with the commit that measured them) as "
                                          "JSON lines to this file, unless it holds them"),
    from_records: Optional[Path] = typer.Option(None, "--from", help="only print (and plot) the points of a --record "
                                                "file, for --tasks, --demos, --agents (and --unet-head-input, if given)"),
    commits: Optional[str] = typer.Option(None, help="with --from: only the points of these comma-separated commits"),
    device: str = typer.Option("auto"),
    workers: int = typer.Option(1, min=1, help="processes for demo generation"),
) -> None:
    """Success vs SGD steps, agents side by side, mean over training seeds (the paper's convergence figure)."""
    from etn.bench import converge

    _threads(None)  # its training runs follow the cores other jobs leave free, as `etn train`'s
    try:
        if up_to is not None and from_records is None and not stored:
            raise ValueError("--up-to only filters the points of --from or --stored")
        if from_records is not None:
            points = converge.load_point_records(from_records, tasks.split(","), _ints(demos, "demos"),
                                                 agents.split(","), commits.split(",") if commits else None,
                                                 None if unet_head_input is None else [unet_head_input])
            if not points:
                raise ValueError(f"{from_records} holds no points for these tasks, demos, agents and commits")
        elif stored:
            points = converge.stored_points(root)
        else:
            points = converge.run(
                tasks.split(","), _ints(demos, "demos"), agents.split(","), _ints(steps, "steps"),
                _ints(seeds, "seeds"), test_episodes=test_episodes, root=root, size=size, lr=lr, device=device,
                workers=workers, place_border=place_border,
                unet_head_input=unet_head_input or TrainConfig.unet_head_input,
            )
        if record is not None and from_records is None:
            converge.record_points(record, points)  # every point: --up-to only narrows what is shown
        if from_records is not None or stored:
            if up_to is not None:
                points = converge.points_up_to(points, up_to)
            converge.print_table(points)
        if plot is not None:
            converge.plot(points, plot)
        if best:
            converge.print_best_table(points, at_step)
    except ValueError as err:
        _fail(str(err))
    summary = converge.summarize(points)
    _emit(command="bench-converge", points=len(points),
          **{f"{t}/{a}/{n}@{s}": round(100 * v[0], 1) for (t, n, a), by in summary.items() for s, v in by.items()})


def _command_args(ctx: typer.Context, leave_out: tuple[str, ...] = ()) -> list[str]:
    """The arguments that give this command the values it was called with (``leave_out``: none of those)."""
    args = []
    for param in ctx.command.params:
        if param.name in leave_out or param.name not in ctx.params or not getattr(param, "opts", None):
            continue
        value = ctx.params[param.name]
        if param.param_type_name == "argument":
            args.append(str(value))
        elif value is None:
            continue
        elif getattr(param, "is_flag", False):
            if value:
                args.append(param.opts[0])
            elif param.secondary_opts:
                args.append(param.secondary_opts[0])
        else:
            args += [param.opts[0], str(value)]
    return args


def _ints(text: str, name: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        _fail(f"--{name} must be comma-separated integers, got {text!r}")


@app.command()
def quickstart(
    task: str = typer.Argument("block-insertion", help="task name"),
    root: Path = typer.Option(Path("quickstart"), help="folder for the demos and the run"),
    demos: int = typer.Option(1, min=1, help="demonstrations to train on"),
    steps: int = typer.Option(50, min=1, help="SGD steps (about 0.7-1 s each for the lite model on 2 CPU cores)"),
    episodes: int = typer.Option(20, min=1, help="test episodes to evaluate on"),
    agent: str = typer.Option("equivariant", help="agent"),
) -> None:
    """The main job: generate demos, train an agent, evaluate it on unseen seeds."""
    from etn.demos import generate
    from etn.evaluate import evaluate_agent
    from etn.policy import load_agent
    from etn.train import train as run_training

    _threads(None)
    try:
        data = root / f"{task}-train"
        generate(task, "train", max(demos, 10), data)
        run_dir = root / f"{task}-{agent}-{demos}demos"
        run_training(TrainConfig(task=task, data=str(data), out=str(run_dir), agent=agent, demos=demos,
                                 steps=steps))
        agent_net, coder, config, step = load_agent(run_dir)
        result = evaluate_agent(agent_net, coder, task, episodes, next(agent_net.parameters()).device.type)
    except ValueError as err:
        _fail(str(err))
    typer.echo(f"{task}: {agent} trained on {demos} demo(s) for {steps} steps -> mean reward "
               f"{100 * result['mean_reward']:.1f}% on {episodes} unseen test seeds "
               f"({100 * result['solved']:.0f}% solved)")
    _emit(command="quickstart", task=task, agent=agent, demos=demos, steps=steps, run=str(run_dir),
          mean_reward=result["mean_reward"], solved=result["solved"])


def _threads(threads: int | None) -> None:
    """A fixed torch thread count, or (None) a governor that follows the cores other processes
    leave free (``etn.threads``); the training and evaluation loops poll it."""
    import torch

    from etn import threads as governed

    if threads is not None:
        torch.set_num_threads(threads)
        governed.set_governor(None)
    else:  # a second command in one process keeps the first one's ceiling, not the count it left
        before = governed.governor()
        governed.set_governor(governed.ThreadGovernor(max_threads=before.max_threads if before else None))


def main(argv: list[str] | None = None) -> None:
    """The console entry point: ``app`` with every expected failure as one ``error:`` line.

    Missing, unreadable or read-only paths (``OSError``), bad values (``ValueError``) and a
    policy refusing to act (``RuntimeError``) end with exit code 2 and no traceback; set
    ``ETN_DEBUG=1`` to see the traceback.
    """
    import os
    import sys

    # Idle OpenMP threads: spinning briefly (OpenMP's default) is the fastest on an idle CPU;
    # where they would spin against another job's threads, the thread governor of train,
    # evaluate, quickstart and bench learn / converge (etn.threads) steps down to the cores left free. Where it cannot
    # read the machine's load (no /proc), idle threads sleep instead. Must be set before torch
    # is imported; an explicit OMP_WAIT_POLICY in the environment wins.
    from etn.threads import passive_waits_needed

    if passive_waits_needed():
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    try:
        app(args=argv, standalone_mode=True)
    except (OSError, ValueError, RuntimeError) as err:
        if os.environ.get("ETN_DEBUG"):
            raise
        typer.secho(f"error: {_describe(err)}", err=True, fg="red")
        sys.exit(2)


def _describe(err: Exception) -> str:
    if isinstance(err, OSError) and err.filename is not None:
        reason = err.strerror or type(err).__name__
        return f"{reason}: {err.filename}"
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


if __name__ == "__main__":  # pragma: no cover
    main()
