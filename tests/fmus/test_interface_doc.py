"""docs/interface.md is generated from the built FMUs and must match a fresh build."""
from cosim.interface_doc import DEFAULT_OUT, interface_markdown

from .conftest import ROOT


def test_interface_doc_matches_a_fresh_build(plant_fmu):
    fresh = interface_markdown([plant_fmu, plant_fmu.with_name("rac_controller.fmu")])
    assert (ROOT / DEFAULT_OUT).read_text() == fresh, \
        "docs/interface.md is stale: python -m cosim.build && python -m cosim.interface_doc"
