"""collector_off: the heap frozen and the collector off inside, both undone after (an error
inside included)."""

from __future__ import annotations

import gc

import pytest

from hybrid_em.collector import collector_off


def test_collector_off_inside_and_on_again_after() -> None:
    assert gc.isenabled()
    frozen_before = gc.get_freeze_count()
    with collector_off():
        assert not gc.isenabled()
        assert gc.get_freeze_count() > frozen_before
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_collector_on_again_after_an_error() -> None:
    with pytest.raises(RuntimeError), collector_off(collect_first=True):
        assert not gc.isenabled()
        raise RuntimeError("inside")
    assert gc.isenabled() and gc.get_freeze_count() == 0
