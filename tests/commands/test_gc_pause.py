"""The command's start-up holds the garbage collector and freezes what it imported; library use is left alone."""

from __future__ import annotations

import gc

import pytest

from mcq.commands import gc_pause


@pytest.fixture
def collector():
    state = dict(gc_pause._state)
    yield
    gc.enable()
    gc.unfreeze()
    gc_pause._state.update(state)


def test_start_up_holds_the_collector_until_release_freezes_what_exists(collector):
    gc.unfreeze()
    gc_pause.hold_for_start_up()
    assert not gc.isenabled()
    with gc_pause.held():  # inside start-up's hold: nothing more to do
        assert not gc.isenabled()
    gc_pause.release()
    assert gc.isenabled() and gc.get_freeze_count() > 0
    frozen = gc.get_freeze_count()
    gc_pause.release()  # once only
    with gc_pause.held():
        assert not gc.isenabled()
        imported = [[i] for i in range(3)]  # containers: objects the collector tracks
    assert gc.isenabled() and gc.get_freeze_count() >= frozen + len(imported)


def test_outside_the_command_the_collector_is_left_as_it_was(collector):
    gc_pause._state.update(start_up=False, managed=False)
    with gc_pause.held():
        assert gc.isenabled()
    gc_pause.release()
    assert gc.isenabled()
