"""pytest set-up shared by the unit tests and the nbval run of the notebooks."""
import json
from pathlib import Path

from cgm_lite.utils import machine_kind
from tests.nbval_cpu import made_on, marked, relax

HERE = machine_kind()


def pytest_collectstart(collector):
    # MuJoCo's C-level warnings and library deprecation notices reach stderr inconsistently between
    # runs: nbval compares stdout and text/plain results, never stderr (errors still fail the cell).
    if collector.fspath and collector.fspath.ext == ".ipynb":
        collector.skip_compare += ("stderr",)


def pytest_collection_modifyitems(config, items):
    # cells tagged "output-depends-on-cpu" are compared only on the kind of CPU that made their outputs
    relax(items, HERE)


def pytest_report_header(config):
    compared, relaxed = 0, 0
    for path in Path(__file__).parent.glob("notebooks/*.ipynb"):
        nb = json.loads(path.read_text())
        n = sum(marked(c) for c in nb["cells"] if c["cell_type"] == "code")
        if made_on(nb.get("metadata", {})) == HERE:
            compared += n
        else:
            relaxed += n
    return (f"nbval: this machine is {HERE!r}; of the cells tagged 'output-depends-on-cpu', {compared} are "
            f"compared (outputs made on this kind), {relaxed} run without comparing (made on another kind)")
