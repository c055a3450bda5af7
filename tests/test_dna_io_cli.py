"""CSV input checks and the ``extract`` command (through main(argv) and a subprocess)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rodcont.dna.cli import main
from rodcont.dna.errors import DataError
from rodcont.dna.io import read_response_csv
from rodcont.dna.synthetic import CurveSpec, generate_curves, write_response_csv

ROOT = Path(__file__).resolve().parents[1]
L = 48000 * 0.34
SPECS = [CurveSpec(0.25, 0.427, 1.88), CurveSpec(1.1, 0.488, 1.86), CurveSpec(2.95, 0.507, 1.62)]


@pytest.fixture
def good_csv(tmp_path):
    curves = generate_curves(SPECS, A_nm=51, kT=4.17, length_nm=L, noise_nm=20, seed=2)
    return write_response_csv(curves, tmp_path / "good.csv")


def _write(path, text):
    path.write_text(text)
    return path


def _lines(path):
    return path.read_text().splitlines()


def test_read_any_row_order(good_csv, tmp_path):
    lines = _lines(good_csv)
    body = lines[1:]
    rng = np.random.default_rng(0)
    shuffled = [body[i] for i in rng.permutation(len(body))]
    hdr = "extension_nm, force_pN ,turns"  # other column order, spaces
    rows = [",".join([r.split(",")[2], r.split(",")[0], r.split(",")[1]]) for r in shuffled]
    p = _write(tmp_path / "shuffled.csv", "\n".join([hdr, *rows]) + "\n")
    a, b = read_response_csv(good_csv), read_response_csv(p)
    assert a.forces == b.forces == [0.25, 1.1, 2.95]
    for f in a.forces:
        np.testing.assert_array_equal(a.curves[f][0], b.curves[f][0])
        np.testing.assert_array_equal(a.curves[f][1], b.curves[f][1])


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda ls: [], "empty file"),
        (lambda ls: ["# only a comment"], "empty file"),
        (
            lambda ls: ["force_pN,turns"] + [",".join(r.split(",")[:2]) for r in ls[1:]],
            "missing column 'extension_nm'",
        ),
        (lambda ls: ls[:1] + [r for r in ls[1:] if r.startswith("0.25,")], "1 force"),
        (lambda ls: ls[:5] + ["1.1,3.0,-12.5"] + ls[5:], r":6: negative extension_nm -12.5"),
        (lambda ls: ls[:3] + ["1.1,nan,1000"] + ls[3:], r":4: NaN in column 'turns'"),
        (
            lambda ls: ls[:3] + ["1.1,2,abc"] + ls[3:],
            r":4: non-numeric value 'abc' in column "
            r"'extension_nm'",
        ),
        (lambda ls: ls[:3] + ["1.1,,1000"] + ls[3:], r":4: empty cell in column 'turns'"),
        (lambda ls: ls[:3] + ["0,2,1000"] + ls[3:], r":4: force_pN must be positive"),
        (lambda ls: ls[:3] + ["1.1,2"] + ls[3:], r":4: expected 3 cells"),
    ],
)
def test_bad_inputs_are_reported(good_csv, tmp_path, mutate, match):
    p = _write(tmp_path / "bad.csv", "\n".join(mutate(_lines(good_csv))) + "\n")
    with pytest.raises(DataError, match=match):
        read_response_csv(p)


def test_nan_rows_can_be_dropped_but_are_reported(good_csv, tmp_path, caplog):
    ls = _lines(good_csv)
    p = _write(tmp_path / "nan.csv", "\n".join(ls[:3] + ["1.1,nan,1000", "nan,1,2"] + ls[3:]))
    d = read_response_csv(p, drop_nan_rows=True)
    assert d.dropped_lines == [4, 5]
    assert "line(s) 4, 5" in caplog.text
    assert sum(v[0].size for v in d.curves.values()) == len(ls) - 1


def _run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_extract_writes_table_and_figure(good_csv, tmp_path, capsys):
    out = tmp_path / "out"
    code, so, se = _run(
        [
            "extract",
            str(good_csv),
            "--basepairs",
            "48000",
            "--fit-persistence",
            "--kT",
            "4.17",
            "--out",
            str(out),
            "--window",
            "1.1:150:300",
            "--monte-carlo",
            "300",
        ],
        capsys,
    )
    assert code == 0, se
    with (out / "extraction.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    need = [
        "force_pN",
        "z0",
        "slope",
        "intercept",
        "theta_rad",
        "rho_nm",
        "K3_over_K0",
        "slope_err",
        "intercept_err",
        "theta_rad_err",
        "rho_nm_err",
        "K3_over_K0_err",
        "window_turns_min",
        "window_turns_max",
        "theta_rad_err_mc",
    ]
    assert all(k in rows[0] for k in need)
    assert [float(r["force_pN"]) for r in rows] == [0.25, 1.1, 2.95]
    assert rows[1]["window_auto"] == "0" and float(rows[1]["window_turns_min"]) >= 150
    for r, s in zip(rows, SPECS, strict=True):
        assert abs(float(r["theta_rad"]) - s.theta_rad) < 5 * float(r["theta_rad_err"])
        assert abs(float(r["K3_over_K0"]) - s.K3_over_K0) < 5 * float(r["K3_over_K0_err"])
    assert abs(float(rows[0]["A_nm"]) - 51) < 5 * float(rows[0]["A_nm_err"])
    png = (out / "extraction.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000


def test_cli_temperature_and_length_options(good_csv, tmp_path, capsys):
    a = tmp_path / "a"
    b = tmp_path / "b"
    T = 4.17 / 1.380649e-2
    assert (
        _run(
            [
                "extract",
                str(good_csv),
                "--contour-length-nm",
                str(L),
                "--persistence-length",
                "51",
                "--temperature-K",
                repr(T),
                "--out",
                str(a),
                "--no-plot",
            ],
            capsys,
        )[0]
        == 0
    )
    assert (
        _run(
            [
                "extract",
                str(good_csv),
                "--basepairs",
                "48000",
                "--persistence-length",
                "51",
                "--kT",
                "4.17",
                "--out",
                str(b),
                "--no-plot",
            ],
            capsys,
        )[0]
        == 0
    )
    keys = ["force_pN", "z0", "slope", "intercept", "theta_rad", "rho_nm", "K3_over_K0"]
    with (a / "extraction.csv").open() as fa, (b / "extraction.csv").open() as fb:
        ra, rb = next(csv.DictReader(fa)), next(csv.DictReader(fb))
    np.testing.assert_allclose(
        [float(ra[k]) for k in keys], [float(rb[k]) for k in keys], rtol=1e-9
    )


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "no such file"),
        ("onef", "need at least 2"),
        ("negext", "negative extension_nm"),
        ("badwin", "not in the data"),
        ("badphi", "phi3 table file not found"),
        ("badkT", "--kT must be positive"),
    ],
)
def test_cli_bad_input_exit_2(good_csv, tmp_path, capsys, case, match):
    data = good_csv
    extra = []
    ls = _lines(good_csv)
    if case == "missing":
        data = tmp_path / "nope.csv"
    elif case == "onef":
        data = _write(
            tmp_path / "x.csv", "\n".join(ls[:1] + [r for r in ls[1:] if r.startswith("0.25,")])
        )
    elif case == "negext":
        data = _write(tmp_path / "x.csv", "\n".join(ls[:2] + ["1.1,2,-1"] + ls[2:]))
    elif case == "badwin":
        extra = ["--window", "7.5:10:20"]
    elif case == "badphi":
        extra = ["--phi", str(tmp_path / "nophi.csv")]
    kT = "-1" if case == "badkT" else "4.17"
    code, so, se = _run(
        [
            "extract",
            str(data),
            "--basepairs",
            "48000",
            "--persistence-length",
            "51",
            "--kT",
            kT,
            "--out",
            str(tmp_path / "o"),
            *extra,
        ],
        capsys,
    )
    assert code == 2
    assert match in se and "Traceback" not in se
    assert len(se.strip().splitlines()) == 1


def test_cli_failed_forces_exit_1_with_rows(good_csv, tmp_path, capsys):
    # one flat force (no plectonemic regime) and one with its turn sign flipped: both get a
    # failed row with the reason, the good forces are still extracted, exit code 1
    ls = _lines(good_csv)
    flat = [f"0.5,{n},{0.8 * L}" for n in range(-20, 60)]
    flipped = [
        f"0.7,{-float(r.split(',')[1])!r},{r.split(',')[2]}"
        for r in ls[1:]
        if r.startswith("1.1,") and float(r.split(",")[1]) >= -20
    ]
    data = _write(tmp_path / "x.csv", "\n".join(ls + flat + flipped) + "\n")
    out = tmp_path / "o"
    code, so, se = _run(
        [
            "extract",
            str(data),
            "--basepairs",
            "48000",
            "--persistence-length",
            "51",
            "--kT",
            "4.17",
            "--out",
            str(out),
            "--no-plot",
        ],
        capsys,
    )
    assert code == 1
    with (out / "extraction.csv").open() as fh:
        rows = {float(r["force_pN"]): r for r in csv.DictReader(fh)}
    assert [rows[f]["status"] for f in (0.25, 1.1, 2.95)] == ["ok"] * 3
    assert rows[0.5]["status"] == "failed" and "does not decrease" in rows[0.5]["status_reason"]
    assert rows[0.7]["status"] == "failed" and "flipped" in rows[0.7]["status_reason"]
    assert rows[0.5]["theta_rad"] == "nan"
    assert "f = 0.5 pN failed" in se and "Traceback" not in se
    assert "status" in so and "K3/K0" in so  # the printed summary table
    # -q: nothing on stdout, same exit code
    code, so, se = _run(
        [
            "extract",
            str(data),
            "--basepairs",
            "48000",
            "--persistence-length",
            "51",
            "--kT",
            "4.17",
            "--out",
            str(out),
            "--no-plot",
            "-q",
        ],
        capsys,
    )
    assert code == 1 and so == ""


def test_cli_repeated_window_refused(good_csv, tmp_path, capsys):
    code, so, se = _run(
        [
            "extract",
            str(good_csv),
            "--basepairs",
            "48000",
            "--persistence-length",
            "51",
            "--kT",
            "4.17",
            "--out",
            str(tmp_path / "o"),
            "--window",
            "1.1:150:300",
            "--window",
            "1.1:160:280",
        ],
        capsys,
    )
    assert code == 2 and "--window given twice for force 1.1 pN" in se


def test_cli_usage_error_is_exit_2(capsys):
    code, so, se = _run(["extract", "x.csv", "--kT", "4.1", "--out", "o"], capsys)
    assert code == 2 and "required" in se


def test_cli_subprocess_and_generator_script(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    data = tmp_path / "t2.csv"
    gen = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "synthetic_curves.py"),
            "--table",
            "2",
            "--noise-nm",
            "5",
            "--seed",
            "7",
            "--out",
            str(data),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert gen.returncode == 0, gen.stderr
    ok = subprocess.run(
        [
            sys.executable,
            "-m",
            "rodcont.dna.cli",
            "extract",
            str(data),
            "--basepairs",
            "11000",
            "--persistence-length",
            "57",
            "--kT",
            "4.1358",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "o" / "extraction.csv").is_file()
    bad = _write(tmp_path / "bad.csv", "force_pN,turns,extension_nm\n1,0,10\n2,0,oops\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rodcont.dna.cli",
            "extract",
            str(bad),
            "--basepairs",
            "11000",
            "--persistence-length",
            "57",
            "--kT",
            "4.1",
            "--out",
            str(tmp_path / "o2"),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"rodcont extract: error: {bad}:3: non-numeric value 'oops' in column 'extension_nm'"
    )


def test_cli_verbosity(good_csv, tmp_path, capsys):
    import logging

    argv = [
        "extract",
        str(good_csv),
        "--basepairs",
        "48000",
        "--persistence-length",
        "51",
        "--kT",
        "4.17",
        "--out",
        str(tmp_path / "o"),
        "--no-plot",
    ]
    assert main(argv) == 0
    assert not logging.getLogger("rodcont.dna").isEnabledFor(logging.INFO)
    assert main([*argv, "-v"]) == 0
    assert logging.getLogger("rodcont.dna").isEnabledFor(logging.INFO)
    assert main([*argv, "-q"]) == 0
    assert not logging.getLogger("rodcont.dna").isEnabledFor(logging.WARNING)
    assert capsys.readouterr().out.count("f (pN)") == 2  # the table, not with -q
    logging.getLogger("rodcont.dna").setLevel(logging.NOTSET)
