"""Presets: the thesis-sized prototype set, held-out novel expressions, and a tiny one for tests."""

from synthetic_capture.head import CONTROLS, PRESETS, Preset
from synthetic_capture.head.presets import HELD_OUT_SEED, _held_out


def _valid(ctr):
    return isinstance(ctr, dict) and all(k in CONTROLS and 0.0 <= v <= 1.0 for k, v in ctr.items())


def test_default_preset_is_neutral_plus_at_least_19_prototypes():
    p = PRESETS["default"]
    assert isinstance(p, Preset) and p.resolution == "default" and p.neutral == "neutral"
    names = list(p.expressions)
    assert names[0] == "neutral" and p.expressions["neutral"] == {}
    assert len(names) - 1 >= 19
    assert all(_valid(c) for c in p.expressions.values())
    singles = [c for c in p.expressions.values() if len(c) == 1]
    assert {next(iter(c)) for c in singles} == set(CONTROLS)               # every control alone
    assert len({tuple(c.values()) for c in singles}) >= 2                  # at two strengths
    assert sum(len(c) > 1 for c in p.expressions.values()) >= 5            # and combinations
    assert len(set(map(lambda c: tuple(sorted(c.items())), p.expressions.values()))) == len(names)
    assert len(p.identities) >= 2 and p.identities[0] != p.identities[1]


def test_held_out_expressions_are_recorded_random_combinations():
    p = PRESETS["default"]
    assert len(p.held_out) >= 5
    protos = [sorted(c.items()) for c in p.expressions.values()]
    for name, ctr in p.held_out.items():
        assert _valid(ctr) and len(ctr) >= 2, name
        assert sorted(ctr.items()) not in protos, name
    assert _held_out(len(p.held_out), HELD_OUT_SEED) == p.held_out          # seeded: reproducible
    assert not set(p.held_out) & set(p.expressions)


def test_tiny_preset():
    p = PRESETS["tiny"]
    assert p.resolution == "tiny" and list(p.expressions)[0] == "neutral"
    assert 2 <= len(p.expressions) - 1 <= 3 and len(p.held_out) >= 1
    assert all(_valid(c) for c in {**p.expressions, **p.held_out}.values())
