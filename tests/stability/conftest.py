"""Stability suite: hard numerical cases. They run by default; select with -m stability."""


def pytest_configure(config):
    config.addinivalue_line("markers", "stability: hard numerical cases of the twin (run by default)")
