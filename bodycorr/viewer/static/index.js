/*
 * bodycorr batch index: a sortable table of the scans of a batch, and the selected scan's viewer.
 *
 * Data: <script type="application/json" id="bodycorr-index"> with {title, summary, columns, rows},
 * each row {id, status, flagged, reason, shape_distance_mm, figures: {...}, href | embed}. A row with
 * "href" opens that per-scan page (a sibling file) in the iframe; a row with "embed" names a
 * <script type="application/json"> element holding the whole per-scan page as a JSON string (single-file mode), shown
 * through the iframe's srcdoc. Rows without either (failed, skipped) only show their reason.
 * Status for automated checks: the title becomes "bodycorr-index-ok" once the table is built.
 */
(function () {
  "use strict";

  function reportError(message) {
    var box = document.getElementById("bodycorr-errors");
    if (box) { box.style.display = "block"; box.appendChild(document.createTextNode(String(message) + "\n")); }
    document.title = "bodycorr-index-error";
  }
  window.addEventListener("error", function (e) { reportError("error: " + e.message); });

  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (text !== undefined) e.textContent = text;
    return e;
  }

  var data, sortKey = "shape_distance_mm", sortDir = -1, selected = null;

  /** The value a column sorts by: numbers numerically (missing last), text alphabetically. */
  function value(row, key) {
    if (key in row) return row[key];
    return row.figures ? row.figures[key] : undefined;
  }
  function compare(a, b) {
    var x = value(a, sortKey), y = value(b, sortKey);
    var nx = typeof x === "number", ny = typeof y === "number";
    if (x === undefined || x === null) return 1;
    if (y === undefined || y === null) return -1;
    if (nx && ny) return sortDir * (x - y);
    return sortDir * String(x).localeCompare(String(y));
  }
  function show(x) {
    if (x === undefined || x === null) return "-";
    if (typeof x === "number") return Math.abs(x) >= 100 || Number.isInteger(x) ? String(Math.round(x * 100) / 100) : x.toPrecision(3);
    if (typeof x === "boolean") return x ? "yes" : "no";
    return String(x);
  }

  function render() {
    var tbl = document.getElementById("index-table");
    tbl.innerHTML = "";
    var head = el("tr");
    data.columns.forEach(function (c) {
      var th = el("th", { "data-key": c[0] }, c[1]);
      if (c[0] === sortKey) th.className = sortDir > 0 ? "sorted-asc" : "sorted-desc";
      th.addEventListener("click", function () {
        if (sortKey === c[0]) sortDir = -sortDir; else { sortKey = c[0]; sortDir = c[0] === "id" ? 1 : -1; }
        render();
      });
      head.appendChild(th);
    });
    var thead = el("thead"); thead.appendChild(head); tbl.appendChild(thead);
    var body = el("tbody");
    data.rows.slice().sort(compare).forEach(function (r) {
      var cls = ["row", r.status];
      if (r.flagged) cls.push("flagged");
      if (r.status === "failed") cls.push("failed");
      if (selected === r.id) cls.push("selected");
      var tr = el("tr", { "class": cls.join(" "), "data-id": r.id });
      data.columns.forEach(function (c) {
        var td = el("td");
        var v = value(r, c[0]);
        if (c[0] === "status") td.appendChild(el("span", { "class": "badge " + r.status }, r.status));
        else if (c[0] === "flagged") { if (v) td.appendChild(el("span", { "class": "badge flag" }, "flagged")); }
        else td.textContent = show(v);
        tr.appendChild(td);
      });
      tr.addEventListener("click", function () { open(r); });
      body.appendChild(tr);
    });
    tbl.appendChild(body);
  }

  /** Show one scan in the right-hand pane. */
  function open(r) {
    selected = r.id;
    var pane = document.getElementById("index-view");
    pane.innerHTML = "";
    var bar = el("div", { "class": "placeholder", style: "padding:6px 10px" });
    bar.appendChild(el("b", {}, r.id + " "));
    if (r.href) {
      var a = el("a", { href: r.href, target: "_blank" }, "open in its own tab");
      bar.appendChild(a);
    }
    if (r.reason) bar.appendChild(el("div", {}, "reason: " + r.reason));
    pane.appendChild(bar);
    if (r.href || r.embed) {
      var frame = el("iframe", { title: "viewer of " + r.id, id: "index-frame" });
      if (r.embed) {
        // the per-scan page is stored as a JSON string (see index_page in bodycorr/viewer/page.py)
        frame.srcdoc = JSON.parse(document.getElementById(r.embed).textContent);
      } else frame.src = r.href;
      pane.appendChild(frame);
    } else {
      pane.appendChild(el("div", { "class": "placeholder" }, "No result to show for this scan (status " + r.status + ")."));
    }
    render();
  }

  function main() {
    data = JSON.parse(document.getElementById("bodycorr-index").textContent);
    var s = data.summary;
    document.getElementById("index-summary").textContent = s.text;
    render();
    // open the scan named in the URL hash (#scan=ID), else the first viewable row in the current order
    var want = (window.location.hash.match(/scan=([^&]+)/) || [])[1];
    var rows = data.rows.slice().sort(compare);
    var first = rows.filter(function (r) { return want ? r.id === decodeURIComponent(want) : (r.href || r.embed); })[0];
    if (first) open(first);
    if (document.title !== "bodycorr-index-error") document.title = "bodycorr-index-ok";
  }
  try { main(); } catch (e) { reportError(e && e.message ? e.message : e); }
})();
