/* gi-bench leaderboard: click a column header to sort (a second click reverses).
   Reads the sort values from the page's embedded JSON (<script id="leaderboard-data" type="application/json">),
   so the numbers sort exactly, not by their formatted text. "inf" sorts as +infinity, "-inf" as -infinity;
   missing values (null) always go last. No network, no libraries: works when opened from file://.
   The table's data-default-order is "1" while it is in the page's default ranking, else "0": the "than the method
   above" marks (.mark.vs-above) refer to that ranking, and the stylesheet greys them in any other order. */
(function () {
  "use strict";

  function numeric(value) {
    if (value === "inf") return Infinity;
    if (value === "-inf") return -Infinity;
    if (typeof value === "number" && isFinite(value)) return value;
    return null;
  }

  function sortKey(value, type) {
    if (value === null || value === undefined) return null;
    return type === "text" ? String(value).toLowerCase() : numeric(value);
  }

  function compare(a, b, dir) {
    if (a.key === null && b.key === null) return a.order - b.order;
    if (a.key === null) return 1;
    if (b.key === null) return -1;
    if (a.key < b.key) return -dir;
    if (a.key > b.key) return dir;
    return a.order - b.order;
  }

  function setUp(table, spec) {
    var tbody = table.tBodies[0];
    var cellsBySlug = {};
    spec.rows.forEach(function (row) { cellsBySlug[row.slug] = row.cells; });
    var headers = Array.prototype.slice.call(table.tHead.rows[0].cells);
    var initial = headers.filter(function (h) { return h.hasAttribute("aria-sort"); })[0] || null;
    var initialDir = initial ? initial.getAttribute("aria-sort") : null;

    function sortBy(th, dir) {
      var col = spec.columns[Number(th.getAttribute("data-col"))];
      var items = Array.prototype.slice.call(tbody.rows).map(function (tr) {
        var cells = cellsBySlug[tr.getAttribute("data-slug")] || {};
        return { tr: tr, order: Number(tr.getAttribute("data-order")), key: sortKey(cells[col.key], col.type) };
      });
      items.sort(function (a, b) { return compare(a, b, dir); });
      items.forEach(function (item) { tbody.appendChild(item.tr); });
      headers.forEach(function (h) { if (h !== th) h.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", dir === 1 ? "ascending" : "descending");
      var isDefault = th === initial && th.getAttribute("aria-sort") === initialDir;
      table.setAttribute("data-default-order", isDefault ? "1" : "0");
    }

    function onActivate(th) {
      var col = spec.columns[Number(th.getAttribute("data-col"))];
      var current = th.getAttribute("aria-sort");
      var dir;
      if (current === "ascending") dir = -1;
      else if (current === "descending") dir = 1;
      else dir = col.higher_is_better === true ? -1 : 1; // best first
      sortBy(th, dir);
    }

    headers.forEach(function (th) {
      if (!th.classList.contains("sortable")) return;
      th.addEventListener("click", function () { onActivate(th); });
      th.addEventListener("keydown", function (event) {
        if (event.key === "Enter" || event.key === " ") { event.preventDefault(); onActivate(th); }
      });
    });
  }

  function main() {
    var node = document.getElementById("leaderboard-data");
    if (!node) return;
    var data = JSON.parse(node.textContent);
    var table = document.getElementById("leaderboard");
    if (table && data.table) setUp(table, data.table);
    document.documentElement.setAttribute("data-ready", "1");
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
  else main();
})();
