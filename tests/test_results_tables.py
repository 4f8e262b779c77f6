"""Tables of benchmarks/RESULTS.md that must be what the benchmarks' own code prints from the
stored results (the instructor's: the student edition has no ``benchmarks/*.py``)."""

from __future__ import annotations


def test_results_section_holds_the_tables_printed_from_the_stored_run():
    """benchmarks/RESULTS.md's "System identification (issue 26)" pastes ``format_table`` of
    benchmarks/results/sysid.json: every line of it, unedited."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("bench_sysid", root / "benchmarks/bench_sysid.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    results = json.loads((root / "benchmarks/results/sysid.json").read_text())
    text = (root / "benchmarks/RESULTS.md").read_text()
    section = text[text.index("## System identification (issue 26)") :]
    section = section[: section.index("\n## ", 1)]
    missing = [line for line in bench.format_table(results).splitlines() if line not in section]
    assert not missing, missing[:3]
    assert "| nominal model | [-9.50, -0.85, -1.11, -1.76] | 34.1% | 47/50 |" in section
