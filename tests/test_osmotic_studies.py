"""The solute and permeability studies' tables (membrane_fem/osmotic_studies.py) on run folders
written here: what they read off a time series, and the linear-theory prediction of t_b."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from membrane_fem import osmotic_studies as st
from membrane_fem.spectral import growth_rate_theory

COLUMNS = ["step", "t", "dt", "area", "volume", "E_b", "E_p", "E_c", "dE_c", "D",
           "pressure_jump", "contact_flagged"]


def _folder(path, rows):
    path.mkdir(parents=True)
    (path / "status.json").write_text(json.dumps({"status": "finished"}))
    with open(path / "timeseries.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def _deflation(t, v_end, contact_at=None, rise_at=None):
    """A volume decaying from 4 to 4 v_end, F decreasing as D dt except one rise, which is a
    jump of E_c that the contact force's work (dE_c = 0) does not make."""
    rows, F, Ec = [], 100.0, 0.0
    for k, tk in enumerate(t):
        ratio = v_end + (1 - v_end) * math.exp(-tk / 0.05)
        D = 10.0 * math.exp(-tk / 0.05)
        dt = t[k] - t[k - 1] if k else 0.01
        F -= D * dt if k else 0.0
        if rise_at is not None and k == rise_at:
            Ec += 1.5 * D * dt  # a net rise of D dt / 2
        rows.append({"step": k, "t": tk, "dt": dt, "area": 4 * math.pi, "volume": 4.0 * ratio,
                     "E_b": F, "E_p": 0.0, "E_c": Ec, "dE_c": 0.0, "D": D,
                     "pressure_jump": 16 * math.pi * (1 - 0.75 / ratio) / 0.25,
                     "contact_flagged": int(contact_at is not None and tk >= contact_at)})
    return rows


def test_arrest_row_reads_the_final_volume_the_arrest_and_the_energy(tmp_path):
    t = np.linspace(0.0, 1.0, 201)
    _folder(tmp_path / "vstar_0.75" / "gamma_1", _deflation(t, 0.78, rise_at=40))
    (row,) = st.arrest_collect(tmp_path)["runs"]
    assert row["gamma"] == 1.0 and row["v_star"] == 0.75 and row["status"] == "finished"
    assert row["volume_ratio_end"] == pytest.approx(0.78, abs=1e-6)
    # |V/V_0 - final| = 0.22 exp(-t/0.05) falls below 0.01 at t = 0.05 ln 22 = 0.155
    assert row["t_arrest"] == pytest.approx(0.05 * math.log(22.0), abs=0.006)
    assert row["pressure_ratio_end"] == pytest.approx((1 - 0.75 / 0.78) / 0.25, rel=1e-6)
    fe = row["free_energy"]
    assert fe["F"]["steps_with_a_rise"] == 1 and fe["F"]["max_rise_t"] == pytest.approx(t[40])
    # against the energy the step dissipates at its start, D(t_39) dt
    assert fe["F"]["max_rise_over_step_dissipation"] == pytest.approx(0.5 * math.exp(-0.1))
    assert fe["G"]["steps_with_a_rise"] == 0  # the contact force did no work in that step
    assert row["t_b"] is None and not row["contact_at_end"]


def test_permeation_table_predicts_t_b_from_the_impermeable_run(tmp_path):
    t = np.linspace(0.0, 0.5, 101)
    _folder(tmp_path / "Lp_inf" / "gamma_1", _deflation(t, 0.5, contact_at=0.03))
    _folder(tmp_path / "Lp_0.1" / "gamma_1", _deflation(t, 0.5, contact_at=0.2))
    table = st.permeation_collect(tmp_path)
    ref, lp = (next(r for r in table["runs"] if r["permeability"] == key) for key in ("inf", 0.1))
    assert ref["t_b"] == pytest.approx(0.03) and lp["t_b"] == pytest.approx(0.2)
    s_inf = max(float(growth_rate_theory(l, 1.0)) for l in range(2, 80))
    s_lp = max(float(growth_rate_theory(l, 1.0, 0.1)) for l in range(2, 80))
    assert lp["t_b_theory"] == pytest.approx(0.03 * s_inf / s_lp, rel=1e-12)
    assert lp["t_b_over_theory"] == pytest.approx(0.2 / lp["t_b_theory"])
    assert table["crossover_permeability"] == pytest.approx(1.0 / ref["zeta_l_max"])
    json.dumps(table, allow_nan=False)  # strict JSON: the infinite L_p is written "inf"
