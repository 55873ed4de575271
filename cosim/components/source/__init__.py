"""Sources: blocks without inputs whose outputs are given signals (a CSV table of inputs)."""
