"""Compiled loops behind :class:`~msviper_gym.tree.DecisionTree`.

Each kernel is written once as plain Python and compiled with ``numba.njit(cache=True)`` when
numba imports; without numba the same functions run as Python (slow, but identical results).
The kernels trust their arguments: callers pass only validated trees (child ids in range, no
cycles) and native float32/float64 observation arrays, so compilation never meets an odd dtype and
the loops never read out of bounds.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

try:  # pragma: no branch - numba is a dependency; the fallback exists for broken installs
    import numba as _numba
    from llvmlite import ir as _ir
    from numba.core import cgutils as _cgutils
    from numba.extending import intrinsic as _intrinsic

    def _jit(fn: F) -> F:
        return _numba.njit(cache=True, nogil=True)(fn)  # type: ignore[no-any-return]

    def _prefetch_codegen(locality: int) -> Callable[..., Any]:
        """Code for LLVM's ``llvm.prefetch`` (a read) of the line of ``arr[i, j]``."""

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = _cgutils.get_item_pointer(
                context, builder, aryty, ary, [args[1], args[2]], wraparound=False
            )
            i8p = _ir.IntType(8).as_pointer()
            i32 = _ir.IntType(32)
            fnty = _ir.FunctionType(_ir.VoidType(), [i8p, i32, i32, i32])
            fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p], fnty)
            # read, the given temporal locality, data cache
            builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(locality), i32(1)])
            return context.get_dummy_value()

        return codegen

    @_intrinsic
    def _prefetch(typingctx, arr, i, j):  # type: ignore[no-untyped-def]
        """Hint the CPU to load the cache line of ``arr[i, j]`` into every cache level."""
        return _numba.types.void(arr, i, j), _prefetch_codegen(3)

    @_intrinsic
    def _prefetch_l2(typingctx, arr, i, j):  # type: ignore[no-untyped-def]
        """Hint the CPU to load the cache line of ``arr[i, j]`` into the L2 cache (not L1)."""
        return _numba.types.void(arr, i, j), _prefetch_codegen(2)

    HAVE_NUMBA = True
except Exception:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def _jit(fn: F) -> F:
        return fn

    def _prefetch(arr: Any, i: int, j: int) -> None:
        return None

    _prefetch_l2 = _prefetch


__all__ = [
    "CHECK_CHUNK_BYTES",
    "HAVE_NUMBA",
    "LOCKSTEP_BLOCK",
    "MAX_AHEAD_PER_STEP",
    "any_nonfinite",
    "any_nonfinite_words",
    "apply_rows",
    "as_words",
    "boxes",
    "check_chunk_rows",
    "check_route_rows",
    "fill_paths",
    "first_nonfinite",
    "first_nonfinite_rows",
    "preorder",
    "route",
    "route_ahead",
    "route_rows",
]

#: Rows routed together by :func:`route_rows`.
LOCKSTEP_BLOCK = 128

#: The most cache lines of the next chunk :func:`check_route_rows` prefetches per routing step
#: (measured on float32 and float64 rows of 213 features: at about 1-2 lines a step routing and
#: prefetching overlap; at 3-4, float64, the prefetches held the routing back).
MAX_AHEAD_PER_STEP = 2


def _apply_rows_py(X, feature, threshold, left, right, action, want_action, out):  # type: ignore[no-untyped-def]
    """Route every row of ``X`` to its leaf; write the leaf id (or its action) into ``out``.

    A row goes left at node ``i`` when ``float32(X[row, feature[i]]) <= threshold[i]``, exactly as
    scikit-learn compares. Returns ``-1``, or the first row that met a NaN on its path (``out``
    is then incomplete).
    """
    n = X.shape[0]
    for r in range(n):
        node = 0
        while left[node] != -1:
            v = np.float32(X[r, feature[node]])
            if v <= threshold[node]:
                node = left[node]
            elif v > threshold[node]:
                node = right[node]
            else:
                return r
        if want_action:
            out[r] = action[node]
        else:
            out[r] = node
    return -1


def _any_nonfinite_py(bits, exponent):  # type: ignore[no-untyped-def]
    """Whether some value of ``bits`` is NaN or an infinity.

    ``bits`` is a 1-D view of float data as unsigned integers of the same width (``uint32``
    for float32, ``uint64`` for float64) and ``exponent`` the mask of the exponent bits: a value
    is NaN or infinite exactly when all of them are set. The loop is an integer ``max`` over
    ``bits & exponent``, which the compiler turns into wide vector instructions (no float
    comparison, no order of float operations to keep), so the check runs at memory speed.
    """
    top = exponent ^ exponent
    for i in range(bits.shape[0]):
        top = max(top, bits[i] & exponent)
    return top == exponent


def _any_nonfinite_words_py(words, mask, low):  # type: ignore[no-untyped-def]
    """Whether some value packed in the ``uint64`` ``words`` is NaN or an infinity.

    ``words`` is float data viewed 8 bytes at a time (one float64 or two float32 values per
    word), ``mask`` the exponent bits of each value in a word and ``low`` the lowest exponent
    bit of each (:data:`_WORD_MASKS`). ``(word & mask) + low`` carries into a value's top bit
    exactly when all its exponent bits are set, and never into the next value, so an OR over
    the words followed by one test of the top bits answers for every value. The loop runs in
    64-bit lanes whatever the float width: numba computes on unsigned integers at 64 bits, and a
    ``max`` over 32-bit values (:func:`any_nonfinite`) is widened and runs at half the speed.
    """
    acc = mask ^ mask
    for i in range(words.shape[0]):
        acc |= (words[i] & mask) + low
    return (acc & (mask + low)) != (mask ^ mask)


def _first_nonfinite_rows_py(bits, exponent, start, stop):  # type: ignore[no-untyped-def]
    """The first row in ``[start, stop)`` of the 2-D ``bits`` holding NaN or an infinity, or
    ``-1``; ``bits``/``exponent`` as for :func:`any_nonfinite` (any memory layout)."""
    m = bits.shape[1]
    for r in range(start, stop):
        top = exponent ^ exponent
        for j in range(m):
            top = max(top, bits[r, j] & exponent)
        if top == exponent:
            return r
    return -1


def _route_rows_py(
    X, kfeat, threshold, kchild, inner, feature, left, right, action, want_action, out
):  # type: ignore[no-untyped-def]
    """Route rows in blocks that move down the tree together; same results as ``apply_rows``.

    Observations are wide (213 float64 values are 27 cache lines) and a row reads a handful of
    them at places that depend on earlier comparisons, so a row-by-row walk waits on one cache
    miss after another. Here a block of rows advances one level per pass, with no branch on the
    comparison (``kchild[2 * node + (float32(x) > threshold[node])]``), and as soon as a row's
    next node is known the line holding its next feature is prefetched; the root's line of the
    next block is prefetched too. Rows drop out of the pass when they reach a leaf (``inner`` is 0
    there). A block whose paths met a NaN is redone by ``apply_rows``, which reports the first
    such row. Returns ``-1`` or that row. The root must not be a leaf.

    ``kfeat``, ``kchild`` and ``inner`` are ``uint64`` and the pass indexes with unsigned
    integers only: numba wraps a negative signed index around (a compare and a select at every
    array access), which an unsigned one cannot be, and that bookkeeping was half the pass.
    """
    return route_ahead(X, kfeat, threshold, kchild, inner, feature, left, right, action,
                       want_action, out, X, 0, 0, 0)[0]


def _route_ahead_py(
    X, kfeat, threshold, kchild, inner, feature, left, right, action, want_action, out,
    ahead, a0, a1, per,
):  # type: ignore[no-untyped-def]
    """:func:`route_rows`, also prefetching rows ``a0 .. a1 - 1`` of ``ahead`` into the L2
    cache, ``per`` lines at each routing step (while any are left).

    Routing waits on the cache, not on memory; the prefetches keep memory busy meanwhile with
    the rows that :func:`check_route_rows` checks next. Returns ``(row, steps)``: ``row`` as
    :func:`route_rows` returns it, ``steps`` the routing steps taken (rows times levels).
    """
    n = X.shape[0]
    n_cols = ahead.shape[1]
    line = np.uint64(64 // ahead.itemsize)  # values per cache line
    pr = a0
    pc = np.uint64(0)
    node = np.zeros(LOCKSTEP_BLOCK, dtype=np.uint64)
    active = np.zeros(LOCKSTEP_BLOCK, dtype=np.uint64)
    zero = np.uint64(0)
    one = np.uint64(1)
    two = np.uint64(2)
    f0 = kfeat[0]
    steps = 0
    for s in range(0, n, LOCKSTEP_BLOCK):
        m = min(LOCKSTEP_BLOCK, n - s)
        block = X[s : s + m]
        for r in range(s + LOCKSTEP_BLOCK, min(s + 2 * LOCKSTEP_BLOCK, n)):
            _prefetch(X, r, f0)
        for k in range(m):
            node[k] = zero
            active[k] = np.uint64(k)
        count = np.uint64(m)
        bad = False
        while count > zero:
            kept = zero
            q = zero
            while q < count:
                k = active[q]
                nd = node[k]
                v = np.float32(block[k, kfeat[nd]])
                bad |= v != v
                nxt = kchild[two * nd + (one if v > threshold[nd] else zero)]
                node[k] = nxt
                _prefetch(block, k, kfeat[nxt])
                for _ in range(per):
                    if pr < a1:
                        _prefetch_l2(ahead, pr, pc)
                        pc += line
                        if pc >= n_cols:
                            pc = zero
                            pr += 1
                active[kept] = k
                kept += inner[nxt]
                q += one
            steps += count
            count = kept
        if bad:
            r = apply_rows(
                block, feature, threshold, left, right, action, want_action, out[s : s + m]
            )
            if r >= 0:
                return s + r, steps
            continue
        if want_action:
            for k in range(m):
                out[s + k] = action[node[k]]
        else:
            for k in range(m):
                out[s + k] = node[k]
    return -1, steps


def _check_route_rows_py(
    words, mask, low, chunk, X, kfeat, threshold, kchild, inner, feature, left, right, action,
    want_action, out,
):  # type: ignore[no-untyped-def]
    """:func:`route_rows` over chunks of ``chunk`` rows, each checked for NaN/infinity first.

    ``X`` must be C-contiguous and ``words`` its memory as one flat ``uint64`` view (of all its
    bytes, or all but a last odd float32; see :func:`any_nonfinite_words` and
    :func:`as_words`); ``chunk`` a multiple of :data:`LOCKSTEP_BLOCK`, which keeps every
    chunk's start on a word boundary. A chunk is small enough to stay in the core's cache
    between its check (which reads all its values) and its routing (which then reads them from
    the cache), and while a chunk is routed the next one is prefetched (:func:`route_ahead`),
    so that its check finds it in the cache. Returns ``-1``; or ``n + s``, ``s`` the first row
    of the first chunk holding NaN or an infinity (the chunk is not routed and later ones are
    not looked at); or the first row that met a NaN on its path (which a checked chunk cannot
    hold).
    """
    n = X.shape[0]
    row_bytes = X.shape[1] * X.itemsize
    n_words = words.shape[0]
    lines_per_row = (row_bytes + 63) // 64
    per = 1
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        if any_nonfinite_words(words[s * row_bytes // 8 : min(e * row_bytes // 8, n_words)], mask,
                               low):
            return n + s
        e2 = min(e + chunk, n)
        r, steps = route_ahead(
            X[s:e], kfeat, threshold, kchild, inner, feature, left, right, action, want_action,
            out[s:e], X, e, e2, per,
        )
        if r >= 0:
            return s + r
        # Prefetch the chunk after next at the rate this chunk was routed: lines per step,
        # rounded up; beyond MAX_AHEAD_PER_STEP the batch is bound by memory, not by routing
        # (wide float64 rows), and the prefetches would only delay the routing.
        need = ((min(e2 + chunk, n) - e2) * lines_per_row + steps - 1) // max(1, steps)
        per = need if need <= MAX_AHEAD_PER_STEP else 0
    return -1


def _preorder_py(left, right, order, parent, depth):  # type: ignore[no-untyped-def]
    """Depth-first (left child first) walk from node 0, without recursion.

    ``order``, ``parent`` and ``depth`` are int64 arrays of the tree's length, filled in place;
    ``parent``/``depth`` must arrive filled with ``-1`` (they mark unvisited nodes). Child ids must
    already be known to lie in ``[-1, n)``. Returns ``(count, bad_child, bad_parent)``: ``count``
    nodes were reached, listed in ``order[:count]``; when a node is met a second time (the root
    as a child, a cycle, or a node shared by two parents) the walk stops and ``bad_child`` is that
    node and ``bad_parent`` the node that pointed at it again, else both are ``-1``.
    """
    stack = np.empty(left.shape[0] + 1, dtype=np.int64)
    top = 0
    stack[0] = 0
    parent[0] = -1
    depth[0] = 0
    count = 0
    while top >= 0:
        node = stack[top]
        top -= 1
        order[count] = node
        count += 1
        if left[node] == -1:
            continue
        # push right first so the left subtree is listed first
        for child in (right[node], left[node]):
            if depth[child] != -1:  # already reached (the root has depth 0)
                return count, child, node
            depth[child] = depth[node] + 1
            parent[child] = node
            top += 1
            stack[top] = child
    return count, -1, -1


def _fill_paths_py(leaves, parent, depth, indptr, indices):  # type: ignore[no-untyped-def]
    """Write each row's root-to-leaf node ids into the CSR ``indices`` (``indptr`` prefilled)."""
    for r in range(leaves.shape[0]):
        node = leaves[r]
        k = indptr[r] + depth[node]
        while node != -1:
            indices[k] = node
            k -= 1
            node = parent[node]


def _boxes_py(order, count, feature, threshold, left, right, lower, upper):  # type: ignore[no-untyped-def]
    """Fill the per-node feature boxes (rows of ``lower``/``upper``) in preorder.

    The root's row must hold ``-inf``/``+inf``. Going left tightens the upper bound
    (``x <= thr``), going right the lower bound (``x > thr``).
    """
    for k in range(count):
        node = order[k]
        if left[node] == -1:
            continue
        f = feature[node]
        t = threshold[node]
        a = left[node]
        b = right[node]
        lower[a, :] = lower[node, :]
        upper[a, :] = upper[node, :]
        lower[b, :] = lower[node, :]
        upper[b, :] = upper[node, :]
        if t < upper[a, f]:
            upper[a, f] = t
        if t > lower[b, f]:
            lower[b, f] = t


apply_rows = _jit(_apply_rows_py)
any_nonfinite = _jit(_any_nonfinite_py)
any_nonfinite_words = _jit(_any_nonfinite_words_py)
first_nonfinite_rows = _jit(_first_nonfinite_rows_py)
route_ahead = _jit(_route_ahead_py)
route_rows = _jit(_route_rows_py)
check_route_rows = _jit(_check_route_rows_py)
preorder = _jit(_preorder_py)
fill_paths = _jit(_fill_paths_py)
boxes = _jit(_boxes_py)


_ROUTE_FAILED: list[str] = []

#: The unsigned integer of the same width, and the mask of the exponent bits, per float dtype.
_EXPONENT_BITS = {
    np.dtype(np.float32): (np.uint32, np.uint32(0x7F800000)),
    np.dtype(np.float64): (np.uint64, np.uint64(0x7FF0000000000000)),
}


def _as_bits(X: Any) -> tuple[Any, Any]:
    """``X`` (native float32/float64, any layout) viewed as unsigned ints, and its exponent mask."""
    uint, exponent = _EXPONENT_BITS[X.dtype]
    return X.view(uint), exponent


#: Per float dtype: the exponent bits of each value in a ``uint64`` word, and the lowest of them.
_WORD_MASKS = {
    np.dtype(np.float32): (np.uint64(0x7F8000007F800000), np.uint64(0x0080000000800000)),
    np.dtype(np.float64): (np.uint64(0x7FF0000000000000), np.uint64(0x0010000000000000)),
}


def as_words(X: Any) -> tuple[Any, Any, Any, bool]:
    """A C-contiguous native float32/float64 ``X`` as ``(words, mask, low, tail_bad)`` for
    :func:`any_nonfinite_words`: its memory as one flat ``uint64`` view (an odd float32 count
    leaves the last value out of it, and ``tail_bad`` says whether that value is NaN or
    infinite)."""
    mask, low = _WORD_MASKS[X.dtype]
    bits, exponent = _as_bits(X.reshape(-1))
    tail_bad = False
    if X.dtype == np.float32 and bits.shape[0] % 2:
        tail_bad = bool((bits[-1] & exponent) == exponent)
        bits = bits[:-1]
    return bits.view(np.uint64), mask, low, tail_bad


def _first_nonfinite_bits(X: Any, bits: Any, exponent: Any, start: int, stop: int) -> int:
    """:func:`first_nonfinite` on ``X`` and its bit view ``bits``."""
    if start >= stop:
        return -1
    if X.flags.c_contiguous:  # the common case: one vectorised pass over the rows' memory
        words, mask, low, tail_bad = as_words(X[start:stop])
        if not tail_bad and not any_nonfinite_words(words, mask, low):
            return -1
    return int(first_nonfinite_rows(bits, exponent, start, stop))


def first_nonfinite(X: Any, start: int, stop: int) -> int:
    """The first row in ``[start, stop)`` of ``X`` (a native float32/float64 2-D array in any
    memory layout) holding NaN or an infinity, or ``-1``.

    A C-contiguous block is checked in one pass over its memory (:func:`any_nonfinite_words`);
    only a block that holds a bad value, or one in another layout, is scanned row by row
    (:func:`first_nonfinite_rows`). Huge finite values are fine.
    """
    bits, exponent = _as_bits(X)
    return _first_nonfinite_bits(X, bits, exponent, int(start), int(stop))


#: Bytes of observations checked for NaN/infinity and then routed together by :func:`route`
#: with ``check``: small enough that the routing finds them still in a core's cache.
CHECK_CHUNK_BYTES = 512 * 1024


def check_chunk_rows(X: Any) -> int:
    """Rows per chunk of :func:`route` with ``check``: ``CHECK_CHUNK_BYTES`` of ``X``'s rows,
    a whole number of lockstep blocks (at least one)."""
    row_bytes = max(1, X.shape[1] * X.itemsize)
    return max(1, CHECK_CHUNK_BYTES // row_bytes // LOCKSTEP_BLOCK) * LOCKSTEP_BLOCK


def route(
    X, kfeat, threshold, kchild, inner, feature, left, right, action, want_action, out,
    check=False,
) -> int:  # type: ignore[no-untyped-def]
    """Run :func:`route_rows` (or :func:`apply_rows` where the former cannot be compiled).

    Returns ``-1``, or the first row that met a NaN on its path. With ``check``, every value is
    also checked for NaN and infinity, chunk by chunk (:func:`check_chunk_rows`) just before the
    chunk is routed, so the routing reads rows the check has brought into the cache: for a
    C-contiguous ``X`` in one compiled loop (:func:`check_route_rows`), else chunk by chunk with
    :func:`first_nonfinite`. The first bad row ``r`` is returned as ``len(X) + r``. The
    compiled kernels release the GIL.
    """
    args = (kfeat, threshold, kchild, inner, feature, left, right, action, want_action)
    if not check:
        return _route(X, *args, out)
    n = X.shape[0]
    bits, exponent = _as_bits(X)
    chunk = check_chunk_rows(X)
    if X.flags.c_contiguous and not _ROUTE_FAILED and n:
        words, mask, low, tail_bad = as_words(X)
        r = _compiled(check_route_rows, words, mask, low, chunk, X, *args, out)
        if r is not None:
            if r >= n:  # the chunk from row r - n holds the first bad value
                return n + int(first_nonfinite_rows(bits, exponent, r - n, n))
            if tail_bad:  # the last value of the last row (outside the words) is bad
                return n + n - 1
            return r
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        r = _first_nonfinite_bits(X, bits, exponent, s, e)
        if r >= 0:
            return n + r
        r = _route(X[s:e], *args, out[s:e])
        if r >= 0:  # pragma: no cover - a checked chunk has no NaN
            return s + r
    return -1


def _compiled(kernel: Callable[..., Any], *args: Any) -> int | None:
    """``kernel(*args)``, or ``None`` (after one warning) where numba cannot compile the block
    kernels; callers then use the row-by-row kernel."""
    if _ROUTE_FAILED:
        return None
    try:
        return int(kernel(*args))
    except Exception as exc:  # pragma: no cover - only where numba cannot build the kernel
        if HAVE_NUMBA and not isinstance(exc, _numba.core.errors.NumbaError | RuntimeError):
            raise
        _ROUTE_FAILED.append(repr(exc))
        warnings.warn(
            f"msviper_gym.tree: the block prediction kernel could not be compiled ({exc!r}); "
            "using the row-by-row kernel",
            RuntimeWarning,
            stacklevel=4,
        )
        return None


def _route(
    X, kfeat, threshold, kchild, inner, feature, left, right, action, want_action, out
) -> int:  # type: ignore[no-untyped-def]
    r = _compiled(
        route_rows, X, kfeat, threshold, kchild, inner, feature, left, right, action,
        want_action, out,
    )
    if r is not None:
        return r
    return int(apply_rows(X, feature, threshold, left, right, action, want_action, out))
