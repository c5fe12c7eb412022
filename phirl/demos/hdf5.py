"""Demonstrations in robomimic's HDF5 layout, for every task (robosuite or not).

Layout (as robomimic writes it)::

    data/                 attrs: total (int), env_args (JSON: env_name, type, env_kwargs)
      demo_N/             attrs: num_samples, model_file (robosuite XML; "" for other tasks)
        states            (N, S)   simulator state before each action
        actions           (N, A)
        rewards, dones    (N,)
        obs/<key>         (N, k)
        next_obs/<key>    (N, k)
    mask/<name>           array of demo names (bytes): train, valid, better, okay, worse, ...

``env_args["type"]`` is robomimic's env type: 1 robosuite, 2 gymnasium. We add one optional demo
attrs, ``operator`` (who recorded it) and ``reset_seed`` (the env seed the demo's episode was reset
with, so evaluation can start in other scenes); robomimic readers ignore unknown attrs, and
imported files may lack both.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from phirl.common.files import atomic_path

ENV_TYPE_ROBOSUITE = 1
ENV_TYPE_GYM = 2


class DatasetFormatError(ValueError):
    """A file is not a readable robomimic-layout dataset; the message names what is wrong."""


@dataclass
class Demo:
    """One demonstration: ``N`` transitions."""

    name: str
    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    obs: dict[str, np.ndarray] = field(default_factory=dict)
    next_obs: dict[str, np.ndarray] = field(default_factory=dict)
    model_file: str = ""
    operator: str | None = None
    #: The env seed this demo's episode was reset with (None: not recorded, e.g. imported files).
    reset_seed: int | None = None

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @classmethod
    def from_episode(
        cls,
        name: str,
        states: Sequence[np.ndarray] | np.ndarray,
        actions: Sequence[np.ndarray] | np.ndarray,
        rewards: Sequence[float] | np.ndarray,
        frames: Mapping[str, np.ndarray],
        operator: str | None = None,
        model_file: str = "",
        reset_seed: int | None = None,
    ) -> Demo:
        """One recorded episode of ``N`` steps as a demo.

        ``frames[key]`` holds that observation key at frames ``0..N`` (``N + 1`` rows): rows
        ``0..N-1`` become ``obs``, rows ``1..N`` ``next_obs``. The last step is marked done, as
        robomimic marks the end of every demo.
        """
        dones = np.zeros(len(actions), dtype=np.int64)
        dones[-1] = 1
        return cls(
            name=name,
            states=np.asarray(states, dtype=np.float64),
            actions=np.asarray(actions, dtype=np.float64),
            rewards=np.asarray(rewards, dtype=np.float64),
            dones=dones,
            obs={k: np.asarray(v[:-1], dtype=np.float64) for k, v in frames.items()},
            next_obs={k: np.asarray(v[1:], dtype=np.float64) for k, v in frames.items()},
            model_file=model_file,
            operator=operator,
            reset_seed=reset_seed,
        )

    def flat_obs(self, keys: Sequence[str]) -> np.ndarray:
        """Observations at frames ``0..N`` (``obs`` then the last ``next_obs``), keys concatenated.

        Frame ``t < N`` is the observation before action ``t``; frame ``N`` is the one after the
        last action. Shape ``(N + 1, sum of key dims)``, float32.
        """
        missing = [k for k in keys if k not in self.obs or k not in self.next_obs]
        if missing:
            raise DatasetFormatError(f"{self.name}: observation keys {missing} are not stored")
        obs = np.concatenate([self.obs[k].reshape(len(self), -1) for k in keys], axis=1)
        last = np.concatenate([self.next_obs[k][-1:].reshape(1, -1) for k in keys], axis=1)
        return np.concatenate([obs, last], axis=0).astype(np.float32)


@dataclass
class DemoDataset:
    """A set of demos with the env they were recorded in and robomimic's filter masks."""

    env_args: dict[str, Any]
    demos: list[Demo]
    masks: dict[str, list[str]] = field(default_factory=dict)

    @property
    def env_name(self) -> str:
        """The env's name (a gymnasium id for type-2 datasets)."""
        return str(self.env_args.get("env_name", ""))

    def by_name(self) -> dict[str, Demo]:
        """Demos keyed by name."""
        return {d.name: d for d in self.demos}

    def reset_seeds(self) -> list[int] | None:
        """Every demo's reset seed, or None when any demo does not record one."""
        seeds = [d.reset_seed for d in self.demos]
        return None if any(s is None for s in seeds) else [int(s) for s in seeds if s is not None]


def demo_sort_key(name: str) -> tuple[int, str]:
    """Sort ``demo_2`` before ``demo_10`` (robomimic names demos ``demo_<int>``)."""
    prefix, _, num = name.rpartition("_")
    return (int(num), prefix) if num.isdigit() else (1 << 62, name)


def write_dataset(path: str | os.PathLike[str], dataset: DemoDataset) -> None:
    """Write a dataset atomically: a temporary file in the same folder, renamed when complete."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["total"] = int(sum(len(d) for d in dataset.demos))
        data.attrs["env_args"] = json.dumps(dataset.env_args)
        for demo in dataset.demos:
            g = data.create_group(demo.name)
            g.attrs["num_samples"] = len(demo)
            g.attrs["model_file"] = demo.model_file
            if demo.operator is not None:
                g.attrs["operator"] = demo.operator
            if demo.reset_seed is not None:
                g.attrs["reset_seed"] = int(demo.reset_seed)
            g.create_dataset("states", data=demo.states)
            g.create_dataset("actions", data=demo.actions)
            g.create_dataset("rewards", data=demo.rewards)
            g.create_dataset("dones", data=demo.dones)
            for group, arrays in (("obs", demo.obs), ("next_obs", demo.next_obs)):
                og = g.create_group(group)
                for key, arr in arrays.items():
                    og.create_dataset(key, data=arr)
        if dataset.masks:
            mask = f.create_group("mask")
            for key, names in dataset.masks.items():
                mask.create_dataset(key, data=np.array([n.encode() for n in names], dtype="S"))


#: The most data a file may declare (every dataset's uncompressed size, summed) by default.
MAX_DECLARED_BYTES = 16 << 30
#: Declared data beyond this many times the file's size is a decompression bomb (real datasets
#: compress a few to a few tens of times) ...
MAX_EXPANSION = 200
#: ... unless it is this small anyway.
EXPANSION_FLOOR = 256 << 20


def check_self_contained(path: str | os.PathLike[str], max_bytes: int = MAX_DECLARED_BYTES) -> int:
    """Refuse a file that reaches outside itself or declares too much data; else its declared size.

    Looks only at the file's metadata, before any data is read: external links (to other files),
    soft links and arrays with several hard links (each name would be read, so a small file could
    declare one array and have it read many times), datasets stored in external raw files or
    virtual datasets (both read other files), and the
    declared uncompressed size of every dataset, summed: more than ``max_bytes``, or more than
    :data:`MAX_EXPANSION` times the file's size (chunks never written read back as fill values, so
    an 8 KB file can declare terabytes). Raises :class:`DatasetFormatError` naming the problem.
    """
    size = Path(path).stat().st_size
    limit = min(max_bytes, max(EXPANSION_FLOOR, MAX_EXPANSION * size))
    declared = 0
    problem: list[str] = []

    # h5py's visitors stop at a callback's first non-None return (an exception inside one breaks
    # h5py's lock), so the callbacks record the problem and stop.
    def link(name: str, value: Any) -> bool | None:
        if isinstance(value, h5py.ExternalLink):
            problem.append(f"{name}: an external link (to another file); not accepted")
        elif isinstance(value, h5py.SoftLink):
            # Read by path, a linked array is read once per link: 50 links to one array read 50x.
            problem.append(f"{name}: a soft link; datasets must hold each array once")
        return True if problem else None

    def dataset(name: str, obj: Any) -> bool | None:
        nonlocal declared
        if not isinstance(obj, h5py.Dataset):
            return None
        if h5py.h5o.get_info(obj.id).rc > 1:
            problem.append(f"{name}: an array reachable by several names (hard links); not accepted")
        elif obj.external:
            problem.append(f"{name}: data stored in external files; not accepted")
        elif obj.is_virtual:
            problem.append(f"{name}: a virtual dataset (reads other files); not accepted")
        else:
            count = 1
            for n in obj.shape or ():
                count *= int(n)
            declared += count * obj.dtype.itemsize
            if declared > limit:
                problem.append(
                    f"the file ({size / 2**20:.1f} MiB) declares more than {limit / 2**30:.2f} GiB of "
                    f"data uncompressed (at {name}); not read"
                )
        return True if problem else None

    try:
        with h5py.File(path, "r") as f:
            f.visititems_links(link)
            if not problem:
                f.visititems(dataset)
    except OSError as exc:
        raise DatasetFormatError(f"not a readable HDF5 file: {exc}") from exc
    if problem:
        raise DatasetFormatError(problem[0])
    return declared


def _require(group: h5py.Group, key: str, where: str) -> Any:
    if key not in group:
        raise DatasetFormatError(f"{where}: missing '{key}'")
    return group[key]


def read_dataset(
    path: str | os.PathLike[str], *, load_obs: bool = True, max_obs_dim: int | None = None
) -> DemoDataset:
    """Read a robomimic-layout HDF5 file; raise :class:`DatasetFormatError` naming what is missing.

    ``max_obs_dim``: observation keys with more numbers per frame (camera images) are not read.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetFormatError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DatasetFormatError(f"{path}: not an HDF5 file ({exc})") from exc
    with f:
        data = _require(f, "data", str(path))
        if "env_args" not in data.attrs:
            raise DatasetFormatError(f"{path}: 'data' has no 'env_args' attribute (not a robomimic file)")
        try:
            env_args = json.loads(data.attrs["env_args"])
        except (TypeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DatasetFormatError(f"{path}: 'data.attrs[env_args]' is not JSON ({exc})") from exc
        if not isinstance(env_args, dict) or not isinstance(env_args.get("env_kwargs", {}), dict):
            raise DatasetFormatError(f"{path}: 'data.attrs[env_args]' must be a JSON object (env_kwargs too)")
        names = sorted((k for k in data if isinstance(data[k], h5py.Group)), key=demo_sort_key)
        if not names:
            raise DatasetFormatError(f"{path}: 'data' holds no demos")
        demos = []
        for name in names:
            where = f"{path}: data/{name}"
            try:
                demos.append(_read_demo(data[name], name, where, load_obs, max_obs_dim))
            except DatasetFormatError:
                raise
            except (TypeError, ValueError, KeyError, OSError) as exc:  # odd dtypes, broken chunks
                raise DatasetFormatError(f"{where}: unreadable ({type(exc).__name__}: {exc})") from exc
        masks: dict[str, list[str]] = {}
        if "mask" in f:
            for key in f["mask"]:
                masks[key] = [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask"][key][()]]
    return DemoDataset(env_args=env_args, demos=demos, masks=masks)


def _array(group: h5py.Group, key: str, where: str, ndim: int, rows: int | None = None) -> np.ndarray:
    """``group[key]`` as a numeric array of ``ndim`` dimensions (and ``rows`` rows), else refused."""
    item = _require(group, key, where)
    if not isinstance(item, h5py.Dataset):
        raise DatasetFormatError(f"{where}/{key}: a group where an array belongs")
    if item.ndim != ndim or item.dtype.kind not in "biuf":
        raise DatasetFormatError(
            f"{where}/{key}: a {ndim}-d numeric array expected, got {item.shape} {item.dtype}"
        )
    if rows is not None and item.shape[0] != rows:
        raise DatasetFormatError(f"{where}/{key}: {item.shape[0]} rows but {rows} actions")
    return np.asarray(item)


def _read_demo(g: h5py.Group, name: str, where: str, load_obs: bool, max_obs_dim: int | None = None) -> Demo:
    actions = _array(g, "actions", where, 2)
    n = actions.shape[0]
    states = _array(g, "states", where, 2)
    if states.shape[0] != n:
        raise DatasetFormatError(f"{where}: {states.shape[0]} states but {n} actions")
    rewards = _array(g, "rewards", where, 1, n) if "rewards" in g else np.zeros(n)
    dones = _array(g, "dones", where, 1, n) if "dones" in g else np.zeros(n, dtype=np.int64)
    obs: dict[str, np.ndarray] = {}
    next_obs: dict[str, np.ndarray] = {}
    if load_obs:
        for group, out in (("obs", obs), ("next_obs", next_obs)):
            if group not in g:
                continue
            if not isinstance(g[group], h5py.Group):
                raise DatasetFormatError(f"{where}/{group}: an array where a group of keys belongs")
            for key in g[group]:
                item = g[group][key]
                if not isinstance(item, h5py.Dataset) or item.ndim < 1 or item.shape[0] != n:
                    raise DatasetFormatError(f"{where}/{group}/{key}: an array of {n} rows expected")
                if max_obs_dim is not None and int(np.prod(item.shape[1:], dtype=np.int64)) > max_obs_dim:
                    continue
                out[key] = np.asarray(item)
    model_file = g.attrs.get("model_file", "")
    operator = g.attrs.get("operator")
    reset_seed = g.attrs.get("reset_seed")
    return Demo(
        name=name,
        states=states,
        actions=actions,
        rewards=rewards,
        dones=dones,
        obs=obs,
        next_obs=next_obs,
        model_file=model_file.decode() if isinstance(model_file, bytes) else str(model_file),
        operator=None if operator is None else str(operator),
        reset_seed=None if reset_seed is None else int(reset_seed),
    )


@dataclass(frozen=True)
class DemoEntry:
    """A demo's name, length (transitions) and operator, read without its arrays."""

    name: str
    length: int
    operator: str | None


def read_demo_index(path: str | os.PathLike[str]) -> list[DemoEntry]:
    """The file's demos in order, from array shapes and attributes only (no array is read).

    What a registry needs for its rows (70k demos: a second, where :func:`read_dataset` takes
    minutes); check the file with :func:`read_dataset` or the importer first.
    """
    try:
        f = h5py.File(Path(path), "r")
    except OSError as exc:
        raise DatasetFormatError(f"{path}: not an HDF5 file ({exc})") from exc
    with f:
        data = _require(f, "data", str(path))
        names = sorted((k for k in data if isinstance(data[k], h5py.Group)), key=demo_sort_key)
        entries = []
        for name in names:
            g = data[name]
            actions = _require(g, "actions", f"{path}: data/{name}")
            if not isinstance(actions, h5py.Dataset) or actions.ndim != 2:
                raise DatasetFormatError(f"{path}: data/{name}/actions: a 2-d array expected")
            operator = g.attrs.get("operator")
            entries.append(
                DemoEntry(name, int(actions.shape[0]), None if operator is None else str(operator))
            )
    return entries


def read_reset_seeds(path: str | os.PathLike[str]) -> list[int] | None:
    """The demos' reset seeds from a file's attributes only (no arrays read); None if any lacks one."""
    try:
        f = h5py.File(Path(path), "r")
    except OSError as exc:
        raise DatasetFormatError(f"{path}: not an HDF5 file ({exc})") from exc
    with f:
        data = _require(f, "data", str(path))
        seeds = []
        for name in data:
            g = data[name]
            if not isinstance(g, h5py.Group):
                continue
            if "reset_seed" not in g.attrs:
                return None
            seeds.append(int(g.attrs["reset_seed"]))
    return seeds
