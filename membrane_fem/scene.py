"""Scenes: TOML files of run parameters, validated on load with clear messages.

Units: lengths in R (rest radius), time in t_c = mu R^2 / kappa_b, energies in kappa_b. Keys are
grouped by physical term. ``--set key=value`` overrides any key (value parsed as TOML).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, Callable

SHIPPED = Path(__file__).parent / "scenes"


class SceneError(ValueError):
    """An invalid scene: unknown key, wrong type, or out-of-range value."""


@dataclasses.dataclass(frozen=True)
class Key:
    kind: type
    default: Any = None
    check: Callable[[Any], bool] | None = None
    rule: str = ""
    choices: tuple | None = None
    doc: str = ""


def _finite_nonneg(x: float) -> bool:
    return math.isfinite(x) and x >= 0.0


def _finite_pos(x: float) -> bool:
    return math.isfinite(x) and x > 0.0


REQUIRED = object()

#: Every key a scene may have. ``None`` default: computed (see :func:`resolve`).
KEYS: dict[str, Key] = {
    "name": Key(str, "scene", doc="label written to meta.json"),
    "gamma": Key(float, REQUIRED, _finite_nonneg, "a finite number >= 0",
                 doc="Gamma = [p] R^3 / (16 pi kappa_b)"),
    "mesh.vertices": Key(int, 800, lambda n: 50 <= n <= 2_000_000, "an integer in [50, 2e6]",
                         doc="target vertex count of the gmsh sphere (within 3%)"),
    "mesh.order": Key(int, 2, choices=(1, 2), doc="geometry order"),
    "mesh.file": Key(str, "", doc="gmsh .msh file of a closed surface instead of the sphere"),
    "mesh.redistribute": Key(bool, False, doc="tangential redistribution (ALE) after every "
                                              "step; false: Lagrangian mesh"),
    "mesh.redistribute_strength": Key(float, 0.2, lambda w: math.isfinite(w) and 0.0 < w <= 1.0,
                                      "a number in (0, 1]",
                                      doc="fraction of the vertex smoothing correction applied "
                                          "per step"),
    "mesh.redistribute_energy": Key(float, 0.0, _finite_nonneg, "a finite number >= 0",
                                    doc="undo a redistribution pass that changes E_b by more "
                                        "than this fraction of the step's dissipated energy "
                                        "D dt; 0: every pass is kept"),
    "mesh.remesh_quality": Key(float, 0.0, lambda q: math.isfinite(q) and 0.0 <= q <= 0.6,
                               "a number in [0, 0.6]",
                               doc="remesh the shape (new connectivity, membrane_fem/remesh.py; "
                                   "in memory, with or without an output folder) when the min "
                                   "triangle quality falls below this, and after a step-limiter "
                                   "stop for an element that would invert; 0: never"),
    "mesh.remesh_edge": Key(float, 0.0, lambda h: math.isfinite(h) and h >= 0.0, ">= 0",
                            doc="target edge length of a remesh; 0: the equilateral edge of "
                                "the area and vertex count of the first mesh"),
    "initial.kind": Key(str, "sphere", choices=("sphere", "mode", "noise"),
                        doc="initial shape: the meshed sphere; radius 1 + amplitude Y_lm "
                            "(initial.l, initial.m); or seeded white noise in every Y_lm, "
                            "2 <= l <= initial.lmax"),
    "initial.l": Key(int, 2, lambda n: 0 <= n <= 200, "an integer in [0, 200]",
                     doc="degree l of the initial mode (initial.kind = mode)"),
    "initial.m": Key(int, 0, doc="order m of the initial mode (real orthonormal Y_lm; "
                                 "|m| <= initial.l)"),
    "initial.amplitude": Key(float, 0.01, lambda a: math.isfinite(a) and abs(a) < 0.5,
                             "finite with |amplitude| < 0.5",
                             doc="coefficient of the mode, or the standard deviation of each "
                                 "noise coefficient (units R)"),
    "initial.seed": Key(int, 0, doc="seed of the noise coefficients"),
    "initial.lmax": Key(int, 0, lambda n: n >= 0, ">= 0 (0: the mesh's resolution)",
                        doc="highest noise degree (0: the largest l with (l+1)^2 <= "
                            "vertices / 4)"),
    "membrane.permeability": Key(float, math.inf, lambda L: L > 0.0,
                                 "a number > 0 (inf: no hydraulic resistance)",
                                 doc="hydraulic permeability L_p (units R^2 / mu): the normal "
                                     "velocity permeates the membrane and dissipates "
                                     "int (v.n)^2 / L_p; inf: the paper's limit, the "
                                     "solvent crosses freely (no term)"),
    "osmotic.reduced_volume": Key(float, 0.0, lambda v: math.isfinite(v) and 0.0 <= v < 1.0,
                                  "a number in [0, 1)",
                                  doc="v* = V*/V_0 of a trapped internal solute (van 't Hoff): "
                                      "the jump at volume V is [p]_0 (1 - V*/V) / (1 - v*), "
                                      "[p]_0 of gamma; 0: the constant pressure jump"),
    "osmotic.implicit": Key(bool, True,
                            doc="with osmotic.reduced_volume > 0: the jump at the new volume, "
                                "linearised (a seventh border row); false: the jump of the "
                                "step's shape, explicit, which makes the volume a stiff mode "
                                "(docs/formulation.md)"),
    "bending.curvature_degree": Key(int, 2, choices=(1, 2),
                                    doc="degree of the curvature auxiliary (2: default, see docs)"),
    "bending.implicit": Key(bool, True, doc="linearly implicit stiff bending part"),
    "incompressibility.area_feedback": Key(
        float, 1.0, lambda b: math.isfinite(b) and 0.0 <= b <= 1.0, "a number in [0, 1]",
        doc="fraction of the total-area drift removed per step by a uniform div_G v source "
            "(0: the exact constraint div_G v = 0 only)"),
    "time.dt": Key(float, None, _finite_pos, "a finite number > 0",
                   doc="time step; default 0.0012 / Gamma^2, the paper's (0.0012 when Gamma = 0; "
                       "at most half the accuracy guard's step, which it is below Gamma = 0.25)"),
    "time.t_end": Key(float, REQUIRED, _finite_pos, "a finite number > 0",
                      doc="end time (units t_c)"),
    "time.scheme": Key(str, "euler", choices=("euler", "extrapolated", "bdf2"),
                       doc="euler: linearly implicit Euler (first order); extrapolated: two half "
                           "steps and Richardson extrapolation (second order, 3 solves/step); "
                           "bdf2: variable-step BDF2 on the extrapolated shape (second order, "
                           "1 solve/step)"),
    "time.dt_check": Key(bool, True,
                         doc="refuse a fixed step (no time.tolerance) longer than "
                             "DT_LIMIT / sigma_ref, sigma_ref the fastest linear rate "
                             "(accuracy_step); false: run any step"),
    "time.max_steps": Key(int, 1_000_000, lambda n: n >= 1, ">= 1",
                          doc="a run that needs more steps fails (its state written); a scene "
                              "with t_end / dt above it is refused"),
    "time.adaptive": Key(bool, True, doc="shorten steps whose largest node displacement would "
                                         "exceed time.max_move (then grow back to time.dt)"),
    "time.max_move": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: automatic)",
                         doc="largest node displacement per step, units R (0: a fifth of the "
                             "mean edge length, and a quarter of contact.gap with contact)"),
    "time.dt_min": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: time.dt / 1000)",
                       doc="the run stops if the step limiter needs a shorter step"),
    "time.tolerance": Key(float, 0.0, lambda e: math.isfinite(e) and 0.0 <= e < 1.0,
                          "a number in [0, 1) (0: off)",
                          doc="error-controlled steps (time.scheme = extrapolated: the free "
                              "energy of the Euler and two-half-step shapes may differ by at "
                              "most this fraction of the energy the step changes; bdf2: the "
                              "energy defect of the step's solve, as a fraction of the energy "
                              "it dissipates; docs/formulation.md)"),
    "time.hold_contact": Key(bool, True,
                             doc="with time.tolerance: the second half step takes X^n's contact "
                                 "subdivision and pairs, so that the contact force is continuous "
                                 "within a step and its switches do not enter the error estimate "
                                 "(docs/formulation.md)"),
    "time.stall_steps": Key(int, 200, lambda n: n >= 0, "an integer >= 0 (0: off)",
                            doc="stop the run (failed, last state written) when its last this "
                                "many steps together advanced t by less than time.dt / 1000"),
    "time.stop_at_contact": Key(bool, False,
                                doc="end the run (status finished) at the first step with a face "
                                    "flagged for contact, t_b (for sweeps of the buckling time)"),
    "time.stop_at_neck": Key(bool, False,
                             doc="end the run (status finished) at the first written frame whose "
                                 "neck radius is at most the mesh resolution, t_f "
                                 "(docs/analysis.md)"),
    "time.stop_at_intersection": Key(bool, True,
                                     doc="with contact, stop the run (status failed) at the "
                                         "first written frame that intersects itself; that "
                                         "frame is written but not checkpointed, so a resume "
                                         "continues from the last frame without (with a larger "
                                         "contact.depth, say)"),
    "time.dt_max": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: automatic)",
                       doc="longest step; 0: time.dt, or 100 time.dt with time.tolerance"),
    "output.every": Key(int, 10, lambda n: n >= 1, "an integer >= 1",
                        doc="write a shape frame every N steps (timeseries: every step)"),
    "output.shapes": Key(bool, True, doc="write the shape series (shapes.pvd, shapes/*.vtu)"),
    "output.instant_budget": Key(bool, False,
                                 doc="also solve the instantaneous Onsager problem at every "
                                     "frame and write its power budget to budget.csv (the "
                                     "paper's Fig. 3 identity; one extra solve per frame on a "
                                     "solver of its own: the trajectory is unchanged)"),
    "output.checkpoints": Key(bool, True, doc="write checkpoint.npz at every frame (for "
                                                "--resume)"),
    "output.snapshots": Key(bool, True, doc="also write each frame as frames/NNNN.npz "
                                            "(coordinates and cells, numpy)"),
    "contact.enabled": Key(bool, False, doc="tangent-point self-contact"),
    "contact.gap": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: automatic)",
                       doc="rest gap of two flat sheets under the pressure jump; sets xi "
                           "(0: twice the contact point spacing after one subdivision, i.e. "
                           "the mean edge length; twice it at contact.depth = 0)"),
    "contact.xi": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: from contact.gap)",
                      doc="tangent-point strength xi (units kappa_b R^(4-alpha)); the paper "
                          "used 8.89e-7 Gamma, see docs/formulation.md"),
    "contact.cutoff": Key(float, 0.0, _finite_nonneg, "a finite number >= 0 (0: automatic)",
                          doc="pairs further apart than r_c (units R) are dropped (0: 2.25 "
                              "contact.gap, which is the paper's 0.15 R on its 3230-vertex "
                              "mesh)"),
    "contact.taper": Key(float, 0.0, lambda x: math.isfinite(x) and 0.0 <= x < 1.0,
                         "a number in [0, 1)",
                         doc="outer fraction of r_c over which each pair's kernel goes "
                             "smoothly (C^2) to zero (0: pairs dropped at r_c, the paper's "
                             "truncation)"),
    "contact.implicit": Key(bool, False, doc="linearly implicit contact: the load is taken at "
                                             "X + dt v through its stiffness (removes the "
                                             "explicit penalty's step-size limit)"),
    "contact.depth": Key(int, 1, lambda n: 0 <= n <= 6, "an integer in [0, 6]",
                         doc="nested 1->4 subdivisions of flagged faces (0: none)"),
    "contact.flag_distance": Key(float, 0.0, _finite_nonneg,
                                 "a finite number >= 0 (0: twice the mean edge length)",
                                 doc="faces are subdivided where the alpha = 3 force is that of "
                                     "a flat sheet this close"),
    "analysis.intersections": Key(bool, True, doc="self-intersection test at every written "
                                                  "frame (frames.csv)"),
    "analysis.lmax": Key(int, 0, lambda n: n >= 0, ">= 0 (0: automatic)",
                         doc="degree of the spherical-harmonic fit for mode_amplitude"),
    "analysis.spectrum_lmax": Key(int, 0, lambda n: 0 <= n <= 60, "in [0, 60] (0: off)",
                                  doc="write the power spectrum S_l, l <= this, every step"),
    "solver.quadrature_degree": Key(int, 0, lambda n: 0 <= n <= 20, "in [0, 20] (0: automatic)",
                                    doc="one quadrature degree for every form (0: 4, as "
                                        "accurate as 6: docs/formulation.md)"),
    "solver.linear": Key(str, "lu", choices=("lu", "lagged", "iterative"),
                         doc="lu: a fresh MUMPS factorisation every solve; lagged: GMRES "
                             "preconditioned by an earlier step's LU (refactor on demand); "
                             "iterative: FGMRES with the fieldsplit/GAMG block preconditioner"),
    "solver.refactor_iterations": Key(int, 8, lambda n: 1 <= n <= 50, "an integer in [1, 50]",
                                      doc="with solver.linear = lagged: refactorise after a solve "
                                          "that took more GMRES iterations than this"),
    "solver.assembly": Key(str, "native", choices=("native", "petsc"),
                           doc="native: blocks into dolfinx CSR, re-assembled only when the "
                               "geometry or dt changed; petsc: dolfinx's blocked PETSc "
                               "assembly every solve (the reference)"),
}


#: Keys of older scene files, and what to write instead (given the value the file sets).
REPLACED = {
    "solver.lagged_lu": lambda v: (
        "the linear solver is chosen by solver.linear: write solver.linear = "
        + ('"lagged"' if str(v).lower() in ("true", "1") else '"lu"')
        + ' (or "iterative"; docs/scene_keys.md)'),
}


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """A nested scene dict as flat ``"a.b"`` keys ({"time": {"dt": 1}} -> {"time.dt": 1})."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _nest(flat: dict[str, Any]) -> dict:
    out: dict = {}
    for key, v in flat.items():
        parts = key.split(".")
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = v
    return out


def _coerce(key: str, value: Any) -> Any:
    spec = KEYS[key]
    if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if spec.kind is float and isinstance(value, str) and value.strip().lower() in ("nan", "inf",
                                                                                 "-inf"):
        value = float(value)
    if not isinstance(value, spec.kind) or (spec.kind is int and isinstance(value, bool)):
        raise SceneError(f"{key} must be {spec.kind.__name__}, got {value!r}")
    if spec.choices is not None and value not in spec.choices:
        raise SceneError(f"{key} must be one of {list(spec.choices)}, got {value!r}")
    if spec.check is not None and not spec.check(value):
        raise SceneError(f"{key} must be {spec.rule}, got {value!r}")
    return value


def parse_set(items: list[str]) -> dict[str, Any]:
    """Parse ``key=value`` overrides; values are TOML literals (bare words become strings)."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SceneError(f"--set expects key=value, got {item!r}")
        key, raw = item.split("=", 1)
        key = key.strip()
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out[key] = value
    return out


def find_scene(name_or_path: str) -> Path:
    """A scene file path, or the name of a shipped scene (``relax``, ``growth``, ``collapse``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = SHIPPED / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    names = sorted(q.stem for q in SHIPPED.glob("*.toml"))
    raise SceneError(f"no scene file {name_or_path!r} and no shipped scene of that name "
                     f"(shipped: {', '.join(names)})")


def load(source: str | Path | dict, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Load, override, validate and resolve a scene into a flat ``{key: value}`` dict."""
    if isinstance(source, dict):
        raw = dict(source)
    else:
        path = find_scene(str(source))
        try:
            raw = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{path}: not valid TOML: {e}") from e
    flat = flatten(raw)
    flat.update(overrides or {})
    for key in sorted(set(flat) & set(REPLACED)):
        raise SceneError(f"{key} = {flat[key]!r} is not a scene key; {REPLACED[key](flat[key])}")
    unknown = sorted(set(flat) - set(KEYS))
    if unknown:
        raise SceneError(f"unknown scene key(s): {', '.join(unknown)}; valid keys: "
                         f"{', '.join(KEYS)}")
    scene: dict[str, Any] = {}
    for key, spec in KEYS.items():
        if key in flat:
            scene[key] = _coerce(key, flat[key])
        elif spec.default is REQUIRED:
            raise SceneError(f"missing required scene key {key}")
        else:
            scene[key] = spec.default
    return resolve(scene)


def resolve(scene: dict[str, Any]) -> dict[str, Any]:
    """Fill computed defaults and check cross-key rules."""
    g = scene["gamma"]
    if scene["time.dt"] is None:
        # the paper's step, and at small Gamma at most half the accuracy guard's step
        scene["time.dt"] = min(0.0012 / g**2, 0.5 * accuracy_step(g)) if g > 0 else 0.0012
    if scene["time.dt"] > scene["time.t_end"]:
        raise SceneError(f"time.dt = {scene['time.dt']} exceeds time.t_end = "
                         f"{scene['time.t_end']}")
    nsteps = int(round(scene["time.t_end"] / scene["time.dt"]))
    if nsteps > scene["time.max_steps"]:
        raise SceneError(f"{nsteps} steps exceed time.max_steps = {scene['time.max_steps']}")
    if not scene["time.dt_min"]:
        scene["time.dt_min"] = scene["time.dt"] / 1000.0
    if scene["time.dt_min"] > scene["time.dt"]:
        raise SceneError(f"time.dt_min = {scene['time.dt_min']} exceeds time.dt = "
                         f"{scene['time.dt']}")
    _check_step(scene)
    if scene["time.tolerance"] and scene["time.scheme"] == "euler":
        raise SceneError("time.tolerance needs time.scheme = \"bdf2\" or \"extrapolated\" "
                         "(the Euler scheme has no error estimate)")
    if scene["osmotic.reduced_volume"] and g == 0:
        raise SceneError("osmotic.reduced_volume > 0 needs gamma > 0: the solute law scales the "
                         "initial pressure jump [p]_0 = 16 pi gamma, which is 0")
    if scene["time.stop_at_contact"] and not scene["contact.enabled"]:
        raise SceneError("time.stop_at_contact needs contact.enabled = true (first contact is "
                         "detected by the contact module's face flags)")
    if not scene["time.dt_max"]:
        scene["time.dt_max"] = scene["time.dt"] * (100.0 if scene["time.tolerance"] else 1.0)
    if scene["time.dt_max"] < scene["time.dt"]:
        raise SceneError(f"time.dt_max = {scene['time.dt_max']} is below time.dt = "
                         f"{scene['time.dt']}")
    if scene["initial.kind"] == "mode":
        l, m = scene["initial.l"], scene["initial.m"]
        if abs(m) > l:
            raise SceneError(f"initial.m must satisfy |m| <= l, got l = {l}, m = {m}")
    if scene["solver.quadrature_degree"] == 0:
        scene["solver.quadrature_degree"] = 4  # measured: as accurate as 6 (docs)
    if scene["contact.enabled"]:
        if scene["contact.xi"] == 0 and g == 0:
            raise SceneError("contact.enabled with gamma = 0: there is no pressure to set xi from "
                             "contact.gap; give contact.xi > 0")
        if (scene["contact.gap"] and scene["contact.cutoff"]
                and scene["contact.gap"] > scene["contact.cutoff"] / 2):
            raise SceneError(f"contact.gap = {scene['contact.gap']} must be at most half of "
                             f"contact.cutoff = {scene['contact.cutoff']}")
    return scene


#: The accuracy guard's bound on sigma_ref dt for a fixed step. The paper's step,
#: 0.0012 / Gamma^2, is sigma_ref dt = 8 pi^2 0.0012 = 0.095; the Euler rate error is about
#: sigma dt / 2 (docs/robustness.md, "Steps too long for the physics").
DT_LIMIT = 0.2
#: sigma_ref never falls below the l = 2 bending relaxation rate at Gamma = 0, |sigma_2| = 4.5.
SIGMA_FLOOR = 4.5


def reference_rate(gamma: float) -> tuple[float, int]:
    """sigma_ref and its degree: the fastest linear rate max_l sigma_l(Gamma), l >= 2, of
    sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2), at least :data:`SIGMA_FLOOR` (l = 2)."""
    best, best_l = SIGMA_FLOOR, 2
    for l in range(2, int(math.sqrt(8.0 * math.pi * gamma)) + 3):
        x = l * (l + 1)
        sigma = x / 4.0 * (8.0 * math.pi * gamma - x / 2.0)
        if sigma > best:
            best, best_l = sigma, l
    return best, best_l


def accuracy_step(gamma: float) -> float:
    """The longest fixed step the accuracy guard accepts: DT_LIMIT / sigma_ref."""
    return DT_LIMIT / reference_rate(gamma)[0]


def _check_step(scene: dict[str, Any]) -> None:
    """Refuse a fixed step too long to follow the scene's fastest linear mode."""
    if scene["time.tolerance"] or not scene["time.dt_check"]:
        return
    sigma, l = reference_rate(scene["gamma"])
    dt = scene["time.dt"]
    if sigma * dt > DT_LIMIT:
        paper = 0.0012 / scene["gamma"] ** 2 if scene["gamma"] > 0 else 0.0012
        raise SceneError(
            f"time.dt = {dt:g} is too long for Gamma = {scene['gamma']:g}: the fastest linear "
            f"mode (l = {l}, rate {sigma:.4g} / t_c) needs sigma dt <= {DT_LIMIT:g}, i.e. "
            f"time.dt <= {DT_LIMIT / sigma:.3g} (the paper's step is {paper:.3g}); a longer "
            "fixed step damps or distorts it without any error. Lower time.dt, or let the "
            "error control choose the steps (time.scheme = \"extrapolated\", "
            "time.tolerance = 0.05), or set time.dt_check = false to run it anyway")


def dumps(scene: dict[str, Any]) -> str:
    """The resolved scene as TOML."""
    import tomli_w

    return tomli_w.dumps(_nest({k: v for k, v in scene.items() if v is not None}))
