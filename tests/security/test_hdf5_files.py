"""Issue 17, 4: dataset files are checked from their metadata before any data is read.

Was: an 8 KB file declaring 2 x 1 GiB of never-written chunks was accepted after 20 s and +2 GB;
an 8 TiB one gave a 500; external storage and external links pointing outside the data dir were
accepted and kept live.
"""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from fastapi.testclient import TestClient

from phirl.demos.hdf5 import DatasetFormatError, check_self_contained


def _copy_with(demo_file: Path, out: Path, change) -> Path:  # type: ignore[no-untyped-def]
    out.write_bytes(demo_file.read_bytes())
    with h5py.File(out, "a") as f:
        change(f)
    return out


def bomb(f: h5py.File, tib: float) -> None:
    rows = int(tib * 2**40 / 16)
    f.create_dataset(
        "data/demo_0/obs/bomb", shape=(rows, 4), dtype="f4", chunks=(4096, 4), compression="gzip"
    )


@pytest.mark.parametrize(
    ("what", "change", "message"),
    [
        ("2 GiB unwritten", lambda f: bomb(f, 2 / 1024), "uncompressed"),
        ("8 TiB unwritten", lambda f: bomb(f, 8), "uncompressed"),
        (
            "external storage",
            lambda f: f.create_dataset(
                "data/demo_0/obs/ext", shape=(10,), dtype="u1", external=[("/etc/hostname", 0, 10)]
            ),
            "external files",
        ),
        (
            "external link",
            lambda f: f.__setitem__("data/demo_99", h5py.ExternalLink("/etc/other.h5", "/data/demo_0")),
            "external link",
        ),
    ],
)
def test_a_file_that_is_not_self_contained_or_too_big_is_refused_unread(
    client: TestClient,
    demo_file: Path,
    tmp_path: Path,
    what: str,
    change,
    message: str,  # type: ignore[no-untyped-def]
) -> None:
    path = _copy_with(demo_file, tmp_path / "bad.hdf5", change)
    assert path.stat().st_size < 2 << 20  # a small file
    with pytest.raises(DatasetFormatError, match=message):
        check_self_contained(path, max_bytes=1 << 30)
    t0 = time.monotonic()
    r = client.post("/api/datasets", json={"path": str(path), "name": "bad"})
    assert r.status_code == 400 and message in r.json()["detail"], (what, r.text)
    assert time.monotonic() - t0 < 2.0
    assert client.get("/api/datasets").json() == []  # nothing registered
    with path.open("rb") as fh:
        r = client.post("/api/datasets/upload", files={"file": ("bad.hdf5", fh)})
    assert r.status_code == 400 and message in r.json()["detail"], (what, r.text)


def _hard_links(f: h5py.File) -> None:
    for i in range(1, 12):
        del f[f"data/demo_{i}/actions"]
        f[f"data/demo_{i}/actions"] = f["data/demo_0/actions"]  # one array, many names


def _soft_links(f: h5py.File) -> None:
    for i in range(1, 12):
        del f[f"data/demo_{i}/states"]
        f[f"data/demo_{i}/states"] = h5py.SoftLink("/data/demo_0/states")


@pytest.mark.parametrize(("change", "says"), [(_hard_links, "hard links"), (_soft_links, "soft link")])
def test_links_that_multiply_what_is_read_are_refused(
    demo_file: Path, tmp_path: Path, change, says: str
) -> None:  # type: ignore[no-untyped-def]
    # a reviewer's 62 KB file declared 198 MiB but read 9.7 GiB through 50 links to one array
    path = _copy_with(demo_file, tmp_path / "links.hdf5", change)
    with pytest.raises(DatasetFormatError, match=says):
        check_self_contained(path)


def test_a_virtual_dataset_is_refused(demo_file: Path, tmp_path: Path) -> None:
    def virtual(f: h5py.File) -> None:
        layout = h5py.VirtualLayout(shape=(4,), dtype="f4")
        layout[:] = h5py.VirtualSource("/etc/elsewhere.h5", "x", shape=(4,))
        f.create_virtual_dataset("data/demo_0/obs/virtual", layout)

    path = _copy_with(demo_file, tmp_path / "vds.hdf5", virtual)
    with pytest.raises(DatasetFormatError, match="virtual"):
        check_self_contained(path)


def test_a_normal_file_passes_with_its_declared_size(demo_file: Path) -> None:
    declared = check_self_contained(demo_file)
    with h5py.File(demo_file) as f:
        actions = f["data/demo_0/actions"]
        assert declared >= int(np.prod(actions.shape)) * actions.dtype.itemsize
