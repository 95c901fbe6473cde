"""tests/nbval_cpu.py and scripts/stamp_notebooks.py: cells whose numbers depend on the kind of CPU."""
import json
from types import SimpleNamespace

import nbformat
import pytest

from tests import scripts
from tests.nbval_cpu import MARKER, STAMP, made_on, marked, relax


def cell_item(tags, made, name):
    """What relax reads of an nbval cell: its metadata's tags, its notebook's metadata, its options."""
    nb = SimpleNamespace(metadata={} if made is None else {STAMP: {"outputs_made_on": made}})
    return SimpleNamespace(cell=SimpleNamespace(source="print(1)", metadata={"tags": tags}),
                           parent=SimpleNamespace(nb=nb), options={"check": True}, nodeid=name)


def test_only_marked_cells_of_notebooks_made_elsewhere_are_relaxed():
    items = [cell_item([MARKER], "CPU A", "marked, made here"),
             cell_item(["nbval-ignore-output", MARKER], "CPU B", "marked, made elsewhere"),
             cell_item([MARKER], None, "marked, not recorded"),
             cell_item(["other-tag"], "CPU B", "unmarked"),
             SimpleNamespace(nodeid="a unit test", options={"check": True})]
    assert relax(items, "CPU A") == ["marked, made elsewhere", "marked, not recorded"]
    assert [i.options["check"] for i in items] == [True, False, False, True, True]


def test_marker_and_stamp_are_read_as_written():
    assert marked({"metadata": {"tags": [MARKER]}}) and not marked({"metadata": {}})
    assert not marked({"metadata": {"tags": ["output-depends"]}})
    assert made_on({STAMP: {"outputs_made_on": "CPU A"}}) == "CPU A" and made_on({}) is None


def test_stamp_writes_the_machine_kind_and_keeps_the_rest(tmp_path, monkeypatch):
    mod = scripts.load_script("stamp_notebooks")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print(1)")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = tmp_path / "n.ipynb"
    path.write_text(nbformat.writes(nb) + "\n")
    before = json.loads(path.read_text())
    monkeypatch.setattr(mod, "machine_kind", lambda: "CPU Z (avx2 fma)")
    assert mod.main([str(path)]) == 0
    after = json.loads(path.read_text())
    assert after["metadata"][STAMP] == {"outputs_made_on": "CPU Z (avx2 fma)"}
    assert made_on(after["metadata"]) == "CPU Z (avx2 fma)"  # what the script writes is what nbval reads
    assert {k: v for k, v in after["metadata"].items() if k != STAMP} == before["metadata"]
    assert after["cells"] == before["cells"]


def test_stamp_refuses_what_is_not_a_notebook(tmp_path, capsys):
    mod = scripts.load_script("stamp_notebooks")
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path / "a.txt")])
    assert "not a notebook file" in capsys.readouterr().err and (tmp_path / "a.txt").read_text() == "x"


def test_every_committed_notebook_with_marked_cells_says_where_its_outputs_were_made():
    """A marked cell in a notebook without the stamp would never be compared anywhere."""
    from pathlib import Path
    for path in sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb")):
        nb = json.loads(path.read_text())
        if any(marked(c) for c in nb["cells"] if c["cell_type"] == "code"):
            assert made_on(nb["metadata"]), f"{path.name} has cells marked {MARKER} but no {STAMP}.outputs_made_on"
