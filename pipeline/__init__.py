"""The engine: run configs, the stage DAG, the artifact store, Dask scheduling and the CLI."""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"
