"""The student edition of the notebooks, made by nbgrader's own ``generate_assignment``.

    python scripts/make_student.py                     # notebooks/*.ipynb -> build/student/*.ipynb  (make student)
    python scripts/make_student.py --only 04_convformer --out /tmp/s

The committed notebooks are the instructor edition, nbgrader's *source*: each exercise is a solution cell
(nbgrader metadata ``solution: true``, the solution between ``### BEGIN SOLUTION`` and ``### END SOLUTION``)
followed by an autograded test cell that calls the checker (``grade: true``, one point). nbgrader replaces
every solution by its stub (``# YOUR CODE HERE`` / ``raise NotImplementedError()``), clears the outputs and
locks the test cells. This script runs it in a temporary course folder (its ``source/workbook/``, its
gradebook database) and copies the released notebooks to ``--out``; an instructor with a course of their
own can take ``notebooks/`` as an assignment's source as it is.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "workbook"


def nbgrader(course: Path, *args: str) -> subprocess.CompletedProcess:
    """Run ``nbgrader ARGS`` for the course in ``course`` (nbgrader calls alembic, from this environment)."""
    env = dict(os.environ, PATH=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
    p = subprocess.run([sys.executable, "-m", "nbgrader", *args, f"--CourseDirectory.root={course}"],
                       cwd=course, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"nbgrader {' '.join(args)} failed (exit {p.returncode}):\n{tail}")
    return p


def generate(notebooks: list[Path], out: Path) -> list[Path]:
    """The student edition of ``notebooks`` in ``out`` (one file each, written whole: a copy then a rename)."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cgm-course-") as tmp:
        course = Path(tmp)
        source = course / "source" / ASSIGNMENT
        source.mkdir(parents=True)
        for nb in notebooks:
            shutil.copy2(nb, source / nb.name)
        nbgrader(course, "generate_assignment", ASSIGNMENT, "--force")
        written = []
        for nb in notebooks:
            part = out / (nb.name + ".part")
            shutil.copyfile(course / "release" / ASSIGNMENT / nb.name, part)
            part.replace(out / nb.name)
            written.append(out / nb.name)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=ROOT / "notebooks")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "student")
    ap.add_argument("--only", nargs="*", default=None, help="notebook names without .ipynb (default: all)")
    args = ap.parse_args(argv)
    notebooks = sorted(args.src.glob("[0-9]*.ipynb"))
    if args.only:
        unknown = sorted(set(args.only) - {p.stem for p in notebooks})
        if unknown:
            raise SystemExit(f"error: no notebook {', '.join(unknown)} in {args.src}; there are "
                             f"{', '.join(p.stem for p in notebooks)}")
        notebooks = [p for p in notebooks if p.stem in args.only]
    for path in generate(notebooks, args.out):
        print(f"student edition: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
