import os

import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.workers import available, check_workers, ordered_map


def test_ordered_map_keeps_the_order_and_runs_in_other_processes():
    data = np.arange(10.0)  # a closure over data: inherited by the forked workers, not pickled
    out = list(ordered_map(lambda k: (k, float(data[k] ** 2), os.getpid()), range(10), 2))
    assert [k for k, _, _ in out] == list(range(10)) and [v for _, v, _ in out] == list(data**2)
    if "fork" in __import__("multiprocessing").get_all_start_methods():
        assert os.getpid() not in {pid for _, _, pid in out}


def test_ordered_map_in_place_for_one_worker_and_inside_a_map():
    assert {pid for pid in ordered_map(lambda _: os.getpid(), range(3), 1)} == {os.getpid()}
    inner = list(ordered_map(lambda k: list(ordered_map(lambda j: (j, os.getpid()), range(2), 2)), range(2), 2))
    for pairs in inner:  # each worker ran its own map in place: one process per inner map
        assert [j for j, _ in pairs] == [0, 1] and len({pid for _, pid in pairs}) == 1
    assert list(ordered_map(str, [], 4)) == []


def test_an_error_in_a_worker_reaches_the_caller():
    def fail(k):
        if k == 3:
            raise ValueError("replicate 3")
        return k

    with pytest.raises(ValueError, match="replicate 3"):
        list(ordered_map(fail, range(6), 2))


def test_check_workers():
    assert check_workers(None) == available() >= 1 and check_workers(3) == 3
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(InvalidInput, match="^workers"):
            check_workers(bad)
