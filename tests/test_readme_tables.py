"""The generated sections of README.md and docs/paper.md equal what
tools/update_readme.py writes for the committed results (docs/results/): a number
typed into them fails this test."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("update_readme", ROOT / "tools/update_readme.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_equals_what_the_script_writes_for_the_committed_results(tool) -> None:
    current, expected = tool.expected_readme()
    assert current == expected, "README.md is stale: run python tools/update_readme.py"
    files = tool.expected_files()
    assert [path.name for path, _, _ in files] == ["README.md", "paper.md"]
    for path, current, expected in files:
        assert current == expected, f"{path} is stale: run python tools/update_readme.py"
    assert tool.main(["--check"]) == 0


def test_the_readme_headline_table_carries_the_results_rows(tool) -> None:
    from gpdmp.apps.experiment import paper_table_rows

    results = json.loads((ROOT / "docs/results/experiment.json").read_text())
    readme = (ROOT / "README.md").read_text()
    for quantity, paper, ours in paper_table_rows(results):
        assert f"| {quantity} | {paper} | {ours} |" in readme
    paper_page = (ROOT / "docs/paper.md").read_text()
    assert tool.sweep_section(json.loads((ROOT / "docs/results/sweep.json").read_text())) in (
        paper_page
    )
    assert tool.experiment_section(results) in paper_page


def test_the_generated_sections_carry_the_results_numbers(tool) -> None:
    from gpdmp.apps.experiment import paper_table_rows

    results = json.loads((ROOT / "docs/results/experiment.json").read_text())
    text = tool.experiment_section(results)
    for quantity, paper, ours in paper_table_rows(results):
        assert f"| {quantity} | {paper} | {ours} |" in text
    assert f"{results['gp_loo_mean_error_mm']:.1f} mm (leave-one-out)" in text
    best = tool.best_method(results)
    assert best not in (None, "gp")
    assert f"{results[f'{best}_heldout_mean_error_mm']:.2f} mm" in text
    # another result changes the text
    changed = dict(results, gp_loo_mean_error_mm=results["gp_loo_mean_error_mm"] + 1.0)
    assert tool.experiment_section(changed) != text


def test_a_typed_number_is_found_by_check(tool, tmp_path) -> None:
    readme = (ROOT / "README.md").read_text()
    results = json.loads((ROOT / "docs/results/experiment.json").read_text())
    good = tool.render(readme, results, json.loads((ROOT / "docs/results/sweep.json").read_text()))
    typed = good.replace(f"{results['gp_loo_mean_error_mm']:.1f} mm", "3.1 mm", 1)
    assert typed != good
    path = tmp_path / "README.md"
    path.write_text(typed)
    assert tool.main(["--check", "--readme", str(path)]) == 1
    assert tool.main(["--readme", str(path)]) == 0
    assert path.read_text() == good
    assert tool.main(["--check", "--readme", str(path)]) == 0


def test_a_typed_number_in_the_paper_page_is_found_by_check(tool, tmp_path) -> None:
    page = (ROOT / "docs/paper.md").read_text()
    results = json.loads((ROOT / "docs/results/experiment.json").read_text())
    sweep = json.loads((ROOT / "docs/results/sweep.json").read_text())
    good = tool.render_paper(page, results, sweep)
    typed = good.replace(f"{results['stereo_error_mean_mm']:.0f} mm** (paper 63 mm)", "12 mm**", 1)
    assert typed != good
    path = tmp_path / "paper.md"
    path.write_text(typed)
    assert tool.main(["--check", "--paper", str(path)]) == 1
    assert tool.main(["--paper", str(path)]) == 0
    assert path.read_text() == good
    assert tool.main(["--check", "--paper", str(path)]) == 0


def test_missing_markers_and_bad_results_are_clear_errors(tool, tmp_path, capsys) -> None:
    path = tmp_path / "README.md"
    path.write_text("# no markers\n")
    assert tool.main(["--check", "--readme", str(path)]) == 2
    assert "headline-table:begin" in capsys.readouterr().err
    assert tool.main(["--check", "--paper", str(path)]) == 2
    assert "experiment-table:begin" in capsys.readouterr().err
    bad = tmp_path / "results.json"
    bad.write_text('{"not": "results"}')
    assert tool.main(["--check", "--results", str(bad)]) == 2
    assert "not the results.json" in capsys.readouterr().err
    assert tool.main(["--check", "--sweep", str(tmp_path / "missing.json")]) == 2
    bad.write_text('{"format": "something else"}')
    assert tool.main(["--check", "--sweep", str(bad)]) == 2
    assert "swivel sweep" in capsys.readouterr().err
