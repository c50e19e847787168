"""SupportPhase enum: seed eq. 5.35 names and indices."""

import pytest

from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError

SEED_535 = {
    1: "SSP-L", 2: "SSP-R", 3: "SSP-L-T", 4: "SSP-R-T", 5: "DSP-L",
    6: "DSP-R", 7: "DSP-L-T", 8: "DSP-R-T", 9: "DSP-L-TH", 10: "DSP-R-TH",
}


def test_members_match_seed_eq_5_35():
    assert {p.seed_index: p.seed_name for p in SupportPhase} == SEED_535


@pytest.mark.parametrize("index,name", sorted(SEED_535.items()))
def test_parse_accepts_seed_name_q_index_and_int(index, name):
    p = SupportPhase(index)
    assert SupportPhase.parse(name) is p
    assert SupportPhase.parse(name.lower().replace("-", "_")) is p
    assert SupportPhase.parse(f"q{index}") is p
    assert SupportPhase.parse(index) is p
    assert SupportPhase.parse(p) is p


def test_properties():
    assert SupportPhase.DSP_L.is_double_support and not SupportPhase.SSP_R.is_double_support
    assert SupportPhase.SSP_R_T.side == "right" and SupportPhase.DSP_L_TH.side == "left"
    assert SupportPhase.SSP_L_T.toe_only and not SupportPhase.DSP_L_TH.toe_only


@pytest.mark.parametrize("bad", ["DSP", "q11", "q0", 0, 11, "", "SSP-X"])
def test_parse_rejects_unknown(bad):
    with pytest.raises(ConfigError, match="unknown support phase"):
        SupportPhase.parse(bad)
