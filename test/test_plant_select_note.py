"""The warning of ``select_controller`` when it selects a controller nobody vouches for
(plant_sim.plant_node.unheard_selection_note): a typo is accepted, so the reply says what follows."""

from plant_sim.plant_node import unheard_selection_note


def test_a_selection_nobody_vouches_for_is_accepted_with_a_warning():
    note = unheard_selection_note("gpi_windws", set(), ["gpi_windows", "lqr"], 0.25)
    assert "'gpi_windws'" in note and "gpi_windows, lqr" in note and "0.25 s" in note and "controllers" in note
    assert "no fail-safe" in unheard_selection_note("x", set(), [], 0.0)
    assert "none" in unheard_selection_note("x", set(), [], 0.25)


def test_no_warning_for_a_heard_or_listed_controller_or_none():
    assert unheard_selection_note("lqr", set(), ["lqr"], 0.25) == ""
    assert unheard_selection_note("gpi", {"gpi"}, [], 0.25) == ""
    assert unheard_selection_note("", set(), [], 0.25) == ""
