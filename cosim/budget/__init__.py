"""The energy budget a run ends in: ledger table, Sankey, figures, HTML report."""
