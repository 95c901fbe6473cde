"""The student edition and grading, with nbgrader itself: every exercise is a solution cell followed by its
autograded check cell; ``scripts/make_student.py`` (nbgrader's generate_assignment) replaces each solution by
nbgrader's stub and clears the outputs; no cell shows an exercise's answer before the exercise asks for it;
nbgrader's autograde gives the instructor edition full points and the student edition none, with the
checker's "not written yet" in its outputs."""
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import make_student  # noqa: E402

NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
# exercises per notebook: the method's pieces in 02-07, one exercise of their own in 00, 01, 08, 09
EXERCISES = {"00_welcome": 1, "01_offline_data": 1, "02_value_fitting": 3, "03_gae_relabelling": 3,
             "04_convformer": 3, "05_dual_attention": 3, "06_decoder_and_cgm": 2, "07_rollouts": 1,
             "08_experiments": 1, "09_stitching_mazes": 1}
# answers that would be given away in words or formulas before their exercise (the code is checked below)
FORMULAS = {"ex02-3-polyak-steps": [r"1\s*-\s*\(1\s*-\s*\\?tau\)\^", r"\(1\s*-\s*tau\)\s*\*\*"],
            "ex04-3-receptive-field": [r"2\s*\(L\s*-\s*1\)\s*\+\s*1", r"convformer\.receptive_field\("],
            "ex05-2-rule": [r"dual_attention_rule\("],
            "ex05-1-interleave": [r"\binterleave\("],
            "ex06-2-action-loss": [r"\[\s*\w+\.mask\s*\]\.mean\(\)"]}


def src(cell) -> str:
    return "".join(cell["source"])


def grading(cell) -> dict:
    return cell.get("metadata", {}).get("nbgrader") or {}


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    out = tmp_path_factory.mktemp("student")
    make_student.generate(NOTEBOOKS, out)
    return {p.stem: json.loads((out / p.name).read_text()) for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_exercise_is_a_solution_cell_and_a_graded_check_cell(path):
    cells = json.loads(path.read_text())["cells"]
    solutions = [i for i, c in enumerate(cells) if grading(c).get("solution")]
    assert len(solutions) == EXERCISES[path.stem]
    for i in solutions:
        g, check = grading(cells[i]), grading(cells[i + 1])
        assert "### BEGIN SOLUTION" in src(cells[i]) and "### END SOLUTION" in src(cells[i])
        assert check == {**check, "grade": True, "solution": False, "locked": True, "points": 1,
                         "grade_id": g["grade_id"] + "-check"}
        assert re.search(r"^\s*check_\w+\(", src(cells[i + 1]), re.M), src(cells[i + 1])
    marked = [i for i, c in enumerate(cells) if "### BEGIN SOLUTION" in src(c)]
    assert marked == solutions  # nbgrader refuses solution markers in a cell without the metadata


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_student_edition_has_the_stub_and_no_outputs(path, student):
    cells = json.loads(path.read_text())["cells"]
    mine = student[path.stem]["cells"]
    assert len(mine) == len(cells)
    for ours, theirs in zip(cells, mine):
        if grading(ours).get("solution"):
            head, rest = src(ours).split("### BEGIN SOLUTION")
            indent = head.split("\n")[-1]
            tail = rest.split("### END SOLUTION")[1]
            expected = head + "# YOUR CODE HERE\n" + indent + "raise NotImplementedError()" + tail
            assert src(theirs) == expected  # the solution, and only it, replaced by nbgrader's stub
        elif ours["cell_type"] == "code":
            assert src(theirs) == src(ours)
        if theirs["cell_type"] == "code":
            assert theirs["outputs"] == []


def solution_lines(cell) -> list[str]:
    body = src(cell).split("### BEGIN SOLUTION")[1].split("### END SOLUTION")[0]
    return [ln.strip() for ln in body.splitlines()
            if len(ln.strip()) >= 16 and not ln.strip().startswith(("#", '"""', "return ", "for ", "if "))]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_cell_shows_an_answer_before_its_exercise(path):
    """No line of a solution appears in a code cell before its exercise, and none of the answer's formulas
    in any cell before it (markdown included)."""
    cells = json.loads(path.read_text())["cells"]
    for i, cell in enumerate(cells):
        if not grading(cell).get("solution"):
            continue
        gid = grading(cell)["grade_id"]
        before = [c for c in cells[:i] if not grading(c).get("solution")]
        for line in solution_lines(cell):
            for c in before:
                if c["cell_type"] == "code":
                    assert line not in src(c), f"{gid}: '{line}' is computed before the exercise"
        for pattern in FORMULAS.get(gid, []):
            for c in before:
                assert not re.search(pattern, src(c)), f"{gid}: the answer ({pattern}) stands before the exercise"


def test_the_leak_test_finds_an_answer_given_before_its_exercise(tmp_path):
    """The check above can fail: a notebook whose earlier cell computes the solution's line, or writes its
    formula, is caught."""
    sol = {"cell_type": "code", "metadata": {"nbgrader": {"solution": True, "grade_id": "ex02-3-polyak-steps"}},
           "source": ["def f():\n", "    ### BEGIN SOLUTION\n", "    answer = value.polyak_update(t, o, 5e-3)\n",
                      "    ### END SOLUTION\n"]}
    for earlier in ({"cell_type": "code", "metadata": {}, "source": ["answer = value.polyak_update(t, o, 5e-3)\n"]},
                    {"cell_type": "markdown", "metadata": {}, "source": ["the target is at $1-(1-\\tau)^k$\n"]}):
        fake = tmp_path / "leak-probe.ipynb"
        fake.write_text(json.dumps({"cells": [earlier, sol]}))
        with pytest.raises(AssertionError, match="before the exercise"):
            test_no_cell_shows_an_answer_before_its_exercise(fake)


def test_nbgrader_autograde_gives_the_instructor_full_points_and_the_student_none(tmp_path):
    """nbgrader's own autograde on notebook 04 (its three exercises): the instructor edition submitted as a
    student gets 3 of 3; the student edition as released gets 0 of 3, every checker saying "not written yet"
    in its one line, and the notebook ran to its last cell."""
    from nbgrader.api import Gradebook
    nb = ROOT / "notebooks" / "04_convformer.ipynb"
    course = tmp_path / "course"
    (course / "source" / make_student.ASSIGNMENT).mkdir(parents=True)
    (course / "source" / make_student.ASSIGNMENT / nb.name).write_bytes(nb.read_bytes())
    make_student.nbgrader(course, "generate_assignment", make_student.ASSIGNMENT, "--force")
    released = course / "release" / make_student.ASSIGNMENT / nb.name
    for who, edition in (("instructor", nb), ("student", released)):
        folder = course / "submitted" / who / make_student.ASSIGNMENT
        folder.mkdir(parents=True)
        (folder / nb.name).write_bytes(edition.read_bytes())
    make_student.nbgrader(course, "autograde", make_student.ASSIGNMENT, "--create", "--force",
                          "--ExecutePreprocessor.timeout=600")
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        scores = {who: (gb.find_submission(make_student.ASSIGNMENT, who).score,
                        gb.find_submission(make_student.ASSIGNMENT, who).max_score) for who in ("instructor", "student")}
    assert scores == {"instructor": (3.0, 3.0), "student": (0.0, 3.0)}
    graded = json.loads((course / "autograded" / "student" / make_student.ASSIGNMENT / nb.name).read_text())
    streams = [(o.get("name"), "".join(o.get("text", ""))) for c in graded["cells"] if c["cell_type"] == "code"
               for o in c.get("outputs", [])]
    errs = [text for name, text in streams if name == "stderr" and "✗" in text]
    assert len(errs) == 3 and all("is not written yet" in e and e.count("\n") == 1 for e in errs), errs
    assert graded["cells"][-2]["outputs"] or graded["cells"][-2]["cell_type"] != "code"  # it ran to the end
    assert not any(o.get("output_type") == "error" for c in graded["cells"] for o in c.get("outputs", []))
    make_student.nbgrader(course, "generate_feedback", make_student.ASSIGNMENT, "--force")
    feedback = (course / "feedback" / "student" / make_student.ASSIGNMENT / nb.name.replace(".ipynb", ".html")).read_text()
    assert feedback.count("is not written yet") == 3 and "Score: 0.0 / 3.0" in feedback.replace("\n", " ")


def test_make_student_refuses_an_unknown_notebook(tmp_path, capsys):
    with pytest.raises(SystemExit, match="no notebook 99_nothing"):
        make_student.main(["--only", "99_nothing", "--out", str(tmp_path)])
