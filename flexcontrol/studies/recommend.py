"""The recommendation: nominal performance on the plant weighed against the Monte Carlo.

The controller comparison ranks controllers by how fast they settle on one plant; the robustness
study counts how often each one settles on plants and loops drawn at random. A controller is
recommended for a manoeuvre by :func:`recommend` only if all of these hold (:data:`RULE`, printed
in the report with the table it is applied to):

1. it passes the manoeuvre in the controller comparison (settles on the plant, overshoot within
   bound, margins for linear designs);
2. its p99 step time fits its sample period;
3. it is in the Monte Carlo, and the lower end of the 95 % Wilson score interval of its settled
   fraction is at least :data:`MIN_SETTLED_LOWER`.

Among the eligible controllers the one that settles first is recommended, unless another
settles within the longer of the two sample periods of it: then no single controller is
recommended, and the tie is named.

Examples
--------
>>> lo, hi = wilson_interval(95, 100)
>>> round(lo, 3), round(hi, 3)
(0.888, 0.978)
"""

from __future__ import annotations

import math

from flexcontrol.studies.setup import slug

__all__ = ["MIN_SETTLED_LOWER", "Z95", "RULE", "wilson_interval", "recommend", "recommendation_results"]

#: Lowest acceptable lower 95 % bound of the Monte Carlo settled fraction.
MIN_SETTLED_LOWER = 0.90
#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: The rule, as printed in the report.
RULE = (f"A controller is recommended for a manoeuvre only if (1) it passes that manoeuvre on the plant of the "
        f"controller comparison, (2) its p99 step time fits its sample period and (3) the lower end of the 95 % "
        f"Wilson interval of its Monte Carlo settled fraction is at least {100 * MIN_SETTLED_LOWER:g} %. Among those, "
        "the one that settles first; if another settles within the longer of their two sample periods, none "
        "(a tie).")

_CC, _MC = "controller-comparison", "robustness"


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial fraction ``k / n`` (95 % by default); (0, 1) for ``n = 0``."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # the bounds at k = 0 and k = n are exactly 0 and 1 (the formula leaves round-off there)
    return (0.0 if k == 0 else max(0.0, c - h)), (1.0 if k == n else min(1.0, c + h))


def _row(label: str, man: str, cc: dict, mc: dict) -> dict:
    s = slug(label)
    settle = cc.get(f"{man}_{s}_tip_settling_time_s")
    passed = cc.get(f"{man}_{s}_passed")
    real_time = cc.get(f"{s}_real_time")
    period = cc.get(f"{s}_period_s")
    n, k = mc.get(f"{s}_runs"), mc.get(f"{s}_settled_runs")
    lo, hi = wilson_interval(int(k), int(n)) if n else (None, None)
    reasons = []
    if not passed:
        reasons.append("does not pass on the plant")
    if real_time is not None and not real_time:
        reasons.append("p99 step time exceeds its period")
    if not n:
        reasons.append("not in the Monte Carlo")
    elif lo < MIN_SETTLED_LOWER:
        reasons.append(f"Monte Carlo lower bound {100 * lo:.3g} % < {100 * MIN_SETTLED_LOWER:g} %")
    return {"label": label, "settle": settle, "passed": bool(passed), "period": period, "runs": n, "settled": k,
            "ci": (lo, hi), "eligible": not reasons, "reasons": reasons}


def recommend(labels, man: str, cc_metrics: dict, mc_metrics: dict) -> tuple[dict | None, str, list[dict]]:
    """Apply :data:`RULE` to manoeuvre ``man`` of the controller comparison.

    Parameters
    ----------
    labels : sequence of str
        Controller labels of the comparison, in table order.
    man : str
        Manoeuvre label (``"small"``, ``"large"``).
    cc_metrics, mc_metrics : dict
        ``metrics`` of the controller-comparison and robustness results.

    Returns
    -------
    (dict or None, str, list of dict)
        The recommended row (None: none), the reason in one sentence, and every row.
    """
    rows = [_row(lb, man, cc_metrics, mc_metrics) for lb in labels]
    ok = sorted((r for r in rows if r["eligible"] and r["settle"] is not None and math.isfinite(r["settle"])),
                key=lambda r: r["settle"])
    if not ok:
        return None, f"no controller meets the rule on the {man} manoeuvre", rows
    lead = ok[0]
    tied = [r for r in ok[1:] if r["settle"] - lead["settle"] <= max(lead["period"] or 0.0, r["period"] or 0.0)]
    mc = f"Monte Carlo {lead['settled']}/{lead['runs']} settled, 95 % CI {_pct(lead['ci'])}"
    if tied:
        names = ", ".join(f"{r['label']} {r['settle']:.4g} s" for r in [lead, *tied])
        return None, f"no single choice on the {man} manoeuvre: a tie on tip settling ({names})", rows
    nxt = f"; the next eligible, {ok[1]['label']}, {ok[1]['settle']:.4g} s" if len(ok) > 1 else ""
    return lead, (f"on the {man} manoeuvre use {lead['label']}: it settles first among the eligible controllers "
                  f"({lead['settle']:.4g} s{nxt}), {mc}"), rows


def _pct(ci) -> str:
    lo, hi = ci
    return "-" if lo is None else f"{100 * lo:.3g}-{100 * hi:.3g} %"


def recommendation_results(results: dict) -> dict | None:
    """A results record (the shape of a study's ``results.json``) with the recommendation per
    manoeuvre, from the stored controller-comparison and robustness results; None without both."""
    cc, mc = results.get(_CC), results.get(_MC)
    if not cc or not mc:
        return None
    outcomes = next((t for t in mc.get("tables", []) if t.get("id") == "outcomes"), None)
    labels = [str(r[0]) for r in outcomes["rows"]] if outcomes else []
    mans = [m for m in ("small", "large") if f"{m}_passed" in cc.get("metrics", {})]
    if not labels or not mans:
        return None
    tables, findings = [], []
    for man in mans:
        best, text, rows = recommend(labels, man, cc["metrics"], mc.get("metrics", {}))
        findings.append({"text": text[0].upper() + text[1:], "refs": [f"recommend-{man}"], "headline": True})
        tables.append({"id": f"recommend-{man}", "title": f"Recommendation rule applied: {man} manoeuvre",
                       "columns": ["controller", "passes on the plant", "tip settling (s)", "Monte Carlo settled",
                                   "95 % CI", "eligible", "why not"],
                       "rows": [[r["label"], "yes" if r["passed"] else "no",
                                 "-" if r["settle"] is None or not math.isfinite(r["settle"]) else f"{r['settle']:.4g}",
                                 "-" if not r["runs"] else f"{r['settled']}/{r['runs']}", _pct(r["ci"]),
                                 "yes" if r["eligible"] else "no", "; ".join(r["reasons"]) or "-"] for r in rows]})
    quick = bool(cc.get("quick")) or bool(mc.get("quick"))
    return {"name": "recommendation", "title": "Recommendation: nominal performance weighed by robustness",
            "summary": RULE + " The nominal figures are the controller comparison's; the settled fractions are the "
                              "robustness study's Monte Carlo; the controllers of the comparison that are not in the Monte Carlo "
                              "are not candidates (rule 3)" + (" (quick runs: few draws, wide intervals)." if quick else "."),
            "status": "success", "message": "applied", "quick": quick, "arm": cc.get("arm", {}), "tables": tables,
            "figures": [], "findings": findings, "metrics": {}}
