"""README's tables are the ones scripts/readme_tables.py makes from the committed cards and results stores:
a trial, a card or a checkpoint committed without refreshing README fails here, and so does a number edited
by hand in one of those tables."""
from pathlib import Path

import pytest

from tests import scripts

ROOT = Path(__file__).resolve().parents[1]
TABLES = ("dataset_table", "dataset_arrays_table", "maze_dataset_table", "policy_table", "checkpoint_table",
          "experiment_tables", "rerun_table", "probe_table", "posture_table", "iql_diagnosis_table", "maze_tables")


def load_script():
    return scripts.load_script("readme_tables")


@pytest.mark.parametrize("name", TABLES)
def test_readme_holds_the_table_the_store_gives(name):
    readme = (ROOT / "README.md").read_text()
    blocks = [b.strip() for b in getattr(load_script(), name)().split("\n\n") if b.strip()]
    assert blocks
    for block in blocks:
        first = block.splitlines()[0]
        near = [x for x in block.splitlines() if x not in readme]
        # the whole block between blank lines: a stale row left above or below a fresh copy fails too
        assert f"\n\n{block}\n\n" in f"\n\n{readme}\n\n", (
            f"README.md lacks the {name}() block {first[:60]!r}... as a paragraph of its own (lines not in README: "
            f"{near[:2]}); print it with `python scripts/readme_tables.py` and paste it between blank lines")
