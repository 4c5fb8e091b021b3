"""The ``dmp-cosim`` command line: each subcommand runs and reports what it promises."""

from __future__ import annotations

import json
import re

import pytest

from co_sim.cli import main


def test_demo_writes_plot_and_proposed_beats_conventional(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    proposed = result["proposed"]["final_tracking_error_m"]
    conventional = result["conventional"]["final_tracking_error_m"]
    assert proposed < 1e-3 < 15e-3 < conventional


def test_bench_dmp_prints_microseconds_per_step(capsys):
    assert main(["bench", "dmp", "--steps", "200"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"online step .*:\s+[0-9.]+ us", out)
    assert re.search(r"LS:\s+[0-9.]+ ms", out)


def test_bad_argument_exits_with_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "nothing"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
