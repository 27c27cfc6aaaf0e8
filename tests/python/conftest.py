"""pytest's configuration for the Python tests: the `router` marker."""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "router: runs a standalone Zenoh router (helpers.router_command), as docker-compose does",
    )
