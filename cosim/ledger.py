"""Energy ledger of a run: every component's energy terms and the balance.

Terms come from the components' ``E_<kind>_<mechanism>_J`` outputs (see
:mod:`cosim.block`).  The balance reads

    input = losses + change in stored energy + delivered + coupling + residual

``coupling`` is, bond by bond, the energy that the co-simulation's coupling
destroyed (positive) or created (negative): what left one side of a power
port minus what the other side received.  ``residual`` is what is left after
that: the blocks' own integration error.  The relative residual divides by
the energy the run drew on (input plus energy released from storage), so a
parked run living on its supercapacitor is judged on what it used.
:func:`table` lays the balance out along the chain, one row per term.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd
from pandas.api.extensions import ExtensionArray

from .block import parse_ledger_name


@dataclass
class Balance:
    terms: pd.DataFrame  # columns: component, kind, mechanism, energy_J
    coupling: pd.DataFrame  # columns: bond, energy_J
    input_J: float
    losses_J: float
    stored_J: float
    delivered_J: float
    coupling_J: float

    @property
    def residual_J(self) -> float:
        """input - losses - stored - delivered (includes the coupling error)."""
        return self.input_J - self.losses_J - self.stored_J - self.delivered_J

    @property
    def sources_J(self) -> float:
        """Energy the run drew on: the input plus what storage released (the sum of
        the negative stored-energy changes), the scale of the relative residual."""
        stored = self.terms.loc[self.terms.kind == "stored", "energy_J"]
        return self.input_J + float(-stored[stored < 0].sum())

    @property
    def relative_residual(self) -> float | None:
        """residual / sources; None when the run drew on no energy at all."""
        return self.residual_J / self.sources_J if self.sources_J > 0 else None

    def as_dict(self) -> dict:
        return {
            "input_J": self.input_J,
            "sources_J": self.sources_J,
            "losses_J": self.losses_J,
            "stored_change_J": self.stored_J,
            "delivered_J": self.delivered_J,
            "residual_J": self.residual_J,
            "relative_residual": self.relative_residual,
            "coupling_J": self.coupling_J,
            "unexplained_J": self.residual_J - self.coupling_J,
            "coupling_by_bond_J": dict(zip(self.coupling["bond"], self.coupling["energy_J"])),
        }


def snapshot(master, variant: int | None = None) -> dict[tuple[str, str], float]:
    """Current value of every ledger output of the master's system [J]; of the
    ``variant``-th (flattened) variant of a batched system."""
    out = {}
    for (comp, var), value in master.values.items():
        if parse_ledger_name(var):
            value = np.asarray(value, dtype=float)
            out[(comp, var)] = float(value if variant is None else value.reshape(-1)[variant])
    return out


def snapshots(master) -> list[dict[tuple[str, str], float]]:
    """:func:`snapshot` of every variant (one for an unbatched system)."""
    n = int(np.prod(master.system.batch_shape)) if master.system.batch_shape else 0
    return [snapshot(master, k) for k in range(n)] if n else [snapshot(master)]


def balance(system, start: dict, end: dict) -> Balance:
    """The balance of the ledger terms' changes from ``start`` to ``end`` (:func:`snapshot`)."""
    return _balance(system, start, end)[0]


def balance_and_table(system, start: dict, end: dict, order) -> tuple[Balance, pd.DataFrame]:
    """:func:`balance` and its :func:`table`, the table's rows taken from the balance's own
    (read back from its frames, they were a third of the table's cost: a run's fixed cost)."""
    found, rows, bonds = _balance(system, start, end)
    return found, _table(found, rows, bonds, order)


def _balance(system, start: dict, end: dict) -> tuple[Balance, list[tuple], list[tuple]]:
    """The balance, with the rows of its terms and of its coupling."""
    change = {key: value - start.get(key, 0.0) for key, value in end.items()}
    rows = [(comp, *parse_ledger_name(var), value) for (comp, var), value in change.items()]
    terms = _frame(rows, ("component", "kind", "mechanism", "energy_J"), 3)
    bonds = [
        (
            f"{a}.{pa} <-> {b}.{pb}",
            -(change[(a, f"E_port_{pa}_J")] + change[(b, f"E_port_{pb}_J")]),
        )
        for (a, pa), (b, pb) in system.bonds
    ]
    coupling = _frame(bonds, ("bond", "energy_J"), 1)
    # the totals on NumPy arrays, not DataFrame selections (a run's fixed cost): a pandas
    # sum is NumPy's over the selected values with NaN as 0, so they are the same numbers
    kinds = np.array([row[1] for row in rows], dtype=object)
    energies = _finite(np.array([row[3] for row in rows], dtype=float))

    def total(kind):
        return float(energies[kinds == kind].sum())

    found = Balance(
        terms,
        coupling,
        total("in"),
        total("loss"),
        total("stored"),
        total("delivered"),
        float(_finite(np.array([e for _, e in bonds], dtype=float)).sum()),
    )
    return found, rows, bonds


def _finite(values: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(values, nan=0.0)``, which costs ~10 us even when every value is
    finite (then ``values`` as they are)."""
    return values if np.isfinite(values).all() else np.nan_to_num(values, nan=0.0)


TABLE_COLUMNS = ("component", "kind", "mechanism", "energy_J", "share")


def table(balance: Balance, order) -> pd.DataFrame:
    """The ledger as one table along the chain (upstream component first).

    Rows: every non-port ledger term of every component (kind ``in``, ``loss``,
    ``stored`` = change over the run, ``delivered``), then one row per power bond
    with the energy its coupling destroyed (kind ``coupling``), then the
    ``residual`` the blocks' own integration left.  ``share`` is the fraction of
    the total input.  By construction the rows after the inputs sum to the input.
    ``order``: component names upstream first."""
    # the rows from the columns' lists (itertuples makes a namedtuple class at every call)
    return _table(balance, _rows(balance.terms), _rows(balance.coupling), order)


def _table(balance: Balance, terms: list[tuple], bonds: list[tuple], order) -> pd.DataFrame:
    """:func:`table` from the rows of the balance's terms and coupling."""
    rank = {name: k for k, name in enumerate(order)}
    # built from plain rows in one DataFrame (each pandas step costs a run's fixed time)
    rows = [row for row in terms if row[1] != "port"]
    rows.sort(key=lambda row: rank.get(row[0], len(rank)))  # stable: upstream first
    rows += [(bond, "coupling", "interface", e) for bond, e in bonds]
    rows.append(
        ("(all blocks)", "residual", "integration", balance.residual_J - balance.coupling_J)
    )
    total = balance.input_J
    return _frame(
        [(*row, row[3] / total if total else float("nan")) for row in rows], TABLE_COLUMNS, 3
    )


def _rows(frame: pd.DataFrame) -> list[tuple]:
    """The rows of ``frame`` as tuples of Python values."""
    return list(zip(*(frame[c].tolist() for c in frame.columns)))


def _frame(rows: list[tuple], columns: tuple[str, ...], n_text: int) -> pd.DataFrame:
    """``pd.DataFrame(rows, columns=columns)`` for rows of ``n_text`` text cells, then floats.
    The text columns are the same from run to run of a system: they are built once per set
    of labels and copied, and the frame is made from its column arrays by pandas' own
    ``DataFrame._from_arrays`` (what ``from_records`` ends in; a frame with text columns
    costs ~100 us to build, a kept one's copy with its numbers set 30-80 us, this ~20:
    a run builds three)."""
    if not rows:  # no rows to type the columns: pandas' own object columns
        return pd.DataFrame(rows, columns=list(columns))
    text, names = _labelled(tuple(row[:n_text] for row in rows), columns)
    numbers = [np.array([row[k] for row in rows], dtype=float) for k in range(n_text, len(columns))]
    return pd.DataFrame._from_arrays(  # type: ignore[attr-defined]
        [array.copy() for array in text] + numbers,
        columns=names.copy(),  # copies: a change to a frame never reaches the next one
        index=pd.RangeIndex(len(rows)),
        verify_integrity=False,  # the arrays are the constructor's own, of one length
    )


@lru_cache(maxsize=64)
def _labelled(
    labels: tuple[tuple[str, ...], ...], columns: tuple[str, ...]
) -> tuple[list[ExtensionArray], pd.Index]:
    """The text columns' arrays of these rows and the frame's columns, as the constructor
    types them (copied, never handed out)."""
    zeros = (0.0,) * (len(columns) - len(labels[0]))
    frame = pd.DataFrame([(*row, *zeros) for row in labels], columns=list(columns))
    return [frame[c].array for c in columns[: len(labels[0])]], frame.columns
