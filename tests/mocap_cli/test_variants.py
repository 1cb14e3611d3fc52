"""``mocap variants --body`` through the console script: the examples are chosen on that part of
the body, as ``POST /v1/search/variants?body=…`` chooses them; a bad part exits 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from indexer.library_build import build_index
from motion.sample_data import generate_library
from tests.mocap_cli.conftest import Mocap
from worker.synthesis.sample_set import write_sample_set


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """An index over one generated clip per action and six walks of one performer."""
    root = Path(tmp_path_factory.mktemp("variants-cli"))
    generate_library(root / "lib", clips_per_class=1, seed=5)
    walks = write_sample_set(root / "walks", label="walk", n=6, seed=7)
    build_index([root / "lib", root / "walks"], root / "index", progress=False)
    return root / "index", walks


def _plan(mocap: Mocap, *args: str | Path) -> dict:
    run = mocap("variants", *args, "--plan-only", "--json")
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    plan: dict = json.loads(run.stdout)
    return plan


def test_body_chooses_the_examples_on_that_part(
    mocap: Mocap, library: tuple[Path, list[Path]]
) -> None:
    index, walks = library
    query = walks[1]
    args = (query, "--index", index, "-k", "4")
    arm = _plan(mocap, *args, "--body", "right-arm")
    whole = _plan(mocap, *args)
    assert arm["query"]["body"]["name"] == "right-arm" and "body" not in whole["query"]
    # the scores are those of `mocap search --body right-arm`: the part reached the search
    search = mocap("search", query, "--index", index, "--body", "right-arm", "-k", "40", "--json")
    assert search.returncode == 0, search.stderr[-2000:]
    scores = {h["id"]: h["score"] for h in json.loads(search.stdout)["results"]}
    assert len(arm["examples"]) == 4
    for example in arm["examples"]:
        assert example["score"] == pytest.approx(scores[example["id"]], rel=1e-9)
    assert [e["score"] for e in arm["examples"]] != [e["score"] for e in whole["examples"]]
    weights = _plan(mocap, *args, "--body", "HandRight=1,ElbowRight=0.5")
    assert weights["query"]["body"]["weights"] == {"ElbowRight": 0.5, "HandRight": 1.0}


def test_bad_parts_exit_2_before_the_index_is_read(
    mocap: Mocap, library: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    index, walks = library
    for body, kind in (("torso", "UnknownBodyPart"), ("Tail=1", "UnknownJoint")):
        run = mocap("variants", walks[0], "--index", index, "--body", body, "--plan-only")
        assert run.returncode == 2 and f"error ({kind})" in run.stderr, run.stderr[-2000:]
    # refused before the index is opened: a missing index does not come into it
    run = mocap("variants", walks[0], "--index", tmp_path / "none", "--body", "torso",
                "--plan-only")  # fmt: skip
    assert run.returncode == 2 and "error (UnknownBodyPart)" in run.stderr, run.stderr[-2000:]
    # subsequence search is not offered: the route refuses it (SubsequenceVariants), the CLI
    # has no such option
    run = mocap("variants", walks[0], "--index", index, "--subsequence", "--plan-only")
    assert run.returncode == 2 and "--subsequence" in run.stderr
