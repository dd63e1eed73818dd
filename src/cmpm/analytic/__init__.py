"""Closed-form solutions used to verify the solver."""

from .lame import LameCylinder

__all__ = ["LameCylinder"]
