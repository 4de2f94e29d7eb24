"""Taichi's source excerpts, memoized (kernels/source_excerpts.py): the same text as Taichi's
own formatting on every node it transforms, and compile errors that still show the line."""

import numpy as np
import pytest
import taichi as ti

from neuroplan.kernels import runtime, source_excerpts


@ti.func
def _clamped(x: ti.f64, lo: ti.f64) -> ti.f64:
    out = x
    if x < lo:
        out = lo
    return out


def _kernels():
    """A kernel that inlines one function at two places and indents, and one that fails."""

    @ti.kernel
    def inlined(a: ti.types.ndarray(), lo: ti.f64):
        for i in range(a.shape[0]):
            a[i] = _clamped(a[i], lo)
            for j in range(2):
                if j == 1:
                    a[i] = _clamped(a[i] + 0.0, lo) * 1.0

    @ti.kernel
    def broken(a: ti.types.ndarray()):
        for i in range(a.shape[0]):
            a[i] = undefined_name  # noqa: F821

    return inlined, broken


def test_memoized_excerpts_equal_taichis_own_on_every_node(monkeypatch):
    runtime.init()
    context = source_excerpts.ast_transformer_utils.ASTTransformerContext
    memoized = context.get_pos_info
    assert getattr(memoized, "memoized", False)  # installed by runtime.init
    # Taichi's own formatting, unwrapped from the memo, beside the memoized one on each call
    taichis = memoized.__wrapped__
    compared = []

    def both(ctx, node):
        got = memoized(ctx, node)
        compared.append((got, taichis(ctx, node)))
        return got

    monkeypatch.setattr(context, "get_pos_info", both)
    inlined, broken = _kernels()
    a = np.array([-1.0, 0.5, 2.0])
    inlined(a, 0.0)
    assert np.allclose(a, [0.0, 0.5, 2.0])
    with pytest.raises(ti.TaichiCompilationError) as raised:
        broken(a)
    assert len(compared) > 50
    assert all(got == want for got, want in compared)
    # the error names the function and shows the line it failed on, with a caret under it
    message = str(raised.value)
    assert "in broken" in message and "a[i] = undefined_name" in message and "^" in message
