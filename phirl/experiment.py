"""Experiment grids: methods x datasets x seeds x annotated fractions x ablations, run and reported.

A spec (YAML or JSON)::

    name: fastlift-baselines
    task: fastlift
    datasets:                          # name -> files (labels for phirl, preferences for pref*)
      mh: {demos: data/mh.hdf5, labels: data/mh-labels, preferences: data/mh-prefs.json}
    methods: [phirl, airl, pref, airlpref, rank2reward, ppo]
    seeds: [0, 1, 2, 3, 4]
    seeds_by_variant: {phirl: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}  # more seeds for some variants
    annotated_fractions: [0.2, 0.5]    # phirl's; the other methods do not use progress labels
    ablations: [none, delta, magnitude, potential, completion]   # phirl's: drop that term
    base: {total_steps: 300000, n_envs: 8}                       # any TrainConfig fields
    per_method: {ppo: {normalize_reward: false}}                 # overrides by method

becomes one run per combination that means something (:func:`grid_runs`: phirl once per ablation
at the first fraction and once per further fraction without ablation, as the paper's ablation and
sensitivity rows; a method that uses neither runs once per dataset and seed), each in
``OUT/<dataset>/<variant>/seed<k>/``.
:func:`run_experiment` trains the runs not finished yet in parallel processes, resuming any that
left a checkpoint, so an interrupted grid goes on where it stopped; :func:`report` aggregates the
summaries: mean and standard deviation (ddof 1) of the final evaluation's return and success per
dataset and variant (the primary metric); each variant against PHIRL's default on the same dataset:
the difference with its 95% CI, Welch's t-test, Hedges' g, the seeds per arm 80% power would need,
and a paired test over the seeds both have (:mod:`phirl.common.stats`); the in-training best as a
secondary figure; and a bar chart with error bars per dataset (the paper's figure).
"""

from __future__ import annotations

import dataclasses
import io
import json
import multiprocessing
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from phirl.algos import ALGOS, NEEDS_PREFERENCES, NEEDS_PROGRESS
from phirl.common.files import atomic_write_text
from phirl.common.stats import MAX_SEEDS, compare, paired

# phirl.train (torch, stable-baselines3) is imported where runs are checked or trained, so the
# grid and the report stay light for the API (backend.services.experiments).

#: Ablation name -> the alignment weight it sets to 0 ("none": PHIRL as is).
ABLATIONS = {
    "none": None,
    "delta": "lambda_delta",
    "magnitude": "lambda_magnitude",
    "potential": "lambda_potential",
    "completion": "lambda_completion",
}
#: The variant every other one is tested against.
REFERENCE = "phirl"


class SpecError(ValueError):
    """An experiment spec that cannot be run; the message says what is wrong."""


@dataclass(frozen=True)
class Run:
    """One training run of a grid."""

    dataset: str
    method: str
    seed: int
    fraction: float | None = None
    ablation: str = "none"
    #: The spec's first annotated fraction: runs at it are named without it.
    default_fraction: float | None = None
    #: The run's TrainConfig fields.
    config: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    @property
    def variant(self) -> str:
        """``phirl``, ``phirl-f0.5``, ``phirl-no-delta``, ... or the method's name."""
        name = self.method
        if self.fraction is not None and self.fraction != self.default_fraction:
            name += f"-f{self.fraction:g}"
        if self.ablation != "none":
            name += f"-no-{self.ablation}"
        return name

    @property
    def path(self) -> str:
        """Folder of the run under the experiment's."""
        return f"{self.dataset}/{self.variant}/seed{self.seed}"


def load_spec(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML or JSON spec."""
    text = Path(path).read_text()
    if str(path).endswith(".json"):
        return dict(json.loads(text))
    import yaml

    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise SpecError(f"{path}: expected a mapping at the top level")
    return data


def grid_runs(
    dataset: str,
    methods: Sequence[str],
    seeds: Sequence[int],
    fractions: Sequence[float] = (0.2,),
    ablations: Sequence[str] = ("none",),
    seeds_by_variant: Mapping[str, Sequence[int]] | None = None,
) -> list[Run]:
    """The cells of one dataset's grid, without configs.

    phirl runs at ``fractions[0]`` once per ablation and at each further fraction without one;
    every other method once; each of them for every seed, or for the seeds ``seeds_by_variant``
    gives its variant (e.g. ``{"phirl": [0..9], "airl": [0..9]}``: the headline pair with more
    seeds). Runs come in priority order: the methods (phirl first), then phirl's ablations, then
    its further fractions, each group seed by seed (phirl s0, airl s0, ..., phirl s1, ...) with the
    variants ``seeds_by_variant`` names (the headline) before the rest of their group, so a grid cut
    short holds complete pairs of its headline comparison.
    """
    default = fractions[0]
    groups: list[list[tuple[str, float | None, str]]] = [
        [(m, default if m == REFERENCE else None, "none") for m in methods],
        [(REFERENCE, default, a) for a in ablations if a != "none"] if REFERENCE in methods else [],
        [(REFERENCE, f, "none") for f in fractions[1:]] if REFERENCE in methods else [],
    ]
    if REFERENCE in methods:  # phirl leads its group whatever the methods' order
        groups[0].sort(key=lambda c: c[0] != REFERENCE)
    by_variant = dict(seeds_by_variant or {})
    runs: list[Run] = []
    seen: set[tuple[str, float | None, str]] = set()
    for group in groups:
        ranked = []
        for i, cell in enumerate(group):
            if cell in seen:
                continue
            seen.add(cell)
            template = Run(dataset, cell[0], 0, cell[1], cell[2], default)
            headline = template.variant not in by_variant  # False sorts first
            for rank, seed in enumerate(dict.fromkeys(by_variant.get(template.variant, seeds))):
                ranked.append((headline, rank, i, dataclasses.replace(template, seed=int(seed))))
        runs += [run for *_, run in sorted(ranked, key=lambda x: x[:3])]
    return runs


def expand(spec: Mapping[str, Any], root: str | os.PathLike[str] = ".") -> list[Run]:
    """The runs of a spec, checked: every method known, every run's files there, configs valid.

    Every run's evaluation seeds (final and selection) must avoid its dataset's demo reset seeds
    (when the file records them) and each other (``phirl.evaluate.check_seeds``). Relative file
    paths are taken from ``root`` (the spec's folder).
    """
    from phirl.demos.hdf5 import read_reset_seeds
    from phirl.evaluate import SeedOverlapError, check_seeds, seed_range
    from phirl.train import TrainConfig

    root = Path(root)
    unknown = sorted(
        set(spec)
        - {
            "name",
            "task",
            "datasets",
            "methods",
            "seeds",
            "annotated_fractions",
            "ablations",
            "seeds_by_variant",
            "base",
            "per_method",
            "out",
        }
    )
    if unknown:
        raise SpecError(f"unknown spec keys: {unknown}")
    datasets = spec.get("datasets")
    if not isinstance(datasets, Mapping) or not datasets:
        raise SpecError("datasets: give at least one, name -> {demos: ..., labels: ..., preferences: ...}")
    methods = list(spec.get("methods", [REFERENCE]))
    bad = [m for m in methods if m not in ALGOS]
    if bad:
        raise SpecError(f"unknown methods {bad}: use {list(ALGOS)}")
    seeds = [int(s) for s in spec.get("seeds", [0])]
    seeds_by_variant = spec.get("seeds_by_variant") or {}
    if not isinstance(seeds_by_variant, Mapping) or not all(
        isinstance(v, list) and v and all(isinstance(x, int) for x in v) for v in seeds_by_variant.values()
    ):
        raise SpecError("seeds_by_variant: give variant -> a non-empty list of integer seeds")
    for variant, values in {"seeds": seeds, **seeds_by_variant}.items():
        if len(set(values)) != len(values):
            raise SpecError(
                f"seeds_by_variant: {variant} lists a seed twice"
                if variant != "seeds"
                else "seeds: each seed once"
            )
    fractions = [float(f) for f in spec.get("annotated_fractions", [0.2])]
    ablations = list(spec.get("ablations", ["none"]))
    bad = [a for a in ablations if a not in ABLATIONS]
    if bad:
        raise SpecError(f"unknown ablations {bad}: use {list(ABLATIONS)}")
    base = dict(spec.get("base", {}))
    per_method = dict(spec.get("per_method", {}))
    runs = []
    for name, files in datasets.items():
        if not isinstance(files, Mapping) or "demos" not in files:
            raise SpecError(f"dataset {name!r}: needs at least demos")
        paths = {
            k: str((root / str(v)).resolve())
            for k, v in files.items()
            if k in ("demos", "labels", "preferences")
        }
        for key, value in paths.items():
            if not Path(value).exists():
                raise SpecError(f"dataset {name!r}: {key} {value} does not exist")
        try:
            demo_seeds = read_reset_seeds(paths["demos"])
        except ValueError as exc:  # DatasetFormatError
            raise SpecError(f"dataset {name!r}: {exc}") from exc
        if demo_seeds is None:
            import warnings

            from phirl.evaluate import UnrecordedSeedsWarning

            warnings.warn(
                f"dataset {name!r}: the demos do not record their reset seeds; evaluation seeds "
                "cannot be checked against their scenes",
                UnrecordedSeedsWarning,
                stacklevel=2,
            )
        for method in methods:
            if method in NEEDS_PROGRESS and "labels" not in paths:
                raise SpecError(f"dataset {name!r}: {method} needs labels")
            if method in NEEDS_PREFERENCES and "preferences" not in paths:
                raise SpecError(f"dataset {name!r}: {method} needs preferences")
        cells = grid_runs(name, methods, seeds, fractions, ablations, seeds_by_variant)
        unknown_variants = sorted(set(seeds_by_variant) - {r.variant for r in cells})
        if unknown_variants:
            raise SpecError(f"seeds_by_variant: no such variant in the grid: {unknown_variants}")
        for run in cells:
            method = run.method
            cfg = {**base, **per_method.get(method, {}), "algo": method, "seed": run.seed}
            cfg["task"] = spec.get("task", cfg.get("task", "fastlift"))
            cfg["demos"] = paths["demos"]
            cfg["labels"] = paths.get("labels") if method in NEEDS_PROGRESS else None
            cfg["preferences"] = paths.get("preferences") if method in NEEDS_PREFERENCES else None
            if run.fraction is not None:
                cfg["annotated_fraction"] = run.fraction
            if ABLATIONS[run.ablation] is not None:
                cfg["align"] = {**cfg.get("align", {}), ABLATIONS[run.ablation]: 0.0}
            try:
                train_config = TrainConfig.from_dict(cfg)
            except (TypeError, ValueError) as exc:
                raise SpecError(f"{name}/{method}: {exc}") from exc
            if train_config.eval_episodes < 1:  # the report is of the final evaluation
                raise SpecError(f"{name}/{method}: eval_episodes must be at least 1")
            in_training = train_config.eval_every or train_config.bc_epochs
            try:
                check_seeds(
                    seed_range(train_config.eval_first_seed, train_config.eval_episodes),
                    demo_seeds,
                    seed_range(
                        train_config.selection_first_seed,
                        train_config.eval_episodes_during if in_training else 0,
                    ),
                )
            except SeedOverlapError as exc:
                raise SpecError(f"dataset {name!r}, run {run.path}: {exc}") from exc
            runs.append(dataclasses.replace(run, config=cfg))
    return runs


def select_seeds(runs: Sequence[Run], seeds: Sequence[int]) -> list[Run]:
    """The runs of ``seeds``; a seed the grid does not have is refused with :class:`SpecError`."""
    unknown = sorted(set(seeds) - {r.seed for r in runs})
    if unknown:
        raise SpecError(
            f"the grid has no runs with seeds {unknown} (its seeds: {sorted({r.seed for r in runs})})"
        )
    return [r for r in runs if r.seed in set(seeds)]


def _train_one(config: dict[str, Any], out: str) -> dict[str, Any]:
    """Train (or resume) one run in this process; returns its summary."""
    from phirl.train import TrainConfig, has_checkpoint, train

    return train(TrainConfig.from_dict(config), out, resume=has_checkpoint(out))


def run_experiment(
    spec: Mapping[str, Any],
    out: str | os.PathLike[str],
    workers: int = 1,
    root: str | os.PathLike[str] = ".",
    on_run: Callable[[Run, dict[str, Any] | None], None] | None = None,
    only_seeds: Sequence[int] | None = None,
) -> list[Run]:
    """Train every run of ``spec`` that has no ``summary.json`` yet; returns all runs.

    ``only_seeds``: train only the runs of these seeds (the others are neither trained nor
    reported to ``on_run``; ``experiment.json`` still lists the whole grid). A seed the grid does
    not have is refused with :class:`SpecError`.

    ``workers`` runs train at once, each in its own process (spawned: MuJoCo and torch do not
    survive a fork). ``experiment.json`` records the spec and the runs. ``on_run`` is called as
    each run finishes (or is found finished) with its summary; a run that fails is reported with
    None and the others go on, and the error is kept in its ``error.txt``.
    """
    out = Path(out)
    runs = expand(spec, root)
    chosen = runs if only_seeds is None else select_seeds(runs, only_seeds)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        out / "experiment.json",
        json.dumps(
            {"spec": dict(spec), "runs": [{"path": r.path, "variant": r.variant} for r in runs]}, indent=2
        ),
    )
    todo = []
    for run in chosen:
        summary_file = out / run.path / "summary.json"
        if summary_file.exists():
            if on_run is not None:
                on_run(run, json.loads(summary_file.read_text()))
        else:
            todo.append(run)
    if not todo:
        return runs
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))), mp_context=ctx) as pool:
        futures = {pool.submit(_train_one, r.config, str(out / r.path)): r for r in todo}
        for fut in as_completed(futures):
            run = futures[fut]
            try:
                summary: dict[str, Any] | None = fut.result()
            except Exception as exc:  # one failed run must not stop the grid
                (out / run.path).mkdir(parents=True, exist_ok=True)
                (out / run.path / "error.txt").write_text(f"{type(exc).__name__}: {exc}\n")
                summary = None
            if on_run is not None:
                on_run(run, summary)
    return runs


def variant_share(variant: str) -> float | None:
    """The annotated fraction in a variant's name (``phirl-f0.5`` -> 0.5), None for the default."""
    prefix = f"{REFERENCE}-f"
    return float(variant.removeprefix(prefix).split("-no-")[0]) if variant.startswith(prefix) else None


def variant_row(variant: str) -> str:
    """The figure row of a variant (the inverse of :attr:`Run.variant`'s naming).

    ``phirl-no-*`` are ablations, ``phirl-f*`` annotated shares (``sensitivity``), the rest
    ``methods`` (phirl and the baselines).
    """
    if variant.startswith(f"{REFERENCE}-no-"):
        return "ablation"
    if variant_share(variant) is not None:
        return "sensitivity"
    return "methods"


#: What the report's tests and its first table are about.
PRIMARY_METRIC = "final policy: evaluation success rate and return (seeds disjoint from demos and selection)"
#: The report's secondary figures.
SECONDARY_METRIC = (
    "best in-training evaluation (summary best_eval): selected on the evaluations it reports, so "
    "optimistic; secondary, not tested"
)
#: How the report's standard deviations are taken.
STD_CONVENTION = "sample standard deviation over seeds (ddof 1); 0.0 for a single run"


def _values(summaries: Sequence[Mapping[str, Any]], key: str) -> list[float]:
    return [float(s[key]) for s in summaries]


def _best(summaries: Sequence[Mapping[str, Any]], key: str) -> list[float]:
    """The in-training best's ``key`` of each run that has one."""
    found = []
    for s in summaries:
        best = s.get("best_eval")
        if isinstance(best, Mapping) and best.get(key) is not None:
            found.append(float(best[key]))
    return found


def _by_seed(summaries: Sequence[Mapping[str, Any]]) -> dict[int, float]:
    return {int(s["seed"]): float(s["eval_return"]) for s in summaries if s.get("seed") is not None}


#: The fields :func:`aggregate` adds to a row compared with the reference (None on the reference's
#: own row and where a test cannot be made).
COMPARISON_FIELDS = (
    "t",
    "p",
    "df",
    "diff",
    "ci_low",
    "ci_high",
    "hedges_g",
    "seeds_needed",
    "success_diff",
    "success_p",
    "success_ci_low",
    "success_ci_high",
    "paired_n",
    "paired_diff",
    "paired_p",
)


def _comparison(
    summaries: Sequence[Mapping[str, Any]], reference: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """A variant's runs against the reference's on the same dataset (:mod:`phirl.common.stats`)."""
    ret = compare(_values(summaries, "eval_return"), _values(reference, "eval_return"))
    ok = compare(_values(summaries, "eval_success"), _values(reference, "eval_success"))
    mine, theirs = _by_seed(summaries), _by_seed(reference)
    seeds = sorted(set(mine) & set(theirs))
    pair = paired([mine[k] for k in seeds], [theirs[k] for k in seeds])
    return {
        **{k: ret[k] for k in ("t", "p", "df", "diff", "ci_low", "ci_high", "hedges_g", "seeds_needed")},
        "success_diff": ok["diff"],
        "success_p": ok["p"],
        "success_ci_low": ok["ci_low"],
        "success_ci_high": ok["ci_high"],
        "paired_n": pair["n"],
        "paired_diff": pair["diff"],
        "paired_p": pair["p"],
    }


def aggregate(
    name: str,
    entries: Iterable[tuple[str, str, Mapping[str, Any] | None]],
    default_fraction: float | None = None,
) -> dict[str, Any]:
    """A grid's table: per dataset and variant, the final evaluations over seeds.

    The primary metric (``PRIMARY_METRIC``) is the final policy's evaluation, ``eval_return``
    and ``eval_success`` of each run's summary. Each row: ``runs`` finished, mean and std
    (ddof 1) of return and success, and, for every variant but PHIRL's default
    (``REFERENCE``), its comparison with PHIRL's runs on the same dataset
    (:func:`phirl.common.stats.compare`, the variant first, so a positive ``diff`` is the
    variant ahead): of the returns ``diff``, Welch's ``t``, ``p`` and ``df``, the 95% CI
    ``ci_low``/``ci_high`` of the difference, ``hedges_g`` and ``seeds_needed`` (per arm, for 80%
    power to detect that g); of the success rates ``success_diff``, ``success_p`` and
    ``success_ci_low``/``success_ci_high``; and, over the seeds both have (summaries' ``seed``),
    the paired difference of returns ``paired_n``, ``paired_diff``, ``paired_p``
    (:func:`phirl.common.stats.paired`). These are None on the reference's row and where too few
    runs allow no test. Secondary (``SECONDARY_METRIC``): ``best_return_mean`` and
    ``best_success_mean``, means over the ``best_runs`` runs whose summary has a ``best_eval``.

    ``entries`` are (dataset, variant, summary) per run, summary None for a run not finished
    (counted in ``missing_runs``). ``default_fraction`` is phirl's default annotated fraction (the
    sensitivity row's label for plain ``phirl``).
    """
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    missing = 0
    for dataset, variant, summary in entries:
        if summary is None:
            missing += 1
            continue
        groups.setdefault((dataset, variant), []).append(summary)
    rows = []
    for (dataset, variant), summaries in sorted(groups.items()):
        returns = _values(summaries, "eval_return")
        success = _values(summaries, "eval_success")
        best_return, best_success = _best(summaries, "eval_return"), _best(summaries, "eval_success")
        row: dict[str, Any] = {
            "dataset": dataset,
            "variant": variant,
            "row": variant_row(variant),
            "runs": len(summaries),
            "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns, ddof=1)) if len(returns) > 1 else 0.0,
            "success_mean": float(np.mean(success)),
            "success_std": float(np.std(success, ddof=1)) if len(success) > 1 else 0.0,
            **dict.fromkeys(COMPARISON_FIELDS),
            "best_runs": len(best_success),
            "best_return_mean": float(np.mean(best_return)) if best_return else None,
            "best_success_mean": float(np.mean(best_success)) if best_success else None,
        }
        reference = groups.get((dataset, REFERENCE))
        if variant != REFERENCE and reference:
            row.update(_comparison(summaries, reference))
        rows.append(row)
    return {
        "name": name,
        "rows": rows,
        "missing_runs": missing,
        "default_fraction": default_fraction,
        "reference": REFERENCE,
        "primary_metric": PRIMARY_METRIC,
        "secondary_metric": SECONDARY_METRIC,
        "std_convention": STD_CONVENTION,
    }


def report(
    out: str | os.PathLike[str],
    plot: bool = True,
    summary_of: Callable[[Path, str], Mapping[str, Any] | None] | None = None,
    figure: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Aggregate a grid's finished runs (:func:`aggregate`) into ``out``.

    Writes ``report.json``, ``report.md`` and the figure (:func:`plot_report`; ``figure``, by
    default ``out/report.png``). ``summary_of(out, run_path)`` reads a run's summary (None: not
    finished); by default ``out/<run_path>/summary.json``, a kept-summaries folder passes its own.
    """
    out = Path(out)
    manifest = json.loads((out / "experiment.json").read_text())

    def run_summary(root: Path, path: str) -> Mapping[str, Any] | None:
        summary_file = root / path / "summary.json"
        return json.loads(summary_file.read_text()) if summary_file.exists() else None

    read = summary_of or run_summary
    entries = [(e["path"].split("/")[0], e["variant"], read(out, e["path"])) for e in manifest["runs"]]
    fractions = manifest["spec"].get("annotated_fractions", [0.2])
    result = aggregate(manifest["spec"].get("name", out.name), entries, float(fractions[0]))
    atomic_write_text(out / "report.json", json.dumps(result, indent=2))
    atomic_write_text(out / "report.md", _markdown(result))
    if plot and result["rows"]:
        plot_report(result, figure if figure is not None else out / "report.png")
    return result


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "" if x is None else format(x, fmt)


def _ci(diff: float | None, low: float | None, high: float | None, scale: float = 1.0) -> str:
    """``diff [low, high]``, or the difference alone where there is no interval."""
    if diff is None:
        return ""
    if low is None or high is None:
        return f"{scale * diff:+.2f}"
    return f"{scale * diff:+.2f} [{scale * low:+.2f}, {scale * high:+.2f}]"


def _markdown(result: Mapping[str, Any]) -> str:
    ref = result.get("reference", REFERENCE)
    lines = [
        f"# {result['name']}",
        "",
        f"Primary metric: {result.get('primary_metric', PRIMARY_METRIC)}. Mean +- std over seeds "
        f"(std: {result.get('std_convention', STD_CONVENTION)}). diff = variant - {ref} on the same "
        "dataset, with its 95% CI (Welch-Satterthwaite df); Hedges' g of the returns (pooled sd); "
        "Welch's two-sided p; seeds per arm for 80% power at two-sided alpha 0.05 to detect the "
        "observed g (post hoc: the effect these seeds saw, which few seeds overstate; independent "
        "arms, so a paired design needs fewer); paired: the return difference over the seeds both "
        "have. Return and success are both primary and every variant is tested against the "
        "reference, so read single p-values near 0.05 with the number of comparisons in mind. "
        "p >= 0.05 is absence of evidence, not evidence of equivalence: read the CI and the seeds "
        "needed.",
        "",
        f"| dataset | variant | runs | return (mean +- std) | success (mean +- std) "
        f"| return diff vs {ref} (95% CI) | Hedges g | Welch p | seeds/arm for 80% power "
        f"| success diff vs {ref}, points (95% CI) | success p | paired return diff (n, p) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in result["rows"]:
        ret = f"{r['return_mean']:.2f} +- {r['return_std']:.2f}"
        succ = f"{100 * r['success_mean']:.0f}% +- {100 * r['success_std']:.0f}%"
        seeds = _num(r.get("seeds_needed"), "d")
        if not seeds and r.get("hedges_g"):  # an effect, but past the search's cap
            seeds = f"> {MAX_SEEDS}"
        pair = ""
        if r.get("paired_diff") is not None:
            pair = f"{r['paired_diff']:+.2f} ({r['paired_n']}, p {_num(r.get('paired_p'), '.3f') or '-'})"
        cols = [
            r["dataset"],
            r["variant"],
            str(r["runs"]),
            ret,
            succ,
            _ci(r.get("diff"), r.get("ci_low"), r.get("ci_high")),
            _num(r.get("hedges_g")),
            _num(r.get("p"), ".3f"),
            seeds,
            _ci(r.get("success_diff"), r.get("success_ci_low"), r.get("success_ci_high"), 100),
            _num(r.get("success_p"), ".3f"),
            pair,
        ]
        lines.append("| " + " | ".join(cols) + " |")
    lines += [
        "",
        f"## Secondary: {result.get('secondary_metric', SECONDARY_METRIC)}",
        "",
        "| dataset | variant | runs with a best | best return (mean) | best success (mean) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in result["rows"]:
        best_success = r.get("best_success_mean")
        cols = [
            r["dataset"],
            r["variant"],
            str(r.get("best_runs", 0)),
            _num(r.get("best_return_mean")),
            "" if best_success is None else f"{100 * best_success:.0f}%",
        ]
        lines.append("| " + " | ".join(cols) + " |")
    if result["missing_runs"]:
        lines += ["", f"{result['missing_runs']} runs have not finished."]
    return "\n".join(lines) + "\n"


#: The figure's rows, top to bottom, and their titles (the paper's Figure: comparison, ablation,
#: sensitivity to the annotated share).
FIGURE_ROWS = {
    "methods": "methods",
    "ablation": "ablation (phirl without a term)",
    "sensitivity": "annotated share",
}


def _figure_bars(result: Mapping[str, Any], dataset: str, row: str) -> list[tuple[str, dict[str, Any]]]:
    """(bar label, report row) for one panel; phirl is the anchor of every row."""
    default = result.get("default_fraction")
    anchor = [r for r in result["rows"] if r["dataset"] == dataset and r["variant"] == REFERENCE]
    members = [
        r for r in result["rows"] if r["dataset"] == dataset and r["row"] == row and r["variant"] != REFERENCE
    ]
    if row == "sensitivity":

        def share(r: Mapping[str, Any]) -> float:
            found = variant_share(r["variant"])
            return found if found is not None else float(default or 0)

        bars = sorted(anchor + members, key=share)
        return [(f"{100 * share(r):g}%", r) for r in bars]
    members.sort(key=lambda r: r["variant"])
    if row == "ablation":
        return [(r["variant"].removeprefix(f"{REFERENCE}-"), r) for r in anchor + members]
    return [(r["variant"], r) for r in anchor + members]


def plot_report(result: Mapping[str, Any], path: str | os.PathLike[str] | io.BytesIO) -> None:
    """Draw the report as the paper's figure, a PNG, into ``path``.

    One column per dataset, a row each for the methods, the ablations and the annotated shares the
    grid compares phirl with; bars are mean +- std of the final return over seeds, phirl red,
    ``*`` where Welch's p < 0.05 against phirl.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    datasets = sorted({r["dataset"] for r in result["rows"]})
    # a row of phirl alone says nothing (a grid of phirl's ablations has no methods to compare)
    present = {r["row"] for r in result["rows"] if r["variant"] != REFERENCE} or {"methods"}
    rows = [k for k in FIGURE_ROWS if k in present]
    fig, axes = plt.subplots(
        len(rows), len(datasets), figsize=(4.5 * len(datasets), 3.2 * len(rows)), squeeze=False
    )
    for i, row in enumerate(rows):
        for j, dataset in enumerate(datasets):
            ax = axes[i][j]
            bars = _figure_bars(result, dataset, row)
            x = np.arange(len(bars))
            means = [r["return_mean"] for _, r in bars]
            stds = [r["return_std"] for _, r in bars]
            colours = ["tab:red" if r["variant"] == REFERENCE else "tab:gray" for _, r in bars]
            ax.bar(x, means, yerr=stds, color=colours, capsize=3)
            ax.set_xticks(x, [label for label, _ in bars], rotation=35, ha="right", fontsize=8)
            for xi, (_, r) in zip(x, bars, strict=True):
                if r["p"] is not None and r["p"] < 0.05:
                    ax.annotate("*", (xi, r["return_mean"] + r["return_std"]), ha="center", va="bottom")
            ax.set_title(f"{dataset}: {FIGURE_ROWS[row]}", fontsize=9)
            if j == 0:
                ax.set_ylabel("final eval return\n(mean +- std over seeds)", fontsize=8)
    fig.suptitle(f"{result['name']}  (* Welch p < 0.05 against phirl)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
