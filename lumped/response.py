"""Labelled time responses returned by every simulation.

A :class:`TimeResponse` holds the time vector, named signals with their units, and the scalar facts of
the run (static travel, parameters used). Signals are attributes (``r.a_s``) and items (``r["a_s"]``);
``cut(t_cut)`` drops the initial transient (the paper's step 1a) and returns a new response.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class TimeResponse:
    t: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        for name, s in self.signals.items():
            if s.shape[0] != self.t.shape[0]:
                raise ValueError(f"signal {name} has {s.shape[0]} samples, time has {self.t.shape[0]}")
            if name not in self.units:
                raise ValueError(f"signal {name} has no unit")

    def __getattr__(self, name):
        signals = self.__dict__.get("signals")
        if signals is not None and name in signals:
            return signals[name]
        raise AttributeError(name)

    def __getitem__(self, name) -> np.ndarray:
        return self.signals[name]

    def __contains__(self, name) -> bool:
        return name in self.signals

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.signals)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def fs(self) -> float:
        """Sampling rate [Hz]."""
        return 1.0 / self.dt

    def cut(self, t_cut: float) -> TimeResponse:
        """Drop samples with t < t_cut [s] (transient of the start of the run, paper step 1a)."""
        if not (t_cut >= 0.0):
            raise ValueError(f"transient cut must be >= 0 s, got {t_cut!r}")
        keep = self.t >= self.t[0] + t_cut - 1e-12
        if keep.sum() < 2:
            raise ValueError(f"transient cut {t_cut} s leaves fewer than 2 samples of a "
                             f"{self.t[-1] - self.t[0]:.3f} s run")
        return TimeResponse(self.t[keep], {k: v[keep] for k, v in self.signals.items()}, dict(self.units),
                            {**self.info, "transient_cut": t_cut})

    def to_dict(self) -> dict:
        return {"t": self.t, **self.signals}
