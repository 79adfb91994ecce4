"""Quantities: exactly one number followed by one unit expression; anything pint would read
differently from the user is refused, and the message says what is wrong."""

from __future__ import annotations

import pytest

from granchain.config import ConfigError, build_config, load_config
from granchain.units import UnitError, a_kind, excerpt, to_si

PAPER = "configs/paper.yaml"


@pytest.mark.parametrize("text, kind, si", [
    ("9.53 mm", "length", 9.53e-3), ("7800 kg/m^3", "density", 7800.0),
    ("7800 kg*m^-3", "density", 7800.0), ("9.81 m/s**2", "acceleration", 9.81),
    ("9.81 m / s^2", "acceleration", 9.81), ("1e9 Pa", "pressure", 1e9),
    ("-0.5e-3 s", "time", -5e-4), (".5 mm", "length", 5e-4), ("0.01", "length", 0.01),
    ("1 µm", "length", 1e-6), ("5 %", "dimensionless", 0.05),
    ("2 GB", "information", 2e9), ("500 MiB", "information", 500 * 2**20),
])
def test_one_number_and_one_unit_expression_are_read(text, kind, si):
    assert to_si(text, kind) == si


@pytest.mark.parametrize("text, kind, reason", [
    ("14,1 g", "mass", "a comma in the number (write a decimal point, no thousands separators; "
                       "write '14.1 g')"),
    ("1,000 g", "mass", "a comma in the number (write a decimal point, no thousands "
                        "separators)"),
    ("14.1 g 2", "mass", "a second number after the first (write one number and its unit)"),
    ("14.1 2 g", "mass", "a second number after the first (write one number and its unit)"),
    ("14.1 g kg", "mass", "two units side by side (write '*' or '/' between units)"),
    ("3 parsecs per fortnight", "length", "two units side by side"),
    ("kg", "mass", "write one number and its unit, e.g. '9.53 mm'"),
    ("1 m/", "length", "an incomplete unit expression"),
    ("1 m)", "length", "unbalanced parentheses in the unit"),
    ("1 ^2", "length", "'^' without a unit before it"),
    ("1 foo", "length", "unknown unit 'foo'"),
    ("3 kg", "length", "'kg' is not a unit of length (m)"),
    ("5 %", "length", "'%' is not a unit of length (m)"),
    ("2 m", "information", "'m' is not a unit of information (B)"),
])
def test_what_pint_would_misread_is_refused_with_the_reason(text, kind, reason):
    """issue 13 item 2: "14,1 g" was 141 g, "14.1 g 2" was 28.2 g (an implicit product)."""
    with pytest.raises(UnitError) as info:
        to_si(text, kind)
    assert str(info.value).startswith(reason)


def test_config_errors_give_the_key_the_value_as_typed_and_the_reason():
    """issue 13 items 2 and 9: one line, the key, 'an acceleration' (not 'a acceleration'),
    the value as typed and why it is not a quantity."""
    cases = {
        ("beads", "mass", "14,1 g"): "cfg.yaml: beads.mass: expected a mass, got '14,1 g': a "
                                     "comma in the number (write a decimal point, no thousands "
                                     "separators; write '14.1 g')",
        ("striker", "diameter", "19.1 mm 2"): "cfg.yaml: striker.diameter: expected a length, "
                                              "got '19.1 mm 2': a second number after the first",
        (None, "gravity", "3 kg"): "cfg.yaml: gravity: expected an acceleration, got '3 kg': "
                                   "'kg' is not a unit of acceleration (m/s**2)",
        ("contact", "alpha_n", "lots"): "cfg.yaml: contact.alpha_n: expected a number, got "
                                        "'lots'",
    }
    for (section, key, value), message in cases.items():
        raw = {key: value} if section is None else {section: {key: value}}
        with pytest.raises(ConfigError) as info:
            build_config(raw, "cfg.yaml")
        assert str(info.value).startswith(message), str(info.value)
    assert [a_kind(k) for k in ("acceleration", "information", "length", "dimensionless")] == \
        ["an acceleration", "an information", "a length", "a number"]


def test_an_unquoted_list_split_at_a_decimal_comma_is_explained():
    """issue 13 item 2: unquoted [14,1 g] is two YAML items, 14 (kg) and '1 g'."""
    with pytest.raises(ConfigError) as info:
        load_config(PAPER, ["striker.masses=[14,1 g]"])
    assert str(info.value) == (
        "--set striker.masses=[14,1 g]: striker.masses: items 0 and 1 (14 and '1 g') read "
        "like one value with a decimal comma, which YAML splits into two items; write "
        "'14.1 g' (a decimal point), or give 14 its unit")
    # a bare 0 beside quantities is an ordinary SI zero, and so are quantities with units
    cfg = build_config({"offsets": [0, "11.4 mm"], "striker": {"masses": ["14 kg", "1 g"]}})
    assert sorted({s.offset for s in cfg.scenes}) == [0.0, 0.0114]


def test_implausible_values_warn_with_the_value_and_its_unit():
    """issue 13 item 2: a bare number is SI; a value outside its key's plausible range gets a
    warning stored with the scene (Scene.warnings), once per sweep (SweepConfig.warnings)."""
    cfg = build_config({"striker": {"masses": [14.1, "28.2 g"]}, "beads": {"radius": "9.53 m"},
                        "materials": {"ptfe": {"youngs_modulus": 0.46}}})
    heavy, light = cfg.scenes
    common = ("beads.radius = 9.53 m is outside the plausible range 0.1 mm - 10 cm for this key",
              "materials.ptfe.youngs_modulus = 0.46 Pa is outside the plausible range 100 kPa "
              "- 1.5 TPa for this key; a bare number is read in SI (Pa)")
    assert light.warnings == common
    assert heavy.warnings == common + (
        "striker.masses[0] = 14.1 kg is outside the plausible range 1 g - 10 kg for this key; "
        "a bare number is read in SI (kg)",)
    assert cfg.warnings == heavy.warnings
    assert heavy.run_id == build_config({"striker": {"masses": [14.1]},
                                         "beads": {"radius": "9.53 m"},
                                         "materials": {"ptfe": {"youngs_modulus": 0.46}}}
                                        ).scenes[0].run_id  # warnings are not in the id


def test_the_paper_config_gives_no_warning():
    """issue 13 item 2: every paper value sits inside its key's plausible range."""
    assert load_config(PAPER).warnings == ()


def test_every_physical_key_declares_a_parsable_plausible_range():
    from granchain.scene import settings
    from granchain.units import DIMENSIONS

    for _, key, spec in settings():
        if spec.kind in DIMENSIONS and spec.kind not in ("dimensionless", "information"):
            assert spec.plausible is not None, key
            low, high = (to_si(v, spec.kind) for v in spec.plausible)
            # a signed key (issue 26: a negative guides.clearance is an interference, an
            # imperfection either way out of the plane) spans 0; the others start at 0 or above
            signed = key in ("guides.clearance", "beads.out_of_plane.amplitude")
            assert (low < 0.0 < high) if signed else (0 <= low < high), key


def test_excerpt_bounds_what_a_message_quotes():
    assert excerpt("x" * 10) == "x" * 10
    assert excerpt("x" * 1000) == "x" * 57 + "..." and len(excerpt("y" * 61)) == 60
