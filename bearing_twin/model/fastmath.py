"""
Elementary functions and LLVM intrinsics the compiler can vectorise (numba, nopython).

The element loop of :mod:`.kernel` evaluates all rolling elements in one loop that LLVM
compiles to SIMD code. It can do so only if the loop body holds nothing but arithmetic,
selects, sqrt and fabs: the libm exp and log are scalar calls (numba has no SVML here) and a
branch around a call stops it too. :func:`exp`, :func:`log` and :func:`root18` are
plain-arithmetic versions, accurate to about 1 ulp. The intrinsics reinterpret bits, inline a
function into its callers, set its vector width, give it a buffer on the stack, read an
array's first values as a tuple (:func:`leading_values`), or move a few doubles as one
vector (:func:`move_lanes`).

Nothing here knows about bearings; :mod:`.laws` and :mod:`.kernel` use it.
"""

from __future__ import annotations

import math

from llvmlite import ir as llvm_ir
import numba as nb
from numba.core import cgutils, types
from numba.extending import intrinsic

from . import cache

cache.install()  # before the first compiled function of the model (cache.py)

from . import vectorizer  # noqa: E402 - after the cache's locators

vectorizer.install()  # before the first compile (vectorizer.py)
scalar_loops = vectorizer.scalar_loops


# fastmath without 'nnan'/'ninf': the divergence check relies on NaN and inf propagating.
JIT = {'cache': True, 'error_model': 'numpy',
       'fastmath': {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}}
"""numba options of the model's compiled functions."""

# exp, log and root18 are compiled without 'reassoc', so that their rounding steps are
# kept as written.
JIT_EXACT = {'cache': True, 'error_model': 'numpy', 'fastmath': {'nsz', 'arcp', 'contract'}}
"""numba options of the elementary functions."""


@intrinsic
def bits_of(typingctx, x):
    """Reinterpret the bits of a float64 as an int64 (IEEE 754 pattern; free)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def float_of(typingctx, b):
    """Reinterpret the bits of an int64 as a float64 (IEEE 754 pattern; free)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())
    return types.float64(types.int64), codegen


_LN2_HI = 6.93147180369123816490e-01  # ln 2 = _LN2_HI + _LN2_LO; k _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
_LOG2_E = 1.4426950408889634
_SHIFT = 6755399441055744.0           # 1.5 2^52: x + _SHIFT rounds x to an integer in the low bits
_SQRT_HALF_BITS = 0x3FE6A09E667F3BCD  # bits of sqrt(1/2)
_EXPONENT = -(1 << 52)                 # 0xFFF0000000000000: sign and exponent bits
# fdlibm e_log.c: log(1 + f) = 2 atanh(s), s = f / (2 + f), minimax in s^2 (error < 2^-58.45).
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01


@nb.njit(**JIT_EXACT)
def exp(x):
    """
    Return e^x within 2 ulp for -708 <= x <= 709 (x clamped to that range; NaN stays NaN).

    x = k ln 2 + r with |r| <= ln 2 / 2; e^r by its Taylor series to r^13 (truncation below
    4e-18); 2^k put straight into the exponent bits.
    """
    x = -708.0 if x < -708.0 else x
    x = 709.0 if x > 709.0 else x
    t = x * _LOG2_E + _SHIFT
    k = t - _SHIFT
    r = (x - k * _LN2_HI) - k * _LN2_LO
    # Estrin's scheme: the same polynomial as Horner's, but a chain of about 5 dependent
    # operations instead of 13, which the processor overlaps better.
    r2 = r * r
    r4 = r2 * r2
    p = ((1.0 + r) + (1.0 / 2 + r * (1.0 / 6)) * r2
         + ((1.0 / 24 + r * (1.0 / 120)) + (1.0 / 720 + r * (1.0 / 5040)) * r2) * r4
         + (((1.0 / 40320 + r * (1.0 / 362880)) + (1.0 / 3628800 + r * (1.0 / 39916800)) * r2)
            + (1.0 / 479001600 + r * (1.0 / 6227020800)) * r4) * (r4 * r4))
    two_k = float_of((bits_of(t) - bits_of(_SHIFT) + 1023) << 52)
    return p * two_k


@nb.njit(**JIT_EXACT)
def log(x):
    """
    Return ln x within 1 ulp for a normal x > 0 (x >= 2.2e-308).

    A subnormal x gives about -709 in place of its own logarithm (-709 to -744); a zero,
    negative or non-finite x gives a finite value, to be discarded by the caller. For a
    contact deflection below 1e-308 m either is immaterial (a force below 1e-15 N), and not
    rescaling subnormals keeps the dependency chain short.
    """
    b = bits_of(x)
    # x = z 2^k with sqrt(1/2) <= z < sqrt(2), by integer arithmetic on the bits (as in musl).
    t = b - _SQRT_HALF_BITS
    k = float(t >> 52)
    z = float_of(b - (t & _EXPONENT))
    f = z - 1.0
    s = f / (2.0 + f)
    w = s * s
    w2 = w * w
    w4 = w2 * w2
    R = w * ((_LG1 + w * _LG2) + (_LG3 + w * _LG4) * w2 + ((_LG5 + w * _LG6) + w2 * _LG7) * w4)
    hfsq = 0.5 * f * f
    return k * _LN2_HI - ((hfsq - (s * (hfsq + R) + k * _LN2_LO)) - f)


# x^(1/18), the power of the roller law n = 10/9, without a log, an exp or a division.
# An estimate u of x^(-1/18) (error below 2e-5) comes from two short polynomials: y = -log2(x)/18
# from the exponent and a polynomial in the reduced mantissa, u = 2^y from the exponent bits
# and a polynomial in the fraction. Then q0 = x u^17 and e = q0 u - 1 = x u^18 - 1 (one fused
# operation, |e| < 4e-4), and x^(1/18) = q0 (1 + e)^(-17/18) exactly, whatever u: the error of u
# cancels, the rounding of q0 enters divided by 18, and the binomial series in e to e^4 leaves
# below 1e-18. The coefficients of the estimate need no precision of their own.
_R18_L1 = -0.08012816966  # -log2(1 + f)/18 ~ f (L1 + L2 f + L3 f^2 + L4 f^3), |f| < 0.42
_R18_L2 = 0.04026110263
_R18_L3 = -0.02834351318
_R18_L4 = 0.01792353282
_R18_E1 = 0.6931367339    # 2^g ~ 1 + g (E1 + E2 g + E3 g^2 + E4 g^3), |g| <= 1/2
_R18_E2 = 0.2402253010
_R18_E3 = 0.05583828295
_R18_E4 = 0.009656710289
_R18_C1 = -17.0 / 18.0                # (1 + e)^(-17/18) - 1 = C1 e + C2 e^2 + C3 e^3 + C4 e^4
_R18_C2 = 595.0 / 648.0
_R18_C3 = -31535.0 / 34992.0
_R18_C4 = 2238985.0 / 2519424.0
_EIGHTEENTH_HI = 1.0 / 18.0           # 1/18 = _EIGHTEENTH_HI + _EIGHTEENTH_LO
_EIGHTEENTH_LO = 3.0839528461809902e-18
_SHIFT_OF_ROOT = -18.0 * math.log(2.0)  # x^da = 1 + da ln x, ln x = -18 ln 2 y (y above)


@nb.njit(**JIT_EXACT)
def root18(x, da):
    """
    Return x^(1/18 + da) within 1 ulp for a normal x > 0 and |da| < 1e-12.

    The power of the roller law: n = 10/9 rounds to a double that makes (n - 1)/2 exceed 1/18
    by da = 2.5e-17, and x^da = 1 + da ln x is applied to first order (a relative 7e-16 at
    x = 1e-12), so that the result is x^((n - 1)/2) for the n given. The same limits as
    :func:`log`: a subnormal x gives a value below 2^(-1022/18), a zero, negative or
    non-finite x a finite value or NaN, to be discarded by the caller.
    """
    b = bits_of(x)
    # x = z 2^k with sqrt(1/2) <= z < sqrt(2) (as in log); y = -log2(x)/18 to about 1e-5.
    t = b - _SQRT_HALF_BITS
    k = float(t >> 52)
    f = float_of(b - (t & _EXPONENT)) - 1.0
    f2 = f * f
    y = k * (-1.0 / 18.0) + f * ((_R18_L1 + _R18_L2 * f) + (_R18_L3 + _R18_L4 * f) * f2)
    # u = 2^y = 2^j 2^g with j = round(y), as in exp.
    s = y + _SHIFT
    j = s - _SHIFT
    g = y - j
    g2 = g * g
    two_j = float_of((bits_of(s) - bits_of(_SHIFT) + 1023) << 52)
    u = (1.0 + g * ((_R18_E1 + _R18_E2 * g) + (_R18_E3 + _R18_E4 * g) * g2)) * two_j
    u2 = u * u
    u4 = u2 * u2
    u8 = u4 * u4
    q0 = (x * u) * (u8 * u8)  # x u^17
    e = q0 * u - 1.0          # one fused multiply-add: x u^18 - 1 with its rounding of q0
    e2 = e * e
    c = e * ((_R18_C1 + _R18_C2 * e) + (_R18_C3 + _R18_C4 * e) * e2) + (_SHIFT_OF_ROOT * da) * y
    return q0 + q0 * c


@nb.njit(**JIT_EXACT)
def root18_excess(n):
    """Return (n - 1)/2 - 1/18, the da of :func:`root18` (exact for n near 10/9)."""
    return (0.5 * (n - 1.0) - _EIGHTEENTH_HI) - _EIGHTEENTH_LO


@intrinsic
def inline_into_callers(typingctx):
    """
    Make LLVM inline the calling function into every compiled function that calls it.

    numba links each compiled function's callees into its own module as weak
    (``linkonce_odr``) definitions, and its JIT binds a call to a function left out of line
    to the FIRST definition loaded in the process. The copies are optimised again in each
    module (with 'reassoc'), so they need not round alike: with the element passes out of
    line, a process that compiled the kernel ran the callee's own copy and a process that
    loaded the kernel from numba's cache ran its caller's copy, and their states differed
    by 6e-11 relative after 0.05 s of the 6304, so that a replay in another process than
    the live run's could take other automatic steps. Inlined, each compiled entry point runs
    only its own code, the same whether it was compiled or loaded.
    """
    def codegen(context, builder, signature, args):
        builder.function.attributes.add('alwaysinline')
        return context.get_dummy_value()
    return types.none(), codegen


@intrinsic
def runtime(typingctx, x):
    """
    Return ``x`` typed as a run-time value: a literal constant's plain type (free).

    numba compiles a function once per literal constant its callers pass (``True``,
    ``LAW_BALL``, ...). A flag passed through ``runtime`` gives one compiled version for every
    value. In a function inlined by LLVM (:func:`inline_into_callers`) the caller's constant
    still reaches the body, and LLVM removes the branches it decides before it vectorises.
    """
    plain = types.unliteral(x)

    def codegen(context, builder, signature, args):
        return context.cast(builder, args[0], signature.args[0], signature.return_type)
    return plain(x), codegen


@intrinsic(prefer_literal=True)
def prefer_wide_vectors(typingctx, wide):
    """
    Let LLVM use 512-bit vectors in the calling function if ``wide`` is literally True.

    The target prefers 256 bits; this function attribute overrides it. The attributes of the
    function a loop ends up in decide its width, so the integrator that inlines the wide
    element pass sets it (measured on an AVX-512 machine: the same time as with the
    attribute on the element pass alone, 0.996; docs/performance.md).
    """
    if not isinstance(wide, types.BooleanLiteral):
        return None  # a typing error: a run-time flag would silently keep 256-bit vectors
    on = wide.literal_value

    def codegen(context, builder, signature, args):
        if on:
            # A string attribute, which llvmlite's checked add() does not know.
            set.add(builder.function.attributes, '"prefer-vector-width"="512"')
        return context.get_dummy_value()
    return types.none(wide), codegen


@intrinsic(prefer_literal=True)
def stack_doubles(typingctx, n):
    """Pointer to ``n`` (a literal int) float64 on the stack of the calling function."""
    if not isinstance(n, types.IntegerLiteral):
        return None
    size = n.literal_value

    def codegen(context, builder, signature, args):
        return cgutils.alloca_once(builder, llvm_ir.DoubleType(), size=size)
    return types.CPointer(types.float64)(n), codegen


@intrinsic(prefer_literal=True)
def leading_values(typingctx, arr, n):
    """
    Return the first ``n`` (a literal int) values of a float64 array as a tuple, unchecked.

    Plain loads at constant offsets, which LLVM keeps in registers; numba's ``to_fixed_tuple``
    checks the array's size at run time, which cost 0.45 us per element pass here.
    The caller guarantees that the array has ``n`` values at least.
    """
    if not isinstance(n, types.IntegerLiteral) or arr.dtype != types.float64:
        return None
    size = n.literal_value
    tup = types.UniTuple(types.float64, size)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        values = [builder.load(cgutils.gep_inbounds(builder, data, k)) for k in range(size)]
        return context.make_tuple(builder, tup, values)
    return tup(arr, n), codegen


@intrinsic(prefer_literal=True)
def move_lanes(typingctx, dst, i, src, j, n):
    """
    Copy ``n`` (a literal int) float64 from src's flat index j to dst's flat index i.

    One vector load and one vector store (a copy loop of a few doubles between numba arrays
    compiles to scalar moves, at 2.3 ns per 4 doubles here against 0.8 ns). Only for
    C-contiguous float64 arrays and integer indices (else no match); the ranges are not
    checked: the caller guarantees them.
    """
    if (not isinstance(n, types.IntegerLiteral) or not isinstance(dst, types.Array)
            or not isinstance(src, types.Array) or dst.dtype != types.float64
            or src.dtype != types.float64 or dst.layout != 'C' or src.layout != 'C'
            or not isinstance(i, types.Integer) or not isinstance(j, types.Integer)):
        return None
    vty = llvm_ir.VectorType(llvm_ir.DoubleType(), n.literal_value)

    def codegen(context, builder, signature, args):
        d = context.make_array(signature.args[0])(context, builder, args[0]).data
        s = context.make_array(signature.args[2])(context, builder, args[2]).data
        from_ = builder.bitcast(cgutils.gep_inbounds(builder, s, args[3]), vty.as_pointer())
        to = builder.bitcast(cgutils.gep_inbounds(builder, d, args[1]), vty.as_pointer())
        builder.store(builder.load(from_, align=8), to, align=8)
        return context.get_dummy_value()
    return types.void(dst, i, src, j, n), codegen
