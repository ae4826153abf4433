"""The scene-key reference, docs/scene_keys.md, generated from :data:`membrane_fem.scene.KEYS`.

Every key as a row of a Markdown table per section: key, type, default, allowed values, meaning.
Defaults that :func:`membrane_fem.scene.resolve` computes are shown with their rule
(:data:`COMPUTED`), and the rules across keys that it checks follow the tables
(:data:`CROSS_RULES`). Regenerate the committed page with

    ./mf python -m membrane_fem.scene_doc docs/scene_keys.md

(``tests/test_scene_doc.py`` fails when the page and the schema differ).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from membrane_fem.scene import KEYS, REQUIRED, Key

COMMAND = "./mf python -m membrane_fem.scene_doc docs/scene_keys.md"

#: Section of each key prefix, in the order of the page ("" : the keys without a prefix).
SECTIONS = {
    "": "Top level",
    "mesh": "Mesh (`[mesh]`)",
    "initial": "Initial shape (`[initial]`)",
    "membrane": "Membrane permeability (`[membrane]`)",
    "osmotic": "Trapped solute (`[osmotic]`)",
    "bending": "Bending (`[bending]`)",
    "incompressibility": "Incompressibility (`[incompressibility]`)",
    "time": "Time stepping (`[time]`)",
    "output": "Output (`[output]`)",
    "contact": "Self-contact (`[contact]`)",
    "analysis": "Analysis (`[analysis]`)",
    "solver": "Solver (`[solver]`)",
}

#: Defaults that resolve() fills in: a None default, or a 0 that stands for "computed".
COMPUTED = {
    "time.dt": "min(0.0012/Γ², 0.1/σ_ref), σ_ref the fastest linear rate "
               "(`scene.reference_rate`); 0.0012 at Γ = 0",
    "time.dt_min": "time.dt / 1000",
    "time.dt_max": "time.dt; 100 time.dt with time.tolerance",
    "solver.quadrature_degree": "4",
}

#: Rules across keys that resolve() checks: (rule, overrides of a valid scene that break it).
CROSS_RULES = [
    ("time.dt ≤ time.t_end", {"time.dt": 0.2, "time.t_end": 0.1}),
    ("time.t_end / time.dt ≤ time.max_steps", {"time.max_steps": 10}),
    ("time.dt_min ≤ time.dt", {"time.dt": 1e-3, "time.dt_min": 2e-3}),
    ("time.dt_max ≥ time.dt", {"time.dt": 1e-3, "time.dt_max": 5e-4}),
    ("a fixed step (no time.tolerance) needs σ_ref time.dt ≤ 0.2 unless time.dt_check = false "
     "(`scene.DT_LIMIT`)", {"time.dt": 0.05}),
    ('time.tolerance needs time.scheme = "extrapolated"', {"time.tolerance": 0.1}),
    ("time.stop_at_contact needs contact.enabled = true", {"time.stop_at_contact": True}),
    ('initial.kind = "mode" needs |initial.m| ≤ initial.l',
     {"initial.kind": "mode", "initial.l": 2, "initial.m": 3}),
    ("contact.enabled with gamma = 0 needs contact.xi > 0",
     {"gamma": 0.0, "contact.enabled": True}),
    ("osmotic.reduced_volume > 0 needs gamma > 0",
     {"gamma": 0.0, "osmotic.reduced_volume": 0.5}),
    ("contact.gap ≤ contact.cutoff / 2 when both are given",
     {"contact.enabled": True, "contact.gap": 0.1, "contact.cutoff": 0.15}),
]

#: A valid scene that each rule's overrides are applied to (tests/test_scene_doc.py).
BASE_SCENE = {"gamma": 1.0, "time.t_end": 0.12}


def section_of(key: str) -> str:
    return key.split(".", 1)[0] if "." in key else ""


def _literal(value: Any) -> str:
    """A value as a TOML literal in code marks."""
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    return f"`{value!r}`"


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def default_text(key: str, spec: Key) -> str:
    if spec.default is REQUIRED:
        return "**required**"
    if spec.default is None:
        if key not in COMPUTED:
            raise KeyError(f"{key} has a computed default (None) but no rule in COMPUTED")
        return f"auto: {COMPUTED[key]}"
    if key in COMPUTED:
        return f"{_literal(spec.default)} (auto: {COMPUTED[key]})"
    return _literal(spec.default)


def allowed_text(spec: Key) -> str:
    if spec.choices is not None:
        return ", ".join(_literal(c) for c in spec.choices)
    if spec.rule:
        return spec.rule
    if spec.kind is bool:
        return "`true`, `false`"
    return {int: "any integer", float: "any number", str: "any string"}[spec.kind]


def reference_markdown() -> str:
    """docs/scene_keys.md: every key of :data:`membrane_fem.scene.KEYS`, grouped by section."""
    unknown = sorted({section_of(k) for k in KEYS} - set(SECTIONS))
    if unknown:
        raise KeyError(f"scene sections without a title in SECTIONS: {unknown}")
    lines = [
        "# Scene keys",
        "",
        "Generated from `membrane_fem/scene.py` (`KEYS`) by",
        f"`{COMMAND}`; do not edit by hand.",
        "",
        "A scene is a TOML file; `[section]` tables hold the dotted keys, and `--set key=value`",
        "overrides any key (the value parsed as TOML). Unknown keys and values outside the",
        "allowed ones are refused with a message. Units: lengths in R, time in t_c = μR²/κ_b,",
        "energies in κ_b (docs/formulation.md). \"auto\" defaults are computed when the scene is",
        "loaded (`membrane_fem.scene.resolve`).",
        "",
    ]
    for section, title in SECTIONS.items():
        keys = [k for k in KEYS if section_of(k) == section]
        if not keys:
            continue
        lines += [f"## {title}", "", "| key | type | default | allowed | meaning |",
                  "| --- | --- | --- | --- | --- |"]
        for key in keys:
            spec = KEYS[key]
            cells = [f"`{key}`", spec.kind.__name__, default_text(key, spec), allowed_text(spec),
                     spec.doc]
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        lines.append("")
    lines += ["## Rules across keys", "", "Checked when the scene is loaded:", ""]
    lines += [f"- {rule}" for rule, _ in CROSS_RULES]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = reference_markdown()
    if not args:
        sys.stdout.write(text)
    else:
        Path(args[0]).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
