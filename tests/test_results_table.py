"""The README's results table is the one data/results_table.py makes from the files in data/ today."""

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).parent.parent


def results_table():
    """data/results_table.py as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("results_table", REPO / "data" / "results_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_table_is_made_from_data():
    table = results_table().table()
    assert table.count("\n") > 20  # every task has rows
    assert table in (REPO / "README.md").read_text(), (
        "README.md's results table is out of date: paste the output of `python data/results_table.py`"
    )


def test_write_readme_replaces_only_the_table(tmp_path):
    module = results_table()
    table = module.table()
    header = table.split("\n", 1)[0]
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\nbefore\n\n{header}\n|---|\n| old | row |\n\nafter\n")
    assert module.write_readme(readme)  # changed
    assert readme.read_text() == f"# title\n\nbefore\n\n{table}\n\nafter\n"
    assert not module.write_readme(readme)  # a second write changes nothing
    readme.write_text("no table here\n")
    with pytest.raises(SystemExit, match="no line"):
        module.write_readme(readme)
