"""The ``htspg`` command line: parses, calls :mod:`htspg.runs`, :mod:`htspg.engine` and
:mod:`htspg.figures`, prints.

Progress and logs go to stderr; ``--json`` prints exactly one JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from htspg.errors import HtspgError
from htspg.flags import defaults_epilog
from htspg.threads import default_to_one_thread

default_to_one_thread()


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be an integer >= 1")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors: the bad value and what is allowed, not the usage
    (subcommand parsers inherit this class)."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message`` as one line and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = _Parser(
        prog="htspg",
        description="Heavy-tailed policy gradients (HT-SPG) for sparse-reward continuous control.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS.values():
        options: dict[str, Any] = {"help": command.help, "description": command.description}
        if command.epilog is not None:  # printed as written: one line a task
            options.update(
                epilog=command.epilog(), formatter_class=argparse.RawDescriptionHelpFormatter
            )
        command.arguments(sub.add_parser(command.name, **options))
        for old in command.old_names:
            # parsed the same, absent from the help (a parser given no help= is not listed)
            command.arguments(sub.add_parser(old))
    # the help lists the commands without the old names, which still parse
    sub.metavar = "{" + ",".join(a.dest for a in sub._choices_actions) + "}"
    return parser


def _train_arguments(t: argparse.ArgumentParser) -> None:
    from htspg.distributions import family_names
    from htspg.flags import add_param_flags, grouped, train_params
    from htspg.runs.learners import learner_names

    run, algos, families = train_params()
    for p in run:
        if p.name in ("env", "algo", "policy"):
            choices = {"algo": learner_names(), "policy": family_names()}.get(p.name)
            listed = f" ({', '.join(choices)})" if choices else ""
            t.add_argument(p.flag, default=p.default, help=f"{p.doc}{listed} (default {p.default})")
    t.add_argument("--seeds", default="0", help="seeds, e.g. 0-9 or 0,3,5 (default 0)")
    add_param_flags(t, [(p, []) for p in run], skip=("env", "algo", "policy", "seeds"))
    add_param_flags(
        t.add_argument_group("algorithm hyperparameters ([which algorithms take it])"),
        grouped(algos),
    )
    add_param_flags(t.add_argument_group("policy family parameters"), grouped(families))
    t.add_argument("--out", default="runs", help="output folder (default runs)")
    t.add_argument("--restart", action="store_true", help="ignore existing checkpoints, start over")
    t.add_argument("--json", action="store_true", help="print one JSON object with the results")


def _evaluate_arguments(e: argparse.ArgumentParser) -> None:
    e.add_argument("run_dir", help="a seed folder, or a folder holding seed_* folders")
    e.add_argument(
        "--episodes", type=_positive_int, default=100, help="episodes per seed (default 100)"
    )
    e.add_argument(
        "--seed",
        type=int,
        default=12345,
        help="seed of the evaluation episodes (every run folder sees the same episodes)",
    )
    e.add_argument("--json", action="store_true", help="print one JSON object")


def _plot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", help="a folder of run folders (as written by train)")
    p.add_argument("--out", help="PNG path (default DIR/curves.png)")
    p.add_argument("--statistic", choices=["mean", "iqm"], default="mean")


def _no_arguments(parser: argparse.ArgumentParser) -> None:
    """A command that takes no arguments (``list``)."""


def _reproduce_arguments(r: argparse.ArgumentParser) -> None:
    from htspg.figures.catalog import describe

    r.add_argument("figure", help=describe.figure_choices())
    r.add_argument(
        "--seeds",
        help=f"a number of seeds (0..N-1) or a list like 0-9 ({describe.quick_seeds_help()})",
    )
    r.add_argument("--quick", action="store_true", help=describe.quick_help())
    r.add_argument(
        "--with-peers",
        action="store_true",
        help="add Stable-Baselines3 PPO and SAC (default hyperparameters, the panel's step "
        "budget) to the sparse 1-D panels; needs htspg[sb3]",
    )
    r.add_argument(
        "--env",
        action="append",
        default=[],
        help="run only this task's entries of the figure (repeatable), into the same run "
        "folders: the whole figure then reuses them",
    )
    r.add_argument("--out", default="runs/reproduce", help="output folder")
    _add_backend_argument(r)
    r.add_argument(
        "--seeds-per-job",
        type=_positive_int,
        default=5,
        help="seeds a job trains together (default 5: batched, yet work for 2 workers)",
    )
    _add_executor_arguments(r)


def _tune_arguments(tn: argparse.ArgumentParser) -> None:
    from htspg.figures.catalog import describe

    tn.add_argument("figure", help=describe.tune_choices())
    tn.add_argument("--out", default="runs/tune", help="output folder for the tuning runs")
    tn.add_argument(
        "--seeds-per-job",
        type=_positive_int,
        default=None,
        help="tuning seeds a job trains together (default: all five of a candidate; 1 "
        "balances two workers better when the candidates are few and long)",
    )
    tn.add_argument(
        "--entry",
        action="append",
        default=[],
        metavar="KEY",
        help="tune only this entry (repeatable; e.g. hopper/htspg-cauchy-constant-guidance), "
        "keeping the other entries' stored values",
    )
    _add_executor_arguments(tn)


def _render_arguments(rd: argparse.ArgumentParser) -> None:
    rd.add_argument("run_dir", help="a seed folder, or a folder holding seed_* (the first)")
    rd.add_argument("--out", required=True, help="FILE.gif or FILE.mp4")
    rd.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    rd.add_argument("--size", type=_positive_int, default=240, help="frame width/height px")
    rd.add_argument("--fps", type=_positive_int, default=25, help="frames per second")
    rd.add_argument("--every", type=_positive_int, default=2, help="render every N-th step")
    rd.add_argument(
        "--deterministic",
        action="store_true",
        help="act on the policy's location (the deterministic evaluation), not sampled actions",
    )


def _sweep_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("grid", help="the grid's JSON file")
    s.add_argument("--out", help="output folder (default: the grid's 'out', else runs)")
    s.add_argument(
        "--seeds-per-job", type=_positive_int, help="seeds a job trains together (default: all)"
    )
    _add_executor_arguments(s)
    s.add_argument("--json", action="store_true", help="print one JSON object with the results")


def _demonstrations_arguments(d: argparse.ArgumentParser) -> None:
    from htspg.demos import DEFAULT_PATH

    ds = d.add_subparsers(dest="demonstrations_command", required=True)
    m = ds.add_parser(
        "make",
        help="train a dense-reward PPO demonstrator and record its episodes",
        description="Train SB3 PPO on dense Hopper-v5 until the mean return of its last "
        "WINDOW training episodes reaches TARGET (about 5 minutes on 2 cores), then record "
        "EPISODES deterministic episodes on htspg/SparseHopper-v0 into OUT (.npz) with its "
        "provenance (.json beside it).",
    )
    m.add_argument("--out", default=str(DEFAULT_PATH), help="the .npz to write")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--max-steps", type=int, default=400_000)
    m.add_argument("--target-return", type=float, default=1300.0)
    m.add_argument("--window", type=int, default=20)
    m.add_argument("--episodes", type=int, default=5)
    s = ds.add_parser("show", help="print a demonstrations file's episodes and provenance")
    s.add_argument("path", nargs="?", default=str(DEFAULT_PATH))
    s.add_argument("--json", action="store_true", help="print one JSON object")


def _add_backend_argument(parser: argparse.ArgumentParser) -> None:
    from htspg.rollout import BACKENDS

    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="compiled",
        help="how the 1-D tasks' trajectories are played: compiled (numba, the default; "
        "numpy where a task has no compiled form or numba is missing) or numpy (the reference)",
    )


def _add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    from htspg.engine.executors import EXECUTORS

    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="inprocess",
        help="where jobs run: this process (default), a process pool, or Ray",
    )
    parser.add_argument(
        "--workers",
        type=_positive_int,
        help="processes of the pool / CPUs of a local Ray instance (default: all cores)",
    )
    parser.add_argument(
        "--address", help="Ray: 'auto' or HEAD:6379 of a running cluster (default: start one)"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``htspg`` console script."""
    from htspg.runs.stopping import RunStopped, handle_signals

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in RENAMED_COMMANDS:
        new = RENAMED_COMMANDS[args.command]
        print(
            f"htspg: note: `htspg {args.command}` is deprecated; it is `htspg {new}` now",
            file=sys.stderr,
        )
        args.command = new
    command = COMMANDS[args.command]
    try:
        with handle_signals() if command.trains else nullcontext():
            return command.run(args)
    except HtspgError as exc:
        print(f"htspg: error: {exc}", file=sys.stderr)
        return 2
    except RunStopped as stop:
        print(f"htspg: {stop.message()}", file=sys.stderr)
        return stop.exit_status
    except KeyboardInterrupt:
        print("htspg: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


def _emit(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=None) + "\n")


def _train(args: argparse.Namespace) -> int:
    from htspg.flags import given, train_params
    from htspg.runs.config import make_config, parse_seeds
    from htspg.runs.train import train

    run, algos, families = train_params()
    params = [*run, *(p for ps in (*algos.values(), *families.values()) for p in ps)]
    fixed = ("env", "algo", "policy", "seeds")
    values = given(args, {p.name for p in params if p.name not in fixed})
    config = make_config(args.env, args.algo, args.policy, seeds=parse_seeds(args.seeds), **values)
    result = train(config, args.out, restart=args.restart)
    if args.json:
        _emit(result.to_json())
    else:
        for s in result.summaries:
            print(
                f"seed {s['seed']}: final success rate {s['final_success_rate']:.2f}, "
                f"final return {s['final_mean_return']:.3f}, {s['env_steps']} env steps",
                file=sys.stderr,
            )
        print(f"runs written under {Path(args.out) / config.env}", file=sys.stderr)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from htspg.figures.finished_runs import evaluate_run_dir

    results = evaluate_run_dir(Path(args.run_dir), args.episodes, args.seed)
    if args.json:
        _emit({"run_dir": args.run_dir, "episodes": args.episodes, "seeds": results})
    else:
        for r in results:
            print(
                f"{r['run_dir']}: success rate {r['success_rate']:.3f}, mean return "
                f"{r['mean_return']:.3f}, mean episode length {r['episode_length']:.1f}; "
                f"deterministic: success rate {r['det_success_rate']:.3f}, mean return "
                f"{r['det_mean_return']:.3f}"
            )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from htspg.figures.finished_runs import plot_dir

    path = plot_dir(Path(args.dir), Path(args.out) if args.out else None, args.statistic)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _list(args: argparse.Namespace) -> int:
    from htspg.algorithms import ALGORITHMS
    from htspg.distributions import family_names
    from htspg.envs import ENV_IDS
    from htspg.figures.catalog import figure_descriptions

    print("figures (htspg reproduce NAME [--quick], or all):")
    for name, description in figure_descriptions().items():
        print(f"  {name:<22} {description}")
    print("tasks:")
    for name, env_id in ENV_IDS.items():
        print(f"  {name:<22} {env_id}")
    print("algorithms:  " + ", ".join(ALGORITHMS))
    from htspg.runs.learners import peers_by_extra

    listed = "; ".join(f"{', '.join(n)} (htspg[{x}])" for x, n in peers_by_extra().items())
    print(f"peers:       {listed}; every family")
    print("policies:    " + ", ".join(family_names()))
    return 0


def _seed_list(text: str) -> tuple[int, ...]:
    from htspg.runs.config import parse_seeds

    if text.isdigit():
        if int(text) < 1:
            raise HtspgError(f"--seeds {text} must be at least 1")
        return tuple(range(int(text)))
    return parse_seeds(text)


def _reproduce(args: argparse.Namespace) -> int:
    from htspg.engine.executors import make_executor
    from htspg.figures import catalog
    from htspg.figures.options import with_backend, with_peers, zoo_available
    from htspg.figures.reproduce import run_figure
    from htspg.runs.bc_cache import CACHE_FOLDER, share_fits
    from htspg.runs.defaults import load_tuned
    from htspg.runs.sb3_trainer import require_libraries

    names = catalog.reproduce_all() if args.figure == "all" else [args.figure]
    figures = [catalog.figure(name, quick=args.quick) for name in names]
    figures = [with_backend(fig, args.backend) for fig in figures]
    if args.env:
        from htspg.envs import canonical_env_name

        tasks = [canonical_env_name(env) for env in args.env]
        figures = [fig.only_tasks(tasks) for fig in figures]
    algos = {e.algo for fig in figures for e in fig.entries}
    require_libraries(algos | ({"sb3-sac"} if args.with_peers else set()))
    figures = [zoo_available(fig) for fig in figures]
    if args.with_peers:
        peered = [with_peers(fig) for fig in figures]
        for fig, new in zip(figures, peered, strict=True):
            if new is fig:
                print(f"note: {fig.name} has no sparse 1-D task panel; no peers", file=sys.stderr)
        figures = peered
    executor = make_executor(args.executor, args.workers, args.address)
    for fig in figures:
        default = str(fig.quick_seeds) if args.quick and fig.quick_seeds else "10"
        seeds = _seed_list(args.seeds or default)
        if len(seeds) < 10:
            print(f"note: {len(seeds)} seeds; claims need at least 10", file=sys.stderr)
        if fig.tuned_source and not load_tuned(fig.tuned_source):
            print(f"note: {fig.name} has no tuned values; using the defaults", file=sys.stderr)
        out = Path(args.out) / fig.name
        if any(e.overrides.get("bc_warm_start") for e in fig.entries):
            share_fits(out / "runs", Path(args.out) / CACHE_FOLDER, {e.env for e in fig.entries})
        run_figure(fig, out, seeds=seeds, executor=executor, seeds_per_job=args.seeds_per_job)
        print(f"wrote {out / (fig.name + '.png')} and {out / (fig.name + '.md')}", file=sys.stderr)
        print((out / f"{fig.name}.md").read_text())
    return 0


def _render(args: argparse.Namespace) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "osmesa")
    from htspg.figures.render import play, renderable_run, write_video

    if Path(args.out).suffix.lower() not in (".gif", ".mp4"):
        raise HtspgError(f"--out {args.out} must end in .gif or .mp4")
    episode = play(
        renderable_run(args.run_dir),
        seed=args.seed,
        every=args.every,
        size=args.size,
        deterministic=args.deterministic,
    )
    path = write_video(episode.frames, args.out, fps=args.fps)
    print(
        f"wrote {path}: {len(episode.frames)} frames, {episode.steps} steps survived, "
        f"sparse return {episode.sparse_return:g}"
    )
    return 0


def _tune(args: argparse.Namespace) -> int:
    from htspg.engine.executors import make_executor
    from htspg.figures.tuning import tune

    executor = make_executor(args.executor, args.workers, args.address)
    command = "htspg tune " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else ""
    record = tune(
        args.figure,
        Path(args.out) / args.figure,
        executor=executor,
        command=command,
        seeds_per_job=args.seeds_per_job,
        only=tuple(dict.fromkeys(args.entry)),
    )
    for key, entry in record["entries"].items():
        print(f"{key}: {entry['chosen']}", file=sys.stderr)
    return 0


def _demonstrations(args: argparse.Namespace) -> int:
    from htspg.demos import Demonstrations, describe, make_demonstrations

    if args.demonstrations_command == "make":
        # the command as typed, under the command's current name
        typed = sys.argv[1:2] in ([args.command], *([old] for old in RENAMED_COMMANDS))
        command = " ".join(["htspg", args.command, *sys.argv[2:]]) if typed else ""
        names = ("seed", "max_steps", "target_return", "window", "episodes")
        values = {name: getattr(args, name) for name in names}
        demos = make_demonstrations(args.out, command=command, **values)
        print(f"wrote {args.out} and {Path(args.out).with_suffix('.json')}", file=sys.stderr)
        _emit(demos.summary())
        return 0
    demos = Demonstrations.load(args.path)
    if args.json:
        _emit({"path": args.path, **demos.summary(), "provenance": demos.provenance})
        return 0
    print(describe(demos, args.path))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from htspg.engine.executors import make_executor
    from htspg.engine.grid import Grid
    from htspg.engine.sweep import run_sweep

    grid = Grid.from_json(args.grid)
    if args.seeds_per_job is not None:
        grid = replace(grid, seeds_per_job=args.seeds_per_job)
    executor = make_executor(args.executor, args.workers, args.address)
    report = run_sweep(grid, executor, args.out)
    print(report.table(), file=sys.stderr)
    if args.json:
        _emit(report.to_json())
    return 0 if report.ok else 1


@dataclass(frozen=True)
class _Command:
    """A subcommand: its name and texts, what adds its arguments and what runs it."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None
    #: the text after the options, printed as written (made when the parser is: it reads the
    #: task registry)
    epilog: Callable[[], str] | None = None
    #: it trains, so a signal stops it cleanly at a checkpoint (the others stop at once)
    trains: bool = False
    #: earlier names, parsed the same and left out of the help, kept for a release
    old_names: tuple[str, ...] = ()


#: every subcommand, in the order of the help
COMMANDS = {
    command.name: command
    for command in (
        _Command(
            "train",
            "train one configuration on several seeds",
            _train_arguments,
            _train,
            "Train one (env, algo, policy) on several seeds stepped together. Writes "
            "OUT/<env>/<algo>-<policy>/seed_<k>/ with config.json, progress.csv, summary.json "
            "and checkpoint.npz; an interrupted run resumes from its checkpoint. Every flag but "
            "--out, --restart and --json is a config field; unset, it takes the task's default.",
            epilog=defaults_epilog,
            trains=True,
        ),
        _Command(
            "evaluate",
            "evaluate trained policies on fresh episodes",
            _evaluate_arguments,
            _evaluate,
        ),
        _Command("plot", "plot every configuration found under a folder", _plot_arguments, _plot),
        _Command(
            "list", "list the figures, tasks, algorithms and policy families", _no_arguments, _list
        ),
        _Command(
            "reproduce",
            "reproduce a figure of the paper (see `htspg list`), or all of them",
            _reproduce_arguments,
            _reproduce,
            "Train every configuration of a figure on the reported seeds (tuned "
            "hyperparameters from src/htspg/data/tuned/ applied, the same environment-step "
            "budget for every curve of a panel), then write OUT/<figure>/<figure>.png, .md and "
            "results.json. Finished runs are reused and interrupted ones resume.",
            trains=True,
        ),
        _Command(
            "tune",
            "tune a figure's entries on tuning seeds (equal budget per algorithm)",
            _tune_arguments,
            _tune,
            "Run every entry's candidate settings on tuning seeds 100-104 (the same number and "
            "budget for every tuned entry: six at a quarter of the figure's budget for the 1-D "
            "figures; hopper: the scale, then the step size, then + constant guidance's weight, "
            "200 iterations each) and store the winners in src/htspg/data/tuned/<figure>.json.",
            trains=True,
        ),
        _Command(
            "render",
            "render a Sparse Hopper run's final policy to a GIF or MP4",
            _render_arguments,
            _render,
            "Play one evaluation episode of a Sparse Hopper run's final policy (stochastic, or "
            "--deterministic) and write it as a video, rendered offscreen on the CPU "
            "(MUJOCO_GL=osmesa; needs libosmesa6: make render-deps).",
        ),
        _Command(
            "sweep",
            "run a grid of configurations described in a JSON file",
            _sweep_arguments,
            _sweep,
            "Expand GRID.json (envs × algos × policies × hyperparameters × seeds) into jobs and "
            "run them; finished jobs are skipped and interrupted ones resume, so running the "
            "same command again continues a sweep. See examples/grid_small.json.",
            trains=True,
        ),
        _Command(
            "demonstrations",
            "make or show the Sparse Hopper demonstrations (docs/design.md §5)",
            _demonstrations_arguments,
            _demonstrations,
            old_names=("demos",),  # htspg 0.1's name
        ),
    )
}
#: old command names kept as hidden aliases for a release: old name → the command's name
RENAMED_COMMANDS = {old: c.name for c in COMMANDS.values() for old in c.old_names}


if __name__ == "__main__":
    sys.exit(main())
