"""`python -m bench NAME`: a name that matches no bench is refused, and results.json is kept."""

from __future__ import annotations

from bench.__main__ import HERE, main


def test_an_unmatched_bench_name_is_refused_and_leaves_the_results_alone(capsys):
    out = HERE / "results.json"
    before = out.read_bytes() if out.exists() else None
    assert main(["no_such_bench_xyz"]) == 2
    assert "no bench matches no_such_bench_xyz" in capsys.readouterr().err
    assert (out.read_bytes() if out.exists() else None) == before
