"""The student edition (scripts/make_student.py): solutions marked with nbgrader's markers are replaced by
its stub, and every checker rejects the blank answer with a message that says what to do."""
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import make_student  # noqa: E402

NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))


def test_strip_solutions_keeps_the_indentation_and_the_rest():
    src = "def f(x):\n    ### BEGIN SOLUTION\n    y = x + 1\n    return y\n    ### END SOLUTION\n\ncheck(f)"
    text, n = make_student.strip_solutions(src)
    assert n == 1
    assert text == "def f(x):\n    # YOUR CODE HERE\n    raise NotImplementedError()\n\ncheck(f)"
    two, n2 = make_student.strip_solutions("### BEGIN SOLUTION\na = 1\n### END SOLUTION\nb\n"
                                           "### BEGIN SOLUTION\nc = 2\n### END SOLUTION")
    assert n2 == 2 and two.count("raise NotImplementedError()") == 2 and "a = 1" not in two and "\nb\n" in two


@pytest.mark.parametrize("src, message", [
    ("### BEGIN SOLUTION\nx", "BEGIN SOLUTION without ### END SOLUTION"),
    ("x\n### END SOLUTION", "END SOLUTION without ### BEGIN SOLUTION"),
    ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION", "BEGIN SOLUTION inside another solution"),
])
def test_unbalanced_markers_are_refused(src, message):
    with pytest.raises(ValueError, match=message):
        make_student.strip_solutions(src, "nb cell 3")


def exercise_cell(nb: dict) -> int:
    """The one code cell that calls a checker (a line starting with check_ or exercise.check_)."""
    calls = [i for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"
             and any(line.lstrip().startswith(("check_", "exercise.check_")) for line in "".join(c["source"]).splitlines())]
    assert len(calls) == 1, calls
    return calls[0]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_exercise_has_its_solution_marked(path):
    nb = json.loads(path.read_text())
    i = exercise_cell(nb)
    student, n = make_student.student_notebook(nb, path.name)
    assert n >= 1
    src = "".join(student["cells"][i]["source"])
    assert "# YOUR CODE HERE" in src and "raise NotImplementedError()" in src
    assert all(not c.get("outputs") for c in student["cells"] if c["cell_type"] == "code")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_checker_rejects_the_blank_answer(path, tmp_path):
    """Run the student notebook up to its exercise: the checker says the answer is not written yet.

    The kernel talks over Unix sockets in tmp_path (IPC), not TCP ports: two kernels started at once by
    the two test workers can otherwise be handed the same free port, and the client then waits for
    replies that went to the other kernel (seen here: 10-minute stalls under `make test`)."""
    import nbformat
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError
    nb = nbformat.reads(json.dumps(make_student.student_notebook(json.loads(path.read_text()))[0]), as_version=4)
    i = exercise_cell(nb)
    km = KernelManager(kernel_name="python3", transport="ipc", ip=str(tmp_path / "kernel"))
    client = NotebookClient(nb, km=km, timeout=600, resources={"metadata": {"path": str(ROOT / "notebooks")}})
    with client.setup_kernel():
        for k in range(i):
            client.execute_cell(nb.cells[k], k)
        with pytest.raises(CellExecutionError) as e:
            client.execute_cell(nb.cells[i], i)
    assert "AssertionError" in str(e.value) and "is not written yet" in str(e.value), str(e.value)[-800:]
