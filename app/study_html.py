"""A study report as one self-contained HTML file (plotly inlined, no network): the seed's
Fig. 3-style chart, Table I, Table II (with the executed-command error and the internal
force), the curvature table, the JS plot and the GLM. With an execution axis every row is a
cell x execution option and the chart puts the option beside the level."""

from __future__ import annotations

import html
from typing import Any

import plotly.graph_objects as go
from plotly.offline import get_plotlyjs

from control.vocab import OUTCOME_NAMES, OUTCOMES

COLORS = {"I": "#2e9e4f", "II": "#8cc63f", "III": "#e8812b", "IV": "#d33b3b"}


def _f(x: Any, nd: int = 3) -> str:
    return "—" if x is None else f"{x:.{nd}f}" if isinstance(x, float) else html.escape(str(x))


def _multi(cells: list[dict[str, Any]]) -> bool:
    """More than one execution option among the rows."""
    return len({c.get("execution", "plain") for c in cells}) > 1


def _x(cells: list[dict[str, Any]], done: list[dict[str, Any]]) -> list[list[str]]:
    """Two-level categories: size, then level and seed (and the execution option)."""
    multi = _multi(cells)
    return [[str(c["size"]) for c in done],
            [f"{c['level']} s{c['train_seed']}" + (f" {c['execution']}" if multi else "")
             for c in done]]  # fmt: skip


def success_figure(cells: list[dict[str, Any]]) -> go.Figure:
    """Grouped by size, one bar per level (and execution option), stacked by outcome (percent
    of trials), a Wilson whisker on full successes and binary success as a marker beside
    it."""
    done = [c for c in cells if c.get("n_trials")]
    x = _x(cells, done)
    fig = go.Figure()
    for o in OUTCOMES:
        pct = [100.0 * c["outcomes"][o] / c["n_trials"] for c in done]
        kw: dict[str, Any] = {}
        if o == "I":
            kw["error_y"] = {
                "type": "data", "symmetric": False,
                "array": [100 * (c["full_success_wilson"]["high"] or 0) - p
                          for c, p in zip(done, pct, strict=True)],
                "arrayminus": [p - 100 * (c["full_success_wilson"]["low"] or 0)
                               for c, p in zip(done, pct, strict=True)],
            }  # fmt: skip
        fig.add_bar(x=x, y=pct, name=f"{o} {OUTCOME_NAMES[o]}", marker_color=COLORS[o], **kw)
    fig.add_scatter(
        x=x, y=[100 * (c["binary_success_rate"] or 0) for c in done], mode="markers",
        name="binary success (I+II)", marker={"symbol": "diamond", "size": 10, "color": "#222"},
    )  # fmt: skip
    fig.update_layout(
        barmode="stack", yaxis_title="% of trials", xaxis_title="dataset size / level",
        legend={"orientation": "h", "y": -0.25}, margin={"t": 30}, height=420,
    )  # fmt: skip
    return fig


def js_figure(cells: list[dict[str, Any]]) -> go.Figure:
    done = [c for c in cells if c.get("curvature")]
    x = _x(cells, done)
    fig = go.Figure()
    for stat in ("K_mean", "K_max"):
        fig.add_bar(x=x, y=[(c["curvature"].get(f"js.{stat}") or {}).get("js") for c in done],
                    name=f"JS of rollout {stat} across outcomes (nats)")  # fmt: skip
    fig.update_layout(barmode="group", height=320, margin={"t": 30}, yaxis_title="nats")
    return fig


def _rate(c: dict[str, Any], key: str) -> str:
    """`rate [low, high]` of binary or full success."""
    w = c.get(f"{key}_wilson") or {}
    return f"{_f(c.get(f'{key}_rate'))} [{_f(w.get('low'))}, {_f(w.get('high'))}]"


def _dist(d: dict[str, Any]) -> str:
    return f"{_f(d['mean'])} ± {_f(d['std'])} ({_f(d['median'])})"


def _js(c: dict[str, Any], key: str) -> str:
    v = (c.get("curvature") or {}).get(key) or {}
    return f"{_f(v.get('js'), 4)} ({_f(v.get('pvalue'))})"


def _force(c: dict[str, Any]) -> str:
    """`carry mean; median / max per-trial peak` of |f_int| (N)."""
    f = c.get("force") or {}
    if not f.get("n_knots"):
        return "—"
    return f"{_f(f.get('mean'), 2)}; {_f(f.get('peak_median'), 1)} / {_f(f.get('peak_max'), 1)}"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _glm_html(glm: dict[str, Any]) -> str:
    if glm.get("status") != "ok":
        return f"<p>GLM: {html.escape(str(glm.get('status')))}</p>"
    return _table(
        ["coefficient", "estimate", "95% interval", "p"],
        [[n, _f(v["estimate"]), f'[{_f(v["low"])}, {_f(v["high"])}]', _f(v["p_value"], 4)]
         for n, v in glm["coefficients"].items()],
    ) + "<ul>" + "".join(f"<li>{html.escape(k)}: <b>{html.escape(v)}</b></li>"
                         for k, v in glm["claims"].items()) + "</ul>"  # fmt: skip


def report_html(report: dict[str, Any]) -> str:
    cells = report["cells"]
    st = report["study"]
    div1 = success_figure(cells).to_html(full_html=False, include_plotlyjs=False, div_id="fig3")
    div2 = js_figure(cells).to_html(full_html=False, include_plotlyjs=False, div_id="js")
    grid = _table(
        ["size", "level", "η", "seed", "execution", "state", "I/II/III/IV",
         "binary success [95% Wilson]", "full success [95% Wilson]", "reason"],
        [[str(c["size"]), c["level"], _f(c["eta"], 4), str(c["train_seed"]),
          html.escape(c.get("execution", "plain")), c["state"],
          "/".join(str((c.get("outcomes") or {}).get(o, "—")) for o in OUTCOMES),
          _rate(c, "binary_success"), _rate(c, "full_success"),
          html.escape(c.get("reason") or "")] for c in cells],
    )  # fmt: skip
    t1 = _table(
        ["level", "episodes", "pos err (cm)", "rot err (deg)", "measured pos (cm)",
         "measured rot (deg)"],
        [[lv, str(v["episodes"]), f'{_f(v["pos_err_cm"])} ± {_f(v["pos_err_cm_std"])}',
          f'{_f(v["rot_err_deg"])} ± {_f(v["rot_err_deg_std"])}', _f(v["measured_pos_err_cm"]),
          _f(v["measured_rot_err_deg"])] for lv, v in report["table1"].items() if v],
    )  # fmt: skip
    t2 = _table(
        ["size", "level", "seed", "execution", "binary success [95% Wilson]",
         "knot pos err (cm) mean ± std (median)", "knot rot err (deg) mean ± std (median)",
         "executed-command pos err (cm) mean / max",
         "internal force |f_int| (N): carry mean; median / max trial peak"],
        [[str(c["size"]), c["level"], str(c["train_seed"]),
          html.escape(c.get("execution", "plain")), _rate(c, "binary_success"),
          _dist(c["knot_pos_cm"]), _dist(c["knot_rot_deg"]),
          f'{_f((c.get("command_pos_cm") or {}).get("mean"), 4)} / '
          f'{_f((c.get("command_pos_cm") or {}).get("max"), 3)}', _force(c)]
         for c in cells if c.get("knot_pos_cm")],
    )  # fmt: skip

    def corr(c: dict, key: str) -> str:
        v = (c.get("curvature") or {}).get(key) or {}
        return f"{_f(v.get('statistic'))} [{_f(v.get('low'))}, {_f(v.get('high'))}]"

    t3 = _table(
        ["size", "level", "seed", "execution", "Pearson pos", "Spearman pos", "Pearson rot",
         "Spearman rot", "JS K_mean (p)", "JS K_max (p)"],
        [[str(c["size"]), c["level"], str(c["train_seed"]),
          html.escape(c.get("execution", "plain")), corr(c, "pos_err.pearson"),
          corr(c, "pos_err.spearman"), corr(c, "rot_err.pearson"), corr(c, "rot_err.spearman"),
          _js(c, "js.K_mean"), _js(c, "js.K_max")]
         for c in cells if c.get("curvature")],
    )  # fmt: skip
    glms = report.get("glm_by_execution") or {"plain": report["glm"]}
    gl = "".join(
        (f"<h3>execution {html.escape(ex)}</h3>" if len(glms) > 1 else "") + _glm_html(glm)
        for ex, glm in glms.items()
    )
    title = html.escape(f"Study {st['id']}: {st['name']} ({st['state']})")
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1200px}}table{{border-collapse:collapse;
margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;font-size:13px}}</style>
<script>{get_plotlyjs()}</script></head><body>
<h1>{title}</h1>
<h2>Success by cell (Fig. 3 style)</h2>{div1}
<p>Bars: share of trials per outcome; whisker: two-sided 95 % Wilson interval on full success
(I); diamond: binary success (I + II).</p>
<h2>Cells</h2>{grid}
<h2>Table I: dataset relative-pose error during transport, per level</h2>{t1}
<h2>Table II: policy knot-point constraint error while both grippers hold, and the internal
force on the box</h2>{t2}
<p>Internal force: the part of the two grippers' contact wrenches on the box that cancels
between them, while they carry it alone (docs/specs/internal_force.md); carry mean: time mean
over held knots; peak: each trial's largest |f_int| over a knot's physics steps.</p>
<h2>Curvature: error vs Kretschmann K (rollout-bootstrap 95 % intervals)</h2>{t3}
<h2>JS divergence of rollout curvature across outcomes</h2>{div2}
<h2>Trends: binomial GLM of binary success on log(size) and η</h2>{gl}
</body></html>"""
