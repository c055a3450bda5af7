"""Self-contact of the twisted rod (issue 12): the contact structures against an independent
shooting code (tests/contact_reference.py: rotation-matrix frame, scipy DOP853 + fsolve).

The scene of configs/twisted_rod_contact.yaml (f L²/K0 = 100, ρ/L = 0.02) runs once per module
(~30 s without generated C; marked slow, a shorter run to just past the first contact is
the default test's): straight → BP1 →
buckled → CE (one contact enters) → one-contact branch → its fold of n → CS (the contact
turns degenerate and splits: two contacts) → CE (a third between them) → CS (the middle one
splits: four) → CS of the outer one, whose split does not converge: the run ends there.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from rodcont.config import ConfigError, load
from rodcont.profiles import load_profile
from rodcont.rod.scenes import twisted_rod
from rodcont.rod.symmetry import mirror_half_rod
from rodcont.runner import build_problem, run

sys.path.insert(0, str(Path(__file__).parent))
from contact_reference import (  # noqa: E402
    one_contact,
    perp,
    solve_k_contacts,
    solve_one_contact,
)

CONFIG = Path(__file__).parent.parent / "configs" / "twisted_rod_contact.yaml"
K3 = 1.5


def run_scene(tmp: Path, overrides: list[str] | None = None) -> Path:
    cfg = load(CONFIG, ["output.plot=false", *(overrides or [])])
    run(cfg, out=tmp)
    return tmp


@pytest.fixture(scope="module")
def onset(tmp_path_factory) -> Path:
    """The scene up to just past the first contact (until z < 0.6 after the switch)."""
    return run_scene(
        tmp_path_factory.mktemp("onset"),
        ["solver.compile=false", "continuation.switch.bounds.extension=[0.6,1.01]"],
    )


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    # no generated C: the four structures would each compile on a cold cache (~15 s each)
    return run_scene(tmp_path_factory.mktemp("contact"), ["solver.compile=false"])


def rows(out: Path, branch: int) -> list[dict]:
    with open(out / f"branch_{branch}.csv") as fh:
        return list(csv.DictReader(fh))


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def label(out: Path, lab: str):
    return load_profile(out / "solutions" / f"{lab}.npz")


def guess_from(p, n_free: bool = False) -> np.ndarray:
    """Shooting unknowns from a one-contact profile (the reference converges on its own)."""
    P = p.params
    s0 = p.segment_names[0]
    st = p.states(s0)
    X0 = p.at_sigma([0.0], s0)[:, 0]
    Xe = p.at_sigma([1.0], p.segment_names[-1])[:, 0]
    M0 = X0[[st.index(k) for k in ("Mx", "My", "Mz")]]
    fifth = P["turns"] if n_free else P["contact_dF1"]
    return np.r_[M0, P["force_x"], P["force_y"], P["contact_s1"], fifth, Xe[st.index("Rz")]]


# ------------------------------------------------------------------------------------------
def test_no_contact_section_no_contact_unknowns():
    plain = twisted_rod(rod={"twist_stiffness": 1.5}, load={"tension": 100.0})
    assert plain.rebuild is None and not plain.events
    assert not [m.name for m in plain.monitors if m.name.startswith("contact")]
    assert not [p for p in plain.parameters if p.startswith("contact")]
    with_c = twisted_rod(
        rod={"twist_stiffness": 1.5}, load={"tension": 100.0}, contact={"radius": 0.02}
    )
    assert with_c.rebuild is not None and {e.kind for e in with_c.events} == {"CE"}
    assert {"contacts", "contact_gap"} <= {m.name for m in with_c.monitors}
    # the rest of the problem is the same: same unknowns, same conditions
    assert with_c.parameters == plain.parameters and with_c.free == plain.free
    # the shipped default scene keeps its self-crossing stop
    cfg = load(CONFIG.parent / "twisted_rod.yaml")
    assert {"monitor": "mirror_distance", "value": 0.0, "stop": True} in cfg["continuation"][
        "events"
    ]
    assert build_problem(cfg).rebuild is None


def test_contact_config_errors():
    with pytest.raises(ValueError, match="contact.radius"):
        twisted_rod(rod={"radius": 0.02})
    with pytest.raises(ValueError, match="contact.radius must be > 0"):
        twisted_rod(contact={"radius": 0.0})
    with pytest.raises(ValueError, match="formulation: half"):
        twisted_rod(rod={"formulation": "full"}, contact={"radius": 0.02})
    with pytest.raises(ValueError, match="formulation: half"):
        twisted_rod(rod={"bending_stiffness_2": 2.0}, contact={"radius": 0.02})
    with pytest.raises(ConfigError, match="contact.radius"):
        load(CONFIG, ["contact.radius=-1.0"])
    with pytest.raises(ConfigError, match="contact"):
        build_problem(load(CONFIG.parent / "elastica.yaml", ["contact.radius=0.1"]))


def test_contact_enters_and_run_turns_back(onset):
    """CE on the buckled branch rebuilds the one-contact structure; it starts on the side
    where ΔF grows (n increasing: against the old direction)."""
    tr = summary(onset)["transitions"]
    assert [(t["type"], t["to_structure"]) for t in tr] == [("CE", {"contacts": 1})]
    r = rows(onset, tr[0]["to_branch"])
    assert float(r[-1]["turns"]) > float(r[0]["turns"])
    assert all(float(x["contact_dF1"]) > 0 for x in r[1:])
    assert all(float(x["contacts"]) == 1 for x in r)


@pytest.mark.slow
def test_route_and_transitions(scene):
    """The route of the scene: CE (0 → 1), the fold of n and CS on the one-contact branch,
    where the contact splits (1 → 2), CE of a third contact between them (2 → 3), then CS of
    the middle one, whose split is refused (the strands between the contacts come below 2ρ:
    a line contact opens). Every branch admissible: all ΔF > 0 after the start, contacts in
    order, the gap >= 0."""
    s = summary(scene)
    tr = s["transitions"]
    assert [
        (t["type"], t["from_structure"]["contacts"], t["to_structure"]["contacts"]) for t in tr
    ] == [("CE", 0, 1), ("CS", 1, 2), ("CE", 2, 3)]
    structures = {b["id"]: b.get("structure") for b in s["branches"]}
    for t in tr:
        assert structures[t["from_branch"]] == t["from_structure"]
        assert structures[t["to_branch"]] == t["to_structure"]
    for t in tr:
        k = t["to_structure"]["contacts"]
        r = rows(scene, t["to_branch"])
        assert len(r) > 10
        for x in r[1:]:
            assert min(float(x[f"contact_dF{i}"]) for i in range(1, k + 1)) > 0
            assert all(
                float(x[f"contact_s{i}"]) < float(x[f"contact_s{i + 1}"]) for i in range(1, k)
            )
            assert float(x["contact_gap"]) > -1e-10
    r = rows(scene, tr[0]["to_branch"])
    n = np.array([float(x["turns"]) for x in r])
    assert n[5] > n[0]  # started on the admissible side: the run turned back in n
    assert [x["type"] for x in r if x["type"]] == ["LP", "CS"]
    last = s["branches"][-1]
    assert last["stop"]["kind"] == "event" and last["structure"] == {"contacts": 3}
    assert last["stop"]["label"].startswith("CS")


@pytest.mark.slow
def test_multi_contact_points_against_shooting(scene):
    """Points of the 2- and 3-contact branches against the k-contact shooting. Measured:
    z 4e-13, torque 8e-13, ΔF 2.6e-8 (of ~100), s 6e-12, H across every contact 7e-13."""
    for t in summary(scene)["transitions"][1:]:
        k, b = t["to_structure"]["contacts"], t["to_branch"]
        r = rows(scene, b)
        u = np.load(scene / f"branch_{b}.npz")["u"]
        for j in (len(r) // 3, 2 * len(r) // 3):
            x = r[j]
            sv = [float(x[f"contact_s{i}"]) for i in range(1, k + 1)]
            dv = [float(x[f"contact_dF{i}"]) for i in range(1, k + 1)]
            g = np.r_[
                u[j, 4:7],
                float(x["force_x"]),
                float(x["force_y"]),
                sv,
                dv,
                0.5 * float(x["extension"]),
            ]
            ref = solve_k_contacts(g, float(x["turns"]), 100.0, K3, 0.02, k)
            assert abs(ref["z"] - float(x["extension"])) < 4e-12
            assert abs(ref["torque"] - float(x["torque"])) < 8e-12
            assert np.max(np.abs(ref["dF"] - dv)) < 3e-7
            assert np.max(np.abs(ref["s"] - sv)) < 6e-11
            assert all(abs(a - c) < 7e-12 for a, c in ref["H"])


def test_onset_against_shooting(onset):
    """CE: (n, z, torque) against the shooting solution with ΔF = 0 and n free. Measured:
    n 4e-11, z 2e-12, torque 4e-10."""
    r = rows(onset, summary(onset)["transitions"][0]["to_branch"])[0]
    p = label(onset, "CE1")
    P = p.params
    st = p.states()
    M0 = p.at_sigma([0.0])[:, 0][[st.index(k) for k in ("Mx", "My", "Mz")]]
    g = np.r_[
        M0,
        P["force_x"],
        P["force_y"],
        float(r["contact_s1"]),
        P["turns"],
        0.5 * float(r["extension"]),
    ]
    ref = solve_one_contact(g, None, 100.0, K3, 0.02, dF_zero=True)
    assert abs(ref["n"] - P["turns"]) < 1e-9
    assert abs(ref["z"] - float(r["extension"])) < 1e-10
    assert abs(ref["torque"] - float(r["torque"])) < 1e-8
    assert abs(ref["s1"] - float(r["contact_s1"])) < 1e-8


@pytest.mark.slow
def test_one_contact_points_against_shooting(scene):
    """Points of the one-contact branch at their n: z, torque, ΔF, s1. Measured on the
    sampled rows: z 5.2e-11, torque 6.9e-10, ΔF 1.6e-9 relative, s1 2.4e-11; the jump keeps
    H continuous to 5.4e-13 (tangency: n̂·t = 0) in the reference, and the code's H spread
    along the rod (both sides of the contact) is <= 1.4e-6 (NTST 30, the collocation error).
    """
    b = summary(scene)["transitions"][0]["to_branch"]
    r = rows(scene, b)
    u = np.load(scene / f"branch_{b}.npz")["u"]  # u[:, 4:7]: M at s = 0 (first mesh node)
    for k in range(5, len(r) - 5, 12):
        x = r[k]
        p_guess = np.r_[
            u[k, 4:7],
            float(x["force_x"]),
            float(x["force_y"]),
            float(x["contact_s1"]),
            float(x["contact_dF1"]),
            0.5 * float(x["extension"]),
        ]
        ref = solve_one_contact(p_guess, float(x["turns"]), 100.0, K3, 0.02)
        assert abs(ref["z"] - float(x["extension"])) < 5e-10
        assert abs(ref["torque"] - float(x["torque"])) < 7e-9
        assert abs(ref["dF"] - float(x["contact_dF1"])) < 2e-8 * max(1, ref["dF"])
        assert abs(ref["s1"] - float(x["contact_s1"])) < 2.5e-10
        assert abs(ref["H_left"] - ref["H_right"]) < 5e-12
        assert float(x["hamiltonian_spread"]) < 1.5e-5


@pytest.mark.slow
def test_fold_and_end_of_one_contact(scene):
    """LP of n on the contact branch against the maximum of n(s1) by shooting at fixed s1
    (parabola through 5 points), CS against the shooting solution with the degenerate
    distance (|P t|² + P d·P t' = 0) and n free. Measured: LP 1.9e-8, CS 5e-14 (n and s1)."""
    lp, cs = label(scene, "LP2"), label(scene, "CS1")
    g = guess_from(lp, n_free=True)

    # n(s1) along the branch: unknowns M0 (3), Fx, Fy, n, ΔF, Cz at fixed s1
    from scipy.optimize import fsolve

    def branch_n(s1, y0):
        def res(y):
            M0, Fx, Fy, n, dF, cz = y[:3], y[3], y[4], y[5], y[6], y[7]
            return one_contact(np.r_[M0, Fx, Fy, s1, dF, cz], n, 100.0, K3, 0.02)[0]

        y = fsolve(res, y0, xtol=1e-13)
        assert np.max(np.abs(res(y))) < 1e-9
        return y

    P = lp.params
    y0 = np.r_[g[:5], P["turns"], P["contact_dF1"], g[7]]
    s1c = P["contact_s1"]
    hs = np.linspace(-6e-4, 6e-4, 5)
    ns = []
    for h in hs:
        y0 = branch_n(s1c + h, y0)
        ns.append(y0[5])
    c = np.polyfit(hs, ns, 2)
    n_max = c[2] - c[1] ** 2 / (4 * c[0])
    assert abs(n_max - P["turns"]) < 1e-7

    # CS: the contact's distance minimum degenerates
    Q = cs.params

    def res_cs(x):
        M0, Fx, Fy, s1, dF, cz, n = x[:3], x[3], x[4], x[5], x[6], x[7], x[8]
        rr, d = one_contact(np.r_[M0, Fx, Fy, s1, dF, cz], n, 100.0, K3, 0.02)
        y1 = d["y1"]
        d1, d2, t, M = y1[3:6], y1[6:9], y1[9:12], y1[12:15]
        om = (M @ d1) * d1 + (M @ d2) * d2 + (M @ t) / K3 * t
        w = perp(y1[0:3], cz, n)
        a = np.array([np.cos(np.pi * n), np.sin(np.pi * n), 0.0])
        Pt = t - (t @ a) * a
        dt = np.cross(om, t)
        return np.r_[rr, Pt @ Pt + w @ (dt - (dt @ a) * a)]

    x = fsolve(res_cs, np.r_[guess_from(cs), Q["turns"]], xtol=1e-13)
    assert np.max(np.abs(res_cs(x))) < 1e-9
    assert abs(x[8] - Q["turns"]) < 1e-8
    assert abs(x[5] - Q["contact_s1"]) < 1e-8


@pytest.mark.slow
def test_full_rod_distance(scene):
    """The whole rod rebuilt from the half (π rotation): the minimum distance over non-local
    pairs (|s − s'| > 0.1: the rod's loop radius is > 0.1 here, so local pairs are closer than
    2ρ only through arc length) is 2ρ at the contact pair (s1, L − s1) and >= 2ρ elsewhere.
    Measured on 1200 samples: min − 2ρ = -3e-12 at the contact (|s − s1| <= 3e-4)."""
    rho = 0.02
    r = rows(scene, summary(scene)["transitions"][0]["to_branch"])
    for lab in ("LP2", "CS1", "CE2", "CS2"):
        p = label(scene, lab)
        P = p.params
        s, R = [], []
        off = 0.0
        for seg in p.segment_names:
            ell = p._segment(seg).length
            sig = np.linspace(0.0, 1.0, 600)
            X = p.at_sigma(sig, seg)
            st = p.states(seg)
            s.append(off + ell * sig)
            R.append(X[[st.index(k) for k in ("Rx", "Ry", "Rz")]].T)
            off += ell
        s, R = np.concatenate(s), np.concatenate(R)
        Z = 2 * R[-1, 2]
        sm, mir = mirror_half_rod(P["turns"], Z, 1.0, s, {"R": R})
        S = np.concatenate([s, sm])
        RR = np.concatenate([R, mir["R"]])
        D = np.linalg.norm(RR[:, None, :] - RR[None, :, :], axis=2)
        far = np.abs(S[:, None] - S[None, :]) > 0.1
        dmin = np.where(far, D, np.inf)
        i, j = np.unravel_index(np.argmin(dmin), D.shape)
        assert abs(dmin[i, j] - 2 * rho) < 1e-6  # sampled near a contact
        cs = [P[k] for k in P if k.startswith("contact_s")]
        assert min(min(abs(S[i] - c), abs(S[i] - 1 + c)) for c in cs) < 2e-3 or lab == "CE2"
        assert np.all(dmin >= 2 * rho - 1e-9)
    assert r  # the branch exists


def _onset_check(out: Path, f: float, rho: float) -> float:
    s = summary(out)
    tr = s["transitions"][0]
    assert tr["type"] == "CE"
    r = rows(out, tr["to_branch"])
    p = label(out, tr["at"])
    P = p.params
    st = p.states()
    M0 = p.at_sigma([0.0])[:, 0][[st.index(k) for k in ("Mx", "My", "Mz")]]
    g = np.r_[
        M0,
        P["force_x"],
        P["force_y"],
        float(r[0]["contact_s1"]),
        P["turns"],
        0.5 * float(r[0]["extension"]),
    ]
    ref = solve_one_contact(g, None, f, K3, rho, dF_zero=True)
    assert abs(ref["n"] - P["turns"]) < 1e-9
    assert abs(ref["z"] - float(r[0]["extension"])) < 1e-10
    assert abs(ref["torque"] - float(r[0]["torque"])) < 1e-8
    dF = np.array([float(x["contact_dF1"]) for x in r])
    assert np.all(dF[1:] > 0)
    return P["turns"]


@pytest.mark.slow
@pytest.mark.parametrize("f, rho", [(30.0, 0.02), (10.0, 0.01)])
def test_onset_other_scenes(tmp_path, f, rho):
    """Contact onsets at other (f, ρ) against the shooting code (measured as at f = 100:
    n <= 1e-10). f L²/K0 = 10, ρ/L = 0.01 is the hard case of a contact entering just past the
    buckled branch's second fold (measured 1.1e-3 turn after it): both are located, in order,
    and the contact branch leaves CE with n increasing (no turning back needed there)."""
    out = run_scene(tmp_path, [f"load.tension={f}", f"contact.radius={rho}"])
    n_ce = _onset_check(out, f, rho)
    if f == 30.0:
        _two_contacts_check(out, f, rho)
    if f == 10.0:
        r = rows(out, summary(out)["transitions"][0]["from_branch"])
        lps = [float(x["turns"]) for x in r if x["type"] == "LP"]
        assert len(lps) == 2 and 0 < n_ce - lps[1] < 2e-3


def _two_contacts_check(out: Path, f: float, rho: float) -> None:
    """f L²/K0 = 30, ρ/L = 0.02: a second contact enters (CE) close to the first (Δs = 0.013)
    on the one-contact branch; the two-contact branch has both ΔF > 0, s1 < s2, and its points
    agree with the two-contact shooting. Measured: z 1.1e-12, torque 1.0e-11, ΔF 1.5e-9 (of
    ~100), s 5e-13; H continuous at both contacts to 3e-13."""
    s = summary(out)
    tr = s["transitions"]
    assert [(t["type"], t["to_structure"]["contacts"]) for t in tr[:2]] == [("CE", 1), ("CE", 2)]
    b = tr[1]["to_branch"]
    r = rows(out, b)
    u = np.load(out / f"branch_{b}.npz")["u"]
    assert len(r) > 20
    for x in r[1:]:
        assert float(x["contact_dF1"]) > 0 and float(x["contact_dF2"]) > 0
        assert float(x["contact_s1"]) < float(x["contact_s2"])
    for k in (len(r) // 3, 2 * len(r) // 3):
        x = r[k]
        g = np.r_[
            u[k, 4:7],
            float(x["force_x"]),
            float(x["force_y"]),
            float(x["contact_s1"]),
            float(x["contact_s2"]),
            float(x["contact_dF1"]),
            float(x["contact_dF2"]),
            0.5 * float(x["extension"]),
        ]
        ref = solve_k_contacts(g, float(x["turns"]), f, K3, rho, 2)
        assert abs(ref["z"] - float(x["extension"])) < 1e-11
        assert abs(ref["torque"] - float(x["torque"])) < 1e-10
        assert np.all(np.abs(ref["dF"] - [float(x["contact_dF1"]), float(x["contact_dF2"])]) < 2e-8)
        assert np.all(np.abs(ref["s"] - [float(x["contact_s1"]), float(x["contact_s2"])]) < 5e-12)
        assert all(abs(a - b) < 3e-12 for a, b in ref["H"])


@pytest.mark.slow
def test_tip_tangent_crosses_minus_ez_on_contact_branch(scene):
    """On the one-contact branch the loop tip's tangent passes through −e_z (n ≈ 1.85):
    Fuller's writhe jumps by 2 there while n (the frame's end rotation) and Tw stay smooth.
    Where Fuller is valid, n − Tw − Wr_F is 0 before and 2 after (measured 3.6e-11); the
    Gauss writhe (closed curve, independent of Fuller) gives n = Tw + Wr_G at the labels
    after the crossing (measured 6.5e-12 at LP2 and CS1)."""
    r = rows(scene, summary(scene)["transitions"][0]["to_branch"])
    margin = np.array([float(x["fuller_margin"]) for x in r])
    defect = np.array([float(x["link_defect"]) for x in r])
    valid = np.array([float(x["fuller_valid"]) for x in r]) == 1
    i = int(np.argmin(margin))
    assert margin[i] < 1e-3 and 0 < i < len(r) - 1
    assert np.all(np.abs(defect[:i][valid[:i]]) < 4e-10)
    assert np.all(np.abs(defect[i:][valid[i:]] - 2) < 4e-10)
    tw = np.array([float(x["twist"]) for x in r])
    assert np.max(np.abs(np.diff(tw))) < 0.05  # no jump in the twist
    special = {p["label"]: p for p in summary(scene)["special_points"]}
    for lab in ("LP2", "CS1"):
        m = special[lab]["monitors"]
        assert abs(m["link_defect_gauss"]) < 6e-11


def test_contact_radius_in_physical_units():
    """contact.radius is in the scene's length unit: nm with units.system: physical, scaled by
    rod.length like every length (ρ/L internally)."""
    prob = twisted_rod(
        rod={"length": 1000.0, "bending_stiffness": 205.0, "twist_stiffness": 300.0},
        load={"tension": 1.0},
        units={"system": "physical"},
        contact={"radius": 2.0},
    )
    assert prob.contact_model.radius == pytest.approx(2.0 / 1000.0, rel=1e-15)
    assert prob.units["internal"]["radius"] == pytest.approx(0.002, rel=1e-15)
