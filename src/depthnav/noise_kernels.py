"""The compiled (numba) passes of :mod:`depthnav.noise`, one image at a time, releasing the GIL.

Every expression that reaches an output pixel is the one the module docstring of
:mod:`depthnav.noise` describes, evaluated in the same order and precision, so a change here
that only reorganises the work must leave each noisy image bit-identical (the tests compare it
with a plain-Python reference). Random draws come straight from the numpy Generator's bit
generator, or for a PCG64 (every generator of :mod:`depthnav.rng`) from the same PCG64 steps
computed in the pixel loop on its state; normals are numba's port of numpy's ziggurat (the one
``Generator.standard_normal`` runs inside numba, :func:`_ziggurat` and :func:`_normal_tail`),
inlined there, so they consume the same bits and return the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r
from numba.np.random.generator_core import next_double, next_uint64

_KI = ki_double.astype(np.int64)  # every threshold is below 2**53: the same comparisons, signed


@njit(cache=True, nogil=True)
def ray_norms(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover
    """(H, W) length of each pixel's ray (1, a[u], b[v]) for (W,) slopes ``a`` and (H,) ``b``."""
    out = np.empty((b.size, a.size))
    for v in range(b.size):
        for u in range(a.size):
            out[v, u] = math.sqrt(1.0 + a[u] * a[u] + b[v] * b[v])
    return out


_PCG64_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
"""numpy's PCG64 (PCG XSL RR 128/64): state = state * this + increment (mod 2**128), then the
output is the new state's halves xor-ed, rotated right by its top 6 bits."""


@intrinsic
def _pcg64_step(typingctx: Any, lo: Any, hi: Any, inc_lo: Any, inc_hi: Any) -> Any:  # pragma: no cover
    """(output, new lo, new hi): one PCG64 step of the 128-bit state (hi, lo), increment (inc_hi, inc_lo)."""
    sig = types.UniTuple(types.uint64, 3)(types.uint64, types.uint64, types.uint64, types.uint64)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        i64, i128 = ir.IntType(64), ir.IntType(128)

        def join(low: Any, high: Any) -> Any:
            return builder.or_(builder.zext(low, i128), builder.shl(builder.zext(high, i128), ir.Constant(i128, 64)))

        state = builder.add(builder.mul(join(args[0], args[1]), ir.Constant(i128, _PCG64_MULTIPLIER)), join(args[2], args[3]))
        low, high = builder.trunc(state, i64), builder.trunc(builder.lshr(state, ir.Constant(i128, 64)), i64)
        x, rot = builder.xor(high, low), builder.lshr(high, ir.Constant(i64, 58))
        out = builder.or_(builder.lshr(x, rot), builder.shl(x, builder.and_(builder.neg(rot), ir.Constant(i64, 63))))
        return context.make_tuple(builder, sig.return_type, [out, low, high])
    return sig, codegen


def _u64(src: Any, pos: Any) -> tuple[int, Any]:
    """(next 64 random bits, ``pos`` after): ``src`` is a numba bit generator (``pos`` unused),
    or a PCG64's (2,) uint64 increment (low, high) with ``pos`` its state (low, high), kept in
    registers, so the bits are the ones that PCG64's ``next_uint64`` would hand out."""
    raise NotImplementedError  # pragma: no cover (compiled only)


def _double(src: Any, pos: Any) -> tuple[float, Any]:
    """(next uniform double in [0, 1), ``pos`` after): as :func:`_u64`, ``next_double``'s."""
    raise NotImplementedError  # pragma: no cover (compiled only)


@overload(_u64)
def _u64_impl(src, pos):  # type: ignore[no-untyped-def]  # pragma: no cover  (numba matches the names only, untyped)
    if isinstance(src, types.Array):
        def from_pcg64(src, pos):  # type: ignore[no-untyped-def]
            out, lo, hi = _pcg64_step(pos[0], pos[1], src[0], src[1])
            return out, (lo, hi)
        return from_pcg64
    return lambda src, pos: (next_uint64(src), pos)


@overload(_double)
def _double_impl(src, pos):  # type: ignore[no-untyped-def]  # pragma: no cover
    if isinstance(src, types.Array):  # PCG64's next_double
        def from_pcg64(src, pos):  # type: ignore[no-untyped-def]
            out, lo, hi = _pcg64_step(pos[0], pos[1], src[0], src[1])
            return np.int64(out >> np.uint64(11)) * (1.0 / 9007199254740992.0), (lo, hi)
        return from_pcg64
    return lambda src, pos: (next_double(src), pos)


@njit(cache=True, nogil=True)
def _normal_tail(src: Any, pos: Any, idx: int, rabs: int, x: float) -> tuple[float, Any]:  # pragma: no cover
    """The ziggurat's rare slow path (its first try at (idx, rabs, x) was rejected)."""
    while True:
        if idx == 0:
            while True:
                d, pos = _double(src, pos)
                xx = -ziggurat_nor_inv_r * np.log1p(-d)
                d, pos = _double(src, pos)
                yy = -np.log1p(-d)
                if yy + yy > xx * xx:
                    return (-(ziggurat_nor_r + xx) if (rabs >> 8) & 1 else ziggurat_nor_r + xx), pos
        else:
            d, pos = _double(src, pos)
            if (fi_double[idx - 1] - fi_double[idx]) * d + fi_double[idx] < np.exp(-0.5 * x * x):
                return x, pos
        r, pos = _u64(src, pos)
        idx = np.int64(r & np.uint64(0xFF))
        q = np.int64(r >> np.uint64(8))
        rabs = (q >> 1) & 0x000FFFFFFFFFFFFF
        x = rabs * wi_double[idx]
        if q & 1:
            x = -x
        if rabs < _KI[idx]:
            return x, pos


@njit(cache=True, nogil=True, inline="always")
def _ziggurat(r: int) -> tuple[float, int, int, bool]:  # pragma: no cover
    """The ziggurat's first try on 64 random bits ``r``: (x, layer, |bits|, accepted). Callers
    run ``x, pos = _normal_tail(src, pos, layer, bits, x)`` when not accepted, so that one
    standard normal takes the number and the bits ``Generator.standard_normal()`` takes (this
    shape, rather than one function that returns early, compiles to the fast loop)."""
    idx = np.int64(r & np.uint64(0xFF))
    q = np.int64(r >> np.uint64(8))
    rabs = (q >> 1) & 0x000FFFFFFFFFFFFF
    return rabs * wi_double[idx] * (1.0 - 2.0 * (q & 1)), idx, rabs, rabs < _KI[idx]  # exactly +-x


@njit(cache=True, nogil=True)
def incidence(z: np.ndarray, a: np.ndarray, b: np.ndarray, rn: np.ndarray, out: np.ndarray,
              cap: float = 4.0) -> None:  # pragma: no cover
    """Fill ``out`` (H, W) with the incidence angles of the image ``z`` (H, W), radians, 0 where
    there is no normal; an angle whose cosine is below cos(``cap``) - 1e-6 reads ``cap`` instead
    (it is surely above the cap, so capping gives the same; the default caps nothing).

    The normal is the cross product of the back-projected points' central differences along the
    row and the column (one-sided where a neighbour is missing); ``a`` (W,), ``b`` (H,) are the
    ray slopes and ``rn`` (H, W) :func:`ray_norms`.
    """
    h, w = z.shape
    zp = np.full((h + 2, w + 2), np.nan)  # no return beyond the border: no neighbour there
    zp[1:-1, 1:-1] = z
    ap, bp = np.zeros(w + 2), np.zeros(h + 2)
    ap[1:-1] = a[:w]  # an image smaller than the camera's uses its first rows and columns
    bp[1:-1] = b[:h]
    _cosines(zp, ap, bp, rn, out)
    below = math.cos(cap) - 1e-6 if cap < math.pi / 2 else -1.0
    for v in range(h):
        for u in range(w):
            c = out[v, u]
            out[v, u] = (cap if c < below else math.acos(c)) if math.isfinite(c) else 0.0


@njit(cache=True, nogil=True, error_model="numpy")  # lanes with no normal may divide by 0
def _cosines(zp: np.ndarray, ap: np.ndarray, bp: np.ndarray, rn: np.ndarray,
             out: np.ndarray) -> None:  # pragma: no cover
    """cos(incidence) of the NaN-padded image ``zp`` (H + 2, W + 2) into ``out`` (H, W), NaN where
    no normal; ``ap`` (W + 2,), ``bp`` (H + 2,) are the padded ray slopes. Branch-free on shifted
    row views, so it compiles to vector code; each value is the one-pixel-at-a-time rule's."""
    h, w = out.shape
    al, ac, ar = ap[0:w], ap[1:w + 1], ap[2:w + 2]
    for v in range(h):
        zl, zc, zr = zp[v + 1, 0:w], zp[v + 1, 1:w + 1], zp[v + 1, 2:w + 2]
        zu, zd, rv, o = zp[v, 1:w + 1], zp[v + 2, 1:w + 1], rn[v], out[v]
        bu, bc, bd = bp[v], bp[v + 1], bp[v + 2]
        for j in range(w):
            fa, fb = abs(zr[j]) < math.inf, abs(zl[j]) < math.inf  # neighbours right, left return
            ga, gb = abs(zd[j]) < math.inf, abs(zu[j]) < math.inf  # below, above
            s = 0.5 if fa & fb else 1.0 if fa | fb else math.nan
            p1, p0 = zr[j] if fa else zc[j], zl[j] if fb else zc[j]
            a1, a0 = ar[j] if fa else ac[j], al[j] if fb else ac[j]
            x1, y1, z1 = s * (p1 - p0), s * (p1 * a1 - p0 * a0), s * (p1 * bc - p0 * bc)
            t = 0.5 if ga & gb else 1.0 if ga | gb else math.nan
            q1, q0 = zd[j] if ga else zc[j], zu[j] if gb else zc[j]
            b1, b0 = bd if ga else bc, bu if gb else bc
            x2, y2, z2 = t * (q1 - q0), t * (q1 * ac[j] - q0 * ac[j]), t * (q1 * b1 - q0 * b0)
            nx, ny, nz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
            norm = math.sqrt(nx * nx + ny * ny + nz * nz) * rv[j]
            c = abs(nx + ny * ac[j] + nz * bc) / norm
            c = c if c < 1.0 else 1.0
            o[j] = c if (norm > 0.0) & (norm < math.inf) & (abs(zc[j]) < math.inf) else math.nan


@njit(cache=True, nogil=True, inline="always")
def _lateral_sigma(lateral: float, base: float, angle: float, th: float) -> float:  # pragma: no cover
    """sigma_L (pixels) at capped incidence ``th`` radians."""
    return lateral * (base + angle * th / (math.pi / 2 - th))


@njit(cache=True, nogil=True, error_model="numpy")  # unused lanes may divide by 0
def sigmas(clean: np.ndarray, p: np.ndarray, theta: np.ndarray, sig_z: np.ndarray) -> None:  # pragma: no cover
    """Per pixel of ``clean`` (H, W) metres with incidence ``theta`` (H, W) radians: overwrite
    ``theta`` with the lateral sigma (pixels) and fill ``sig_z`` (H, W) with the axial sigma
    (metres) of a return read from that pixel. Elementwise, so it compiles to vector code."""
    h, w = clean.shape
    lateral, lat_base, lat_angle, axial = p[0], p[1], p[2], p[3]
    ax_base, ax_quad, ax_offset, ax_angle, max_inc = p[4], p[5], p[6], p[7], p[8]
    for v in range(h):
        for u in range(w):
            z, th = clean[v, u], min(theta[v, u], max_inc)
            steep = th / (math.pi / 2 - th)
            sig_z[v, u] = axial * (ax_base + ax_quad * (z - ax_offset) ** 2 + ax_angle / math.sqrt(max(z, 1e-3)) * steep * steep)
            theta[v, u] = _lateral_sigma(lateral, lat_base, lat_angle, th)


@njit(cache=True, nogil=True)
def displace(clean: np.ndarray, sig_l: np.ndarray, sig_z: np.ndarray, lateral: float, axial: float,
             src: Any, pos: Any, out: np.ndarray) -> Any:  # pragma: no cover
    """Terms 1-2 (lateral, axial) of ``clean`` (H, W) metres into ``out`` (H, W), raster order,
    with :func:`sigmas`' ``sig_l`` and ``sig_z`` (H, W), drawing from ``src`` at ``pos`` (see
    :func:`_u64`; returns ``pos`` after)."""
    h, w = clean.shape
    for v in range(h):
        for u in range(w):
            sv, su = v, u
            if lateral > 0.0:
                r, pos = _u64(src, pos)
                n1, idx, rabs, ok = _ziggurat(r)
                if not ok:
                    n1, pos = _normal_tail(src, pos, idx, rabs, n1)
                r, pos = _u64(src, pos)
                n2, idx, rabs, ok = _ziggurat(r)
                if not ok:
                    n2, pos = _normal_tail(src, pos, idx, rabs, n2)
                sigma = sig_l[v, u]
                sv = min(max(v + int(round(n1 * sigma)), 0), h - 1)
                su = min(max(u + int(round(n2 * sigma)), 0), w - 1)
            z = clean[sv, su]
            if math.isfinite(z) and axial > 0.0:
                r, pos = _u64(src, pos)
                n3, idx, rabs, ok = _ziggurat(r)
                if not ok:
                    n3, pos = _normal_tail(src, pos, idx, rabs, n3)
                z += n3 * sig_z[sv, su]
            out[v, u] = z
    return pos


@njit(cache=True, nogil=True, error_model="numpy")  # unused lanes may divide by 0
def quantise(out: np.ndarray, bf: float, step: float) -> None:  # pragma: no cover
    """Term 3 in place on ``out`` (H, W) metres: z = b f / d, d rounded to ``step`` pixels
    (``bf`` = b f, pixels x metres). Elementwise, so it compiles to vector code."""
    h, w = out.shape
    for v in range(h):
        for u in range(w):
            z = out[v, u]
            q = bf / (max(round(bf / z / step), 1.0) * step)
            out[v, u] = q if math.isfinite(z) and z > 0.0 else z


@njit(cache=True, nogil=True)
def shadow(edges: np.ndarray, out: np.ndarray, bf: float, scale: float, left: bool,
           jump: float) -> None:  # pragma: no cover
    """Term 4: blank ``out`` (H, W) on the background beside each horizontal edge of ``edges``
    (H, W, metres), over ``scale`` b f (1/z_near - 1/z_far) pixels on the ``left`` side or the right."""
    h, w = edges.shape
    for v in range(h):
        for k in range(w - 1):
            u, n = (w - 1 - k, w - 2 - k) if left else (k, k + 1)  # near at u, the background at n
            near, far = edges[v, u], edges[v, n]
            if not (math.isfinite(near) and math.isfinite(far)) or far - near <= jump:
                continue
            width = int(math.ceil(scale * bf * (1.0 / near - 1.0 / far)))
            for j in range(1, width + 1):
                c = u - j if left else u + j
                if c < 0 or c >= w:
                    break
                if edges[v, c] > near + jump:
                    out[v, c] = math.nan


@njit(cache=True, nogil=True, inline="always")
def _further(n: float, z: float, best: float, other: float) -> tuple[float, float]:  # pragma: no cover
    """(best, other) after looking at neighbour depth ``n`` of depth ``z``: ``n`` when it returns
    and differs by more than ``best``."""
    d = abs(n - z)
    take = (abs(n) < math.inf) & (d > best)
    return (d if take else best), (n if take else other)


@njit(cache=True, nogil=True, error_model="numpy")
def _partners(edges: np.ndarray, jump: float, other: np.ndarray) -> None:  # pragma: no cover
    """Fill ``other`` (H, W) with the depth of each pixel's 4-neighbour in ``edges`` (H, W,
    metres) that differs from it by most, and by more than ``jump`` (the first of up, down, left,
    right on ties); NaN where none. Branch-free on shifted row views, so it compiles to vector code."""
    h, w = edges.shape
    ep = np.full((h + 2, w + 2), np.nan)  # no neighbour beyond the border
    ep[1:-1, 1:-1] = edges
    for v in range(h):
        zc, zu, zd = ep[v + 1, 1:w + 1], ep[v, 1:w + 1], ep[v + 2, 1:w + 1]
        zl, zr = ep[v + 1, 0:w], ep[v + 1, 2:w + 2]
        o = other[v]
        for j in range(w):
            z = zc[j]
            best, far = _further(zu[j], z, jump, math.nan)
            best, far = _further(zd[j], z, best, far)
            best, far = _further(zl[j], z, best, far)
            o[j] = _further(zr[j], z, best, far)[1]


@njit(cache=True, nogil=True)
def flying(edges: np.ndarray, out: np.ndarray, rate: float, jump: float, src: Any, pos: Any,
           other: np.ndarray) -> Any:  # pragma: no cover
    """Term 5: each edge pixel of ``edges`` (H, W, metres) still returning in ``out`` (H, W) reads,
    with probability ``rate``, a uniform mix of its depth and its most distant 4-neighbour's;
    draws from ``src`` at ``pos`` as :func:`displace`. ``other`` (H, W) is scratch."""
    h, w = edges.shape
    _partners(edges, jump, other)
    for v in range(h):
        for u in range(w):
            if math.isfinite(other[v, u]) and math.isfinite(out[v, u]):
                d, pos = _double(src, pos)
                if d < rate:
                    d, pos = _double(src, pos)
                    z = edges[v, u]
                    out[v, u] = z + d * (other[v, u] - z)
    return pos


@njit(cache=True, nogil=True)
def sensor(clean: np.ndarray, a: np.ndarray, b: np.ndarray, rn: np.ndarray, p: np.ndarray, src: Any,
           pos: Any, work: np.ndarray) -> Any:  # pragma: no cover
    """Terms 1-5 of :mod:`depthnav.noise` on ``clean`` (H, W) metres into ``work[0]``, the (H, W)
    result before the sensor's range and the holes, drawing from ``src`` at ``pos`` (a bit
    generator, or a PCG64's increment and state: see :func:`_u64`); returns ``pos`` after.

    ``a`` (W,), ``b`` (H,) are the ray slopes, ``rn`` (H, W) :func:`ray_norms`, ``work`` (4, H, W)
    float64 scratch; ``p`` holds (lateral, lateral_base, lateral_angle, axial, axial_base,
    axial_quadratic, axial_offset, axial_angle, max_incidence, b f, disparity step px, shadow,
    shadow on the left, edge_jump, flying_rate)."""
    out, theta, sig_z, edges = work[0], work[1], work[2], work[3]
    if p[0] > 0.0 or p[3] > 0.0:
        incidence(clean, a, b, rn, theta, p[8])  # capped at max_incidence: acos only below it
        sigmas(clean, p, theta, sig_z)
        pos = displace(clean, theta, sig_z, p[0], p[3], src, pos, out)
    else:
        out[:] = clean
    if p[10] > 0.0:
        quantise(out, p[9], p[10])
    if p[11] > 0.0 or p[14] > 0.0:
        edges[:] = out
        if p[11] > 0.0:
            shadow(edges, out, p[9], p[11], p[12] > 0.5, p[13])
        if p[14] > 0.0:
            pos = flying(edges, out, p[14], p[13], src, pos, theta)  # theta's plane is free again
    return pos


@njit(cache=True, nogil=True)
def finish(noisy: np.ndarray, near: float, far: float, centres: np.ndarray, r: int) -> np.ndarray:  # pragma: no cover
    """Terms 7 and 6: (H, W) float32 of ``noisy`` (H, W) metres with NaN outside [near, far] and
    over the (2 r + 1)-square holes around the flat pixel indices ``centres`` (K,)."""
    h, w = noisy.shape
    out = np.empty((h, w), dtype=np.float32)
    for v in range(h):
        for u in range(w):
            z = noisy[v, u]
            out[v, u] = z if z >= near and z <= far else math.nan
    for c in centres:
        v, u = c // w, c % w
        for vv in range(max(v - r, 0), min(v + r + 1, h)):
            for uu in range(max(u - r, 0), min(u + r + 1, w)):
                out[vv, uu] = math.nan
    return out

