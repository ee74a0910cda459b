"""Errors raised by mrsolve, one root class so the command line can turn any of
them into one clear line and exit code 2."""

from __future__ import annotations


class MrsolveError(Exception):
    """Root of every error mrsolve raises for bad input."""


class ModelFileError(MrsolveError):
    """An `.osim` (or converted) model file is missing, malformed or uses an
    element mrsolve does not support.

    Attributes:
        path: The file.
        element: The XML element (tag and name) at fault, or "" when the file
            itself is at fault.
        problem: What is wrong and, where possible, what would be right.
    """

    def __init__(self, path: str, element: str, problem: str):
        self.path = str(path)
        self.element = element
        self.problem = problem
        where = f"{self.path}: {element}: " if element else f"{self.path}: "
        super().__init__(where + problem)


class DataFileError(MrsolveError):
    """A motion, marker, loads or results file is missing, malformed or does
    not fit the model (unknown columns, NaN values, time outside the data).

    Attributes:
        path: The file.
        problem: What is wrong and what would be right.
    """

    def __init__(self, path: str, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class UnsupportedElementError(ModelFileError):
    """An element that changes the mechanics and is not modeled
    (:data:`mrsolve.models.osim.UNSUPPORTED`: kinematic constraints other than
    coordinate couplers of one coordinate, force elements other than
    muscles). Pass ``ignore_unsupported=True`` (CLI ``--ignore-unsupported``)
    to drop it with a warning instead."""


class OptionError(MrsolveError, ValueError):
    """An option (of a command, or of a Python call) has a value it cannot
    take.

    Attributes:
        option: The option's name (``intervals``, ``formulation``, ...).
        value: The value given.
        allowed: What would be right, in words (``an integer >= 1``).
    """

    def __init__(self, option: str, value, allowed: str):
        self.option = option
        self.value = value
        self.allowed = allowed
        super().__init__(f"{option}: {value!r} is not allowed; expected {allowed}")
