"""The ledger as one table along the chain (upstream component first).

Rows: every non-port ledger term of every component (kind ``in``, ``loss``,
``stored`` = change over the run, ``delivered``), then one row per power bond
with the energy its coupling destroyed (kind ``coupling``), then the
``residual`` the blocks' own integration left.  ``share`` is the fraction of
the total input.  By construction the rows after the inputs sum to the input.
"""

from __future__ import annotations

import pandas as pd

COLUMNS = ["component", "kind", "mechanism", "energy_J", "share"]


def ledger_table(balance, order) -> pd.DataFrame:
    """``balance``: a :class:`cosim.ledger.Balance`; ``order``: component names upstream first."""
    rank = {name: k for k, name in enumerate(order)}
    terms = balance.terms[balance.terms.kind != "port"].copy()
    terms["rank"] = terms.component.map(rank).fillna(len(rank))
    terms = terms.sort_values(["rank"], kind="stable").drop(columns="rank")
    coupling = pd.DataFrame(
        {
            "component": balance.coupling.bond,
            "kind": "coupling",
            "mechanism": "interface",
            "energy_J": balance.coupling.energy_J,
        }
    )
    residual = pd.DataFrame(
        [
            {
                "component": "(all blocks)",
                "kind": "residual",
                "mechanism": "integration",
                "energy_J": balance.residual_J - balance.coupling_J,
            }
        ]
    )
    table = pd.concat([terms, coupling, residual], ignore_index=True)
    table["share"] = table.energy_J / balance.input_J if balance.input_J else float("nan")
    return table[COLUMNS]
