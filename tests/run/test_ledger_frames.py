"""The ledger's frames, built from text columns kept per set of labels, are pandas' own."""

import math

import pandas as pd
import pytest

from cosim import ledger

COLUMNS = ("component", "kind", "mechanism", "energy_J", "share")
ROWS = [
    ("wheel", "in", "drive", 2.5, 1.0),
    ("pendulum", "loss", "damping", -0.0, math.nan),
    ("generator", "stored", "inertia", 1e-300, -3.0),
]


@pytest.mark.parametrize("rows", [ROWS, ROWS[:1], []])
def test_a_frame_is_the_constructors_frame(rows):
    expected = pd.DataFrame(rows, columns=list(COLUMNS))
    for _ in range(2):  # built, then from the kept labels
        got = ledger._frame(rows, COLUMNS, 3)
        pd.testing.assert_frame_equal(got, expected, check_exact=True)
        assert [math.copysign(1, e) for e in got["energy_J"]] == [
            math.copysign(1, e) for e in expected["energy_J"]
        ]


def test_a_changed_frame_leaves_the_next_one_alone():
    first = ledger._frame(ROWS, COLUMNS, 3)
    first["component"].array[1] = "in place"  # past copy-on-write: the frame's own array
    first.loc[0, "component"] = "edited"
    first.loc[0, "energy_J"] = 99.0
    again = ledger._frame(ROWS, COLUMNS, 3)
    pd.testing.assert_frame_equal(again, pd.DataFrame(ROWS, columns=list(COLUMNS)))


def test_new_values_and_new_labels_are_taken():
    ledger._frame(ROWS, COLUMNS, 3)
    other = [(c, k, m, e + 1, s * 2) for c, k, m, e, s in ROWS[::-1]]
    got = ledger._frame(other, COLUMNS, 3)
    pd.testing.assert_frame_equal(got, pd.DataFrame(other, columns=list(COLUMNS)))
