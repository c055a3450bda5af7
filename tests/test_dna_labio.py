"""Lab input (issue 16 item 3): names, units, delimiters, empty cells, several files,
per-file force, force jitter, and the CALISTO HDF5 route."""

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

from rodcont.dna.cli import main
from rodcont.dna.errors import DataError
from rodcont.dna.extract import extract
from rodcont.dna.io import ColumnMap, read_response_csv, read_response_files

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import lab_hat_curves as lab  # noqa: E402  (the independent generator)

L = 48502 * 0.34
ROWS = (lab.LAMBDA_ROWS[1], lab.LAMBDA_ROWS[2])


@pytest.fixture(scope="module")
def curves():
    return lab.make_dataset(ROWS, seed=21, noise_nm=15, encoder_offset=0.13)


def _same(a, b):
    assert a.forces == pytest.approx(b.forces, rel=1e-12)
    for fa, fb in zip(a.forces, b.forces, strict=True):
        np.testing.assert_allclose(a.curves[fa][0], b.curves[fb][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.curves[fa][1], b.curves[fb][1], rtol=1e-13, atol=0)


def test_names_units_delimiters_and_extra_columns(curves, tmp_path):
    ref = read_response_csv(lab.write_csv(curves, tmp_path / "ref.csv"))
    # 'Force (pN)', 'rotations', 'extension_um' in um, ';' delimiter, a sweep column
    p = lab.write_csv(
        curves,
        tmp_path / "a.csv",
        columns=("Force (pN)", "rotations", "extension_um"),
        delimiter=";",
        extension_scale=1e-3,
        extra_sweep=True,
    )
    d = read_response_files([p])
    _same(ref, d)
    assert set(np.unique(d.sweeps[d.forces[0]])) == {"up", "down"}
    # tab delimiter, names given on the command-line form, unit from the map
    p = lab.write_csv(
        curves,
        tmp_path / "b.tsv",
        columns=("F", "magnet position turns", "height"),
        delimiter="\t",
        extension_scale=1e-3,
    )
    cmap = ColumnMap.parse("force=F,turns=magnet position turns,extension=height,unit=um")
    _same(ref, read_response_files([p], columns=cmap))
    with pytest.raises(DataError, match="missing column 'turns'"):
        read_response_files([p])
    with pytest.raises(DataError, match="--columns item"):
        ColumnMap.parse("colour=red")


def test_empty_cells_are_nan_and_can_be_dropped(curves, tmp_path):
    p = lab.write_csv(curves, tmp_path / "e.csv", blank_every=50)
    with pytest.raises(DataError, match="empty cell in column 'extension_nm'"):
        read_response_files([p])
    d = read_response_files([p], drop_nan_rows=True)
    n_rows = sum(c.turns.size for c in curves)
    assert len(d.dropped_lines) == n_rows // 50
    assert sum(v[0].size for v in d.curves.values()) == n_rows - n_rows // 50


def test_directory_of_per_force_files(curves, tmp_path):
    ref = read_response_csv(lab.write_csv(curves, tmp_path / "ref.csv"))
    files = lab.write_per_force(curves, tmp_path / "dir")  # no force column
    _same(ref, read_response_files([tmp_path / "dir"]))  # force from the name
    renamed = [f.rename(f.with_name(f"bead3_{k}.csv")) for k, f in enumerate(files)]
    with pytest.raises(DataError, match="give the force of this file with --force"):
        read_response_files(renamed)
    _same(ref, read_response_files(renamed, forces=[r[0] for r in ROWS]))
    with pytest.raises(DataError, match="1 --force value"):
        read_response_files(renamed, forces=[0.44])


def test_force_jitter_is_grouped(tmp_path):
    jit = lab.make_dataset(ROWS, seed=22, noise_nm=15, force_jitter=0.003)
    p = lab.write_csv(jit, tmp_path / "j.csv")
    with pytest.raises(DataError, match="only 1 point"):
        read_response_csv(p)  # exact grouping: every row its own force
    d = read_response_files([p])  # default tolerance 2 %
    assert len(d.forces) == 2
    for f, c in zip(d.forces, jit, strict=True):
        assert f == pytest.approx(np.mean(c.force_rows), rel=1e-12)
        assert d.curves[f][0].size == c.turns.size


def test_cli_reads_a_directory_and_um_columns(curves, tmp_path, capsys):
    lab.write_per_force(curves, tmp_path / "dir")
    p = lab.write_csv(
        curves, tmp_path / "u.csv", columns=("force", "turns", "z_um"), extension_scale=1e-3
    )
    outs = []
    for data in ([str(tmp_path / "dir")], [str(p)]):
        out = tmp_path / f"o{len(outs)}"
        code = main(
            [
                "extract",
                *data,
                "--basepairs",
                "48502",
                "--persistence-length",
                "51",
                "--kT",
                "4.173",
                "--out",
                str(out),
                "--no-plot",
                "-q",
            ]
        )
        assert code == 0, capsys.readouterr().err
        with (out / "extraction.csv").open() as fh:
            outs.append([float(r["theta_rad"]) for r in csv.DictReader(fh)])
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-9)


def _write_calisto(path, curves, *, rate_hz=50.0, dwell_s=1.0, tau_s=0.08, seed=0):
    """Raw traces: each recorded point becomes a dwell with an exponential transient."""
    h5py = pytest.importorskip("h5py")
    rng = np.random.default_rng(seed)
    pos_of = {0.44: 1.8, 1.1: 1.2}  # magnet position per force (mm)
    t, pos, rot, z, means = [], [], [], [], []
    now, z_prev = 0.0, None
    k = int(round(rate_hz * dwell_s))
    tt = np.arange(k) / rate_hz
    for c in curves:
        for n, ext in zip(c.turns, c.extension_nm, strict=True):
            start = ext if z_prev is None else z_prev
            zz = ext + (start - ext) * np.exp(-tt / tau_s) + rng.normal(0, 20, k)
            t.append(now + tt)
            pos.append(np.full(k, pos_of[c.force_pN]))
            rot.append(np.full(k, n))
            z.append(zz)
            means.append((c.force_pN, n, zz[tt >= 0.5].mean()))  # the CSV route's average
            now += dwell_s
            z_prev = ext
    with h5py.File(path, "w") as h:
        g = h.create_group("stage")
        g["t_s"], g["mag_pos_mm"] = np.concatenate(t), np.concatenate(pos)
        g["mag_rot_turn"] = np.concatenate(rot)
        h.create_group("bead0")["z_nm"] = np.concatenate(z)
    return means


def test_hdf5_route_gives_the_csv_numbers(tmp_path):
    pytest.importorskip("h5py")
    from rodcont.dna.hdf5 import read_calisto_h5

    curves = lab.make_dataset(ROWS, seed=23, noise_nm=0.0, sweeps="up", step=2.0)
    means = _write_calisto(tmp_path / "run.h5", curves)
    table = tmp_path / "forces.csv"
    # log-linear between the calibration points: 1.8 mm -> 0.44 pN, 1.2 mm -> 1.1 pN
    table.write_text("mag_pos_mm,force_pN\n1.0,2.0\n1.2,1.1\n1.8,0.44\n2.5,0.1\n")
    d5 = read_calisto_h5(tmp_path / "run.h5", force_table=table, settle_s=0.5)
    csv_path = tmp_path / "avg.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["force_pN", "turns", "extension_nm"])
        for f, n, zm in means:
            w.writerow([repr(f), repr(float(n)), repr(float(zm))])
    dc = read_response_csv(csv_path)
    _same(dc, d5)
    kw = dict(length_nm=L, kT=4.173, A_nm=51)
    a, b = extract(d5, **kw), extract(dc, **kw)
    for x, y in zip(a.forces, b.forces, strict=True):
        assert x.status == y.status == "ok"
        assert x.K3_over_K0 == pytest.approx(y.K3_over_K0, rel=1e-10)
        assert x.theta_rad == pytest.approx(y.theta_rad, rel=1e-10)
    # the transients are really dropped: without settling the averages differ
    raw = read_calisto_h5(tmp_path / "run.h5", force_table=table, settle_s=0.0)
    f0 = raw.forces[0]
    assert np.max(np.abs(raw.curves[f0][1] - dc.curves[dc.forces[0]][1])) > 10.0
    with pytest.raises(DataError, match="outside the force table"):
        (tmp_path / "narrow.csv").write_text("mag_pos_mm,force_pN\n1.3,1.0\n1.7,0.5\n")
        read_calisto_h5(tmp_path / "run.h5", force_table=tmp_path / "narrow.csv")


def test_sweeps_apart_show_drift(tmp_path):
    from rodcont.dna.sweeps import extract_by_sweep, sweep_difference_rows

    kw = dict(length_nm=L, kT=4.173, A_nm=51)
    pulls = {}
    for drift in (0.0, 1000.0):
        cs = lab.make_dataset(ROWS, seed=24, noise_nm=15, drift_nm=drift)
        d = read_response_files([lab.write_csv(cs, tmp_path / f"s{drift}.csv", extra_sweep=True)])
        rows = sweep_difference_rows(extract_by_sweep(d, **kw))
        pulls[drift] = np.array([r["pull"] for r in rows if r["quantity"] == "theta_rad"])
    # no drift: the sweeps agree (hysteresis sits at the corner, outside the windows);
    # a 1 um drift over the acquisition (0.5 um between the sweeps at each turn)
    # makes theta differ between the sweeps (measured pulls 4.0 and 6.5)
    assert np.all(np.abs(pulls[0.0]) < 3)
    assert np.all(np.abs(pulls[1000.0]) > 3)
    with pytest.raises(DataError, match="no sweep labels"):
        extract_by_sweep(read_response_csv(lab.write_csv(cs, tmp_path / "n.csv")), **kw)


def test_fit_persistence_refuses_micrometres(curves, tmp_path):
    p = lab.write_csv(curves, tmp_path / "um.csv", extension_scale=1e-3)  # um as nm
    code = main(
        [
            "extract",
            str(p),
            "--basepairs",
            "48502",
            "--fit-persistence",
            "--kT",
            "4.173",
            "--out",
            str(tmp_path / "o"),
            "--no-plot",
            "-q",
        ]
    )
    assert code == 2  # issue 16: used to fit A = 0.0035 nm silently
