/* Interactive 3-D views of the report (pipeline/report/view3d.py): every
 * <canvas class="view3d" data-mesh="ID"> is drawn from the JSON mesh in the element #ID.
 * 2-D canvas, orthographic projection, flat-shaded triangles sorted back to front
 * (painter's algorithm). Drag to rotate, wheel to zoom, double-click to reset.
 * After each drawing the canvas's data-drawn-pixels attribute holds the number of
 * pixels that differ from the background; script errors go to <html data-js-errors>. */
(function () {
  "use strict";
  var root = document.documentElement;
  function recordError(text) {
    var prev = root.getAttribute("data-js-errors");
    root.setAttribute("data-js-errors", (prev ? prev + " | " : "") + text);
  }
  window.addEventListener("error", function (e) {
    recordError((e.message || "error") + " (" + (e.filename || "") + ":" + (e.lineno || 0) + ")");
  });
  window.addEventListener("unhandledrejection", function (e) {
    recordError("unhandled rejection: " + e.reason);
  });

  var BACKGROUND = [255, 255, 255];
  var LIGHT = normalise([-0.35, 0.45, 0.82]);

  function normalise(v) {
    var n = Math.hypot(v[0], v[1], v[2]) || 1;
    return [v[0] / n, v[1] / n, v[2] / n];
  }
  function rgb(hex) {
    var h = hex.replace("#", "");
    return [parseInt(h.slice(0, 2), 16), parseInt(h.slice(2, 4), 16), parseInt(h.slice(4, 6), 16)];
  }
  // world (a_x, a_y, alpha) -> camera (x right, y up, z towards the viewer): a turn by yaw
  // about the alpha axis, then a tilt by pitch about the screen's x axis
  function camera(v, yaw, pitch) {
    var cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
    var x = cy * v[0] - sy * v[1];
    var d = sy * v[0] + cy * v[1];       // depth before the tilt (away from the viewer)
    var z = v[2];
    return [x, cp * z + sp * d, sp * z - cp * d];
  }

  function View(canvas, mesh) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.mesh = mesh;
    this.colours = mesh.legend.map(function (e) { return rgb(e[1]); });
    // the set's extent along each axis: [[-x, -y, -alpha] magnitudes, [+x, +y, +alpha]]
    this.extent = [[0, 0, 0], [0, 0, 0]];
    for (var k = 0; k < mesh.vertices.length; k++) {
      for (var i = 0; i < 3; i++) {
        var c = mesh.vertices[k][i];
        this.extent[0][i] = Math.max(this.extent[0][i], -c);
        this.extent[1][i] = Math.max(this.extent[1][i], c);
      }
    }
    this.reset();
    this.listen();
    this.draw();
  }
  View.prototype.reset = function () {
    this.yaw = -0.6;
    this.pitch = 0.45;
    this.zoom = 1.0;
  };
  View.prototype.listen = function () {
    var self = this, drag = null;
    var c = this.canvas;
    c.addEventListener("pointerdown", function (e) {
      drag = [e.clientX, e.clientY];
      if (c.setPointerCapture) { c.setPointerCapture(e.pointerId); }
    });
    c.addEventListener("pointermove", function (e) {
      if (!drag) { return; }
      self.yaw += (e.clientX - drag[0]) * 0.01;
      self.pitch = Math.max(-1.5, Math.min(1.5, self.pitch + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      self.draw();
    });
    function end() { drag = null; }
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
    c.addEventListener("wheel", function (e) {
      e.preventDefault();
      self.zoom = Math.max(0.3, Math.min(5, self.zoom * Math.exp(-e.deltaY * 0.001)));
      self.draw();
    }, { passive: false });
    c.addEventListener("dblclick", function () { self.reset(); self.draw(); });
  };
  View.prototype.draw = function () {
    var ctx = this.ctx, w = this.canvas.width, h = this.canvas.height;
    var m = this.mesh, yaw = this.yaw, pitch = this.pitch;
    var s = 0.3 * Math.min(w, h) * this.zoom, cx = w / 2, cy = h / 2;
    ctx.fillStyle = "rgb(" + BACKGROUND.join(",") + ")";
    ctx.fillRect(0, 0, w, h);
    var P = m.vertices.map(function (v) { return camera(v, yaw, pitch); });
    var order = m.faces.map(function (f, i) {
      return [P[f[0]][2] + P[f[1]][2] + P[f[2]][2], i];
    });
    order.sort(function (a, b) { return a[0] - b[0]; });   // farthest first
    this.drawAxes(s, cx, cy, -1);
    for (var n = 0; n < order.length; n++) {
      var f = m.faces[order[n][1]], a = P[f[0]], b = P[f[1]], c = P[f[2]];
      var u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]], v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
      var nrm = normalise([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                           u[0] * v[1] - u[1] * v[0]]);
      var lit = nrm[0] * LIGHT[0] + nrm[1] * LIGHT[1] + nrm[2] * LIGHT[2];
      var k = nrm[2] >= 0 ? 0.62 + 0.38 * Math.max(0, lit) : 0.5;  // back faces dim
      var col = this.colours[m.face_colour[order[n][1]]];
      var css = "rgb(" + Math.round(col[0] * k) + "," + Math.round(col[1] * k) + "," +
                Math.round(col[2] * k) + ")";
      ctx.beginPath();
      ctx.moveTo(cx + s * a[0], cy - s * a[1]);
      ctx.lineTo(cx + s * b[0], cy - s * b[1]);
      ctx.lineTo(cx + s * c[0], cy - s * c[1]);
      ctx.closePath();
      ctx.fillStyle = css;
      ctx.strokeStyle = css;             // hides the seams between triangles
      ctx.lineWidth = 0.6;
      ctx.fill();
      ctx.stroke();
    }
    this.drawAxes(s, cx, cy, 1);
    this.canvas.setAttribute("data-drawn-pixels", String(this.countPixels()));
  };
  // the three axes, -1.25 to 1.25 (scaled units). side -1 (before the surface): the
  // half-axes pointing away from the viewer, whole; side 1 (after it): the half-axes
  // pointing towards the viewer beyond the set's extent along them (inside it they are
  // hidden by the surface), and the labels
  View.prototype.drawAxes = function (s, cx, cy, side) {
    var ctx = this.ctx, m = this.mesh, yaw = this.yaw, pitch = this.pitch;
    ctx.lineWidth = 1;
    ctx.font = "12px sans-serif";
    ctx.strokeStyle = "#555";
    for (var i = 0; i < 3; i++) {
      var e = [0, 0, 0];
      e[i] = 1.25;
      var p = camera(e, yaw, pitch);
      for (var sign = -1; sign <= 1; sign += 2) {
        var tip = [sign * p[0], sign * p[1], sign * p[2]];
        var front = tip[2] >= 0;
        if ((side < 0) === front) { continue; }
        var from = front ? this.extent[sign > 0 ? 1 : 0][i] / 1.25 : 0;
        ctx.beginPath();
        ctx.moveTo(cx + s * tip[0] * from, cy - s * tip[1] * from);
        ctx.lineTo(cx + s * tip[0], cy - s * tip[1]);
        ctx.stroke();
      }
      if (side > 0) {
        ctx.fillStyle = "#222";
        var label = m.axes[i][0] + " (" + m.scale[i] + " " + m.axes[i][1] + ")";
        ctx.fillText(label, cx + s * p[0] * 1.04 + 3, cy - s * p[1] * 1.04);
      }
    }
  };
  View.prototype.countPixels = function () {
    var data = this.ctx.getImageData(0, 0, this.canvas.width, this.canvas.height).data;
    var count = 0;
    for (var i = 0; i < data.length; i += 4) {
      if (data[i] !== BACKGROUND[0] || data[i + 1] !== BACKGROUND[1] ||
          data[i + 2] !== BACKGROUND[2]) { count++; }
    }
    return count;
  };

  function start() {
    var canvases = document.querySelectorAll("canvas.view3d");
    for (var i = 0; i < canvases.length; i++) {
      var c = canvases[i];
      var src = document.getElementById(c.getAttribute("data-mesh"));
      if (!src) { recordError("no mesh element #" + c.getAttribute("data-mesh")); continue; }
      new View(c, JSON.parse(src.textContent));
    }
    root.setAttribute("data-views-ready", String(canvases.length));
  }
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
