"""Named random streams: one ``numpy`` generator per purpose, all derived from a run's seed.

``stream(seed, KEY)`` is ``np.random.default_rng([seed, KEY])``. Each purpose has its own key, so
two runs of one seed that differ in what they do with one stream (PHIRL's alignment sampling,
which AIRL lacks) still draw the same numbers from every other (the discriminator's batches):
that is what makes PHIRL and AIRL runs of one seed a pair. The keys are large and distinct so
that no stream equals gymnasium's ``np_random`` after ``reset(seed)`` (``default_rng(seed)``) or a
demo-state reset's ``default_rng([seed, 1])`` for a small env index.
"""

from __future__ import annotations

import numpy as np

#: AIRL's (and every adversarial method's) discriminator batches.
DISC = 0x44495343
#: PHIRL's choice of annotated demos for each alignment step.
ALIGN = 0x414C4E47
#: The preference steps' pairs (Pref, AIRL+Pref).
PREF = 0x50524546
#: Rank2Reward's ranking pairs and discriminator batches.
RANK = 0x52414E4B
#: The annotated subset of a dataset (``phirl.train.choose_annotated``).
ANNOTATED = 0x414E4E4F
#: Active selection's bootstrap ensembles (``phirl.labels.active``: ``[seed, ACTIVE, round]`` per round).
ACTIVE = 0x41435456


def stream(seed: int, key: int) -> np.random.Generator:
    """The generator of purpose ``key`` for ``seed``."""
    return np.random.default_rng([int(seed), int(key)])
