"""Request and response bodies (pydantic)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from backend.db.models import Choice, DatasetStatus, Mode, Role, Source
from phirl.algos import NEEDS_PREFERENCES, NEEDS_PROGRESS
from phirl.common.limits import check_round_size
from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED
from phirl.render import CLIP_SIZE

#: Progress on the 0-100 scale; NaN and infinities are refused.
Progress = Annotated[float, Field(ge=0.0, le=100.0, allow_inf_nan=False)]
#: Largest id / integer a column holds on every backend (Postgres INTEGER is 32-bit).
INT_MAX = 2_147_483_647
#: A row id in a request body.
Id = Annotated[int, Field(ge=1, le=INT_MAX)]
#: The first env seed of an evaluation: numpy seeds below 2**32, with room for its episodes.
FirstSeed = Annotated[int, Field(ge=0, le=2**32 - 1_000_001)]
#: A server-side path: no NUL bytes (the OS refuses them).
ServerPath = Annotated[str, Field(min_length=1, max_length=4096, pattern=r"^[^\x00]+$")]


#: Names and other short text: no control characters (Postgres refuses NUL in text: a 500 before).
PRINTABLE = r"^[^\x00-\x1f\x7f]*$"


def _utc(value: Any) -> Any:
    """A stored time as UTC with its zone (SQLite hands datetimes back without one)."""
    return value.replace(tzinfo=UTC) if isinstance(value, datetime) and value.tzinfo is None else value


class ORM(BaseModel):
    """A response read from ORM attributes; its times always carry their zone (UTC)."""

    model_config = ConfigDict(from_attributes=True)

    @field_validator("*", mode="after")
    @classmethod
    def _times_in_utc(cls, value: Any) -> Any:
        if isinstance(value, list):
            return [_utc(v) for v in value]
        return _utc(value)


class DatasetCreate(BaseModel):
    """Register a file that is already on the server."""

    path: ServerPath = Field(description="Server-side path of a robomimic-layout HDF5 file.")
    name: str | None = Field(
        default=None, min_length=1, max_length=100, pattern=PRINTABLE, description="Default: the file's stem."
    )


class DatasetOut(ORM):
    """A registered dataset."""

    id: int
    name: str
    env_name: str
    env_type: int
    num_demos: int
    created_at: datetime
    summary: dict[str, Any]
    #: ``importing`` while a background import writes its demos (its job: ``import_job_id``).
    status: DatasetStatus
    import_job_id: int | None = None


class DemoOut(ORM):
    """A demo of a dataset."""

    id: int
    dataset_id: int
    name: str
    length: int
    operator: str | None


class SegmentOut(ORM):
    """A segment (frame range) of a demo."""

    id: int
    demo_id: int
    index: int | None
    start_frame: int
    end_frame: int
    has_clip: bool = False


class AnnotatorCreate(BaseModel):
    """A new account."""

    name: str = Field(min_length=1, max_length=100, pattern=PRINTABLE)
    role: Role = Role.annotator


class AnnotatorOut(ORM):
    """An account."""

    id: int
    name: str
    role: Role
    active: bool


class MemberProgress(BaseModel):
    """One person's work in one campaign."""

    campaign_id: int
    annotator_id: int
    #: A member of the campaign (else: labels there, e.g. imported, without being one).
    member: bool
    #: Live labels (progress) or answers other than skips (preference).
    labelled: int
    #: The campaign's segments or pairs: the most one person can give.
    total: int


class AnnotatorWithToken(AnnotatorOut):
    """A new account and its token, shown this once."""

    token: str


class TokenCreate(BaseModel):
    """Options of a new token."""

    model_config = ConfigDict(extra="forbid")

    #: The token stops signing in this many days from now (null: never).
    expires_in_days: int | None = Field(default=None, ge=1, le=3650)


class TokenOut(BaseModel):
    """A new token, shown this once."""

    token: str
    expires_at: datetime | None = None


class ExampleFrame(BaseModel):
    """A demo's segment whose end frame illustrates a progress value."""

    demo: str = Field(min_length=1, max_length=100, pattern=PRINTABLE, description="Demo name.")
    segment: int = Field(ge=1, le=10_000, description="The demo's default segment, 1 = its first.")


class CampaignCreate(BaseModel):
    """A new campaign: a seeded random ``fraction`` of the dataset's demos, or ``demo_names``."""

    name: str = Field(min_length=1, max_length=200, pattern=PRINTABLE)
    dataset_id: Id
    mode: Mode = Mode.progress
    fraction: float | None = Field(default=None, gt=0.0, le=1.0)
    demo_names: list[Annotated[str, Field(max_length=100, pattern=PRINTABLE)]] | None = Field(
        default=None, min_length=1, max_length=100_000
    )
    seed: int = Field(default=0, ge=0, le=INT_MAX)
    k: int = Field(default=1, ge=1, le=100, description="Labels wanted per item.")
    blind: bool = True
    members: list[Id] = Field(
        default_factory=list, max_length=1000, description="Annotator ids who may label."
    )
    pairs: int = Field(default=100, ge=1, le=100_000, description="Preference campaigns: pairs to judge.")
    min_dwell_ms: int | None = Field(
        default=None,
        ge=0,
        le=60_000,
        description=(
            "The annotator's screen takes an answer once the clip has played this long (ms); "
            "null: only once the clip has been seen to its last frame."
        ),
    )
    instructions: str | None = Field(
        default=None,
        max_length=5000,
        description="What annotators are told (what 'complete' means for this task), plain text.",
    )
    example_0: ExampleFrame | None = Field(default=None, description="An end frame that is progress 0.")
    example_100: ExampleFrame | None = Field(default=None, description="An end frame that is progress 100.")
    slider_start: Literal["previous", "zero", "empty"] = Field(
        default="previous",
        description=(
            "Where the slider starts on each segment: the annotator's value for the demo's "
            "previous segment (0 on a demo's first), 0, or empty (a value must be entered)."
        ),
    )

    gold_rate: float = Field(
        default=0.0,
        ge=0.0,
        le=0.5,
        allow_inf_nan=False,
        description="Share of each annotator's queue given to gold items (POST /campaigns/{id}/gold).",
    )
    selection: Literal["random", "active"] = Field(
        default="random",
        description=(
            "Which demos are labelled: 'random', a seeded share chosen at once (or 'demo_names'); "
            "'active', 'fraction' of the dataset's demos chosen as labels arrive: a seeded random "
            "start, then rounds of the demos a progress-model ensemble disagrees on most."
        ),
    )

    @model_validator(mode="after")
    def _one_selection(self) -> CampaignCreate:
        if (self.fraction is None) == (self.demo_names is None):
            raise ValueError("give exactly one of 'fraction' and 'demo_names'")
        if self.gold_rate > 0 and not self.blind:
            raise ValueError(
                "gold items need a blind campaign: annotators who see others' labels would see the "
                "gold items' reference values"
            )
        if self.selection == "active":
            if self.demo_names is not None:
                raise ValueError(
                    "active selection chooses the demos itself: give 'fraction' (the share of the "
                    "dataset's demos to label), not 'demo_names'"
                )
            if self.mode != Mode.progress:
                raise ValueError(
                    "active selection is for progress campaigns (preference pairs are drawn at once)"
                )
        return self


class CampaignOut(ORM):
    """A campaign."""

    id: int
    name: str
    dataset_id: int
    mode: Mode
    fraction: float | None
    seed: int
    k: int
    blind: bool
    min_dwell_ms: int | None = None
    slider_start: str = "previous"
    instructions: str | None = None
    example_0_segment_id: int | None = None
    example_100_segment_id: int | None = None
    #: "random" or "active" (:class:`CampaignCreate`).
    selection: Literal["random", "active"] = "random"
    #: Share of an annotator's queue given to gold items (researchers only: None for annotators).
    gold_rate: float | None = None
    #: Demos to be labelled in all: active campaigns add demos (``demo_ids``) until there are this many.
    budget: int
    demo_ids: list[int]
    member_ids: list[int]
    #: The chosen demos' segments that have no clip yet: annotators cannot label them.
    segments_without_clip: int = 0
    #: What the researcher should know (e.g. segments without clips), in words.
    warnings: list[str] = Field(default_factory=list)


class CampaignChoiceOut(BaseModel):
    """One demo in a campaign's queue: where it stands, why it was chosen, how far its labels are."""

    demo_id: int
    demo: str
    #: Queue order (lowest first).
    position: int | None
    #: "random", "named" or "disagreement" (active rounds).
    criterion: str | None
    #: Disagreement: the ensemble's mean sd of predicted progress (0..1) when it was chosen.
    score: float | None
    #: 0 when the campaign was made, then the active round that added it.
    round: int | None
    #: Its default segments with at least one live label in the campaign, and all of them.
    labelled_segments: int
    segments: int


class GoldValue(BaseModel):
    """A segment's reference progress."""

    segment_id: Id
    value: Progress


class GoldSet(BaseModel):
    """Gold items to set (a segment given again gets the new value), and optionally the rate."""

    items: list[GoldValue] = Field(default_factory=list, max_length=10_000)
    #: Take this account's live labels in the campaign as the reference (e.g. the researcher's own).
    from_annotator: Id | None = None
    #: Reference-format labels (``{demo name: [segments]}``, as ``phirl labels`` and the paper's
    #: reference annotations write them): each segment's end progress becomes a gold item.
    reference: dict[str, Any] | None = Field(default=None, max_length=10_000)
    rate: float | None = Field(default=None, ge=0.0, le=0.5, allow_inf_nan=False)

    @model_validator(mode="after")
    def _something(self) -> GoldSet:
        if not self.items and self.from_annotator is None and self.reference is None and self.rate is None:
            raise ValueError(
                "give 'items' (segments and their reference progress), 'from_annotator' (whose "
                "labels are the reference), 'reference' (reference-format labels), 'rate', or several"
            )
        return self


class GoldItemOut(BaseModel):
    """A gold item: a segment of a campaign's demo and its reference progress."""

    segment_id: int
    demo: str
    #: The segment's index in its demo (0-based).
    index: int | None
    value: float


class CampaignMembers(BaseModel):
    """Annotators to add to a campaign."""

    annotator_ids: list[Id] = Field(min_length=1, max_length=1000)


class ProgressCreate(BaseModel):
    """An annotator's progress for a segment's end frame."""

    segment_id: Id
    campaign_id: Id
    value: Progress


class ProgressEdit(BaseModel):
    """A new value for one's own label."""

    value: Progress


class LabelEditOut(ORM):
    """One entry of a label's history."""

    action: str
    old_value: float | None
    new_value: float | None
    at: datetime
    #: Who made the change for the label's annotator (an import's researcher), else null.
    by_id: int | None = None
    #: Why (an exclusion's reason).
    note: str | None = None


class ChoiceOut(BaseModel):
    """Why a demo was in a campaign's queue."""

    #: "random" (a seeded share or an active campaign's start), "named" (the researcher's list),
    #: "all" (every demo of the dataset), "disagreement" (an active round).
    criterion: Literal["random", "named", "all", "disagreement"]
    #: Disagreement: the ensemble's mean sd of predicted progress (0..1) when it was chosen.
    score: float | None = None
    #: 0 when the campaign was made, then the active round that added it.
    round: int | None = None


class ProgressOut(ORM):
    """A progress label."""

    id: int
    segment_id: int
    annotator_id: int
    campaign_id: int | None
    value: float
    start_value: float | None
    source: Source
    created_at: datetime
    updated_at: datetime
    deleted: bool
    #: A researcher excluded it: training jobs and the JSON export leave it out.
    excluded: bool = False
    excluded_reason: str | None = None
    #: Why the segment's demo was in the campaign's queue when the label was given (None outside
    #: a campaign, and for labels given before campaigns recorded it).
    choice: ChoiceOut | None = None
    history: list[LabelEditOut] = []


class LabelExclusion(BaseModel):
    """Why a label is left out of training."""

    reason: str = Field(min_length=1, max_length=500, pattern=PRINTABLE)


class LabelRow(ORM):
    """One progress label as the dashboard's label table shows it (times in UTC)."""

    id: int
    demo_id: int
    demo: str
    segment_id: int
    #: The segment's place in its demo (0-9), or None for a segment an import added.
    segment_index: int | None
    start_frame: int
    end_frame: int
    annotator_id: int
    annotator: str
    value: float
    source: Source
    created_at: datetime
    updated_at: datetime
    excluded: bool
    excluded_reason: str | None
    #: Why its demo was in the queue when the label was given (:class:`ProgressOut`).
    choice: ChoiceOut | None = None


class QueueItem(BaseModel):
    """The next segment for the caller, with others' labels unless the campaign is blind."""

    campaign_id: int
    segment: SegmentOut
    demo: DemoOut
    others: list[float] | None
    remaining: int
    #: The caller's live labels in the campaign so far (the app shows done / (done + remaining)).
    done: int = 0
    #: The demo's default segments (the app shows "segment 3 of 10").
    segments_in_demo: int = 0
    #: The caller's live value in this campaign for the demo's previous segment, if any.
    previous_value: float | None = None


class PairItem(BaseModel):
    """The next pair for the caller in a preference campaign."""

    campaign_id: int
    pair_id: int
    left: SegmentOut
    right: SegmentOut
    remaining: int
    #: The caller's live answers in the campaign so far.
    done: int = 0
    #: The demos the two segments come from, and how many default segments each demo has (the
    #: app says where each segment sits: "segment 3 of 10 · demo_1").
    left_demo: DemoOut | None = None
    right_demo: DemoOut | None = None
    left_of: int = 0
    right_of: int = 0


class PreferenceCreate(BaseModel):
    """An answer for a pair: which segment made more progress."""

    pair_id: Id
    choice: Choice


class PreferenceOut(ORM):
    """A preference label."""

    id: int
    pair_id: int
    annotator_id: int
    choice: Choice
    source: Source
    created_at: datetime


class PreferenceReviewed(PreferenceOut):
    """A preference answer as a researcher sees it: with a researcher's exclusion and its reason.

    (Annotators get :class:`PreferenceOut`, without them: a reason can tell what others answered.)
    """

    excluded: bool
    excluded_reason: str | None


class PreferenceSide(BaseModel):
    """One side of a pair as the dashboard's answer table shows it."""

    segment_id: int
    demo: str
    #: The segment's place in its demo (0-9), or None for a segment an import added.
    segment_index: int | None
    start_frame: int
    end_frame: int


class PreferenceRow(ORM):
    """One live preference answer with its pair's segments and its annotator (times in UTC)."""

    id: int
    pair_id: int
    left: PreferenceSide
    right: PreferenceSide
    annotator_id: int
    annotator: str
    choice: Choice
    source: Source
    created_at: datetime
    excluded: bool
    excluded_reason: str | None


class LabelImport(BaseModel):
    """Reference-format labels: ``{demo name: [segments]}``, or a server path (file or folder)."""

    labels: dict[str, Any] | None = None
    path: ServerPath | None = None
    annotator_name: str | None = Field(
        default=None,
        max_length=100,
        pattern=PRINTABLE,
        description="Whose labels these are (created as an annotator if new).",
    )
    source: Source = Source.human
    #: The progress campaign of the dataset the labels join (so that training jobs take them);
    #: None: no campaign (export and agreement only).
    campaign_id: Id | None = None

    @model_validator(mode="after")
    def _one_input(self) -> LabelImport:
        if (self.labels is None) == (self.path is None):
            raise ValueError("give exactly one of 'labels' and 'path'")
        return self


class ImportOut(BaseModel):
    """What an import stored."""

    demos: int
    #: Labels stored by this import.
    labels: int
    #: Labels of the file that were stored already (an import repeated adds nothing).
    already: int = 0
    annotator_id: int
    campaign_id: int | None = None


# -- jobs ------------------------------------------------------------------------------------------
#: A method of ``phirl.algos.ALGOS`` (a test checks they are the same).
Algo = Literal["phirl", "airl", "pref", "airlpref", "rank2reward", "ppo"]


class _Strict(BaseModel):
    """Unknown fields are refused (422 naming them), so a typo never silently falls back."""

    model_config = ConfigDict(extra="forbid")


class PPOParams(_Strict):
    """The generator's PPO settings (stable-baselines3 names); see ``phirl.train.PPOConfig``."""

    n_steps: int = Field(default=256, ge=8, le=65_536)
    batch_size: int = Field(default=256, ge=8, le=65_536)
    n_epochs: int = Field(default=10, ge=1, le=100)
    learning_rate: float = Field(default=3e-4, gt=0.0, le=1.0)
    gae_lambda: float = Field(default=0.95, ge=0.0, le=1.0)
    clip_range: float = Field(default=0.2, gt=0.0, le=1.0)
    ent_coef: float = Field(default=0.0, ge=0.0, le=1.0)
    log_std_init: float = Field(default=-0.5, ge=-5.0, le=2.0)
    target_kl: float | None = Field(default=None, gt=0.0, le=10.0)


class SACParams(_Strict):
    """The generator's SAC settings when ``learner`` is "sac"; see ``phirl.train.SACConfig``."""

    steps_per_round: int = Field(default=256, ge=1, le=65_536)
    learning_rate: float = Field(default=3e-4, gt=0.0, le=1.0)
    #: Transitions kept (a worker holds them in memory: about 0.5 kB each on Lift).
    buffer_size: int = Field(default=1_000_000, ge=1_000, le=4_000_000)
    learning_starts: int = Field(default=10_000, ge=0, le=100_000_000)
    batch_size: int = Field(default=256, ge=1, le=65_536)
    tau: float = Field(default=0.005, gt=0.0, le=1.0)
    gradient_steps: int = Field(default=2, ge=0, le=1000)
    #: "auto" (learned, SAC's default) or a fixed coefficient.
    ent_coef: Literal["auto"] | Annotated[float, Field(ge=0.0, le=100.0)] = "auto"
    net_arch: list[Annotated[int, Field(ge=1, le=4096)]] = Field(
        default=[256, 256], min_length=1, max_length=8
    )


class AIRLParams(_Strict):
    """The discriminator's settings; see ``phirl.algos.airl.AIRLConfig``."""

    disc_lr: float = Field(default=3e-4, gt=0.0, le=1.0)
    disc_updates_per_round: int = Field(default=4, ge=1, le=1000)
    disc_batch_size: int = Field(default=512, ge=2, le=65_536)
    entropy_in_reward: bool = False
    disc_policy_term: bool = False
    grad_penalty: float = Field(default=0.0, ge=0.0, le=1e4)


class AlignParams(_Strict):
    """PHIRL's alignment terms; see ``phirl.algos.phirl.AlignmentConfig``."""

    margin: float = Field(default=0.1, ge=0.0, le=100.0)
    margin_relative: bool = False
    completion_return: Literal["sum_g", "increments"] = "sum_g"
    lambda_delta: float = Field(default=1.0, ge=0.0, le=1e4)
    lambda_magnitude: float = Field(default=1.0, ge=0.0, le=1e4)
    lambda_potential: float = Field(default=1.0, ge=0.0, le=1e4)
    lambda_completion: float | None = Field(default=None, ge=0.0, le=1e4)
    fail_threshold: float = Field(default=90.0, ge=0.0, le=100.0)
    align_steps: int = Field(default=4, ge=0, le=1000)
    align_lr: float = Field(default=3e-4, gt=0.0, le=1.0)


class PrefParams(_Strict):
    """Preference learning (pref, airlpref); see ``phirl.algos.preference.PrefConfig``."""

    lr: float = Field(default=3e-4, gt=0.0, le=1.0)
    pref_steps: int = Field(default=4, ge=0, le=1000)
    batch_pairs: int = Field(default=64, ge=1, le=100_000)
    assumed_error: float = Field(default=0.1, ge=0.0, lt=1.0)
    pref_weight: float = Field(default=1.0, ge=0.0, le=1e4)
    segment_score: Literal["increment", "sum"] = "increment"


class Rank2RewardParams(_Strict):
    """Rank2Reward; see ``phirl.algos.rank2reward.Rank2RewardConfig``."""

    rank_lr: float = Field(default=3e-4, gt=0.0, le=1.0)
    rank_steps: int = Field(default=4, ge=0, le=1000)
    rank_batch: int = Field(default=512, ge=1, le=100_000)
    anchor_weight: float = Field(default=1.0, ge=0.0, le=1e4)
    disc_lr: float = Field(default=3e-4, gt=0.0, le=1.0)
    disc_steps: int = Field(default=4, ge=0, le=1000)
    disc_batch: int = Field(default=512, ge=2, le=100_000)
    alpha: float = Field(default=1.0, ge=0.0, le=1e4)


class OnlineParams(_Strict):
    """Online PHIRL; see ``phirl.online.OnlineConfig``. ``vlm`` needs the server's ``PHIRL_VLM_*``.

    ``human``: each round's clips become a campaign for the people of the job's campaign, and the
    trajectories they finish labelling join training as they arrive (``worker.online``).
    """

    every: int = Field(default=0, ge=0, le=100_000)
    trajectories: int = Field(default=4, ge=1, le=1000)
    #: At most this many trajectories in all (0: no limit), e.g. what the annotators have time for.
    limit: int = Field(default=0, ge=0, le=1_000_000)
    annotator: Literal["progress_model", "vlm", "human"] = "progress_model"


class _LabelledJob(_Strict):
    """A job that trains a method on a dataset with labels from the database's campaigns."""

    #: PHIRL, or a baseline (``phirl.algos``): airl, pref, airlpref, rank2reward, ppo (env reward).
    algo: Algo
    dataset_id: Id
    #: Progress labels come from this campaign (required for phirl).
    campaign_id: Id | None = None
    #: Preference answers come from this preference campaign (required for pref and airlpref).
    preference_campaign_id: Id | None = None
    #: Only these annotators' labels (default: everyone's).
    annotators: list[Id] | None = Field(default=None, max_length=1000)
    #: Not these annotators' labels (the server adds those ``max_gold_error`` leaves out).
    excluded_annotators: list[Id] | None = Field(default=None, max_length=1000)
    #: Leave out the labels of annotators whose mean absolute error on the progress campaign's gold
    #: items is above this (0..100); who that was at submission is recorded in ``excluded_annotators``.
    max_gold_error: float | None = Field(default=None, ge=0.0, le=100.0, allow_inf_nan=False)
    #: Label sources used.
    sources: list[Source] = Field(default_factory=lambda: [Source.human, Source.simulated], min_length=1)

    @model_validator(mode="after")
    def _labels_for_the_method(self) -> _LabelledJob:
        if self.algo in NEEDS_PROGRESS and self.campaign_id is None:
            raise ValueError(f"{self.algo} needs progress labels: give campaign_id")
        if self.algo in NEEDS_PREFERENCES and self.preference_campaign_id is None:
            raise ValueError(f"{self.algo} needs preference answers: give preference_campaign_id")
        return self


class TrainJob(_LabelledJob):
    """Train a reward (and a PPO policy on it) on a dataset, with labels from the database."""

    kind: Literal["train"] = "train"
    annotated_fraction: float = Field(default=0.2, gt=0.0, le=1.0)
    seed: int = Field(default=0, ge=0, le=INT_MAX)
    steps: int = Field(default=200_000, ge=1, le=100_000_000)
    eval_episodes: int = Field(default=100, ge=1, le=10_000)
    #: The final evaluation's env seeds start here (``phirl.train.TrainConfig.eval_first_seed``).
    #: They, and the selection seeds, must not be reset seeds of the dataset's demos, nor overlap
    #: each other: 422 naming the overlap otherwise.
    eval_first_seed: FirstSeed = FINAL_FIRST_SEED
    #: In-training evaluations' env seeds start here (``keep_best`` selects a policy on them).
    selection_first_seed: FirstSeed = SELECTION_FIRST_SEED
    n_envs: int = Field(default=8, ge=1, le=256)
    bc_epochs: int = Field(default=0, ge=0, le=10_000)
    #: The generator's RL algorithm: "ppo" (the paper's) or "sac" (off-policy, ``phirl.offpolicy``;
    #: settings in ``sac``; no online labelling or behaviour-cloning warm start).
    learner: Literal["ppo", "sac"] = "ppo"
    sac: SACParams = Field(default_factory=SACParams)
    #: Scale PPO's reward by running statistics (see ``phirl.train.TrainConfig.normalize_reward``).
    normalize_reward: bool = True
    ppo: PPOParams = Field(default_factory=PPOParams)
    airl: AIRLParams = Field(default_factory=AIRLParams)
    align: AlignParams = Field(default_factory=AlignParams)
    pref: PrefParams = Field(default_factory=PrefParams)
    rank2reward: Rank2RewardParams = Field(default_factory=Rank2RewardParams)
    #: Label the policy's trajectories every ``online.every`` rounds (PHIRL; 0 = off). Each round is
    #: a dataset, ``job<id>-online-r<round>``, with its labels (source ``model``, ``vlm``, or, for
    #: ``human``, whatever people give in the round's campaign).
    online: OnlineParams = Field(default_factory=OnlineParams)

    @model_validator(mode="after")
    def _online_for_phirl(self) -> TrainJob:
        if self.online.every and self.algo != "phirl":
            raise ValueError("online labelling (online.every > 0) is a phirl option")
        if self.learner == "sac":
            if self.online.every:
                raise ValueError("online labelling (online.every > 0) needs learner 'ppo'")
            if self.bc_epochs:
                raise ValueError("the behaviour-cloning warm start (bc_epochs > 0) needs learner 'ppo'")
        per_env = self.sac.steps_per_round if self.learner == "sac" else self.ppo.n_steps
        check_round_size(self.n_envs, per_env)  # a worker's memory (phirl.train)
        return self


class RenderJob(_Strict):
    """Render a dataset's clips and link them to its segments."""

    kind: Literal["render"]
    dataset_id: Id
    size: int = Field(default=CLIP_SIZE, ge=16, le=1024, multiple_of=2)
    camera: str = Field(default="agentview", min_length=1, max_length=100, pattern=PRINTABLE)


class EvaluateJob(_Strict):
    """Evaluate a finished training job's policy on a fresh env (``phirl.evaluate.evaluate_run``)."""

    kind: Literal["evaluate"]
    train_job_id: Id
    episodes: int = Field(default=100, ge=1, le=10_000)
    #: ``final`` (the run's last policy) or ``best`` (its best in-training evaluation, when kept).
    policy: Literal["final", "best"] = "final"
    #: Episodes use env seeds ``first_seed .. first_seed + episodes - 1``; null (the default): the
    #: training run's own final seeds. Seeds that overlap its demos' reset seeds or its in-training
    #: evaluations' are refused (422).
    first_seed: FirstSeed | None = None


class TuneParam(_Strict):
    """A searched setting: a range (``low``, ``high``, optionally ``log``) or a list of ``choices``."""

    #: Integers for an int setting (``ppo.n_steps``), numbers for a float one.
    low: int | float | None = None
    high: int | float | None = None
    log: bool | None = None
    choices: list[Any] | None = Field(default=None, min_length=1, max_length=100)


class TunePruner(_Strict):
    """Median pruning on the in-training evaluations (``phirl.tune``)."""

    startup_trials: int = Field(default=5, ge=0, le=10_000)
    warmup_evaluations: int = Field(default=1, ge=0, le=10_000)


class TuneJob(_LabelledJob):
    """Search a method's settings on a dataset, labels from the database (``phirl.tune``).

    Trials are scored on the selection seeds only; the job's ``best_config.json`` is the best
    trial's full TrainConfig and ``trials.json`` every trial (state, score, values, evaluations).
    """

    kind: Literal["tune"] = "tune"
    #: Every trial trains with this seed.
    seed: int = Field(default=0, ge=0, le=INT_MAX)
    #: Finished or pruned trials to reach.
    trials: int = Field(default=20, ge=1, le=1000)
    #: TrainConfig field (nested ones dotted, ``ppo.learning_rate``) -> range or choices.
    params: dict[str, TuneParam] = Field(min_length=1, max_length=50)
    #: TrainConfig fields every trial shares (``phirl.train.TrainConfig``; eval_every > 0).
    base: dict[str, Any] = Field(default_factory=dict)
    validation_episodes: int = Field(default=20, ge=1, le=10_000)
    sampler_seed: int = Field(default=0, ge=0, le=INT_MAX)
    #: null: no pruning.
    pruner: TunePruner | None = Field(default_factory=TunePruner)
    #: Trials training at once on the worker, one process each (its cores shared among them).
    workers: int = Field(default=1, ge=1, le=64)


JobSpec = Annotated[TrainJob | RenderJob | EvaluateJob | TuneJob, Field(discriminator="kind")]


class JobOut(ORM):
    """A job: its spec, where it is, and what it produced."""

    id: int
    kind: str
    status: str
    spec: dict[str, Any]
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    progress: float
    eta_s: float | None
    error: str | None
    cancel_requested: bool
    worker: str | None
    attempts: int
    label_hash: str | None
    code_version: str | None
    result: dict[str, Any] | None
    #: The experiment this job is a run of, and which run (``dataset/variant/seed``), if any.
    experiment_id: int | None = None
    experiment_run: str | None = None


class JobAccepted(BaseModel):
    """The answer to a submitted job."""

    id: int
    status: str


# -- experiments -----------------------------------------------------------------------------------
#: PHIRL as is, or without one alignment term (``phirl.experiment.ABLATIONS``).
Ablation = Literal["none", "delta", "magnitude", "potential", "completion"]


class ExperimentDataset(_Strict):
    """One dataset of a grid and where its labels come from."""

    #: The dataset's name in the report (a column of the figure).
    name: str = Field(min_length=1, max_length=60, pattern=r"^[A-Za-z0-9_.-]+$")
    dataset_id: Id
    #: Progress labels for phirl's runs (a progress campaign of the dataset).
    campaign_id: Id | None = None
    #: Preference answers for pref and airlpref (a preference campaign of the dataset).
    preference_campaign_id: Id | None = None


class ExperimentCreate(_Strict):
    """A grid: methods x datasets x seeds, and for phirl annotated fractions and ablations.

    Like ``phirl experiment run``: phirl runs once per ablation at the first fraction and once per
    further fraction without ablation; every other method once per dataset and seed. Each run is
    a training job (``base`` and ``per_method`` hold its :class:`TrainJob` settings).
    """

    name: str = Field(min_length=1, max_length=200, pattern=PRINTABLE)
    datasets: list[ExperimentDataset] = Field(min_length=1, max_length=20)
    methods: list[Algo] = Field(default_factory=lambda: ["phirl"], min_length=1, max_length=6)
    seeds: list[Annotated[int, Field(ge=0, le=INT_MAX)]] = Field(
        default_factory=lambda: [0], min_length=1, max_length=100
    )
    #: phirl's annotated fractions; the first is its default (the one the ablations use).
    annotated_fractions: list[Annotated[float, Field(gt=0.0, le=1.0)]] = Field(
        default_factory=lambda: [0.2], min_length=1, max_length=10
    )
    ablations: list[Ablation] = Field(default_factory=lambda: ["none"], min_length=1, max_length=5)
    #: Seeds for some variants instead of ``seeds`` (e.g. ``{"phirl": [0..9], "airl": [0..9]}``: the
    #: headline pair with more seeds); a variant the grid does not make is refused.
    seeds_by_variant: dict[
        Annotated[str, Field(max_length=60)],
        Annotated[list[Annotated[int, Field(ge=0, le=INT_MAX)]], Field(min_length=1, max_length=100)],
    ] = Field(default_factory=dict, max_length=20)
    #: :class:`TrainJob` fields every run shares (not algo, dataset, campaigns, seed or fraction).
    base: dict[str, Any] = Field(default_factory=dict)
    #: Overrides per method on top of ``base`` (e.g. ``{"ppo": {"normalize_reward": false}}``).
    per_method: dict[Algo, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _distinct(self) -> ExperimentCreate:
        for what, values in (
            ("datasets", [d.name for d in self.datasets]),
            ("methods", self.methods),
            ("seeds", self.seeds),
            ("annotated_fractions", self.annotated_fractions),
            ("ablations", self.ablations),
            *((f"seeds_by_variant.{v}", seeds) for v, seeds in self.seeds_by_variant.items()),
        ):
            if len(set(values)) != len(values):
                raise ValueError(f"{what}: each value once")
        return self


class ExperimentRunOut(BaseModel):
    """One run of an experiment: its cell of the grid and its job."""

    job_id: int
    dataset: str
    variant: str
    seed: int
    status: str
    progress: float
    eval_return: float | None
    eval_success: float | None
    error: str | None


class ExperimentOut(ORM):
    """An experiment, where its runs are, and (``runs``) each of them."""

    id: int
    name: str
    spec: dict[str, Any]
    created_at: datetime
    #: Runs per job status.
    counts: dict[str, int]
    #: Mean progress over the runs (0..1).
    progress: float
    runs: list[ExperimentRunOut]


class ExperimentAccepted(BaseModel):
    """The answer to a submitted experiment."""

    id: int
    job_ids: list[int]
