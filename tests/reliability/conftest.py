"""Markers of the reliability tests."""


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "slow: real-time flights (tens of seconds); shortened here, full in "
                                       "`offboard faults`")
