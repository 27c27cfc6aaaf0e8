"""pytest's configuration for the Python tests: the `router` marker, and the docs test last.

tests/python/test_docs.py runs cargo (`cargo run --release`, `cargo bench`): scripts/test
builds the docs beside the Python suite, and cargo's lock makes a cargo command wait for that
build, so the one test file that runs cargo runs after all the others."""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "router: runs a standalone Zenoh router (helpers.router_command), as docker-compose does",
    )


def pytest_collection_modifyitems(session, config, items):
    items.sort(key=lambda item: item.path.name == "test_docs.py")
