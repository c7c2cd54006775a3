"""The examples in the simulator's docstrings and in docs/log-format.md run and say what they show."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import numpy as np
import pytest

import lidarmap.sim
import lidarmap.sim.scenario
import lidarmap.sim.simulator
from lidarmap.log import write_log
from lidarmap.sim import load_scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "log-format.md"


@pytest.mark.parametrize("module", [lidarmap.sim, lidarmap.sim.scenario, lidarmap.sim.simulator])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def python_blocks(text):
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_usage_example_in_the_format_document_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(python_blocks(DOC.read_text())[0], str(DOC), "exec"), {})
    assert (tmp_path / "thesis-b.lmlog.gz").is_file() and (tmp_path / "live.lmlog").is_file()


@pytest.mark.parametrize("suffix", [".lmlog", ".lmlog.gz"])
def test_the_standalone_reader_in_the_format_document_reads_our_logs(tmp_path, suffix):
    namespace: dict = {}
    exec(compile(python_blocks(DOC.read_text())[-1], str(DOC), "exec"), namespace)
    run = load_scenario("thesis-a").run(seed=1)
    path = write_log(tmp_path / f"a{suffix}", run)
    header, streams = namespace["read_lmlog"](path)
    assert header["meta"]["scenario"] == "thesis-a"
    for name, stream in run.streams().items():
        if not len(stream):  # a stream without rows has no DATA chunk (a simulated run's "received")
            assert name not in streams
            continue
        for col, arr in stream.columns().items():
            np.testing.assert_array_equal(streams[name][col], arr)
