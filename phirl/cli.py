"""The ``phirl`` command line: train, evaluate, demos, labels, and the quick core demo."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table
from tqdm import tqdm

from phirl.render import CLIP_SIZE

app = typer.Typer(
    help="PHIRL: reward learning from demonstrations plus progress labels.", no_args_is_help=True
)
demos_app = typer.Typer(
    help="Generate and inspect demonstration datasets (robomimic HDF5).", no_args_is_help=True
)
labels_app = typer.Typer(help="Progress labels in the reference JSON format.", no_args_is_help=True)
app.add_typer(demos_app, name="demos")
app.add_typer(labels_app, name="labels")
experiment_app = typer.Typer(
    help="Experiment grids: methods x datasets x seeds x fractions x ablations.", no_args_is_help=True
)
app.add_typer(experiment_app, name="experiment")
analyse_app = typer.Typer(help="Analyses of trained rewards.", no_args_is_help=True)
app.add_typer(analyse_app, name="analyse")
console = Console()

#: Called as ``hook(result, data_dir)`` after a successful ``demos import``; a returned string is
#: printed. The service (``backend.cli``) adds its database registration here, so this module
#: never imports the web stack.
IMPORT_HOOKS: list[Callable[[Any, Path], str | None]] = []


def _fail(message: str) -> typer.Exit:
    console.print(f"[red]error:[/red] {message}")
    return typer.Exit(code=2)


@app.command()
def train(
    out: Annotated[Path, typer.Option(help="Output folder.")],
    demos: Annotated[
        Path | None, typer.Option(help="Demonstrations (robomimic-layout HDF5); or the config's.")
    ] = None,
    algo: Annotated[
        str | None,
        typer.Option(
            help="phirl (default), or a baseline: airl, pref, airlpref, rank2reward, ppo (env reward)."
        ),
    ] = None,
    task: Annotated[str | None, typer.Option(help="Task alias (default fastlift) or gymnasium id.")] = None,
    labels: Annotated[
        Path | None, typer.Option(help="Progress labels: reference JSON file or folder.")
    ] = None,
    preferences: Annotated[
        Path | None,
        typer.Option(help="Segment preferences (JSON, `phirl labels simulate-preferences`): pref, airlpref."),
    ] = None,
    annotated_fraction: Annotated[
        float | None, typer.Option(help="Fraction of demos whose labels are used (default 0.2).")
    ] = None,
    steps: Annotated[int | None, typer.Option(help="Env steps of training (default 200000).")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed (default 0).")] = None,
    n_envs: Annotated[int | None, typer.Option(help="Parallel envs (default 8).")] = None,
    eval_episodes: Annotated[
        int | None, typer.Option(help="Episodes of the final evaluation (default 100).")
    ] = None,
    eval_first_seed: Annotated[
        int | None,
        typer.Option(help="First env seed of the final evaluation (default 2000000000); no demo's."),
    ] = None,
    selection_first_seed: Annotated[
        int | None,
        typer.Option(help="First env seed of in-training evaluations (keep_best; default 1000000000)."),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(
            help="JSON with any TrainConfig fields (`phirl tune`'s best_config.json); the flags given "
            "override it, the flags not given leave it as it is."
        ),
    ] = None,
    bc_epochs: Annotated[
        int | None, typer.Option(help="Behaviour-cloning warm start epochs (default 0: none).")
    ] = None,
    learner: Annotated[
        str | None,
        typer.Option(
            help="The generator's RL algorithm: ppo (default, the paper's) or sac (off-policy, "
            "replay samples rewarded by the current learned reward; settings under sac: in --config)."
        ),
    ] = None,
    collector: Annotated[
        str | None,
        typer.Option(
            help="PPO rollouts: auto (workers where it can, else sb3), sb3 (SB3's, in this "
            "process), workers (in the env processes) or async (workers, one policy update "
            "behind); the last two need a subprocess vec env (robosuite tasks)."
        ),
    ] = None,
    resume: Annotated[bool, typer.Option(help="Continue from OUT/checkpoint.")] = False,
) -> None:
    """Train a reward (PHIRL or a baseline) and a PPO policy on it; writes metrics, summary, nets.

    Evaluation seeds that overlap the demos' reset seeds (or each other) are refused (exit 2).
    """
    from phirl.demos.hdf5 import DatasetFormatError
    from phirl.labels.preferences import PreferenceFormatError
    from phirl.labels.reference_json import LabelFormatError
    from phirl.train import TrainConfig, make_trainer

    base: dict[str, Any] = {}
    if config is not None:
        try:
            base = json.loads(config.read_text())
        except (OSError, ValueError) as exc:
            raise _fail(f"--config {config}: {exc}") from exc
        if not isinstance(base, dict):
            raise _fail(f"--config {config}: a JSON object of TrainConfig fields")
    if resume and (out / "config.json").exists():
        base = json.loads((out / "config.json").read_text())
    given = {
        "algo": algo,
        "task": task,
        "demos": str(demos) if demos else None,
        "labels": str(labels) if labels else None,
        "preferences": str(preferences) if preferences else None,
        "annotated_fraction": annotated_fraction,
        "total_steps": steps,
        "seed": seed,
        "n_envs": n_envs,
        "eval_episodes": eval_episodes,
        "bc_epochs": bc_epochs,
        "collector": collector,
        "learner": learner,
        "eval_first_seed": eval_first_seed,
        "selection_first_seed": selection_first_seed,
    }
    base.update({k: v for k, v in given.items() if v is not None})
    if not base.get("demos"):
        raise _fail("a demos file is required: --demos, or demos in the --config file")
    try:
        cfg = TrainConfig.from_dict(base)
        trainer = make_trainer(cfg, out)
    except (ValueError, DatasetFormatError, LabelFormatError, PreferenceFormatError) as exc:
        raise _fail(str(exc)) from exc
    if resume:
        from phirl.train import has_checkpoint

        console.print(
            f"resuming from {out / 'checkpoint'}"
            if has_checkpoint(out)
            else f"no checkpoint in {out}: training from the start"
        )
    bar = tqdm(total=cfg.total_steps, unit="step", desc=f"{cfg.algo} {cfg.task}", dynamic_ncols=True)
    if resume:
        bar.update(min(cfg.total_steps, trainer.model.num_timesteps))

    def on_round(line: dict[str, Any]) -> None:
        bar.update(min(line["steps"], cfg.total_steps) - bar.n)
        post = {"disc_acc": f"{line.get('disc_acc', 0):.2f}"}
        if line.get("eval_return") is not None:
            post["eval"] = f"{line['eval_return']:.1f}"
        bar.set_postfix(post)

    try:
        summary = trainer.run(resume=resume, on_round=on_round)
    finally:
        trainer.close()
        bar.close()
    _print_summary(summary, out)


@app.command()
def tune(
    spec: Annotated[Path, typer.Argument(help="Tuning spec (YAML or JSON; see phirl.tune).")],
    out: Annotated[Path | None, typer.Option(help="Output folder (default data/tunes/NAME).")] = None,
    storage: Annotated[
        str | None,
        typer.Option(
            help="Optuna storage URL shared by every worker (default sqlite:///OUT/study.db); "
            "postgresql+psycopg://... for several machines (its own database or schema)."
        ),
    ] = None,
    workers: Annotated[int, typer.Option(help="Trials training at once, one process each.")] = 1,
) -> None:
    """Search a method's settings on one dataset (Optuna TPE, pruning on in-training evaluations).

    Trials are scored on selection seeds only; the best trial's full config is written to
    OUT/best_config.json for `phirl train --config` and experiment specs. A stopped study goes on
    where it was: run the same command again.
    """
    from phirl.tune import TuneSpecError, load_spec, open_study, run_tune, write_best

    if workers < 1:
        raise _fail("--workers: at least 1")
    try:
        parsed = load_spec(spec)
    except (TuneSpecError, OSError) as exc:
        raise _fail(str(exc)) from exc
    folder = out or Path("data/tunes") / parsed.name
    url = storage or f"sqlite:///{(folder / 'study.db').resolve()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        open_study(parsed, url)  # the storage reachable, the study this spec's
    except TuneSpecError as exc:
        raise _fail(str(exc)) from exc
    except Exception as exc:  # a bad URL, no server, no driver: say so, not a traceback
        raise _fail(f"--storage {url}: {type(exc).__name__}: {exc}") from exc
    console.print(
        f"tuning {parsed.method} on {Path(parsed.files['demos']).name}: {parsed.trials} trials, "
        f"{len(parsed.params)} settings, {workers} worker(s); trials in {folder}"
    )
    bar = tqdm(total=parsed.trials, unit="trial", desc=f"study {parsed.name}", dynamic_ncols=True)
    stopped: Exception | None = None
    try:
        run_tune(parsed, folder, url, workers, on_progress=lambda n: bar.update(min(n, bar.total) - bar.n))
    except (RuntimeError, KeyboardInterrupt) as exc:
        stopped = RuntimeError(str(exc) or "interrupted")
    finally:
        bar.close()
    result = write_best(parsed, open_study(parsed, url), folder)  # whatever finished, kept
    table = Table(title=f"study {parsed.name}: validation return of each trial")
    for col in ("trial", "state", "validation return", *[p.name for p in parsed.params]):
        table.add_column(col, justify="right")
    for trial in result["trials"]:
        value = "-" if trial["value"] is None else f"{trial['value']:.2f}"
        values = [str(trial["params"].get(p.name)) for p in parsed.params]
        table.add_row(str(trial["number"]), trial["state"], value, *values)
    console.print(table)
    failed = [t for t in result["trials"] if t["state"] == "FAIL" and "error" in t]
    for trial in failed[-3:]:
        console.print(f"[yellow]trial {trial['number']} failed:[/yellow] {trial['error']}")
    if "best" in result:
        console.print(f"best: trial {result['best']['number']}, config in {folder / 'best_config.json'}")
    else:
        console.print("[yellow]no trial finished[/yellow]")
    if stopped is not None:
        raise _fail(f"the study stopped early: {stopped}; run the same command to go on")
    if "best" not in result:
        raise typer.Exit(code=1)


def _print_summary(summary: dict[str, Any], out: Path) -> None:
    table = Table(title=f"{summary['algo']} on {summary['task']} (seed {summary['seed']})")
    for col in ("steps", "eval return", "std", "success", "steps/s"):
        table.add_column(col, justify="right")

    def num(key: str, fmt: str) -> str:
        return "-" if summary.get(key) is None else format(summary[key], fmt)

    table.add_row(
        str(summary["steps"]),
        num("eval_return", ".2f"),
        num("eval_return_std", ".2f"),
        num("eval_success", ".0%"),
        str(summary.get("steps_per_s")),
    )
    console.print(table)
    console.print(f"results in {out}")


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(help="A folder written by `phirl train`.")],
    episodes: Annotated[int, typer.Option(help="Episodes (env seeds FIRST_SEED..FIRST_SEED+N-1).")] = 100,
    policy: Annotated[
        str,
        typer.Option(help="final (policy.zip) or best (policy_best.zip, the best in-training evaluation)."),
    ] = "final",
    first_seed: Annotated[
        int | None,
        typer.Option(
            help="First env seed (default: the run's own final seeds, its eval_first_seed); "
            "never a demo's reset seed or an in-training evaluation's."
        ),
    ] = None,
) -> None:
    """Evaluate a trained policy: mean and std of env return, success rate; writes eval.json."""
    from phirl.evaluate import POLICY_FILES, evaluate_run

    if policy not in POLICY_FILES:
        raise _fail(f"--policy must be one of {', '.join(POLICY_FILES)}")
    if episodes < 1:
        raise _fail("--episodes must be at least 1")
    try:
        with tqdm(total=episodes, unit="episode", desc="evaluating") as bar:
            result = evaluate_run(run_dir, episodes, policy, first_seed, on_episode=lambda _n: bar.update(1))
    except (FileNotFoundError, ValueError) as exc:  # SeedOverlapError and DatasetFormatError too
        raise _fail(str(exc)) from exc
    name = "eval.json" if policy == "final" else f"eval_{policy}.json"
    (run_dir / name).write_text(json.dumps(result.to_dict(), indent=2))
    seeds = f" (env seeds {result.seeds[0]}..{result.seeds[-1]})" if result.seeds else ""
    console.print(
        f"return {result.mean_return:.2f} +- {result.std_return:.2f}, success {result.success_rate:.0%} "
        f"over {episodes} episodes{seeds}"
    )


@demos_app.command("generate")
def demos_generate(
    out: Annotated[Path, typer.Option(help="Output HDF5 file.")],
    task: Annotated[str, typer.Option(help="fastlift, or lift / can (robosuite).")] = "fastlift",
    profile: Annotated[str, typer.Option(help="ph, mh, better, okay or worse.")] = "ph",
    num: Annotated[int, typer.Option(help="Number of demos.")] = 50,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    horizon: Annotated[
        int | None, typer.Option(help="Env horizon (default 100 fastlift, 256 robosuite).")
    ] = None,
    terminate_on_success: Annotated[
        bool, typer.Option(help="fastlift: episodes (demos and training) end on success.")
    ] = False,
) -> None:
    """Generate demos with scripted operators of graded skill."""
    from phirl.demos.generate import GENERATOR_TASKS, PROFILES, generate
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.summary import summarize

    if task not in GENERATOR_TASKS:
        raise _fail(f"no scripted operators for task {task!r}: use one of {', '.join(GENERATOR_TASKS)}")
    if profile not in PROFILES:
        raise _fail(f"unknown profile {profile!r}: use one of {', '.join(PROFILES)}")
    if num < 1:
        raise _fail("--num must be at least 1")
    if terminate_on_success and task != "fastlift":
        raise _fail("--terminate-on-success is a fastlift option; robosuite tasks only truncate")
    with tqdm(total=num, unit="demo", desc=f"{task} {profile}") as bar:
        ds = generate(
            task,
            profile,
            num,
            seed=seed,
            horizon=horizon,
            on_demo=lambda _i: bar.update(1),
            terminate_on_success=terminate_on_success,
        )
    write_dataset(out, ds)
    _print_dataset(summarize(ds, with_success=True), title=f"wrote {num} demos to {out}")


@demos_app.command("expert")
def demos_expert(
    out: Annotated[Path, typer.Option(help="Output HDF5 file.")],
    num: Annotated[int, typer.Option(help="Number of demos.")] = 50,
    steps: Annotated[int, typer.Option(help="PPO training steps of the expert.")] = 250_000,
    seed: Annotated[
        int, typer.Option(help="Seed of the expert's training; demo i starts at seed 1000 + i.")
    ] = 0,
    deterministic: Annotated[
        bool, typer.Option(help="Record the expert's mean actions instead of sampled ones.")
    ] = False,
    save_policy: Annotated[Path | None, typer.Option(help="Also save the expert (SB3 zip).")] = None,
) -> None:
    """FastLift demos from an RL expert (PPO on the shaped reward), full-horizon, sampled actions."""
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.rl_expert import RLExpertConfig, record_policy_demos, train_rl_expert
    from phirl.demos.summary import summarize

    if num < 1:
        raise _fail("--num must be at least 1")
    if steps < 1:
        raise _fail("--steps must be at least 1")
    with tqdm(total=steps, unit="step", desc="training the PPO expert") as bar:
        expert = train_rl_expert(RLExpertConfig(steps=steps, seed=seed), on_steps=bar.update)
    if save_policy is not None:
        expert.save(save_policy)
    with tqdm(total=num, unit="demo", desc="recording") as bar:
        ds = record_policy_demos(
            expert, num, seed=1000, deterministic=deterministic, on_demo=lambda _i: bar.update(1)
        )
    write_dataset(out, ds)
    _print_dataset(summarize(ds, with_success=True), title=f"wrote {num} demos to {out}")


def _print_dataset(summary: dict[str, Any], title: str) -> None:
    console.print(
        f"{title}: env {summary['env_name']} (type {summary['env_type']}), {summary['demos']} demos, "
        f"{summary['steps']} steps, length {summary['length_mean']:.1f} "
        f"(min {summary['length_min']}, max {summary['length_max']})"
    )
    table = Table("group", "demos", "success", "length mean", "min", "max")
    masks = ", ".join(f"{k} {v}" for k, v in summary["masks"].items())
    if masks:
        console.print(f"masks: {masks}")
    for name, g in summary["groups"].items():
        succ = "" if g.get("success") is None else f"{g['success']:.0%}"
        table.add_row(
            name, str(g["demos"]), succ, f"{g['length_mean']:.1f}", str(g["length_min"]), str(g["length_max"])
        )
    console.print(table)


@demos_app.command("info")
def demos_info(path: Annotated[Path, typer.Argument(help="HDF5 file.")]) -> None:
    """Check a dataset and print a summary: demos, lengths, env, masks."""
    from phirl.demos.hdf5 import DatasetFormatError, read_dataset
    from phirl.demos.summary import summarize

    try:
        ds = read_dataset(path, load_obs=False)
    except DatasetFormatError as exc:
        raise _fail(str(exc)) from exc
    _print_dataset(summarize(ds), title=str(path))


@demos_app.command("import")
def demos_import(
    path: Annotated[Path, typer.Argument(help="A robomimic-layout HDF5 file.")],
    name: Annotated[str | None, typer.Option(help="Dataset name (default: the file's stem).")] = None,
    data_dir: Annotated[Path, typer.Option(envvar="PHIRL_DATA_DIR", help="Data folder.")] = Path("data"),
    check: Annotated[int, typer.Option(help="Demos whose states are replayed to check obs.")] = 5,
    force: Annotated[bool, typer.Option(help="Replace a dataset of the same name.")] = False,
) -> None:
    """Check a dataset, replay its states, and register it under DATA_DIR/datasets/NAME.hdf5."""
    from phirl.demos.hdf5 import DatasetFormatError
    from phirl.demos.importer import import_dataset

    try:
        result = import_dataset(path, data_dir, name=name, check_demos=check, force=force)
    except (DatasetFormatError, FileExistsError) as exc:
        raise _fail(str(exc)) from exc
    _print_dataset(result.summary, title=f"imported {path} as {result.name!r}")
    if result.replay is not None:
        console.print(
            f"replayed {result.replay.demos} demos: largest obs difference {result.replay.worst:.2e}"
            + (
                f" (not produced by the env: {result.replay.unmatched_keys})"
                if result.replay.unmatched_keys
                else ""
            )
        )
        own = result.replay.scenes.get("own", 0)
        if own:
            console.print(
                f"[yellow]{own} demos replayed in this env's own scene:[/yellow] robosuite "
                "could not load their model_file (recorded with another robosuite version?)"
            )
    if result.filled_obs:
        console.print("the file had no observations: recomputed them by replaying states")
    console.print(f"registered at {result.path}")
    for hook in IMPORT_HOOKS:
        message = hook(result, data_dir)
        if message:
            console.print(message)


@demos_app.command("hacking")
def demos_hacking(
    kind: Annotated[str, typer.Option(help="lift-drop-loop (Lift) or touch-and-stay (PickPlaceCan).")],
    out: Annotated[Path, typer.Option(help="Output HDF5 file.")],
    num: Annotated[int, typer.Option(help="Number of trajectories.")] = 5,
    horizon: Annotated[int, typer.Option(help="Steps per trajectory.")] = 256,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Record scripted reward-hacking trajectories, for analysing what a learned reward pays for."""
    from phirl.demos.generate import HACKING, generate_hacking
    from phirl.demos.hdf5 import write_dataset

    if kind not in HACKING:
        raise _fail(f"unknown behaviour {kind!r}: use one of {', '.join(sorted(HACKING))}")
    if num < 1:
        raise _fail("--num must be at least 1")
    ds = generate_hacking(kind, num, seed=seed, horizon=horizon)
    write_dataset(out, ds)
    console.print(f"wrote {num} {kind} trajectories ({HACKING[kind]}, {horizon} steps each) to {out}")


@demos_app.command("render")
def demos_render(
    path: Annotated[Path, typer.Argument(help="A robosuite dataset (HDF5).")],
    out: Annotated[Path, typer.Option(help="Output folder for clips, posters and manifest.json.")],
    camera: Annotated[str, typer.Option(help="robosuite camera name.")] = "agentview",
    size: Annotated[int, typer.Option(help="Frame width and height in pixels (even).")] = CLIP_SIZE,
    segments: Annotated[int, typer.Option(help="Equal segments per demo.")] = 10,
    workers: Annotated[int, typer.Option(help="Rendering processes.")] = 2,
) -> None:
    """Render each demo to an MP4, per-segment MP4s and posters; skips demos already rendered."""
    import os

    from phirl.demos.hdf5 import DatasetFormatError, read_dataset
    from phirl.render.clips import RenderSpec, render_dataset

    if size < 16 or size % 2:
        raise _fail("--size must be an even number of pixels, at least 16")
    if segments < 1:
        raise _fail("--segments must be at least 1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        total = len(read_dataset(path, load_obs=False).demos)
        with tqdm(total=total, unit="demo", desc="rendering") as bar:
            manifest = render_dataset(
                path,
                out,
                RenderSpec(camera, size, segments),
                workers=workers,
                on_demo=lambda _n: bar.update(1),
            )
    except DatasetFormatError as exc:
        raise _fail(str(exc)) from exc
    frames = sum(d["frames"] for d in manifest["demos"].values())
    console.print(
        f"rendered {len(manifest['demos'])} demos ({frames} frames) to {out}; manifest.json written"
    )


@labels_app.command("simulate")
def labels_simulate(
    demos: Annotated[Path, typer.Option(help="Demonstrations (HDF5).")],
    out: Annotated[Path, typer.Option(help="Output folder for demo_N.json files.")],
    task: Annotated[
        str, typer.Option(help="Task whose progress oracle to use (robosuite files: taken from the file).")
    ] = "fastlift",
    segments: Annotated[int, typer.Option(help="Equal segments per demo.")] = 10,
    noise: Annotated[float, typer.Option(help="Gaussian noise (progress points).")] = 3.0,
    scale: Annotated[float, typer.Option(help="Annotator scale.")] = 1.0,
    offset: Annotated[float, typer.Option(help="Annotator offset.")] = 0.0,
    rounding: Annotated[float, typer.Option(help="Round to multiples of this.")] = 5.0,
    panel: Annotated[
        int,
        typer.Option(
            help="A panel of this many simulated annotators who differ in scale, offset, noise and "
            "rounding (phirl.labels.simulated.SimulatedPanel), demo i labelled by member i mod N; "
            "0: one annotator with the options above. The members are written to OUT.panel.json."
        ),
    ] = 0,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Label every demo with a simulated annotator (privileged progress oracle), or a panel of them."""
    import dataclasses
    import json

    from phirl.demos.hdf5 import read_dataset
    from phirl.labels.oracle import dataset_oracle
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator, SimulatedPanel

    if panel < 0:
        raise _fail("--panel must be 0 (one annotator) or the number of annotators")
    ds = read_dataset(demos, load_obs=False)
    ann = SimulatedAnnotator(scale=scale, offset=offset, noise=noise, rounding=rounding)
    members = SimulatedPanel(size=panel, seed=seed) if panel else None
    rng = np.random.default_rng(seed)
    try:
        with dataset_oracle(ds, task) as oracle:
            if members is not None:
                labels = members.annotate_all(list(tqdm(ds.demos, unit="demo")), oracle, rng, segments)
            else:
                labels = [ann.annotate(d, oracle(d), rng, segments) for d in tqdm(ds.demos, unit="demo")]
    except ValueError as exc:
        raise _fail(str(exc)) from exc
    written = write_labels(out, labels)
    if members is not None:
        record = {
            "panel": dataclasses.asdict(members),
            "members": [dataclasses.asdict(a) for a in members.annotators()],
        }
        Path(f"{out}.panel.json").write_text(json.dumps(record, indent=2))
        console.print(f"panel of {panel}: members in {out}.panel.json")
    console.print(f"wrote {len(written)} label files to {out}")


@labels_app.command("simulate-preferences")
def labels_simulate_preferences(
    demos: Annotated[Path, typer.Option(help="Demonstrations (HDF5).")],
    out: Annotated[Path, typer.Option(help="Output JSON file of judged pairs.")],
    pairs: Annotated[int, typer.Option(help="Number of segment pairs.")] = 500,
    task: Annotated[
        str, typer.Option(help="Task whose oracle to use (robosuite: from the file).")
    ] = "fastlift",
    segments: Annotated[int, typer.Option(help="Equal segments per demo.")] = 10,
    error_rate: Annotated[float, typer.Option(help="Probability of flipping a non-tied answer.")] = 0.0,
    tie_margin: Annotated[float, typer.Option(help="Progress points within which a pair is 'equal'.")] = 1.0,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Judge random segment pairs with a simulated annotator (more progress is preferred)."""
    from phirl.demos.hdf5 import read_dataset
    from phirl.labels.oracle import dataset_oracle
    from phirl.labels.preferences import SimulatedPreferenceAnnotator, sample_pairs, write_preferences

    if not 0.0 <= error_rate <= 0.5:
        raise _fail("--error-rate must be between 0 and 0.5")
    if pairs < 1:
        raise _fail("--pairs must be at least 1")
    ds = read_dataset(demos, load_obs=False)
    by_name = ds.by_name()
    rng = np.random.default_rng(seed)
    judge = SimulatedPreferenceAnnotator(error_rate=error_rate, tie_margin=tie_margin)
    cache: dict[tuple[str, int], float] = {}
    try:
        with dataset_oracle(ds, task) as oracle:
            fns: dict[str, Any] = {}

            def progress(seg: Any, frame: int) -> float:
                key = (seg.demo, frame)
                if key not in cache:
                    if seg.demo not in fns:
                        fns[seg.demo] = oracle(by_name[seg.demo])
                    cache[key] = float(fns[seg.demo](by_name[seg.demo].states[frame]))
                return cache[key]

            chosen = sample_pairs(ds.demos, pairs, rng, segments)
            labels = [judge.judge(p, progress, rng) for p in tqdm(chosen, unit="pair")]
    except ValueError as exc:
        raise _fail(str(exc)) from exc
    n = write_preferences(out, labels)
    counts = {k: sum(lab.label == k for lab in labels) for k in ("left", "right", "equal")}
    console.print(f"wrote {n} judged pairs to {out}: {counts}")


@labels_app.command("check")
def labels_check(path: Annotated[Path, typer.Argument(help="A label file or folder.")]) -> None:
    """Validate label files and report their quirks."""
    from phirl.labels.reference_json import LabelFormatError, read_labels

    try:
        _, report = read_labels(path)
    except LabelFormatError as exc:
        raise _fail(str(exc)) from exc
    counts = ", ".join(f"{n} segments: {c}" for n, c in sorted(report.segment_counts.items()))
    console.print(
        f"{report.demos} demos, {report.segments} segments ({counts}); "
        f"edited starts {report.edited_starts}, decreasing {report.decreasing}, gaps {report.gaps}"
    )


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the demo's data and run.")] = Path("data/demo"),
    steps: Annotated[int, typer.Option(help="Training steps.")] = 60_000,
) -> None:
    """The quick core demo: generate mixed-skill fastlift demos, simulate labels, train PHIRL, evaluate."""
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator
    from phirl.tasks.fastlift import progress_from_state

    out.mkdir(parents=True, exist_ok=True)
    demos_path, labels_dir = out / "fastlift_mh.hdf5", out / "labels"
    console.print("[bold]1/3[/bold] generating 60 mixed-skill fastlift demos")
    ds = generate_fastlift("mh", 60, seed=0)
    write_dataset(demos_path, ds)
    console.print("[bold]2/3[/bold] simulating progress labels (10 segments per demo)")
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    write_labels(labels_dir, [ann.annotate(d, progress_from_state, rng) for d in ds.demos])
    console.print(f"[bold]3/3[/bold] training PHIRL for {steps} steps")
    train(demos=demos_path, out=out / "phirl", labels=labels_dir, steps=steps, eval_episodes=20)
    _explain_demo(out, steps)


def _explain_demo(out: Path, steps: int) -> None:
    """What the demo's run shows: the learned reward against true progress on unseen scenes."""
    import json

    from phirl.demos.generate import generate_fastlift
    from phirl.reward_quality import progress_correlation, true_progress

    held = generate_fastlift("mh", 20, seed=5000)  # reset seeds 5000..5019: not the demos' 0..59
    truth = true_progress(held, "fastlift")
    learned = progress_correlation(out / "phirl", held, truth)
    summary = json.loads((out / "phirl" / "summary.json").read_text())
    console.print(
        "\n[bold]What this shows[/bold]: a smoke run of the pipeline (demos, labels, PHIRL, "
        "evaluation), too short for the policy to learn to lift. The study's PHIRL runs (300,000 steps, "
        "demos from PPO experts) end at 41% success on average, half the seeds lifting (docs/RESULTS.md).\n"
        f"- the learned reward g on 20 held-out demos from new scenes: Spearman with the task's true "
        f"progress {learned['pooled']:.2f} over all frames, {learned['per_demo_median']:.2f} within "
        "demos (1 = ranks states exactly as progress does, 0 = unrelated)\n"
        f"- the policy after {steps:,} steps: {summary['eval_success']:.0%} success, return "
        f"{summary['eval_return']:.1f} over {summary['eval_episodes']} episodes",
        soft_wrap=True,
    )


@experiment_app.command("run")
def experiment_run(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML or JSON; see phirl.experiment).")],
    out: Annotated[Path | None, typer.Option(help="Output folder (default data/experiments/NAME).")] = None,
    workers: Annotated[int, typer.Option(help="Runs training at once, one process each.")] = 1,
    seed: Annotated[
        list[int] | None, typer.Option(help="Train only this seed's runs (repeat for several).")
    ] = None,
) -> None:
    """Train every run of the grid not finished yet (resuming checkpoints), then report."""
    from phirl.experiment import expand, load_spec, report, run_experiment, select_seeds

    try:
        data = load_spec(spec)
        runs = expand(data, spec.parent)
    except (OSError, ValueError) as exc:  # SpecError is a ValueError
        raise _fail(str(exc)) from exc
    out = out or Path("data") / "experiments" / str(data.get("name", spec.stem))
    only = sorted(set(seed)) if seed else None
    if only is not None:
        try:
            runs = select_seeds(runs, only)
        except ValueError as exc:
            raise _fail(str(exc)) from exc
    bar = tqdm(total=len(runs), unit="run", desc=str(data.get("name", spec.stem)), dynamic_ncols=True)
    failed = []

    def on_run(run: Any, summary: dict[str, Any] | None) -> None:
        if summary is None:
            failed.append(run.path)
        else:
            bar.set_postfix({"last": run.path, "return": f"{summary['eval_return']:.1f}"})
        bar.update(1)

    run_experiment(data, out, workers=workers, root=spec.parent, on_run=on_run, only_seeds=only)
    bar.close()
    result = report(out)
    _print_report(result)
    console.print(f"report: {out / 'report.md'}, {out / 'report.png'}")
    if failed:
        raise _fail(f"{len(failed)} runs failed (see their error.txt): {', '.join(failed[:5])}")


@experiment_app.command("report")
def experiment_report(
    out: Annotated[Path, typer.Argument(help="An experiment's output folder.")],
) -> None:
    """Aggregate a grid's finished runs: table, Welch's t-test against phirl, bar chart."""
    from phirl.experiment import report

    if not (out / "experiment.json").exists():
        raise _fail(f"{out} is not an experiment folder (no experiment.json)")
    _print_report(report(out))


def _print_report(result: dict[str, Any]) -> None:
    table = Table(
        title=str(result["name"]), caption=f"primary: {result.get('primary_metric', 'final policy')}"
    )
    cols = (
        "dataset",
        "variant",
        "runs",
        "return",
        "success",
        "diff vs phirl (95% CI)",
        "g",
        "p",
        "seeds/arm",
    )
    for col in cols:
        table.add_column(col, justify="right")
    for r in result["rows"]:
        ci = ""
        if r.get("diff") is not None and r.get("ci_low") is not None:
            ci = f"{r['diff']:+.2f} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]"
        table.add_row(
            r["dataset"],
            r["variant"],
            str(r["runs"]),
            f"{r['return_mean']:.2f} +- {r['return_std']:.2f}",
            f"{100 * r['success_mean']:.0f}% +- {100 * r['success_std']:.0f}%",
            ci,
            "" if r.get("hedges_g") is None else f"{r['hedges_g']:+.2f}",
            "" if r["p"] is None else f"{r['p']:.3f}",
            "" if r.get("seeds_needed") is None else str(r["seeds_needed"]),
        )
    console.print(table)
    if result["missing_runs"]:
        console.print(f"{result['missing_runs']} runs have not finished")


def _labelled_runs(run: list[str]) -> dict[str, list[str]]:
    """``LABEL=RUN_FOLDER`` options by label (a label given again is another seed)."""
    runs: dict[str, list[str]] = {}
    for item in run:
        label, sep, folder = item.partition("=")
        if not sep or not label:
            raise _fail(f"--run wants LABEL=RUN_FOLDER, got {item!r}")
        if not (Path(folder) / "reward_net.pt").exists():
            raise _fail(f"{folder} has no reward_net.pt (not a finished run)")
        runs.setdefault(label, []).append(folder)
    return runs


@analyse_app.command("progress")
def analyse_progress(
    out: Annotated[Path, typer.Option(help="Output path without suffix: writes .json and .md.")],
    run: Annotated[
        list[str] | None,
        typer.Option(help="LABEL=RUN_FOLDER of a trained reward; repeat (a label again: another seed)."),
    ] = None,
    experiment: Annotated[
        Path | None, typer.Option(help="An experiment folder: every finished run, by dataset/variant.")
    ] = None,
    demos: Annotated[
        Path | None,
        typer.Option(
            help="Judge every run on these held-out demos (default: each run's own; refused when they "
            "share scenes with a run's training demos)."
        ),
    ] = None,
) -> None:
    """Spearman correlation of each learned reward with the task's true progress along demos."""
    from phirl.demos.hdf5 import DatasetFormatError
    from phirl.reward_quality import experiment_runs, progress_report

    runs = _labelled_runs(run or [])
    if experiment is not None:
        if not (experiment / "experiment.json").exists():
            raise _fail(f"{experiment} is not an experiment folder (no experiment.json)")
        runs |= experiment_runs(experiment)
    if not runs:
        raise _fail("give --run LABEL=RUN_FOLDER or --experiment FOLDER with finished runs")
    try:
        result = progress_report(runs, out, demos)
    except (OSError, ValueError, DatasetFormatError) as exc:
        raise _fail(str(exc)) from exc
    table = Table(
        "run", "runs", "progress, all frames", "progress, within demos", "dense, all frames", "dense, within"
    )
    for label, e in result["labels"].items():
        table.add_row(
            label,
            str(len(e["runs"])),
            *(
                f"{e[f'{k}_mean']:.3f} +- {e[f'{k}_std']:.3f}"
                for k in ("pooled", "per_demo_median", "dense_pooled", "dense_per_demo_median")
            ),
        )
    console.print(table)
    console.print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")


@analyse_app.command("hacking")
def analyse_hacking(
    trajectories: Annotated[
        Path, typer.Argument(help="Scripted hacking trajectories (`phirl demos hacking`).")
    ],
    run: Annotated[
        list[str],
        typer.Option(
            help="LABEL=RUN_FOLDER of a trained reward; repeat for each (a label again: another seed)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output path without suffix: writes .json and .png.")],
) -> None:
    """Normalised cumulative reward of each trained reward along the hacking trajectories."""
    from phirl.demos.hdf5 import DatasetFormatError
    from phirl.reward_hacking import hacking_report

    runs = _labelled_runs(run)
    try:
        result = hacking_report(runs, trajectories, out)
    except (OSError, ValueError, DatasetFormatError) as exc:
        raise _fail(str(exc)) from exc
    for label, final in result["final"].items():
        spread = (
            f" +- {final['std']:.3f} over {len(final['per_run'])} runs" if len(final["per_run"]) > 1 else ""
        )
        console.print(f"{label}: {final['mean']:.3f}{spread} at the end")
    console.print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    app()
