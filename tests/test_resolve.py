"""The table of schemes (engine/resolve.py): resolve_scheme decides, a new scheme is one row, and every
refusal is one line naming the field."""
import pytest

from epframework.engine import ExactScheme, LocalScheme, resolve
from epframework.engine.avalanche import EulerScheme, EventScheme
from epframework.engine.timed import KineticMonteCarlo, TimedEuler, TimedExact
from epframework.errors import SceneError

TS, ED = "time_stepped", "event_driven"


def test_the_rows_of_the_engine():
    r = resolve.resolve_scheme
    assert (r("euler", TS, "picard").avalanche, r("euler", TS, "picard", mode="rate").timed) == (None, TimedEuler)
    assert (r("exact", TS, "picard").avalanche, r("exact", TS, "picard", mode="stress").timed) == (ExactScheme,
                                                                                                 TimedExact)
    assert r("euler", ED, "event_driven", mode="stress").timed is KineticMonteCarlo
    assert r("auto", TS, "picard", mode="rate").name == "euler"  # time-driven: euler
    assert r("auto", TS, "picard").name == "euler"  # the law not known yet
    assert r("auto", TS, "picard", own=EventScheme).name == "euler"
    assert r("euler", "deterministic", "probe").avalanche is None  # a family of its own: its own scheme
    assert resolve.scheme_names(TS) == ("euler", "exact", "local") and resolve.scheme_names(ED) == ("euler",)
    assert r("local", TS, "picard").avalanche is LocalScheme and r("local", TS, "picard").timed is None
    assert EulerScheme.law_family == TS


@pytest.mark.parametrize("args,kw,start", [
    (("exact", ED, "event_driven"), {}, "numerics.scheme: 'exact' is not available for rule 'event_driven'"),
    (("euler", ED, "event_driven"), {"mode": "rate", "driver_name": "strain_rate"},
     "driver.strain_rate: the event_driven family (event_driven) cannot run under a finite strain rate"),
    (("euler", "deterministic", "probe"), {"mode": "stress", "driver_name": "stress"},
     "driver.stress: rule.probe (deterministic law, scheme euler) has no time-driven scheme"),
])
def test_refusals_are_one_line_naming_the_field(args, kw, start):
    with pytest.raises(SceneError) as e:
        resolve.resolve_scheme(*args, **kw)
    assert str(e.value).startswith(start) and "\n" not in str(e.value), str(e.value)


def test_a_new_scheme_is_one_row(monkeypatch):
    class Probe(ExactScheme):
        name = "probe"

    monkeypatch.setattr(resolve, "SCHEMES", [*resolve.SCHEMES, resolve.SchemeRow("probe", TS, Probe)])
    choice = resolve.resolve_scheme("probe", TS, "picard")
    assert choice.name == "probe" and choice.avalanche is Probe and choice.timed is None
    assert resolve.scheme_names(TS) == ("euler", "exact", "local", "probe")
    with pytest.raises(SceneError, match=r"^driver\.strain_rate: .*has no time-driven scheme"):
        resolve.resolve_scheme("probe", TS, "picard", mode="rate", driver_name="strain_rate")
    with pytest.raises(SceneError, match=r"^numerics\.scheme: 'probe' is not available"):
        resolve.resolve_scheme("probe", ED, "event_driven")
