"""Optional compiled evaluation: CasADi functions generated as C and built by the system's C
compiler, cached on disk.

CasADi's SX virtual machine interprets the residual and Jacobian instruction by instruction,
and generated C of the whole expanded function is straight-line code that compiles slowly. So
:func:`residual_jacobian` builds an equivalent function from *one* mesh interval's residual and
local Jacobian, mapped over the intervals (a C loop), and assembles the global nonzeros by a
fixed gather: small C that compiles quickly, equal to the SX function to rounding (checked when
built; the measured costs are in the README's "Compiled evaluation"). Shared libraries are
cached under ``$RODCONT_CACHE`` (default ``$XDG_CACHE_HOME/rodcont`` or ``~/.cache/rodcont``;
a private temporary directory if that is not writable) by a hash of their source, the compiler
and the platform, so a model is compiled once per machine; delete the directory to clear it.

Without a C compiler (``$CC``, else ``cc`` or ``gcc``) or when anything fails, the SX function
is used and a warning says why: compilation only changes speed.
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

FLAGS = ("-O1", "-shared", "-fPIC")
COMPILE_TIMEOUT_S = 600


def cache_dir() -> Path:
    """Where compiled functions are kept: ``$RODCONT_CACHE``, else ``$XDG_CACHE_HOME/rodcont``
    or ``~/.cache/rodcont``."""
    env = os.environ.get("RODCONT_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rodcont"


def _writable_cache() -> Path:
    """:func:`cache_dir`, or a private directory under the system's temporary one when it
    cannot be created or written (a read-only home)."""
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    if "RODCONT_CACHE" in os.environ:  # asked for explicitly: say so instead
        raise RuntimeError(f"cache directory {folder} (RODCONT_CACHE) is not writable")
    private = Path(tempfile.gettempdir()) / f"rodcont-{os.getuid() if hasattr(os, 'getuid') else 0}"
    private.mkdir(mode=0o700, parents=True, exist_ok=True)
    return private


def compile_function(fn: ca.Function) -> ca.Function:
    """``fn`` as generated C, compiled and loaded (``ca.external``); raises ``RuntimeError``
    with the reason if that is impossible (no compiler, compiler error, unwritable cache)."""
    try:
        return _compile(fn)
    except RuntimeError:
        raise
    except Exception as e:  # OSError (full disk) and the like
        raise RuntimeError(f"{type(e).__name__}: {e}") from e


def _compiler() -> list[str]:
    cc = os.environ.get("CC")
    if cc:
        return shlex.split(cc)  # e.g. "ccache gcc"
    found = shutil.which("cc") or shutil.which("gcc")
    if not found:
        raise RuntimeError("no C compiler found (set $CC)")
    return [found]


def _first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _compile(fn: ca.Function) -> ca.Function:
    cc = _compiler()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        gen.add(fn)
        code = Path(gen.generate(tmp + os.sep)).read_bytes()
    version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    ident = " ".join([*cc, *FLAGS, sys.platform, platform.machine(), version])
    key = hashlib.sha256(code + ident.encode()).hexdigest()[:24]
    folder = _writable_cache()
    lib = folder / f"{fn.name()}_{key}.so"
    if lib.is_file():
        try:
            return ca.external(fn.name(), str(lib))
        except RuntimeError as e:  # a damaged file: build it again
            log.warning("cached %s unusable (%s); compiling it again", lib, _first_line(e))
            lib.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        c_file, so = Path(tmp) / "f.c", Path(tmp) / "f.so"
        c_file.write_bytes(code)
        try:
            run = subprocess.run(
                [*cc, *FLAGS, str(c_file), "-o", str(so)],
                capture_output=True,
                text=True,
                timeout=COMPILE_TIMEOUT_S,
            )
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"{cc[0]} took more than {COMPILE_TIMEOUT_S} s") from None
        if run.returncode != 0:
            raise RuntimeError(f"{cc[0]} failed: {run.stderr.strip()[:500]}")
        os.replace(so, lib)  # atomic: concurrent runs never load a half-written file
    log.info("compiled %s into %s", fn.name(), lib)
    return ca.external(fn.name(), str(lib))


def residual_jacobian(coll) -> ca.Function:
    """The residual and Jacobian of ``coll`` (same inputs, outputs and sparsity as
    ``coll.residual_jacobian``) built from one interval's local Jacobian mapped over the
    intervals, for compilation (:func:`compile_function`)."""
    bvp, m = coll.bvp, coll.ncol
    nint = len(bvp.integrals)
    u = ca.MX.sym("u", coll.size)
    p_all = ca.MX.sym("p", len(coll.param_names))
    mesh = ca.MX.sym("mesh", coll.mesh_size)
    pl = coll._param_expr(u[coll.n_states_total :], p_all)
    pvec = ca.vertcat(*pl)
    n_col_rows = sum(lay.stride * m * lay.ntst for lay in coll.layout)
    sources: dict[tuple[int, int], list[int]] = defaultdict(list)  # (row, col) -> indices
    parts, n_src = [], 0
    col, cont, integ = [], [], 0
    starts, ends = {}, {}
    row_col = row_cont = 0
    for si, (seg, lay) in enumerate(zip(bvp.segments, coll.layout, strict=True)):
        n, N = seg.n, lay.ntst
        nq = lay.stride * m  # collocation (and algebraic) rows = stage unknowns of an interval
        xj, X, xj1 = ca.SX.sym("xj", n), ca.SX.sym("X", lay.stride, m), ca.SX.sym("xj1", n)
        pv = ca.SX.sym("p", len(coll.param_names))
        sig0, h = ca.SX.sym("sig0"), ca.SX.sym("h")
        rc, rk, ri = coll._interval_function(seg, coll.param_names)(xj, X, xj1, pv, sig0, h)
        r = ca.vertcat(rc, rk, ri)
        Jl = ca.jacobian(r, ca.vertcat(xj, ca.vec(X), xj1, pv))
        local = ca.Function(f"local_{si}", [xj, X, xj1, pv, sig0, h], [r, Jl])
        args, starts[seg.name], ends[seg.name] = coll._interval_args(u, mesh, pvec, si)
        R, JL = local.map(N, "serial")(*args)
        col.append(ca.vec(R[:nq, :]))
        cont.append(ca.vec(R[nq : nq + n, :]))
        if nint:
            integ = integ + ca.sum2(R[nq + n :, :])
        # where every local nonzero goes: interval j's block is nonzeros j·nnz … of JL
        lr, lc = np.array(Jl.sparsity().get_triplet())
        for j in range(N):
            rows = np.where(
                lr < nq,
                row_col + j * nq + lr,
                np.where(lr < nq + n, n_col_rows + row_cont + j * n + lr - nq, -1 - (lr - nq - n)),
            )  # integral rows: placed below
            cols = _local_columns(coll, lay, j, lc)
            for k in map(int, np.flatnonzero(cols >= 0)):
                sources[(int(rows[k]), int(cols[k]))].append(n_src + j * Jl.nnz() + k)
        parts.append(JL.nz[:])
        n_src += N * Jl.nnz()
        row_col += nq * N
        row_cont += n * N
    cond = ca.vertcat(*coll._conditions(starts, ends, pl))
    n_local = n_col_rows + row_cont + cond.numel()
    if cond.numel():
        Jc = ca.jacobian(cond, u)
        cr, cc_ = Jc.sparsity().get_triplet()
        for k, (i, jcol) in enumerate(zip(cr, cc_, strict=True)):
            sources[(n_col_rows + row_cont + i, jcol)].append(n_src + k)
        parts.append(Jc.nz[:] if Jc.nnz() else ca.MX(0, 1))
        n_src += Jc.nnz()
    res = ca.vertcat(*col, *cont, cond, *([integ] if nint else []))
    # the integral rows were numbered −1, −2, …: they follow the local rows
    sources = {((n_local - 1 - r) if r < 0 else r, c): v for (r, c), v in sources.items()}
    rows_s, colind, _ = coll.jac_sparsity
    first = np.full(len(rows_s), n_src)  # n_src: an appended zero (structural zeros)
    extra_r, extra_c = [], []
    k = 0
    for jcol in range(len(colind) - 1):
        for i in rows_s[colind[jcol] : colind[jcol + 1]]:
            got = sources.pop((int(i), jcol), [])
            if got:
                first[k] = got[0]
                extra_r += [k] * (len(got) - 1)
                extra_c += got[1:]  # integrals over the intervals: partials add up
            k += 1
    if sources:
        raise RuntimeError(f"{len(sources)} Jacobian entries outside the sparsity pattern")
    src = ca.vertcat(*parts, ca.MX(1, 1))
    jnz = src[first.tolist()]
    if extra_r:
        S = ca.DM(ca.Sparsity.triplet(len(first), n_src + 1, extra_r, extra_c), 1.0)
        jnz = jnz + ca.mtimes(S, src)
    sp = coll.residual_jacobian.sparsity_out(1)
    return ca.Function("FJ_mapped", [u, p_all, mesh], [res, ca.MX(sp, jnz)])


def _local_columns(coll, lay, j: int, lc: np.ndarray) -> np.ndarray:
    """Columns of ``u`` of interval ``j``'s local unknowns ``[x_j, vec X_j, x_{j+1}, p]``
    (−1 for a parameter that is not free)."""
    n, nq = lay.n, lay.stride * coll.ncol
    out = np.full(lc.shape, -1)
    a = lc < n
    out[a] = lay.mesh_slice.start + j * n + lc[a]
    b = (lc >= n) & (lc < n + nq)
    out[b] = lay.stage_slice.start + j * nq + lc[b] - n
    c = (lc >= n + nq) & (lc < 2 * n + nq)
    out[c] = lay.mesh_slice.start + (j + 1) * n + lc[c] - n - nq
    q = lc - (2 * n + nq)
    for k, fi in enumerate(coll.free_index):
        out[q == fi] = coll.n_states_total + k
    return out


def check_equal(
    reference: ca.Function, candidate: ca.Function, args: list[np.ndarray], rtol: float = 1e-12
) -> float:
    """Largest entry-wise difference of the outputs relative to each entry (entries below a
    thousandth of the output's largest compared at that size: sums that cancel keep rounding
    of the size of their terms); NaN and inf must sit in the same places. Raises
    ``RuntimeError`` above ``rtol``; returns the largest relative difference."""
    worst = 0.0
    for a, b in zip(reference.call(list(args)), candidate.call(list(args)), strict=True):
        a, b = np.asarray(ca.DM(a).nonzeros()), np.asarray(ca.DM(b).nonzeros())
        if a.shape != b.shape:
            raise RuntimeError(f"output sizes differ: {a.shape} vs {b.shape}")
        fa, fb = np.isfinite(a), np.isfinite(b)
        same_special = (a == b) | (np.isnan(a) & np.isnan(b))
        if np.any(fa != fb) or np.any(~fa & ~same_special):
            raise RuntimeError("compiled function has NaN or inf where the reference has not")
        if fa.any():
            a, b = a[fa], b[fa]
            floor = 1e-3 * np.abs(a).max() + 1e-300
            worst = max(worst, float((np.abs(a - b) / np.maximum(np.abs(a), floor)).max()))
    if worst > rtol:
        raise RuntimeError(f"compiled function differs from the reference by {worst:.2e}")
    return worst
