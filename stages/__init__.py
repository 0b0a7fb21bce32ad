"""Pipeline stages: pure, typed functions of their input artifacts and their config.

A stage never imports Dask or the engine (``pipeline``); the engine loads its
inputs, calls it, validates and writes what it returns.
"""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())
