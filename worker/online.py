"""Online PHIRL in the service: where a training job's online trajectories and labels live.

Each online round becomes a dataset of its own, ``job<id>-online-r<round>`` (the Trainer's
``out/online/round_XXXXX.hdf5``). Labels from a model or a VLM are stored on it at once
(:func:`store_online_round`). For the ``human`` annotator the round's clips are rendered and the
dataset becomes an annotation campaign for the people of the job's own campaign
(:class:`CampaignLabelQueue`); the trajectories they have labelled go back into training every
round.
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import (
    Annotator,
    Campaign,
    Dataset,
    Demo,
    Mode,
    ProgressLabel,
    Role,
    Segment,
    Source,
)
from backend.db.session import session_scope
from backend.services.active import place_demos
from backend.services.clips import link_clips
from backend.services.datasets import add_dataset_rows
from backend.services.labels import import_reference, training_labels
from phirl.demos.hdf5 import DemoDataset, write_dataset
from phirl.demos.summary import summarize
from phirl.labels.progress import DemoProgress
from phirl.render import CLIP_SIZE

#: Online annotator plugin -> (the account its labels are stored under, their source).
ONLINE_ANNOTATORS = {"progress_model": ("progress_model", "model"), "vlm": ("vlm", "vlm")}


def online_dataset_name(job_id: int, round_: int) -> str:
    """The dataset that holds one online round of a job."""
    return f"job{job_id}-online-r{round_}"


def _round_file(out: Path, round_: int, trajectories: DemoDataset) -> Path:
    path = out / "online" / f"round_{round_:05d}.hdf5"
    if not path.exists():  # the Trainer writes it first; a queue used on its own writes it here
        write_dataset(path, trajectories)
    return path


def store_online_round(
    factory: sessionmaker[Session],
    job_id: int,
    out: Path,
    round_: int,
    trajectories: DemoDataset,
    labels: list[DemoProgress],
    annotator: str,
) -> None:
    """A model- or VLM-labelled round: its trajectories as a dataset, the labels with their source."""
    account, source = ONLINE_ANNOTATORS[annotator]
    name = online_dataset_name(job_id, round_)
    path = _round_file(out, round_, trajectories)
    with session_scope(factory) as session:
        if session.scalar(select(Dataset).where(Dataset.name == name)) is not None:
            return  # this round was stored before the worker was lost; the resumed run redid it
        dataset = add_dataset_rows(session, path, name, summarize(trajectories))
        owner = session.scalar(select(Annotator).where(Annotator.name == account))
        if owner is None:
            owner = Annotator(name=account, role=Role.annotator)
            session.add(owner)
            session.flush()
        import_reference(session, dataset, {lab.demo: lab for lab in labels}, owner, source=Source(source))


class CampaignLabelQueue:
    """The ``human`` online annotator: each round's clips become a campaign; labels come back.

    A round's campaign takes its people (members, creator), ``k`` and blindness from the job's own
    campaign, so whoever labelled the demos is offered the policy's trajectories next, in the
    same app. A trajectory counts as labelled once every one of its segments has a human label
    in its campaign (the mean where several people labelled a segment). Implements
    :class:`phirl.labels.queue.LabelQueue`.
    """

    def __init__(
        self,
        factory: sessionmaker[Session],
        job_id: int,
        out: Path,
        clips_root: Path,
        source_campaign_id: int,
        render_size: int = CLIP_SIZE,
        camera: str = "agentview",
    ) -> None:
        self.factory = factory
        self.job_id = job_id
        self.out = out
        self.clips_root = clips_root
        self.source_campaign_id = source_campaign_id
        self.render_size = render_size
        self.camera = camera
        #: Ids of the labels handed back so far (what the run trained on, beyond the job's own).
        self.label_ids: set[int] = set()

    def submit(self, round_: int, trajectories: DemoDataset) -> None:
        """Render the round's clips, register it as a dataset, and open a campaign on it."""
        from phirl.render.clips import RenderSpec, render_dataset

        name = online_dataset_name(self.job_id, round_)
        path = _round_file(self.out, round_, trajectories)
        with session_scope(self.factory) as session:
            if session.scalar(select(Dataset).where(Dataset.name == name)) is not None:
                return  # handed out before a lost worker; the resumed run rolled it out again
        clips = self.clips_root / name
        render_dataset(path, clips, RenderSpec(camera=self.camera, size=self.render_size))
        with session_scope(self.factory) as session:
            source = session.get(Campaign, self.source_campaign_id)
            if source is None:
                raise LookupError(f"campaign {self.source_campaign_id} not found")
            dataset = add_dataset_rows(session, path, name, summarize(trajectories))
            session.flush()
            session.refresh(dataset)
            link_clips(session, dataset, clips)
            campaign = Campaign(
                name=f"Job {self.job_id}: policy trajectories, round {round_}",
                dataset_id=dataset.id,
                mode=Mode.progress,
                fraction=1.0,
                seed=0,
                k=source.k,
                blind=source.blind,
                created_by=source.created_by,
            )
            campaign.members = list(source.members)
            session.add(campaign)
            session.flush()
            place_demos(session, campaign, list(dataset.demos), "all")

    def collect(self) -> dict[str, DemoProgress]:
        """Every trajectory of this job's online campaigns with a human label on each segment."""
        out: dict[str, DemoProgress] = {}
        with session_scope(self.factory) as session:
            campaigns = session.scalars(
                select(Campaign.id)
                .join(Dataset, Dataset.id == Campaign.dataset_id)
                .where(Dataset.name.like(f"job{self.job_id}-online-r%"))
            ).all()
            for campaign_id in campaigns:
                labels, _ids = training_labels(session, campaign_id, [Source.human])
                if not labels:
                    continue
                wanted = dict(
                    session.execute(
                        select(Demo.name, func.count(Segment.id))
                        .join(Segment, Segment.demo_id == Demo.id)
                        .join(Campaign, Campaign.dataset_id == Demo.dataset_id)
                        .where(Campaign.id == campaign_id, Segment.index.is_not(None))
                        .group_by(Demo.name)
                    ).all()
                )
                complete = {n: lab for n, lab in labels.items() if len(lab.segments) >= wanted.get(n, 1)}
                out.update(complete)
                if complete:
                    used = select(ProgressLabel.id).join(Segment).join(Demo)
                    self.label_ids.update(
                        session.scalars(
                            used.where(
                                ProgressLabel.campaign_id == campaign_id,
                                ProgressLabel.deleted_at.is_(None),
                                ProgressLabel.source == Source.human,
                                Demo.name.in_(list(complete)),
                            )
                        )
                    )
        return out
