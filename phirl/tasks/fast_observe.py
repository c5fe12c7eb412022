"""The rest of a fast robosuite step: observations, grasp and distance checks without the overhead.

After :class:`~phirl.tasks.fast_control.FastOSCStepper` has stepped the physics, robosuite's path
still spends most of a step's Python time on two things, neither of which changes a number:

- **observations**: ``_get_observations(force_update=True)`` updates every observable the env has
  (about thirty, most of them not in the policy's observation), twice, because some of robosuite's
  sensors read values from a cache that a *later* sensor of the same pass fills
  (:attr:`~phirl.tasks.robosuite_tasks.RobosuiteTaskEnv.obs_passes`). :class:`FastObserver` calls
  only the sensors the flat observation needs, plus what they read, once, in an order where every
  sensor runs after those it reads (found once by recording which cache keys each one reads);
- **reward and success checks**: robosuite's ``_check_grasp`` and ``_gripper_to_target`` rebuild
  the gripper's geom and site name lists on every call (``correct_naming``) and compare contacts
  by name, one contact at a time. :class:`FastChecks` gives the env instance versions that map the
  names to ids once and compare the contact list's id arrays, with the same result.

Both are checked at construction against robosuite's own answers for the current state, and
through whole episodes by ``tests/phirl/tasks/test_fast_control.py`` (observations, rewards and
success at every step, against an env on robosuite's path).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class _Recorder(dict):
    """An observation cache that records which keys a sensor asks for."""

    def __init__(self, values: dict[str, Any]) -> None:
        super().__init__(values)
        self.asked: set[str] = set()

    def __contains__(self, key: object) -> bool:
        self.asked.add(str(key))
        return super().__contains__(key)

    def __getitem__(self, key: str) -> Any:
        self.asked.add(key)
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:  # type: ignore[override]
        self.asked.add(key)
        return super().get(key, default)


def _observable_value(observable: Any, cache: dict[str, Any]) -> Any:
    """What ``Observable.update(force=True)`` stores for one observable, without its timers."""
    obs = np.array(observable._filter(observable._corrupter(observable._sensor(cache))))
    return obs[0] if len(obs.shape) == 1 and obs.shape[0] == 1 else obs


class FastObserver:
    """The flat observation from only the sensors it needs, in dependency order (module docstring).

    ``keys``: the flat observation's parts, robosuite observable names or ``"object"`` (the active
    object-modality observables, concatenated in the env's order, as robosuite's ``object-state``).
    """

    def __init__(self, env: Any, keys: Sequence[str]) -> None:
        self.env = env
        self.keys = tuple(keys)
        observables = env._observables
        self._object_names = [
            name
            for name, o in observables.items()
            if o.modality == "object" and o.is_enabled() and o.is_active()
        ]
        wanted: list[str] = []
        for key in self.keys:
            wanted += self._object_names if key == "object" else [key]
        missing = [name for name in wanted if name not in observables]
        if missing:
            raise ValueError(f"the env has no observables {missing}")
        # Which cache keys each sensor reads, with the cache as robosuite leaves it (every value).
        full = dict(env._get_observations(force_update=True))
        full.update(env._get_observations(force_update=True))
        reads: dict[str, set[str]] = {}
        todo = list(wanted)
        while todo:
            name = todo.pop()
            if name in reads:
                continue
            recorder = _Recorder({k: v for k, v in env._obs_cache.items() if k != name})
            observables[name]._sensor(recorder)
            reads[name] = {k for k in recorder.asked if k in observables and k != name}
            todo += sorted(reads[name])
        self._order = self._topological(reads)
        self._observables = [observables[name] for name in self._order]
        reference = np.concatenate(
            [np.ravel(full["object-state"] if k == "object" else full[k]) for k in self.keys]
        ).astype(np.float32)
        ours = self.observe()
        if not np.array_equal(ours, reference):
            raise ValueError(
                "the fast observation differs from robosuite's "
                f"(largest difference {float(np.max(np.abs(ours - reference))):.3g})"
            )

    @staticmethod
    def _topological(reads: dict[str, set[str]]) -> list[str]:
        order: list[str] = []
        state: dict[str, int] = {}

        def visit(name: str) -> None:
            if state.get(name) == 2:
                return
            if state.get(name) == 1:
                raise ValueError(f"observables read each other in a cycle through {name!r}")
            state[name] = 1
            for dep in sorted(reads[name]):
                visit(dep)
            state[name] = 2
            order.append(name)

        for name in reads:
            visit(name)
        return order

    def values(self) -> dict[str, Any]:
        """Each needed observable's value for the current simulator state."""
        cache: dict[str, Any] = {}
        for observable in self._observables:
            cache[observable.name] = np.array(_observable_value(observable, cache))
        return cache

    def observe(self) -> np.ndarray:
        """The flat float32 observation for the current simulator state."""
        cache = self.values()
        parts = []
        for key in self.keys:
            if key == "object":
                parts += [np.ravel(cache[name]) for name in self._object_names]
            else:
                parts.append(np.ravel(cache[key]))
        return np.concatenate(parts).astype(np.float32)


class FastChecks:
    """``_check_grasp`` and ``_gripper_to_target`` for one robosuite env, by ids (module docstring).

    :meth:`install` puts them on the env instance, so its own ``reward()`` and ``_check_success()``
    use them; robosuite's versions stay reachable as :attr:`slow_check_grasp` /
    :attr:`slow_gripper_to_target` (what the construction check compares with).
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        # robosuite's own methods (from the class: the instance may carry fast ones already)
        self.slow_check_grasp = type(env)._check_grasp.__get__(env)
        self.slow_gripper_to_target = type(env)._gripper_to_target.__get__(env)
        self._grasp_cache: dict[Any, tuple[list[np.ndarray], np.ndarray]] = {}
        self._target_cache: dict[Any, tuple[int, int, str]] = {}
        self._model = env.sim.model._model

    def install(self) -> None:
        """Use the fast checks in the env's reward and success (instance attributes)."""
        self.env._check_grasp = self.check_grasp
        self.env._gripper_to_target = self.gripper_to_target

    def rebind(self) -> None:
        """Forget the name -> id maps (after robosuite rebuilt the model)."""
        self._grasp_cache.clear()
        self._target_cache.clear()

    def _check_model(self) -> None:
        if self.env.sim.model._model is not self._model:  # robosuite rebuilt the sim
            self.rebind()
            self._model = self.env.sim.model._model

    def _geom_mask(self, names: Sequence[str]) -> np.ndarray:
        """A boolean per geom of the model: whether its name is one of ``names``."""
        model = self.env.sim.model
        mask = np.zeros(model.ngeom, dtype=bool)
        for name in names:
            try:
                mask[model.geom_name2id(name)] = True
            except ValueError:
                continue  # robosuite compares names; a name the model lacks never matches
        return mask

    def _grasp_groups(self, gripper: Any, object_geoms: Any) -> tuple[list[np.ndarray], np.ndarray]:
        from robosuite.models.base import MujocoModel
        from robosuite.models.grippers import GripperModel

        key = (
            id(gripper),
            id(object_geoms)
            if not isinstance(object_geoms, str | list | tuple)
            else tuple([object_geoms] if isinstance(object_geoms, str) else object_geoms),
        )
        hit = self._grasp_cache.get(key)
        if hit is not None:
            return hit
        if isinstance(object_geoms, MujocoModel):
            o_geoms = object_geoms.contact_geoms
        else:
            o_geoms = [object_geoms] if isinstance(object_geoms, str) else list(object_geoms)
        if isinstance(gripper, GripperModel):
            g_geoms = [gripper.important_geoms["left_fingerpad"], gripper.important_geoms["right_fingerpad"]]
        elif isinstance(gripper, str):
            g_geoms = [[gripper]]
        else:
            g_geoms = [[g] if isinstance(g, str) else g for g in gripper]
        out = ([self._geom_mask(group) for group in g_geoms], self._geom_mask(o_geoms))
        self._grasp_cache[key] = out
        return out

    def check_grasp(self, gripper: Any, object_geoms: Any) -> bool:
        """Robosuite's ``_check_grasp``: every gripper geom group touches one of the object's geoms."""
        if isinstance(gripper, dict):
            return any(self.check_grasp(gripper[arm], object_geoms) for arm in gripper)
        self._check_model()
        groups, obj = self._grasp_groups(gripper, object_geoms)
        data = self.env.sim.data._data
        n = int(data.ncon)
        if n == 0:
            return False
        g1 = data.contact.geom1[:n]
        g2 = data.contact.geom2[:n]
        if (g1 < 0).any() or (g2 < 0).any():  # a flex contact has no geom: robosuite's way
            return self.slow_check_grasp(gripper, object_geoms)
        in1_obj, in2_obj = obj[g1], obj[g2]
        return all(((group[g1] & in2_obj) | (group[g2] & in1_obj)).any() for group in groups)

    def gripper_to_target(
        self, gripper: Any, target: Any, target_type: str = "body", return_distance: bool = False
    ) -> Any:
        """Robosuite's ``_gripper_to_target``: target position minus the grip site's (or its norm)."""
        if isinstance(gripper, dict):
            found = [
                self.gripper_to_target(gripper[arm], target, target_type, return_distance) for arm in gripper
            ]
            return min(found) if return_distance else min(found, key=lambda x: np.linalg.norm(x))
        from robosuite.models.base import MujocoModel

        self._check_model()
        key = (id(gripper), id(target) if not isinstance(target, str) else target, target_type)
        hit = self._target_cache.get(key)
        if hit is None:
            model = self.env.sim.model
            site = model.site_name2id(gripper.important_sites["grip_site"])
            if isinstance(target, MujocoModel):
                hit = (site, model.body_name2id(target.root_body), "body")
            elif target_type == "body":
                hit = (site, model.body_name2id(target), "body")
            elif target_type == "site":
                hit = (site, model.site_name2id(target), "site")
            else:
                hit = (site, model.geom_name2id(target), "geom")
            self._target_cache[key] = hit
        site, index, kind = hit
        data = self.env.sim.data._data
        gripper_pos = np.array(data.site_xpos[site])
        table = data.xpos if kind == "body" else (data.site_xpos if kind == "site" else data.geom_xpos)
        diff = np.array(table[index]) - gripper_pos
        return np.linalg.norm(diff) if return_distance else diff
