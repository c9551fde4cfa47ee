"""One self-contained HTML page from the report dict: no external references, images inline."""

from __future__ import annotations

from html import escape
from typing import Any

__all__ = ["render_html"]

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#1d2430;background:#f6f7f9}
main{max-width:1480px;margin:0 auto;padding:24px 32px}
h1{font-size:22px;margin:0 0 4px} h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #d8dce3;padding-bottom:4px}
.sub{color:#5b6576;font-size:13px}
.verdict{padding:14px 18px;border-radius:8px;font-size:18px;font-weight:600;margin:16px 0}
.ok{background:#dff3e4;color:#14532d;border:1px solid #9bd3ab} .bad{background:#fde2e1;color:#7f1d1d;border:1px solid #f1a7a4}
table{border-collapse:collapse;font-size:13px;background:#fff;margin:6px 0}
td,th{border:1px solid #dde1e7;padding:4px 10px;text-align:left;vertical-align:top} th{background:#eef1f5}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#166534;font-weight:600} .fail{color:#b91c1c;font-weight:600} .okc{color:#166534} .warnc{color:#a16207;font-weight:600}
.grid{display:flex;flex-wrap:wrap;gap:24px} img{max-width:100%;background:#fff;border:1px solid #dde1e7;border-radius:6px}
.warn{background:#fff7e0;border:1px solid #f0d58c;padding:8px 12px;border-radius:6px;margin:6px 0;font-size:13px}
code{font-size:12px;background:#eef1f5;padding:1px 4px;border-radius:3px}
"""


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    if isinstance(x, (list, tuple)):
        return " × ".join(_num(v, digits) for v in x)
    return escape(str(x))


def _table(rows: list[tuple[str, Any]], head: tuple[str, ...] = ()) -> str:
    h = "<tr>" + "".join(f"<th>{escape(c)}</th>" for c in head) + "</tr>" if head else ""
    body = "".join(f"<tr><th>{escape(k)}</th><td class='num'>{_num(v)}</td></tr>" for k, v in rows)
    return f"<table>{h}{body}</table>"


def _img(embedded: dict[str, str], key: str, alt: str) -> str:
    if key not in embedded:
        return ""
    return f"<figure><img alt='{escape(alt)}' src='data:image/png;base64,{embedded[key]}'><figcaption class='sub'>{escape(alt)}</figcaption></figure>"


def render_html(r: dict[str, Any], embedded: dict[str, str], viewer: dict[str, Any] | None = None) -> str:
    """The page; ``viewer``: the 3D view's data (``report._viewer``), inlined with the viewer's script."""
    v, g, p = r["verdict"], r["geometry"], r["printability"]
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>printprep QA report: {escape(str(r['input'].get('file', '')))}</title>",
             f"<style>{CSS}</style></head><body><main>"]
    parts.append(f"<h1>QA report: {escape(str(r['input'].get('file', '')))}</h1>")
    parts.append(f"<div class='sub'>{escape(p['printer'])} (profile <code>{escape(p['profile'])}</code>) · {escape(r['created'])}</div>")
    ok = v["printable"]
    parts.append(f"<div class='verdict {'ok' if ok else 'bad'}'>{'✔ Printable' if ok else '✘ ' + escape(v['summary'])}</div>")
    for w in v["warnings"]:
        parts.append(f"<div class='warn'>{escape(w)}</div>")
    if v["problems"]:
        rows = "".join(
            f"<tr><td class='fail'>{escape(x['check'])}</td><td class='num'>{x['count']:,}</td><td>{escape(x['meaning'])}</td><td>{escape(x['what_to_do'])}</td></tr>"
            for x in v["problems"]
        )
        parts.append(f"<table><tr><th>failed check</th><th>count</th><th>what it means</th><th>what to do</th></tr>{rows}</table>")
    parts.append("<h2>Pictures</h2><div class='grid'>")
    for key, alt in (("views", "the part on the printer's bed"), ("overhang", "overhangs that need supports"),
                     ("thickness", "wall thickness"), ("deviation", "deviation from the scan")):
        parts.append(_img(embedded, key, alt))
    parts.append("</div>")
    if viewer is not None:
        from printprep.view.embed import viewer_html

        parts.append(viewer_html(viewer["payload"], viewer["caption"], viewer["layers"]))
    parts.append("<h2>Printability</h2><div class='grid'>")
    pl = p["placement"]
    fit_rows = [("fits", p["fits"]), ("part size (mm)", pl["size_mm"]), ("available (mm)", pl["available_mm"]),
                ("overshoot (mm)", pl["overshoot_mm"])] + [(f"margin {k} (mm)", val) for k, val in pl["margins_mm"].items()]
    parts.append(_table(fit_rows, ("fit", "")))
    if p.get("checks"):
        rows = "".join(
            f"<tr><td>{escape(c['name'])}</td><td class='{'fail' if c['status'] == 'fail' else 'warnc' if c['status'] == 'warn' else 'okc'}'>{escape(c['status'])}</td>"
            f"<td class='num'>{_num(c['figure'])}</td><td class='num'>{_num(c['threshold'])}</td><td>{escape(c['unit'])}</td>"
            f"<td>{escape(c['detail'])}</td><td>{escape(c['advice'])}</td></tr>" for c in p["checks"]
        )
        parts.append("</div><h3>What the printer can print</h3><table><tr><th>check</th><th>result</th><th>figure</th><th>threshold</th>"
                     f"<th>unit</th><th>detail</th><th>what to do</th></tr>{rows}</table><div class='grid'>")
    tw = p["thin_walls"]
    wall_rows = [("minimum wall (mm)", p["min_wall_mm"])]
    if tw:
        wall_rows += [("surface thinner than that", f"{tw['share_thin']:.1%}"), ("thinnest (mm)", tw["min_mm"]), ("median (mm)", tw["median_mm"]), ("samples", tw["samples"])]
    oh = p["overhang"]
    wall_rows += [(f"overhang area > {oh['angle_deg']:g}° (mm²)", oh["area_mm2"]), ("overhang share", f"{oh['share']:.1%}"),
                  (f"mass ({p['material']}, g)", p["mass_g"]), ("filament (m)", p["filament_length_m"])]
    parts.append(_table(wall_rows, ("walls, supports, material", "")))
    if tw and tw["thin_spots"]:
        rows = "".join(f"<tr><td class='num'>{_num(s['center_mm'])}</td><td class='num'>{s['samples']}</td><td class='num'>{_num(s['min_mm'])}</td></tr>" for s in tw["thin_spots"])
        parts.append(f"<table><tr><th>thin spot at (mm)</th><th>samples</th><th>thinnest (mm)</th></tr>{rows}</table>")
    parts.append("</div>")
    if r["fidelity"]:
        f = r["fidelity"]
        parts.append("<h2>Fidelity to the scan</h2>")
        parts.append(_table([("points compared", f["points_used"]), ("mean (mm)", f["mean_mm"]), ("RMS (mm)", f["rms_mm"]),
                             ("95th percentile (mm)", f["p95_mm"]), ("max (mm)", f["max_mm"]),
                             (f"within {f['tolerance_mm']:g} mm", f"{f['share_within']:.1%}")]))
    parts.append("<h2>Geometry</h2><div class='grid'>")
    parts.append(_table([("volume (mm³)", g["volume_mm3"]), ("volume (cm³)", g["volume_cm3"]), ("surface area (mm²)", g["area_mm2"]),
                         ("size (mm)", g["size_mm"]), ("bbox min (mm)", g["bbox_min_mm"]), ("bbox max (mm)", g["bbox_max_mm"]),
                         ("centre of mass (mm)", g["center_of_mass_mm"]), ("shells", len(g["shells"])), ("genus", g["genus"]),
                         ("Euler characteristic", g["euler_characteristic"])]))
    if g["shells"]:
        rows = "".join(f"<tr><td class='num'>{s['index']}</td><td class='num'>{s['faces']:,}</td><td class='num'>{_num(s['volume_mm3'])}</td><td>{_num(s['closed'])}</td></tr>" for s in g["shells"][:20])
        parts.append(f"<table><tr><th>shell</th><th>faces</th><th>volume (mm³)</th><th>closed</th></tr>{rows}</table>")
    parts.append("</div>")
    t = r["topology"]
    names = list(t["after_repair"].keys())
    rows = "".join(
        f"<tr><th>{escape(n)}</th><td class='num'>{_num(t['before_repair'].get(n))}</td><td class='num'>{_num(t['after_repair'].get(n))}</td></tr>" for n in names
    )
    parts.append(f"<h2>Topology before and after repair</h2><table><tr><th>check</th><th>input</th><th>output</th></tr>{rows}</table>")
    if t["repair_steps"]:
        rows = "".join(f"<tr><td>{escape(s['name'])}</td><td>{escape(s['action'])}</td><td>{escape(', '.join(f'{k} {_num(val)}' for k, val in s['changes'].items()))}</td></tr>" for s in t["repair_steps"])
        parts.append(f"<table><tr><th>step</th><th>action</th><th>changes</th></tr>{rows}</table>")
    if r["meshing"]:
        mm = r["meshing"]
        parts.append("<h2>Meshing (MCA)</h2>")
        parts.append(_table([("rule", mm["rule"]), ("alpha", mm["alpha"]), ("alpha unit", mm["alpha_units"]), ("solid (carved, manifold)", mm["solid"]),
                             ("planar cloud", mm["planar"]), ("spectrum min", mm["spectrum"]["min"]), ("spectrum median", mm["spectrum"]["median"]),
                             ("spectrum max", mm["spectrum"]["max"]), ("point spacing (median)", mm["spacing"]), ("points", mm["points"]),
                             ("tetrahedra / triangles", mm["simplices"]), ("Delaunay by", mm["delaunay"])] + [(f"time {k} (s)", val) for k, val in mm["timings_s"].items()]))
    i = r["input"]
    sm, simp, shell, relief = i.get("smoothing") or {}, i.get("simplification") or {}, i.get("shell") or {}, i.get("relief") or {}
    if sm or simp or shell or relief:
        from printprep.simplify import patch_note

        finish: list[tuple[str, Any]] = []
        if shell:
            th = shell["measured"]
            finish.append(("shell", f"{_num(shell['thickness'])} mm behind the scanned surface; measured {_num(th['median'])} mm "
                                    f"(5-95%: {_num(th['p5'])}-{_num(th['p95'])} mm); {shell['cavities_filled']} cavities filled, "
                                    f"{shell['bodies_dropped']} crumbs dropped"
                                    + (f"; cut from the scan's relief seen along ({', '.join(f'{c:.3f}' for c in shell['relief']['direction'])})"
                                       if shell.get("relief") else "")))
        if relief:
            finish.append(("relief", f"seen along ({', '.join(f'{c:.3f}' for c in relief['direction'])}): walls from the scan's rim to a flat back "
                                     f"{_num(relief['back'])} mm behind its deepest point; {relief['points_left_out']} points left out of the footprint"))
        if sm:
            finish.append(("smoothed", f"yes: noise {_num(sm['noise'])} mm; points moved {_num(sm['moved_mean'])} mm on average, "
                                     f"at most {_num(sm['moved_max'])} mm; {sm.get('points_on_planes', 0)} of them onto planes (flat faces), "
                                     "the rest onto quadrics" if sm["done"] else f"no ({sm.get('why') or 'not asked'})"))
        if simp:
            finish.append(("simplified", f"{simp['faces_before']} -> {simp['faces_after']} faces; the full-resolution surface is within "
                                       f"{_num(simp['deviation_max'])} mm of the written one (tolerance {_num(simp['tolerance'])} mm){patch_note(simp)}"
                         if simp["done"] else f"no ({simp['why']})"))
        parts.append("<h2>Surface: relief or shell, smoothing and simplification</h2>")
        parts.append(_table(finish))
    parts.append("<h2>Input</h2>")
    parts.append(_table([(k, val) for k, val in i.items() if not isinstance(val, dict)] + [(f"thinning {k}", val) for k, val in (i.get("thinning") or {}).items()]))
    parts.append("<h2>Provenance</h2>")
    parts.append(_table([("command", r["command"])] + [(k, val) for k, val in r["versions"].items()] + [(f"time {k} (s)", val) for k, val in r["timings_s"].items()]))
    parts.append("</main></body></html>")
    return "".join(parts)
