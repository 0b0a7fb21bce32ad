"""The test suite, a package so that tests and bench/ import the shared synthetic worlds as ``tests.worlds``.

Import mode: pytest's default ``prepend``. With this ``__init__.py`` pytest puts the repository root
(the first folder above that is not a package) on ``sys.path`` and imports every test module as
``tests.test_x`` and the conftest as ``tests.conftest`` (one module object, also for ``from tests.conftest
import ...``), so ``from tests.worlds.track import ...`` works under ``python -m pytest`` and ``make test``
alike. (``importlib`` mode would not put the root on ``sys.path``: ``tests.worlds`` would then resolve
only through PYTHONPATH or the current folder.)
Benchmarks run from the repository root as modules (``python -m bench.export``), which puts the root
on ``sys.path`` the same way; ``tests`` is not part of the installed distribution.
"""
