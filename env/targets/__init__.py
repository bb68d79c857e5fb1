"""The targets: SUMO traffic, the trajectory bank, and the sources the engine reads them through."""

from env.targets.sources import BankSource, LiveSource, TargetSource, make_source

__all__ = ["BankSource", "LiveSource", "TargetSource", "make_source"]
