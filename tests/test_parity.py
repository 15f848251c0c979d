"""Parity with URLB-pixels without the reference: seex's Plan2Explore and Dreamer, built from
seeded weights and fed a seeded batch and noise, reproduce the figures of the reference
(mazpie/mastering-urlb) that ``bench/parity.py --record`` wrote into
``tests/parity_reference.json`` after loading the same weights into it: the world model's loss
terms, gradients and step, the imagined trajectories, Plan2Explore's reward, the λ-returns and
the actor's and critic's losses, gradients and steps (``docs/parity.md``). As in the
benchmark, the reference's heads read seex's posterior features and embeddings and its
optimisers step with seex's gradients (each of those is a figure of its own), so each figure
measures one stage. Each figure is a fingerprint (sum, absolute sum, norm and four random
projections) that any entry changes."""

import json
import re
from pathlib import Path

import pytest

from tests.test_bench import bench_module

parity = bench_module("parity")
RECORD = json.loads(parity.RECORD.read_text())
DOC = Path(__file__).resolve().parents[1] / "docs" / "parity.md"


@pytest.fixture(scope="module")
def quantities():
    seeds = parity.Seeds(**RECORD["seeds"])
    return parity.seex_quantities(parity.size_configs(RECORD["size"]), seeds)


def test_every_quantity_has_a_recorded_figure_or_is_a_deliberate_difference(quantities):
    deliberate = {seex for seex, _ in parity.DELIBERATE.values()}
    assert deliberate <= set(quantities)
    assert set(RECORD["figures"]) == set(quantities) - set(parity.DELIBERATE)


@pytest.mark.parametrize("name", sorted(RECORD["figures"]))
def test_seex_reproduces_the_reference_s_figure(quantities, name):
    error = parity.fingerprint_error(parity.fingerprint(quantities[name]),
                                     RECORD["figures"][name])
    assert error <= parity.TOLERANCE, f"{name}: relative error {error:.1e}"


def test_the_fingerprint_sees_a_change_of_one_entry():
    import torch

    value = torch.randn(7, 5)
    changed = value.clone()
    changed[3, 2] += 1e-3 * value.norm()
    figure = parity.fingerprint(value)
    assert parity.fingerprint_error(parity.fingerprint(value), figure) == 0
    assert parity.fingerprint_error(parity.fingerprint(changed), figure) > 1e-4


def test_docs_name_every_deliberate_difference_and_the_recorded_commit():
    text = DOC.read_text()
    for row in parity.DELIBERATE:
        assert f"`{row}`" in text, row
    assert RECORD["commit"] in text
    assert re.fullmatch(r"[0-9a-f]{40}", RECORD["commit"])
