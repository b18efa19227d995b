"""``python -m tsmc_pin`` runs the ``tsmc-pin`` command line."""

from .cli import run

run()
