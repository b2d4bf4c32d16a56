"""A share of a study's runs as a report cell: the percentage to a hundredth of a per cent,
and the count beside it, so that one run in ten thousand still shows."""

from __future__ import annotations


def share_cell(count: int | None, total: int | None) -> str:
    """``count`` of ``total`` runs as "99.98 % (9998/10000)"; "n/a" when there are none
    (``total`` None or 0).

    Raises
    ------
    ValueError
        If ``count`` is negative or above ``total``.
    """
    if not total:
        return "n/a"
    count = int(count or 0)
    if not 0 <= count <= total:
        raise ValueError(f"share_cell: count must be in [0, {total}], got {count}")
    return f"{100.0 * count / total:.2f} % ({count}/{total})"
