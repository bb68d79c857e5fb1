"""The targets: SUMO traffic, the trajectory bank, and the sources the engine reads them through."""

from env.targets.reactive import ReactiveSource
from env.targets.sources import BankSource, LiveSource, TargetSource, make_source

__all__ = ["BankSource", "LiveSource", "ReactiveSource", "TargetSource", "make_source"]
