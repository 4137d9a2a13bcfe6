"""Translate casadi SX Functions into numba-compiled kernels (optional back end).

The casadi virtual machine interprets SX instructions one by one, and that per-instruction
cost dominates the 11-α line-search rollout of a small arm model. Here the instruction list of
each (expanded) SX Function is turned into straight-line Python source, compiled by numba,
and wrapped in loops over time and α, which runs the same arithmetic at compiled speed.
Results agree with the casadi evaluation to rounding (transcendental functions come from
LLVM instead of the C library); floating-point exceptions follow IEEE as in casadi (x/0 is
inf, not ``ZeroDivisionError``). Comparisons and logic produce 0.0/1.0 through conditional
expressions because numba cannot type ``float(bool)``.

The kernels are compiled eagerly for the one signature the caller uses, so every failure
(an instruction without a translation, or generated code numba cannot type) surfaces in
:func:`build_numba_kernels` as ``NotImplementedError`` naming the operation, and the caller
can fall back to the casadi path before any solve starts.
"""
from __future__ import annotations

import re

import numpy as np

from ._codegen import load_generated

__all__ = ["build_numba_kernels"]


def _op_table(ca):
    bin_ = {
        ca.OP_ADD: "({0} + {1})", ca.OP_SUB: "({0} - {1})", ca.OP_MUL: "({0} * {1})",
        ca.OP_DIV: "({0} / {1})", ca.OP_POW: "({0} ** {1})", ca.OP_CONSTPOW: "({0} ** {1})",
        ca.OP_LT: "(1.0 if {0} < {1} else 0.0)", ca.OP_LE: "(1.0 if {0} <= {1} else 0.0)",
        ca.OP_EQ: "(1.0 if {0} == {1} else 0.0)", ca.OP_NE: "(1.0 if {0} != {1} else 0.0)",
        ca.OP_AND: "(1.0 if ({0} != 0.0 and {1} != 0.0) else 0.0)",
        ca.OP_OR: "(1.0 if ({0} != 0.0 or {1} != 0.0) else 0.0)",
        ca.OP_FMIN: "np.fmin({0}, {1})", ca.OP_FMAX: "np.fmax({0}, {1})",
        ca.OP_ATAN2: "np.arctan2({0}, {1})", ca.OP_FMOD: "np.fmod({0}, {1})",
        ca.OP_COPYSIGN: "np.copysign({0}, {1})",
        ca.OP_IF_ELSE_ZERO: "({1} if {0} != 0.0 else 0.0)",
    }
    un = {
        ca.OP_ASSIGN: "{0}", ca.OP_NEG: "(-{0})", ca.OP_EXP: "np.exp({0})",
        ca.OP_LOG: "np.log({0})", ca.OP_SQRT: "np.sqrt({0})", ca.OP_SQ: "({0} * {0})",
        ca.OP_TWICE: "(2.0 * {0})", ca.OP_SIN: "np.sin({0})", ca.OP_COS: "np.cos({0})",
        ca.OP_TAN: "np.tan({0})", ca.OP_ASIN: "np.arcsin({0})", ca.OP_ACOS: "np.arccos({0})",
        ca.OP_ATAN: "np.arctan({0})", ca.OP_NOT: "(1.0 if {0} == 0.0 else 0.0)",
        ca.OP_FLOOR: "np.floor({0})", ca.OP_CEIL: "np.ceil({0})", ca.OP_FABS: "abs({0})",
        ca.OP_SIGN: "np.sign({0})", ca.OP_INV: "(1.0 / {0})", ca.OP_SINH: "np.sinh({0})",
        ca.OP_COSH: "np.cosh({0})", ca.OP_TANH: "np.tanh({0})",
        ca.OP_ASINH: "np.arcsinh({0})", ca.OP_ACOSH: "np.arccosh({0})",
        ca.OP_ATANH: "np.arctanh({0})", ca.OP_ERF: "math.erf({0})",
    }
    for name, tmpl in (("OP_LOG1P", "np.log1p({0})"), ("OP_EXPM1", "np.expm1({0})")):
        if hasattr(ca, name):
            un[getattr(ca, name)] = tmpl
    if hasattr(ca, "OP_HYPOT"):
        bin_[ca.OP_HYPOT] = "np.hypot({0}, {1})"
    return un, bin_


def _op_name(ca, op):
    """``'erfinv' (OP_ERFINV)`` for an instruction code, for error messages."""
    for key in dir(ca):
        if key.startswith("OP_") and getattr(ca, key) == op:
            return f"'{key[3:].lower()}' ({key})"
    return f"code {op}"


def _const(v):
    if np.isnan(v):
        return "np.nan"
    if np.isinf(v):
        return "np.inf" if v > 0 else "-np.inf"
    return repr(float(v))


def _body(ca, fun, var, in_fmt, out_fmt):
    """Straight-line statements (unindented) evaluating a dense SX Function.

    Work variables are named ``var + str(i)``. Input ``j``, nonzero ``k`` is read as
    ``in_fmt[j].format(k)`` and output nonzeros are written to ``out_fmt[j].format(k)``, so
    the generated code indexes the caller's arrays directly (no per-step array views).
    """
    if not fun.is_a("SXFunction"):
        raise NotImplementedError("only SX Functions can be translated")
    un, bin_ = _op_table(ca)
    names = {op: _op_name(ca, op) for op in (*un, *bin_)}
    for j in range(fun.n_in()):
        if fun.nnz_in(j) != fun.numel_in(j):
            raise NotImplementedError("inputs must be dense")
    for j in range(fun.n_out()):
        if fun.nnz_out(j) != fun.numel_out(j):
            raise NotImplementedError("outputs must be dense")
    lines = []
    written = set()
    for kk in range(fun.n_instructions()):
        op = fun.instruction_id(kk)
        ins = fun.instruction_input(kk)
        outs = fun.instruction_output(kk)
        w = f"{var}{outs[0]}"
        if op == ca.OP_INPUT:
            lines.append(f"{w} = " + in_fmt[ins[0]].format(ins[1]))
        elif op == ca.OP_OUTPUT:
            lines.append(out_fmt[outs[0]].format(outs[1]) + f" = {var}{ins[0]}")
            written.add((outs[0], outs[1]))
        elif op == ca.OP_CONST:
            lines.append(f"{w} = {_const(fun.instruction_constant(kk))}")
        elif op in bin_ and len(ins) == 2:
            lines.append(f"{w} = " + bin_[op].format(f"{var}{ins[0]}", f"{var}{ins[1]}")
                         + f"  # {names[op]}")
        elif op in un and len(ins) >= 1:
            lines.append(f"{w} = " + un[op].format(f"{var}{ins[0]}") + f"  # {names[op]}")
        else:
            raise NotImplementedError(
                f"casadi operation {_op_name(ca, op)} in Function {fun.name()!r} has no "
                "translation in the numba back end; use backend='casadi'")
    for j in range(fun.n_out()):
        for k in range(fun.nnz_out(j)):
            if (j, k) not in written:
                lines.append(out_fmt[j].format(k) + " = 0.0")
    return lines


# The per-step model bodies are pasted into the loops as text (markers below, replaced at
# their indentation): the same code as numba's inline='always', without its IR copying,
# which took most of the compile time of ~1000-statement bodies.
_KERNELS = '''
@njit(cache=CACHE, error_model='numpy')
def rollout(x0, Xbar, Ubar, k, K, alphas, lo, hi, X, U, C):
    na = alphas.shape[0]
    T, m = Ubar.shape
    n = x0.shape[0]
    for a in range(na):
        for i in range(n):
            X[a, 0, i] = x0[i]
        for t in range(T):
            for i in range(m):
                s = Ubar[t, i] + alphas[a] * k[t, i]
                for j in range(n):
                    s += K[t, i, j] * (X[a, t, j] - Xbar[t, j])
                if s < lo[i]:
                    s = lo[i]
                elif s > hi[i]:
                    s = hi[i]
                U[a, t, i] = s
            #STEP
            #LRUN
        #LFIN


@njit(cache=CACHE, error_model='numpy')
def derivatives(X, U, A, B, lx, lu, lxx, lux, luu, lfx, lfxx):
    T = U.shape[0]
    for t in range(T):
        #DSTEP
    #DFIN
'''


def _paste(template, marker, lines):
    head, tail = template.split(marker, 1)
    indent = head[head.rindex("\n") + 1:]
    return head + ("\n" + indent).join(lines or ["pass"]) + tail


_IMPORTS = "import math\n\nimport numpy as np\nfrom numba import njit\n\n"


def _compile(ns):
    """Compile ``rollout``/``derivatives`` for the caller's only argument types (no call).

    All arguments are writable C-contiguous float64 arrays; the dimensions per argument are
    those of :class:`ilqg_ld._casadi.CasadiModel`'s numba path.
    """
    from numba import types
    from numba.core.errors import NumbaError

    def sig(*ndims):
        return tuple(types.Array(types.float64, nd, "C") for nd in ndims)

    try:
        ns["rollout"].compile(sig(1, 2, 2, 2, 3, 1, 1, 1, 3, 3, 2))
        ns["derivatives"].compile(sig(2, 2, 2, 2, 2, 2, 2, 2, 2, 1, 1))
    except NumbaError as e:
        # numba quotes the offending generated line, which carries its casadi op name
        detail = str(e).strip()
        ops = re.findall(r"# ('\w+' \(OP_\w+\))", detail)
        what = f"casadi operation {ops[-1]}" if ops else "casadi expressions"
        raise NotImplementedError(
            f"numba could not compile the translated {what}; use backend='casadi'. numba "
            "reported:\n" + "\n".join(detail.splitlines()[:40])) from e


def build_numba_kernels(ca, step, lrun, lfin, dstep, dfin):
    """Compile rollout and derivative kernels from expanded SX Functions.

    ``step(x, u) -> x_next``, ``lrun(x, u) -> l``, ``lfin(x) -> lf``, ``dstep(x, u) ->
    (vec A, vec B, lx, lu, vec lxx, vec lux, vec luu)`` (row-major vecs) and ``dfin(x) ->
    (lfx, vec lfxx)``. Returns ``(rollout, derivatives)`` numba functions; the derivative
    kernel writes into flat per-step rows, so the caller passes (T, n*n)-shaped arrays.

    The generated module is cached on disk (see :mod:`ilqg_ld._codegen`), so the
    compilation is a one-off per model rather than per process.
    """
    xu = ["X[a, t, {}]", "U[a, t, {}]"]
    xt = ["X[t, {}]", "U[t, {}]"]
    src = _KERNELS
    for marker, lines in [
            ("#STEP", _body(ca, step, "s", xu, ["X[a, t + 1, {}]"])),
            ("#LRUN", _body(ca, lrun, "r", xu, ["C[a, t]"])),
            ("#LFIN", _body(ca, lfin, "f", ["X[a, T, {}]"], ["C[a, T]"])),
            ("#DSTEP", _body(ca, dstep, "d", xt, ["A[t, {}]", "B[t, {}]", "lx[t, {}]",
                                                  "lu[t, {}]", "lxx[t, {}]", "lux[t, {}]",
                                                  "luu[t, {}]"])),
            ("#DFIN", _body(ca, dfin, "e", ["X[T, {}]"], ["lfx[{}]", "lfxx[{}]"]))]:
        src = _paste(src, marker, lines)
    if src in _CACHE:       # same model again (e.g. another bound): reuse the compiled code
        return _CACHE[src]
    ns = load_generated(_IMPORTS + src, "casadi_kernels")
    _compile(ns)
    out = (ns["rollout"], ns["derivatives"])
    if len(_CACHE) > 16:
        _CACHE.clear()
    _CACHE[src] = out
    return out


_CACHE: dict = {}
