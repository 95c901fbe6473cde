"""pytest set-up shared by the unit tests and the nbval run of the notebooks."""


def pytest_collectstart(collector):
    # MuJoCo's C-level warnings and library deprecation notices reach stderr inconsistently between
    # runs: nbval compares stdout and text/plain results, never stderr (errors still fail the cell).
    if collector.fspath and collector.fspath.ext == ".ipynb":
        collector.skip_compare += ("stderr",)
