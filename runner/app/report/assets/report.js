/* fmuloop report: interactive plots (plotly, inlined) and the diagram's click-to-select. */
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("fmuloop-data").textContent);
  var plots = Array.prototype.slice.call(document.querySelectorAll(".plot"));
  var rendered = {};

  function render(div) {
    if (rendered[div.id]) { Plotly.Plots.resize(div); return; }
    rendered[div.id] = true;
    var g = data.groups[+div.dataset.index];
    var traces = g.traces.map(function (tr) {
      return {x: tr.x, y: tr.y, name: tr.name, type: "scatter", mode: "lines",
              line: {width: 1.3}};
    });
    var layout = {title: {text: g.key + (g.decimated ? " (min/max of " + g.samples +
                                               " samples)" : ""), font: {size: 13}},
                  height: 300, margin: {l: 64, r: 16, t: 34, b: 70},
                  xaxis: {title: {text: "t (s)"}}, hovermode: "x unified",
                  legend: {orientation: "h", y: -0.32}, showlegend: traces.length > 1};
    Plotly.newPlot(div, traces, layout, {responsive: true, displaylogo: false});
  }

  function visible(div) { return !div.classList.contains("hidden"); }
  var observer = ("IntersectionObserver" in window) ? new IntersectionObserver(
    function (entries) {
      entries.forEach(function (e) { if (e.isIntersecting && visible(e.target)) render(e.target); });
    }, {rootMargin: "400px"}) : null;
  plots.forEach(function (d) { if (observer) observer.observe(d); else render(d); });

  var label = document.getElementById("selection-text");
  function select(title, keep) {
    var n = 0;
    plots.forEach(function (d) {
      var show = keep === null || keep(d);
      d.classList.toggle("hidden", !show);
      if (show) n += 1;
    });
    document.querySelectorAll(".diagram g.block").forEach(function (g) {
      g.classList.toggle("selected", title !== null && g.dataset.block === title.block);
    });
    if (title === null) label.textContent = "All logged signals (" + n + " plots).";
    else if (n === 0) label.textContent = title.text + ": nothing of it is logged (add it to log:).";
    else label.textContent = title.text + " (" + n + " plot" + (n > 1 ? "s" : "") + ").";
    if (title !== null) document.getElementById("signals").scrollIntoView();
    plots.forEach(function (d) {
      if (visible(d)) {
        var r = d.getBoundingClientRect();
        if (r.top < window.innerHeight + 400) render(d);
      }
    });
  }
  window.fmuloopSelect = select;

  document.querySelectorAll(".diagram g.block").forEach(function (g) {
    if (data.blocks.indexOf(g.dataset.block) >= 0) g.classList.add("logged");
    g.addEventListener("click", function () {
      var b = g.dataset.block;
      select({block: b, text: "Signals of block " + b},
             function (d) { return d.dataset.block === b; });
    });
  });
  document.querySelectorAll(".diagram g.wire").forEach(function (g) {
    g.addEventListener("click", function (ev) {
      ev.stopPropagation();
      var ends = [g.dataset.src, g.dataset.dst];
      select({block: null, text: "Signals of wire " + ends.join(" -> ")},
             function (d) { return ends.indexOf(d.dataset.key) >= 0; });
    });
  });
  document.getElementById("show-all").addEventListener("click", function () { select(null, null); });
  select(null, null);
})();
