"""Taichi's source excerpts, formatted once for each place in the source.

Taichi 1.7.4's frontend formats an excerpt of the kernel's source (the line, a caret under the
node, each wrapped to 80 columns by ``textwrap``) for every statement and expression it turns
into IR, eagerly, in case that node raises. It does so again wherever a ``ti.func`` is inlined,
and again in every process, because the offline cache is looked up only after the frontend has
run. That formatting was a large share of a warm start's time (docs/performance.md, "Start-up").

An excerpt depends only on the function's source and the node's place in it, so one excerpt
for each place gives the same text as before: the same IR, the same offline cache entries and
the same compile errors.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Callable
from typing import Any

from taichi.lang.ast import ast_transformer_utils

_Key = tuple[Any, ...]


def memoize_source_excerpts() -> None:
    """Make Taichi's excerpt of a node's source a lookup after its first time (idempotent)."""
    context = ast_transformer_utils.ASTTransformerContext
    if getattr(context.get_pos_info, "memoized", False):
        return
    context.get_pos_info = _memoized(context.get_pos_info)


def _memoized(excerpt: Callable[[Any, ast.AST], str]) -> Callable[[Any, ast.AST], str]:
    excerpts: dict[_Key, str] = {}

    @functools.wraps(excerpt)  # Taichi's own stays reachable as ``__wrapped__``
    def get_pos_info(ctx: Any, node: ast.AST) -> str:
        key = _place(ctx, node)
        text = excerpts.get(key)
        if text is None:
            text = excerpts[key] = excerpt(ctx, node)
        return text

    get_pos_info.memoized = True  # type: ignore[attr-defined]
    return get_pos_info


def _place(ctx: Any, node: Any) -> _Key:
    """Everything Taichi's excerpt reads: the function, its indent, the node's span and kind
    (a compound statement's excerpt ends before its body) and the source lines it spans."""
    body = getattr(node, "body", None)
    first_body_line = body[0].lineno if isinstance(body, list) and body else None
    return (
        ctx.file,
        ctx.lineno_offset,
        ctx.func.func.__name__,
        ctx.indent,
        type(node).__name__,
        node.lineno,
        node.end_lineno,
        node.col_offset,
        node.end_col_offset,
        first_body_line,
        tuple(ctx.src[node.lineno - 1 : node.end_lineno]),
    )
