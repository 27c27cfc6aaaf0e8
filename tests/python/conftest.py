"""pytest's configuration for the Python tests: the `zenohd` marker."""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "zenohd: needs the standalone zenohd (scripts/test builds it in the background and runs these last)",
    )
