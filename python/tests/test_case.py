"""bemdem.Case: loading, the --set overrides, and errors that name the file and the key."""

import pytest

import bemdem
from conftest import CASES

ROD = CASES / "rod-dem.toml"


def test_a_case_file_loads_with_its_values_and_kind():
    case = bemdem.Case.load(ROD)
    assert case.name == "rod-dem"
    assert case.kind == "dem"
    assert case.steps == 5000
    assert case.get("contact.f_e") == 80.0
    assert case.get("probe.0.name") == "tip"
    assert case.probes == ["tip"]
    assert bemdem.Case.load(CASES / "cavity-coupled-20cm.toml").kind == "coupled"
    assert bemdem.Case.load(CASES / "cavity-bem.toml").kind == "bem"


def test_set_applies_the_same_overrides_as_the_command_line():
    case = bemdem.Case.load(ROD)
    case.set("contact.f_e", 75)
    case.set("time.duration", 1e-3)
    case.set("packing.kind", "regular")
    assert case.get("contact.f_e") == 75.0
    assert case.steps == 1000
    assert case.overrides == ["contact.f_e=75", "time.duration=0.001", 'packing.kind="regular"']
    same = bemdem.Case.load(ROD, set=["contact.f_e=75", "time.duration=1e-3"])
    assert same.to_toml() == bemdem.Case.load(ROD, set={"contact.f_e": 75, "time.duration": 1e-3}).to_toml()
    assert same.to_toml() == case.to_toml()


def test_update_and_with_values_validate_once_and_leave_the_original():
    case = bemdem.Case.load(ROD)
    other = case.with_values({"time.dt": 5e-7, "time.duration": 1e-3})
    assert other.steps == 2000 and case.steps == 5000
    case.update({"contact.eta": 0.5})
    assert case.get("contact.eta") == 0.5


def test_a_bad_override_raises_case_error_with_the_file_and_the_key():
    case = bemdem.Case.load(ROD)
    with pytest.raises(bemdem.CaseError) as e:
        case.set("contact.f_e", -3.0)
    assert e.value.key == "contact.f_e"
    assert e.value.file == str(ROD)
    assert str(ROD) in str(e.value) and "contact.f_e" in str(e.value)
    # The case is unchanged by the refused value.
    assert case.get("contact.f_e") == 80.0 and case.overrides == []
    with pytest.raises(bemdem.CaseError) as e:
        case.set("contact.nonsense", 1)
    assert e.value.key == "contact" and "nonsense" in e.value.problem
    assert isinstance(e.value, bemdem.BemdemError)


def test_case_text_errors_have_no_file_and_name_the_key():
    text = ROD.read_text().replace("d_ref = 0.025", "d_ref = -0.025")
    with pytest.raises(bemdem.CaseError) as e:
        bemdem.Case.from_toml(text)
    assert e.value.file is None and e.value.key == "packing.d_ref"


def test_a_missing_file_and_a_bad_value_type_are_clear():
    with pytest.raises(bemdem.CaseError) as e:
        bemdem.Case.load(CASES / "no-such-case.toml")
    assert "no-such-case.toml" in str(e.value)
    with pytest.raises(TypeError):
        bemdem.Case.load(ROD).set("contact.f_e", object())
    with pytest.raises(bemdem.CaseError):
        bemdem.Case.load(ROD).get("contact.no_such_key")
