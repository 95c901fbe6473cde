"""pytest set-up shared by the unit tests and the nbval run of the notebooks."""
import json
from pathlib import Path

from cgm_lite.utils import machine_kind
from tests.nbval_cpu import made_on, relax

HERE = machine_kind()


def pytest_collectstart(collector):
    # MuJoCo's C-level warnings and library deprecation notices reach stderr inconsistently between
    # runs: nbval compares stdout and text/plain results, never stderr (errors still fail the cell).
    if collector.fspath and collector.fspath.ext == ".ipynb":
        collector.skip_compare += ("stderr",)


def pytest_collection_modifyitems(config, items):
    # cells marked "# OUTPUT_DEPENDS_ON_CPU" are compared only on the kind of CPU that made their outputs
    relax(items, HERE)


def pytest_report_header(config):
    made = sorted({made_on(json.loads(p.read_text()).get("metadata", {})) or "not recorded"
                   for p in Path(__file__).parent.glob("notebooks/*.ipynb")})
    same = made == [HERE]
    return (f"nbval: this machine is {HERE!r}; the notebooks' outputs were made on {made}"
            + ("" if same else ": cells marked '# OUTPUT_DEPENDS_ON_CPU' run without comparing their output"))
