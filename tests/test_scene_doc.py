"""docs/scene_keys.md is the scene-key reference generated from membrane_fem.scene.KEYS, and it
stays current: the committed page equals reference_markdown(), every key has its row, the
computed defaults it names are the ones resolve() fills in, and its rules across keys hold."""

from __future__ import annotations

from pathlib import Path

import pytest

from membrane_fem import scene as sc
from membrane_fem import scene_doc

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "scene_keys.md"


def test_committed_page_is_current():
    assert PAGE.is_file(), f"docs/scene_keys.md is missing; write it with {scene_doc.COMMAND}"
    assert PAGE.read_text() == scene_doc.reference_markdown(), (
        f"docs/scene_keys.md differs from membrane_fem/scene.py's KEYS; regenerate it with "
        f"{scene_doc.COMMAND}")


def test_every_key_has_one_row():
    rows = [line for line in scene_doc.reference_markdown().splitlines()
            if line.startswith("| `")]
    keys = [row.split("`")[1] for row in rows]
    assert sorted(keys) == sorted(sc.KEYS), set(keys) ^ set(sc.KEYS)
    for key in sc.KEYS:
        row = rows[keys.index(key)]
        assert len(row.split(" | ")) == 5, row  # no unescaped | inside a cell


def test_computed_defaults_are_those_resolve_fills_in():
    """A key whose value resolve() changes from its default is listed in COMPUTED with its
    rule, and every COMPUTED key is changed in one of these scenes."""
    scenes = [dict(scene_doc.BASE_SCENE),
              {**scene_doc.BASE_SCENE, "time.scheme": "extrapolated", "time.tolerance": 0.1},
              {**scene_doc.BASE_SCENE, "contact.enabled": True, "gamma": 0.0,
               "contact.xi": 1e-3}]
    changed = set()
    for raw in scenes:
        resolved = sc.load(raw)
        changed |= {k for k, spec in sc.KEYS.items()
                    if k not in raw and resolved[k] != spec.default}
    assert changed == set(scene_doc.COMPUTED), changed ^ set(scene_doc.COMPUTED)
    for key in changed:
        assert "auto: " in scene_doc.default_text(key, sc.KEYS[key])


def test_base_scene_is_valid():
    sc.load(dict(scene_doc.BASE_SCENE))


@pytest.mark.parametrize("rule,overrides", scene_doc.CROSS_RULES,
                         ids=[r[:40] for r, _ in scene_doc.CROSS_RULES])
def test_rules_across_keys_are_enforced(rule, overrides):
    with pytest.raises(sc.SceneError):
        sc.load(dict(scene_doc.BASE_SCENE), overrides)


def test_module_writes_the_page(tmp_path):
    out = tmp_path / "keys.md"
    assert scene_doc.main([str(out)]) == 0
    assert out.read_text() == scene_doc.reference_markdown()
