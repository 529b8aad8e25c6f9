"""The paper's claims about its statistical figures, checked with numbers on a study table.

:func:`paper_claims` states each claim of the paper (Sec. V-B, Figs. statsCostByNodes and
statsAmmo) and whether this table supports it: ``True``, ``False``, or ``None`` when the table
cannot tell (too few rows, or a claim about ammo levels the study does not reach), with the
numbers behind the verdict. :func:`write_claims` writes them as ``claims.md`` and
``claims.json`` next to the figures. The checks use the same tables as the figures
(:func:`~adgt.studies.table.cost_by_nodes_table`, :func:`~adgt.studies.table.ammo_table`), so a
claim and its picture cannot disagree. Inequalities allow a relative slack ``rel``: the values
are certified to the solve tolerance, not exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .table import OK, ammo_table, box_series, cost_by_nodes_table, full_ammo_rows

__all__ = ["paper_claims", "write_claims"]

_SECURITY, _NAIVE = "security", "naive"
_SEC_SERIES, _NAIVE_SERIES = "security strategy", "naive strategy"
_PLATEAU = "The mean value plateaus around ammo 4, below the upper bound"


def _claim(claim: str, holds: bool | None, detail: str) -> dict:
    return {"claim": claim, "holds": holds, "detail": detail}


def _fmt_seq(xs: Sequence[float | None]) -> str:
    return ", ".join("-" if x is None else f"{x:.3f}" for x in xs)


def _monotone(xs: Sequence[float | None], decreasing: bool, slack: float = 0.0) -> bool | None:
    v = [x for x in xs if x is not None]
    if len(v) < 2:
        return None
    if decreasing:
        return all(b <= a + slack for a, b in zip(v, v[1:], strict=False))
    return all(b >= a - slack for a, b in zip(v, v[1:], strict=False))


def paper_claims(rows: Sequence[Mapping], *, nodes: Sequence[int] | None = None,
                 rel: float = 1e-6) -> list[dict]:
    """Check the paper's claims about Figs. statsCostByNodes and statsAmmo on a study table.

    Parameters
    ----------
    rows : sequence of mapping
        A study table (ideally of the ``paper`` study).
    nodes : sequence of int, optional
        Node counts to compare (default as :func:`~adgt.studies.table.cost_by_nodes_table`).
    rel : float
        Relative tolerance of the inequalities (the values are certified to ``tol``).

    Returns
    -------
    list of dict
        One entry per claim: ``claim`` (the paper's statement), ``holds`` (True, False, or
        None when the table cannot tell) and ``detail`` (the numbers).
    """
    nontrivial = [r for r in full_ammo_rows(rows) if not r.get("trivial")]
    return [*_bound_claims(rows, nontrivial, rel), *_per_robot_claims(rows, rel),
            *_node_claims(rows, nontrivial, nodes, rel), *_ammo_claims(rows, rel)]


def _bound_claims(rows: Sequence[Mapping], nt: Sequence[Mapping], rel: float) -> list[dict]:
    """J_lower <= V <= J_upper, security cost <= J_upper, naive cost above J_upper somewhere."""
    trivial = len(full_ammo_rows(rows)) - len(nt)
    inside = sum(1 for r in nt if r["J_lower"] * (1 - rel) <= r["value"]
                 <= r["J_upper"] * (1 + rel))
    sec = [r for r in nt if r.get("security_cost") is not None]
    sec_in = sum(1 for r in sec if r["security_cost"] <= r["J_upper"] * (1 + rel))
    naive = [r for r in nt if r.get("naive_normalised") is not None]
    above = [r["naive_normalised"] for r in naive if r["naive_normalised"] > 1 + rel]
    return [
        _claim("The bounds are respected by the NE value and by the security strategy",
               (inside == len(nt) and sec_in == len(sec)) if nt else None,
               f"J_lower <= V <= J_upper in {inside}/{len(nt)} non-trivial cases; security "
               f"cost <= J_upper in {sec_in}/{len(sec)}; {trivial} trivial cases excluded"),
        _claim("The naive strategy cannot guarantee the upper bound (normalised cost above 1)",
               bool(above) if naive else None,
               f"naive normalised cost > 1 in {len(above)}/{len(naive)} cases"
               + (f" (max {max(above):.3f})" if above else "")),
    ]


def _per_robot_claims(rows: Sequence[Mapping], rel: float) -> list[dict]:
    """The baselines' cost per robot is the same for every number of robots M."""
    groups: dict[tuple, dict[int, Mapping]] = {}
    for r in rows:
        if r.get("status") == OK and r.get("security_cost") is not None:
            key = (r.get("model"), r.get("ammo"), r.get("discount"), r.get("weight_scale"),
                   r.get("start_graph"))
            groups.setdefault(key, {})[int(r["robots"])] = r
    multi_m = [g for g in groups.values() if len(g) > 1]
    if not multi_m:
        return []
    same = sum(1 for g in multi_m if all(
        abs(r[f"{m}_cost"] / M - g[min(g)][f"{m}_cost"] / min(g))
        <= rel * max(1.0, abs(r[f"{m}_cost"] / M))
        for M, r in g.items() for m in (_SECURITY, _NAIVE)
        if r.get(f"{m}_cost") is not None))
    return [_claim("The security and naive strategies have the same expected cost per robot "
                   "for any number of robots", same == len(multi_m),
                   f"equal per-robot costs for every M in {same}/{len(multi_m)} (graph, ammo) "
                   "groups")]


def _node_claims(rows: Sequence[Mapping], nt: Sequence[Mapping], nodes: Sequence[int] | None,
                 rel: float) -> list[dict]:
    """The comparisons of Fig. statsCostByNodes: NE < security <= naive, trends in N and M."""
    table = cost_by_nodes_table(rows, nodes=nodes)
    shown = sorted({t["nodes"] for t in table})
    by = {(t["nodes"], t["series"]): t.get("mean") for t in table}
    series = [s for s, _, _ in box_series(rows)]
    ne = [s for s in series if s.startswith("NE")]
    claims = []
    if ne and _SEC_SERIES in series:
        sec = [r for r in nt if r.get("security_cost") is not None]
        lhs = [by[(n, ne[0])] for n in shown]
        rhs = [by[(n, _SEC_SERIES)] for n in shown]
        beat = sum(1 for r in sec if r["value"] <= r["security_cost"] * (1 + rel))
        holds = all(a is not None and b is not None and a < b
                    for a, b in zip(lhs, rhs, strict=True))
        claims.append(_claim(
            "The NE policy has lower costs than the security strategy", holds and beat == len(sec),
            f"V <= security cost in {beat}/{len(sec)} cases; mean normalised by N = "
            f"{shown}: NE ({ne[0]}) {_fmt_seq(lhs)} vs security {_fmt_seq(rhs)}"))
    if _SEC_SERIES in series and _NAIVE_SERIES in series:
        a = [by[(n, _SEC_SERIES)] for n in shown]
        b = [by[(n, _NAIVE_SERIES)] for n in shown]
        claims.append(_claim(
            "The security strategy outperforms the naive strategy (mean normalised cost)",
            all(x is not None and y is not None and x <= y for x, y in zip(a, b, strict=True)),
            f"by N = {shown}: security {_fmt_seq(a)} vs naive {_fmt_seq(b)}"))
    for s in ne:
        claims.append(_trend_claim(s, shown, [by[(n, s)] for n in shown], rel))
    if len(ne) > 1:
        per_n = {n: [by[(n, s)] for s in ne] for n in shown}
        holds_n = [_monotone(v, decreasing=True, slack=rel) for v in per_n.values()]
        claims.append(_claim(
            "The mean value per robot falls as the number of robots grows, at every N",
            None if all(h is None for h in holds_n) else all(h is not False for h in holds_n),
            "; ".join(f"N={n}: {_fmt_seq(v)} for {', '.join(ne)}" for n, v in per_n.items())))
    return claims


def _trend_claim(series: str, shown: Sequence[int], seq: Sequence[float | None],
                 rel: float) -> dict:
    """A downward least-squares trend of one NE series' mean over N."""
    pts = [(n, v) for n, v in zip(shown, seq, strict=True) if v is not None]
    slope = (float(np.polyfit([n for n, _ in pts], [v for _, v in pts], 1)[0])
             if len(pts) > 1 else None)
    mono = _monotone(seq, decreasing=True, slack=rel)
    return _claim(
        f"The mean normalised value shows a downward trend with the number of nodes ({series})",
        None if slope is None else slope < 0,
        f"by N = {shown}: {_fmt_seq(seq)}; least-squares slope "
        + ("-" if slope is None else f"{slope:+.4f} per node")
        + f"; monotone: {'yes' if mono else 'no'}")


def _ammo_claims(rows: Sequence[Mapping], rel: float) -> list[dict]:
    """The claims of Fig. statsAmmo: the value is nondecreasing in ammo and plateaus at 4."""
    amm = ammo_table(rows)
    by_case: dict[str, list[tuple[int, float]]] = {}
    for r in rows:
        if r.get("status") == OK and r.get("value") is not None:
            by_case.setdefault(r["case_id"], []).append((int(r["ammo"]), r["value"]))
    multi = {c: sorted(v) for c, v in by_case.items() if len(v) > 1}
    if not multi:
        return []
    mono = sum(1 for v in multi.values()
               if all(b >= a * (1 - rel) for (_, a), (_, b) in zip(v, v[1:], strict=False)))
    m1 = [t for t in amm if t["robots"] == min((t["robots"] for t in amm), default=1)]
    curve = [t["mean"] for t in m1]
    levels = [t["ammo"] for t in m1]
    claims = [_claim(
        "The value is nondecreasing in ammo",
        mono == len(multi) and _monotone(curve, decreasing=False, slack=rel) is not False,
        f"per case in {mono}/{len(multi)} cases; mean normalised value for ammo "
        f"{levels}: {_fmt_seq(curve)}")]
    if max(levels, default=0) >= 6 and 4 in levels:
        at4 = next(t["mean"] for t in m1 if t["ammo"] == 4)
        top = m1[-1]["mean"]
        gain = (top - at4) if at4 is not None and top is not None else None
        claims.append(_claim(
            _PLATEAU, None if gain is None else bool(gain <= 0.02 and top < 1),
            f"mean at ammo 4: {at4:.4f}, at ammo {levels[-1]}: {top:.4f} (gain {gain:.4f})"
            if gain is not None else "not enough data"))
    else:
        claims.append(_claim(_PLATEAU, None, f"not testable: the table stops at ammo "
                                             f"{max(levels, default=0)}"))
    return claims


def write_claims(claims: Sequence[Mapping], out_dir: str | os.PathLike) -> list[Path]:
    """Write :func:`paper_claims` as ``claims.md`` (a table) and ``claims.json``."""
    out = Path(out_dir)
    mark = {True: "holds", False: "**fails**", None: "n/a"}
    lines = ["| claim (paper, Sec. V-B) | in this run | numbers |", "|---|---|---|"]
    lines += [f"| {c['claim']} | {mark[c['holds']]} | {c['detail']} |" for c in claims]
    (out / "claims.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (out / "claims.json").write_text(json.dumps(list(claims), indent=2) + "\n",
                                     encoding="utf-8")
    return [out / "claims.md", out / "claims.json"]
