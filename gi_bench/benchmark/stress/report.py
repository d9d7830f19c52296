"""The stress report: stress.json (every check), stress.md (a table per axis), stress.html (the same, standalone)."""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass
from pathlib import Path

from gi_bench import __version__
from gi_bench.benchmark.stress.checks import Check
from gi_bench.files import atomic_write_text
from gi_bench.machine import cpu_description
from gi_bench.timestamps import utc_now

REPORT_JSON, REPORT_MD, REPORT_HTML = "stress.json", "stress.md", "stress.html"


@dataclass
class StressReport:
    out: Path
    checks: list[Check]
    seconds: float

    @property
    def failed(self) -> list[Check]:
        """Failed checks that are not documented limitations (these set the exit code)."""
        return [c for c in self.checks if not c.passed and not c.known]

    @property
    def known(self) -> list[Check]:
        return [c for c in self.checks if not c.passed and c.known]

    def summary_line(self) -> str:
        passed = sum(c.passed for c in self.checks)
        return (f"gi-bench: stress: {len(self.checks)} checks, {passed} passed, {len(self.failed)} failed, "
                f"{len(self.known)} known limitation(s), in {self.seconds:.1f} s; report in "
                f"{str(self.out / REPORT_MD)!r}")


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.3g}"


def _rows(checks: list[Check]) -> list[list[str]]:
    return [[c.axis, c.case, c.subject, c.quantity, _fmt(c.value), _fmt(c.tolerance), "yes" if c.finite else "**no**",
             "pass" if c.passed else ("known limitation" if c.known else "**FAIL**"),
             (f"{c.known}. {c.note}" if c.known and not c.passed else c.note)] for c in checks]


HEAD = ["axis", "case", "subject", "quantity", "value", "tolerance", "finite", "result", "note"]


def markdown(checks: list[Check], meta: dict) -> str:
    lines = [f"# gi-bench stress report ({meta['profile']} profile)", "",
             f"Run {meta['created_utc']} on {meta['machine']}, gi-bench {meta['gi_bench_version']}, "
             f"{meta['seconds']:.0f} s. {meta['passed']} of {meta['total']} checks passed, {meta['failed']} failed, "
             f"{meta['known']} known limitation(s).", ""]
    axes = list(dict.fromkeys(c.axis for c in checks))
    for axis in axes:
        sub = [c for c in checks if c.axis == axis]
        lines += [f"## {axis}", "", "| " + " | ".join(HEAD[1:]) + " |", "|" + "---|" * (len(HEAD) - 1)]
        lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row[1:]) + " |" for row in _rows(sub)]
        lines.append("")
    return "\n".join(lines)


def html_page(checks: list[Check], meta: dict) -> str:
    body = [f"<h1>gi-bench stress report ({html.escape(meta['profile'])} profile)</h1>",
            f"<p>Run {html.escape(meta['created_utc'])} on {html.escape(meta['machine'])}; "
            f"{meta['passed']} of {meta['total']} checks passed.</p>"]
    for axis in dict.fromkeys(c.axis for c in checks):
        body.append(f"<h2>{html.escape(axis)}</h2><table><thead><tr>"
                    + "".join(f"<th>{h}</th>" for h in HEAD[1:]) + "</tr></thead><tbody>")
        for c, row in zip([c for c in checks if c.axis == axis], _rows([c for c in checks if c.axis == axis]),
                          strict=True):
            cls = "pass" if c.passed else ("known" if c.known else "fail")
            body.append(f'<tr class="{cls}">' + "".join(f"<td>{html.escape(cell.replace('**', ''))}</td>"
                                                        for cell in row[1:]) + "</tr>")
        body.append("</tbody></table>")
    style = ("body{font:14px/1.45 system-ui,sans-serif;margin:2em;color:#222}table{border-collapse:collapse;"
             "margin-bottom:1.5em}td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;vertical-align:top}"
             "tr.fail td{background:#fde8e8}tr.known td{background:#fdf6e3}th{background:#f5f5f5}")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>gi-bench stress report</title>"
            f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n")


def text_table(checks: list[Check]) -> str:
    rows = [[r[0], r[1], r[2], r[4], r[5], r[7].replace("*", "")] for r in _rows(checks)]
    head = ["axis", "case", "subject", "value", "tolerance", "result"]
    widths = [min(40, max(len(x) for x in col)) for col in zip(head, *rows, strict=True)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    out.append("  ".join("-" * w for w in widths))
    out += ["  ".join(c[:w].ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


def write_report(report: StressReport, config) -> None:
    """Write stress.json, stress.md and stress.html of `report` (a run of `config`) into ``report.out``."""
    meta = {"profile": config.profile, "seed": config.seed, "models": list(config.models),
            "created_utc": utc_now(precise=False),
            "machine": cpu_description(),
            "gi_bench_version": __version__, "seconds": report.seconds, "total": len(report.checks),
            "passed": sum(c.passed for c in report.checks), "known": len(report.known), "failed": len(report.failed)}
    out = report.out
    out.mkdir(parents=True, exist_ok=True)
    doc = {"kind": "gi-bench-stress-report", "version": 1, **meta, "checks": [c.to_dict() for c in report.checks]}
    atomic_write_text(out / REPORT_JSON, json.dumps(doc, indent=1) + "\n")
    atomic_write_text(out / REPORT_MD, markdown(report.checks, meta) + "\n")
    atomic_write_text(out / REPORT_HTML, html_page(report.checks, meta))
