"""Rank-0 logging (dolfiny style): only rank 0 prints INFO; every rank prints errors."""

from __future__ import annotations

import logging
import sys

from mpi4py import MPI


class _Rank0Filter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return MPI.COMM_WORLD.rank == 0 or record.levelno >= logging.ERROR


def get_logger(name: str = "membrane_fem") -> logging.Logger:
    logger = logging.getLogger(name)
    if not logger.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("[membrane-fem] %(message)s"))
        h.addFilter(_Rank0Filter())
        logger.addHandler(h)
        logger.setLevel(logging.INFO)
        logger.propagate = False
    return logger
