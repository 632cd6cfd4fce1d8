"""The floating-point operations whose bits would otherwise depend on the CPU: the networks' matrix
products, and the few elementwise functions that torch hands to MKL.

Torch sends its float32 products to MKL's SGEMM and its ``exp``, ``log`` and ``sqrt`` to MKL's vector
math (VML), and both pick their code for the CPU they find: the same run's rows differ between an
Intel and an AMD CPU even with ``MKL_CBWR=COMPATIBLE`` (docs/design.md, "The same rows on any
machine"). Here, instead:

- ``product``: ``c[g, i, j] = s + sum_k a[g, i, k] * b[g, k, j]``, each sum taken from its start s
  (+0, or a layer's bias) in the order k = 0, 1, ..., K - 1, one float32 multiply and one float32
  add per term, each rounded (no fused multiply-add). That defines every bit of the result; the
  loops that compute it (``_wide``, ``_narrow``, ``_one_row``: along the outputs, the rows or the
  runs) only set the speed. numba compiles them for a pinned target (``lab.numerics``) and without
  fastmath, so the compiler may vectorise across independent sums but may neither reorder a sum
  nor fuse its operations. So every x86-64 CPU gives the same bits, and so does any batch: a row's
  sums read only that row, and a padded row of zeros adds nothing.
- ``layer`` and ``linear``: a layer ``x W + b`` of stacked nets, in NumPy (acting, evaluating) and
  in torch with its gradients (each a ``product`` too);
- ``exp``: NumPy's float32 ``exp`` (its AVX2 loop on every CPU, ``lab.numerics``) with torch's
  gradient;
- ``sqrt``: IEEE square roots (NumPy's, correctly rounded, so the same on every CPU);
- ``tanh``: NumPy's float32 ``tanh`` (its AVX2 loop on every CPU) with torch's gradient ``1 - y^2``
  (torch's own ``tanh`` goes to MKL's vector math);
- ``orthogonal``: an orthogonal matrix from a run's generator, as ``nn.init.orthogonal_`` makes one
  (the QR of a Gaussian matrix, signs fixed by R's diagonal), its QR by NumPy's LAPACK in float64
  (torch's goes to MKL's).

Why not a library: no BLAS fixes its order of summation across CPUs (MKL's CNR mode does not across
vendors, as measured; OpenBLAS's blocking follows the CPU's caches), and torch's own multiply-and-sum
is 3-8x slower than MKL here. tests/test_kernels.py checks ``product`` against float32 arithmetic
done one step at a time, and tests/fingerprints.py hashes it, for every CPU to compare.
"""

from __future__ import annotations

from lab import numerics  # noqa: F401  (first: pins numba's target before numba loads)

import numba
import numpy as np
import torch

_ARRAY = numba.float32[:, :, ::1]
_ROWS = 16  # rows that ``_narrow`` runs along its vectors at a time


@numba.njit(numba.void(_ARRAY, _ARRAY, _ARRAY), cache=True, nogil=True, boundscheck=False)
def _wide(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:  # pragma: no cover (compiled)
    """``c[g, i, j] += a[g, i, k] * b[g, k, j]`` for k = 0, 1, ..., in that order, along j: four rows
    at a time, which share each load of ``b[g, k, j]``, then the rows left one at a time."""
    whole = a.shape[1] - a.shape[1] % 4  # the rows in blocks of four
    for g in range(a.shape[0]):
        for i in range(0, whole, 4):
            for k in range(a.shape[2]):
                x0, x1, x2, x3 = a[g, i, k], a[g, i + 1, k], a[g, i + 2, k], a[g, i + 3, k]
                for j in range(b.shape[2]):
                    w = b[g, k, j]
                    c[g, i, j] += x0 * w
                    c[g, i + 1, j] += x1 * w
                    c[g, i + 2, j] += x2 * w
                    c[g, i + 3, j] += x3 * w
        for i in range(whole, a.shape[1]):
            for k in range(a.shape[2]):
                x = a[g, i, k]
                for j in range(b.shape[2]):
                    c[g, i, j] += x * b[g, k, j]


@numba.njit(numba.void(_ARRAY, _ARRAY, _ARRAY), cache=True, nogil=True, boundscheck=False)
def _narrow(a: np.ndarray, bt: np.ndarray, c: np.ndarray) -> None:  # pragma: no cover (compiled)
    """``c[g, i, j] += a[g, i, k] * bt[g, j, k]`` for k = 0, 1, ..., in that order, along i: the
    same sums as ``_wide`` with b = bt transposed, for few j (a block of rows at a time)."""
    K = a.shape[2]
    block = np.empty((K, _ROWS), dtype=np.float32)  # a block of a's rows, transposed
    acc = np.empty(_ROWS, dtype=np.float32)
    for g in range(a.shape[0]):
        for start in range(0, a.shape[1], _ROWS):
            rows = min(_ROWS, a.shape[1] - start)
            for r in range(rows):
                for k in range(K):
                    block[k, r] = a[g, start + r, k]
            for j in range(bt.shape[1]):
                for r in range(rows):
                    acc[r] = c[g, start + r, j]
                for k in range(K):
                    w = bt[g, j, k]
                    for r in range(rows):
                        acc[r] += block[k, r] * w
                for r in range(rows):
                    c[g, start + r, j] = acc[r]


@numba.njit(numba.void(_ARRAY, _ARRAY, _ARRAY), cache=True, nogil=True, boundscheck=False)
def _one_row(a: np.ndarray, bt: np.ndarray, c: np.ndarray) -> None:  # pragma: no cover (compiled)
    """``_narrow`` for one row a run (acting: one observation each), the runs' sums side by side."""
    for j in range(bt.shape[1]):
        for k in range(a.shape[2]):
            for g in range(a.shape[0]):
                c[g, 0, j] += a[g, 0, k] * bt[g, j, k]


@numba.njit(numba.float32[:, :, ::1](_ARRAY, _ARRAY, numba.float32[:, ::1], numba.boolean, numba.boolean),
            cache=True, nogil=True, boundscheck=False)
def _dense(x: np.ndarray, w: np.ndarray, b: np.ndarray, narrowing: bool,
           relu: bool) -> np.ndarray:  # pragma: no cover (compiled)
    """``layer`` in one call, and torch's ReLU after it when ``relu``: the bias, then the sum."""
    y = np.empty((x.shape[0], x.shape[1], b.shape[1]), dtype=np.float32)
    for g in range(x.shape[0]):
        for n in range(x.shape[1]):
            y[g, n, :] = b[g]
    if not narrowing:
        _wide(x, w, y)
    elif x.shape[1] == 1:
        _one_row(x, w, y)
    else:
        _narrow(x, w, y)
    if relu:
        for g in range(y.shape[0]):
            for n in range(y.shape[1]):
                for j in range(y.shape[2]):
                    if y[g, n, j] < 0:  # as torch.relu: NaN and -0 stay
                        y[g, n, j] = 0
    return y


def compiled_here() -> list[str]:
    """The loops this process compiled instead of loading them from numba's cache (``cache=True``,
    in lab/__pycache__, valid on any machine: numba keys it by the source's content and the pinned
    target). Empty once the cache holds them, on a Ray node too, which gets it with the project."""
    return sorted(f.__name__ for f in (_wide, _narrow, _one_row, _dense) if f.stats.cache_misses)


def _contiguous(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)


def _accumulate(a: np.ndarray, b: np.ndarray, c: np.ndarray, bt: np.ndarray | None = None) -> np.ndarray:
    """``c += a @ b`` (``(G, I, K) @ (G, K, J)``, ``c`` C-contiguous float32), each sum in the
    order of k; ``bt`` is b transposed if the caller has it. Returns c."""
    if b.shape[2] >= _ROWS or a.shape[1] < b.shape[2]:  # along the outputs j
        _wide(_contiguous(a), _contiguous(b), c)
    else:  # few outputs: along the rows i (for one row, along the runs g)
        kernel = _one_row if a.shape[1] == 1 else _narrow
        kernel(_contiguous(a), _contiguous(transposed(b) if bt is None else bt), c)
    return c


def product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The batched product ``(G, I, K) @ (G, K, J) -> (G, I, J)`` in float32, each sum taken from
    +0 in the order of k (see the module's docstring). Either operand may be a view."""
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[2] != b.shape[1]:
        raise ValueError(f"product takes (G, I, K) and (G, K, J), not {a.shape} and {b.shape}")
    return _accumulate(a, b, np.zeros((a.shape[0], a.shape[1], b.shape[2]), dtype=np.float32))


def transposed(x: np.ndarray) -> np.ndarray:
    """``(G, I, J) -> (G, J, I)``, a view."""
    return x.transpose(0, 2, 1)


def layer(x: np.ndarray, w: np.ndarray, b: np.ndarray, narrowing: bool, relu: bool = False,
          tanh: bool = False) -> np.ndarray:
    """``x W + b`` for inputs ``(G, N, in)``, weights ``w`` held ``(G, out, in)`` when ``narrowing``
    and ``(G, in, out)`` otherwise, biases ``(G, out)``: ``(G, N, out)``, and ``max(0, .)`` of it
    when ``relu``, ``tanh`` of it when ``tanh``. Each output is its bias plus the products of its
    inputs, added in the inputs' order."""
    y = _dense(_contiguous(x), _contiguous(w), _contiguous(b), narrowing, relu)
    return np.tanh(y, out=y) if tanh else y


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy()


class Linear(torch.autograd.Function):
    """``layer`` with its gradients, each a ``product`` too (a sum over the batch's rows in their
    order for the weights and the biases)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, narrowing: bool) -> torch.Tensor:
        ctx.save_for_backward(x, w)
        ctx.narrowing = narrowing
        return torch.from_numpy(layer(_numpy(x), _numpy(w), _numpy(b), narrowing))

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        x, w = (_numpy(t) for t in ctx.saved_tensors)
        gy = _numpy(grad)
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:  # dL/dx[n, i] = sum_o gy[n, o] W[i, o], over o in order
            grad_x = torch.from_numpy(product(gy, w if ctx.narrowing else transposed(w)))
        if ctx.needs_input_grad[1]:  # dL/dW[i, o] = sum_n x[n, i] gy[n, o], over the rows in order
            grad_w = torch.from_numpy(product(transposed(gy), x) if ctx.narrowing
                                      else product(transposed(x), gy))
        if ctx.needs_input_grad[2]:  # dL/db[o] = sum_n gy[n, o], over the rows in order
            grad_b = torch.from_numpy(product(np.ones((gy.shape[0], 1, gy.shape[1]), np.float32), gy)[:, 0])
        return grad_x, grad_w, grad_b, None


def linear(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, narrowing: bool) -> torch.Tensor:
    """``layer`` on tensors, differentiable in each: ``(G, N, in) -> (G, N, out)``."""
    return Linear.apply(x, w, b, narrowing)


class _Elementwise(torch.autograd.Function):
    """``y = f(x)`` by NumPy's float32 loop ``f``, with the gradient ``grad * slope(y)``."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, f, slope) -> torch.Tensor:
        y = torch.from_numpy(f(_numpy(x)))
        ctx.save_for_backward(y)
        ctx.slope = slope
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        (y,) = ctx.saved_tensors
        return grad * ctx.slope(y), None, None


def exp(x: torch.Tensor) -> torch.Tensor:
    """``torch.exp`` with the same gradient, computed by NumPy's float32 loop (torch's goes to
    MKL's VML, whose results depend on the CPU)."""
    return _Elementwise.apply(x.contiguous(), np.exp, lambda y: y)  # d exp(x) / dx = exp(x)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """``torch.tanh`` with the same gradient, computed by NumPy's float32 loop (torch's goes to
    MKL's VML, whose results depend on the CPU)."""
    return _Elementwise.apply(x.contiguous(), np.tanh, lambda y: 1 - y * y)  # d tanh(x) / dx = 1 - y^2


def orthogonal(rows: int, cols: int, gain: float, generator: torch.Generator) -> torch.Tensor:
    """A ``(rows, cols)`` float32 matrix with orthonormal rows or columns times ``gain``, as
    ``nn.init.orthogonal_``: the QR of a standard Gaussian matrix (float64 from ``generator``, the
    taller way round), Q's columns signed by R's diagonal."""
    flat = torch.randn(max(rows, cols), min(rows, cols), generator=generator, dtype=torch.float64).numpy()
    q, r = np.linalg.qr(flat)
    q = q * np.sign(np.diag(r))
    return torch.from_numpy((gain * (q if rows >= cols else q.T)).astype(np.float32))


def sqrt(x: torch.Tensor) -> torch.Tensor:
    """``torch.sqrt`` without autograd, by NumPy: the correctly rounded square roots (torch's goes
    to MKL's VML)."""
    return torch.from_numpy(np.sqrt(_numpy(x.contiguous())))
