"""The fault matrix (issue 17): one test per way a user's input, config, command or machine can go wrong.

Each test carries ``@pytest.mark.fault(item=N, case="...")``; ``item`` is the issue's numbered item (0 for a
case that already held when the matrix was written). The session's summary prints every marked test as
``case -> outcome`` grouped by item, with counts (tests/conftest.py, ``pytest_terminal_summary``).
"""
