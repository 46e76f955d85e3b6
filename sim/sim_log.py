"""The log of a hybrid run (`SimLog`): one row per control sample, the events, npz I/O."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from wbc.exceptions import InvalidParameterError
from wbc.sim.biped_model import NQ
from wbc.sim.hybrid_types import Event, EventKind, Outcome
from wbc.sim.row_store import RowStore

__all__ = ["ROW_WIDTH", "SimLog"]

_COLUMNS = (
    ("t", 1),
    ("q", NQ),
    ("v", NQ),
    ("tau", NQ),
    ("mode", 1),
    ("step", 1),
    ("com", 2),  # world CoM (x, z) [m]
    ("com_vel", 2),  # [m/s]
    ("stance_force", 2),  # ground force on the stance (base / rear) foot [N]
    ("front_force", 2),  # on the front foot (zero in single support) [N]
    ("kinetic", 1),  # [J]
    ("potential", 1),  # m g z_G in the world [J]
    ("stance_foot", 2),  # world (x, z) [m]
)
_SLICES: dict[str, slice | int] = {}
_col = 0
for _name, _width in _COLUMNS:
    _SLICES[_name] = _col if _width == 1 else slice(_col, _col + _width)
    _col += _width
_NCOL = _col
#: float64 entries per row (the columns' widths in order; a kernel fills rows in place)
ROW_WIDTH = _NCOL
_INT_COLUMNS = ("mode", "step")
_C_Q, _C_V, _C_TAU, _C_MODE, _C_STEP = (_SLICES[k] for k in ("q", "v", "tau", "mode", "step"))
_C_COM, _C_COM_VEL, _C_F_STANCE, _C_F_FRONT = (
    _SLICES[k] for k in ("com", "com_vel", "stance_force", "front_force")
)
_C_KINETIC, _C_POTENTIAL, _C_STANCE = (_SLICES[k] for k in ("kinetic", "potential", "stance_foot"))


class SimLog:
    """Samples of a run (one row per control sample, plus the final state) and its events.

    Rows are written by `append` (the simulator, once per logged sample) and read
    through attributes named as the columns (``log.t``, ``log.q``, ``log.com``, ...;
    see `COLUMNS`); they live in preallocated chunks.

    Args:
        chunk: rows per preallocated chunk.
        max_rows: keep only the latest `max_rows` rows (None: all); memory stays
            below max_rows + 2 chunk rows (`capacity`).

    Attributes:
        events: the run's `Event` list, in time order.
        outcome: how the run ended (None while it runs).
        meta: JSON-serialisable description (config, parameters).
    """

    COLUMNS = tuple(name for name, _ in _COLUMNS)
    #: entries per row of each column, in `COLUMNS` order
    WIDTHS = tuple(width for _, width in _COLUMNS)

    def __init__(self, chunk: int = 8192, max_rows: int | None = None):
        self._rows = RowStore(_NCOL, chunk, max_rows)
        self.events: list[Event] = []
        self.outcome: Outcome | None = None
        self.meta: dict[str, Any] = {}

    def append(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        mode: int,
        step: int,
        com: np.ndarray,
        com_vel: np.ndarray,
        stance_force: np.ndarray,
        front_force: np.ndarray,
        kinetic: float,
        potential: float,
        stance_foot: np.ndarray,
    ) -> None:
        """Log one sample; the arguments are the columns (`COLUMNS`, `WIDTHS`), in SI units.

        Args:
            t: time [s]; q, v, tau: joint angles [rad], rates [rad/s], torques [N m].
            mode: contact mode (1 single, 2 double support); step: touchdowns so far.
            com, com_vel: world CoM (x, z) [m] and its velocity [m/s].
            stance_force, front_force: ground forces on the stance and front feet [N].
            kinetic, potential: energies [J] (potential m g z_G in the world).
            stance_foot: world (x, z) of the stance foot [m].
        """
        row = self._row()
        row[0] = t
        row[_C_Q] = q
        row[_C_V] = v
        row[_C_TAU] = tau
        row[_C_MODE] = mode
        row[_C_STEP] = step
        row[_C_COM] = com
        row[_C_COM_VEL] = com_vel
        row[_C_F_STANCE] = stance_force
        row[_C_F_FRONT] = front_force
        row[_C_KINETIC] = kinetic
        row[_C_POTENTIAL] = potential
        row[_C_STANCE] = stance_foot

    @property
    def capacity(self) -> int:
        """Rows of memory held (kept, dropped-but-allocated and free), >= len(self)."""
        return self._rows.capacity

    def _row(self) -> np.ndarray:
        """A view of the next row, to fill in place."""
        return self._rows.row()

    def row_address(self) -> int:
        """The address of the next row (`ROW_WIDTH` float64 in `COLUMNS` order), reserved
        as by `append`, for a compiled kernel to fill in place before the log is read."""
        return self._rows.row_address()

    def __len__(self) -> int:
        return len(self._rows)

    def table(self) -> np.ndarray:
        """All (kept) rows as one (n, columns) array."""
        return self._rows.table()

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or name not in _SLICES:
            raise AttributeError(name)
        col = self.table()[:, _SLICES[name]]
        return col.astype(int) if name in _INT_COLUMNS else col

    @property
    def stance_x(self) -> np.ndarray:
        """World x of the stance foot [m] per row."""
        return self.stance_foot[:, 0]

    @property
    def total_energy(self) -> np.ndarray:
        """Kinetic + potential energy [J] per row."""
        return self.kinetic + self.potential

    def events_of(self, kind: EventKind) -> list[Event]:
        return [e for e in self.events if e.kind is kind]

    def save(self, path: str | Path) -> Path:
        """Write arrays, events, outcome and meta to an ``.npz`` file."""
        path = Path(path)
        events = [{"kind": e.kind.value, "t": e.t, "details": e.details} for e in self.events]
        np.savez(
            path,
            table=self.table(),
            columns=np.array(self.COLUMNS),
            events=np.array(json.dumps(events)),
            outcome=np.array("" if self.outcome is None else self.outcome.value),
            meta=np.array(json.dumps(self.meta)),
        )
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> SimLog:
        """Read a log written by `save`."""
        with np.load(Path(path), allow_pickle=False) as f:
            if tuple(str(c) for c in f["columns"]) != cls.COLUMNS:
                raise InvalidParameterError(f"{path}: columns {f['columns']} are not a SimLog's")
            table = f["table"]
            log = cls()
            log._rows = RowStore.of(table)
            log.events = [
                Event(EventKind(e["kind"]), e["t"], e["details"])
                for e in json.loads(str(f["events"]))
            ]
            outcome = str(f["outcome"])
            log.outcome = Outcome(outcome) if outcome else None
            log.meta = json.loads(str(f["meta"]))
        return log
