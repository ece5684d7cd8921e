/*
 * bodycorr viewer: draws one correspondence result with raw WebGL 1 (no library).
 *
 * The page holds the scene as JSON in <script type="application/json" id="bodycorr-data"> (built by
 * bodycorr/viewer/payload.py): meshes as base64 float32 positions / uint32 triangles, already in a
 * "viewer frame" (subject up = +y, facing +z), per-stage distances of the scan vertices to the fit
 * (mm), landmarks, and the report's figures. This file
 *   - decodes the meshes and computes vertex normals,
 *   - draws them with a Lambert-shaded mesh shader (per-vertex colours, two-sided headlight),
 *     landmarks as round screen-space point sprites shaded like small spheres, and lines
 *     between predicted and ground-truth landmarks,
 *   - runs an orbit camera (drag: orbit, shift- or right-drag: pan, wheel / pinch: zoom,
 *     double-click: reset; one-finger touch orbits),
 *   - builds the side panel (stage and layer toggles, heat-map legend and scale, key figures).
 *
 * Status for automated checks: after the first successful draw, document.title becomes
 * "bodycorr-viewer-ok" and #bodycorr-status gets data-status="ok" plus the fraction of canvas pixels
 * that are not background (data-nonblank). Any error goes into #bodycorr-errors and sets the title to
 * "bodycorr-viewer-error".
 */
(function () {
  "use strict";

  // ------------------------------------------------------------------------------------------
  // status and errors

  function reportError(message) {
    var box = document.getElementById("bodycorr-errors");
    if (box) {
      var line = document.createElement("div");
      line.textContent = String(message);
      box.appendChild(line);
      box.style.display = "block";
    }
    document.title = "bodycorr-viewer-error";
    var st = document.getElementById("bodycorr-status");
    if (st) st.setAttribute("data-status", "error");
  }
  window.addEventListener("error", function (e) {
    reportError("error: " + e.message + (e.lineno ? " (line " + e.lineno + ")" : ""));
  });
  window.addEventListener("unhandledrejection", function (e) { reportError("unhandled rejection: " + e.reason); });

  // ------------------------------------------------------------------------------------------
  // decoding

  /** A typed array (Float32Array or Uint32Array) from base64 of its little-endian bytes. */
  function decode(b64, Type) {
    var bin = atob(b64), n = bin.length, bytes = new Uint8Array(n);
    for (var i = 0; i < n; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  /** Area-weighted unit vertex normals (the cross product's length is twice the area). */
  function vertexNormals(pos, faces) {
    var n = new Float32Array(pos.length);
    for (var t = 0; t < faces.length; t += 3) {
      var a = 3 * faces[t], b = 3 * faces[t + 1], c = 3 * faces[t + 2];
      var ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
      var vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
      var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      n[a] += nx; n[a + 1] += ny; n[a + 2] += nz;
      n[b] += nx; n[b + 1] += ny; n[b + 2] += nz;
      n[c] += nx; n[c + 1] += ny; n[c + 2] += nz;
    }
    for (var i = 0; i < n.length; i += 3) {
      var l = Math.hypot(n[i], n[i + 1], n[i + 2]) || 1;
      n[i] /= l; n[i + 1] /= l; n[i + 2] /= l;
    }
    return n;
  }

  // ------------------------------------------------------------------------------------------
  // 4x4 matrices, column-major as WebGL expects

  function perspective(fovy, aspect, near, far) {
    var f = 1 / Math.tan(fovy / 2), r = 1 / (near - far);
    return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * r, -1, 0, 0, 2 * far * near * r, 0]);
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function normalize(a) { var l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  /** World -> camera (camera at eye looking at target, camera looks down -z). */
  function lookAt(eye, target, up) {
    var z = normalize(sub(eye, target)), x = normalize(cross(up, z)), y = cross(z, x);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
      -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
  }
  /** m (4x4) times the point p (w = 1); returns [x, y, z, w]. */
  function apply(m, p) {
    var r = [0, 0, 0, 0];
    for (var i = 0; i < 4; i++) r[i] = m[i] * p[0] + m[4 + i] * p[1] + m[8 + i] * p[2] + m[12 + i];
    return r;
  }

  // ------------------------------------------------------------------------------------------
  // shaders

  var MESH_VS = [
    "attribute vec3 aPos; attribute vec3 aNormal; attribute vec3 aColor;",
    "uniform mat4 uProj; uniform mat4 uView; uniform vec3 uOffset;",
    "varying vec3 vNormal; varying vec3 vColor;",
    "void main() {",
    "  vNormal = (uView * vec4(aNormal, 0.0)).xyz;",   // the view matrix is a rotation + translation
    "  vColor = aColor;",
    "  gl_Position = uProj * uView * vec4(aPos + uOffset, 1.0);",
    "}"].join("\n");
  // Lambert shading with a light near the camera; abs() makes it two-sided, so scans whose
  // triangles are not consistently oriented still look right.
  var MESH_FS = [
    "precision mediump float;",
    "varying vec3 vNormal; varying vec3 vColor; uniform float uAlpha;",
    "void main() {",
    "  vec3 n = normalize(vNormal);",
    "  float key = abs(dot(n, normalize(vec3(-0.35, 0.45, 1.0))));",
    "  float fill = 0.25 * abs(dot(n, normalize(vec3(0.6, -0.2, 0.4))));",
    "  gl_FragColor = vec4(vColor * (0.22 + 0.68 * key + fill), uAlpha);",
    "}"].join("\n");
  // Points: gl.POINTS sprites of a fixed pixel size, lifted towards the camera by uLift (meters) so
  // that landmarks lying on the surface are not half buried in it.
  var POINT_VS = [
    "attribute vec3 aPos; attribute vec3 aColor;",
    "uniform mat4 uProj; uniform mat4 uView; uniform float uSize; uniform float uLift;",
    "varying vec3 vColor;",
    "void main() {",
    "  vec4 p = uView * vec4(aPos, 1.0); p.z += uLift;",
    "  gl_Position = uProj * p; gl_PointSize = uSize; vColor = aColor;",
    "}"].join("\n");
  var POINT_FS = [
    "precision mediump float;",
    "varying vec3 vColor; uniform float uAlpha;",
    "void main() {",
    "  vec2 c = gl_PointCoord * 2.0 - 1.0; float r2 = dot(c, c);",
    "  if (r2 > 1.0) discard;",
    "  vec3 n = vec3(c.x, -c.y, sqrt(1.0 - r2));",                 // the normal of a sphere seen head on
    "  float d = 0.35 + 0.65 * max(dot(n, normalize(vec3(-0.4, 0.5, 1.0))), 0.0);",
    "  vec3 col = r2 > 0.70 ? vec3(0.05) : vColor * d;",            // dark rim
    "  gl_FragColor = vec4(col, uAlpha);",
    "}"].join("\n");
  var LINE_VS = "attribute vec3 aPos; uniform mat4 uProj; uniform mat4 uView;\n" +
    "void main() { gl_Position = uProj * uView * vec4(aPos, 1.0); }";
  var LINE_FS = "precision mediump float; uniform vec4 uColor; void main() { gl_FragColor = uColor; }";

  function compile(gl, type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
    return s;
  }
  function program(gl, vs, fs) {
    var p = gl.createProgram();
    gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, vs));
    gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(p));
    var info = { prog: p, attr: {}, uni: {} };
    var na = gl.getProgramParameter(p, gl.ACTIVE_ATTRIBUTES), nu = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
    for (var i = 0; i < na; i++) { var a = gl.getActiveAttrib(p, i).name; info.attr[a] = gl.getAttribLocation(p, a); }
    for (var j = 0; j < nu; j++) { var u = gl.getActiveUniform(p, j).name; info.uni[u] = gl.getUniformLocation(p, u); }
    return info;
  }
  function buffer(gl, target, data, usage) {
    var b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, data, usage || gl.STATIC_DRAW);
    return b;
  }
  function bindAttr(gl, loc, buf, size) {
    if (loc === undefined || loc < 0) return;
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
  }

  // ------------------------------------------------------------------------------------------
  // colours

  var SCAN_GREY = [0.78, 0.78, 0.80], FIT_COLOR = [0.96, 0.66, 0.38], NO_DATA_COLOR = [0.35, 0.45, 0.95];
  var PRED_COLOR = [0.85, 0.10, 0.10], GT_COLOR = [0.10, 0.75, 0.20], OPTION_COLOR = [0.55, 0.25, 0.85];

  /** RGB of value t in [0, 1] from the lookup table (linear interpolation between samples). */
  function lutColor(lut, t) {
    t = Math.min(1, Math.max(0, t)) * (lut.length - 1);
    var i = Math.min(lut.length - 2, Math.floor(t)), f = t - i, a = lut[i], b = lut[i + 1];
    return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
  }

  // ------------------------------------------------------------------------------------------
  // the viewer

  function Viewer(canvas, scene) {
    var gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true }) ||
      canvas.getContext("experimental-webgl", { preserveDrawingBuffer: true });
    if (!gl) throw new Error("WebGL is not available in this browser");
    if (!gl.getExtension("OES_element_index_uint")) throw new Error("WebGL extension OES_element_index_uint missing");
    this.gl = gl;
    this.canvas = canvas;
    this.scene = scene;
    this.meshProg = program(gl, MESH_VS, MESH_FS);
    this.pointProg = program(gl, POINT_VS, POINT_FS);
    this.lineProg = program(gl, LINE_VS, LINE_FS);
    this.meshes = {};
    this.state = {
      stage: scene.stages.length ? scene.stages[scene.stages.length - 1] : null,
      layers: { scan: true, fit: true, heat: !!scene.meshes.scan && scene.stages.length > 0, corr: false,
                nodata: !!scene.no_data, landmarks: true, ground_truth: true, labels: false },
      layout: "beside", fitAlpha: 1.0, heatMax: scene.heat_max_mm || 10, option: -1
    };
    this.labels = [];
    this._loadMeshes();
    this._loadPoints();
    this._initCamera();
    this._bindInput();
  }

  Viewer.prototype._loadMeshes = function () {
    var gl = this.gl, sc = this.scene, self = this, bbMin = [Infinity, Infinity, Infinity], bbMax = [-Infinity, -Infinity, -Infinity];
    Object.keys(sc.meshes).forEach(function (name) {
      var m = sc.meshes[name];
      var pos = decode(m.positions, Float32Array);
      var faces = decode(m.faces || sc.meshes[m.faces_of].faces, Uint32Array);
      for (var i = 0; i < pos.length; i++) {
        var k = i % 3;
        if (pos[i] < bbMin[k]) bbMin[k] = pos[i];
        if (pos[i] > bbMax[k]) bbMax[k] = pos[i];
      }
      var nv = pos.length / 3, col = new Float32Array(pos.length);
      var base = name === "scan" ? SCAN_GREY : FIT_COLOR;
      for (var v = 0; v < nv; v++) col.set(base, 3 * v);
      self.meshes[name] = {
        nv: nv, count: faces.length, pos: pos,
        posBuf: buffer(gl, gl.ARRAY_BUFFER, pos), nrmBuf: buffer(gl, gl.ARRAY_BUFFER, vertexNormals(pos, faces)),
        colBuf: buffer(gl, gl.ARRAY_BUFFER, col, gl.DYNAMIC_DRAW), idxBuf: buffer(gl, gl.ELEMENT_ARRAY_BUFFER, faces),
        heat: {}
      };
    });
    if (sc.meshes.scan) {
      Object.keys(sc.heat).forEach(function (stage) { self.meshes.scan.heat[stage] = decode(sc.heat[stage], Float32Array); });
    }
    // correspondence colours: template parts on the fit (every stage: same topology) and carried to the scan
    function rgb(b64) { var u = decode(b64, Uint8Array), f = new Float32Array(u.length); for (var i = 0; i < u.length; i++) f[i] = u[i] / 255; return f; }
    if (sc.corr_colors) {
      var fitRgb = sc.corr_colors.fit ? rgb(sc.corr_colors.fit) : null;
      sc.stages.forEach(function (st) { if (fitRgb && self.meshes[st].nv * 3 === fitRgb.length) self.meshes[st].corr = fitRgb; });
      if (sc.corr_colors.scan && self.meshes.scan) self.meshes.scan.corr = rgb(sc.corr_colors.scan);
    }
    // fit vertices that had no scan data under them (a partial scan), marked on the final fit
    if (sc.no_data && self.meshes.shape) {
      var nd = decode(sc.no_data, Uint8Array);
      if (nd.length === self.meshes.shape.nv) self.meshes.shape.noData = nd;
    }
    this.bbMin = bbMin; this.bbMax = bbMax;
    // "beside" layout: the fit stands to the scan's right (the viewer's +x), one body width apart
    this.besideOffset = [(sc.meshes.scan ? 1.15 : 0) * (sc.extent_x || (bbMax[0] - bbMin[0])), 0, 0];
  };

  /** Landmark point buffers: predicted, ground truth, the selected alternative option. */
  Viewer.prototype._loadPoints = function () {
    var gl = this.gl, lm = this.scene.landmarks;
    this.pointSets = {};
    var self = this;
    function make(key, pts, color) {
      if (!pts) return;
      var flat = new Float32Array(pts.length * 3), col = new Float32Array(pts.length * 3);
      pts.forEach(function (p, i) { flat.set(p, 3 * i); col.set(color, 3 * i); });
      self.pointSets[key] = { n: pts.length, pts: pts, posBuf: buffer(gl, gl.ARRAY_BUFFER, flat), colBuf: buffer(gl, gl.ARRAY_BUFFER, col) };
    }
    make("landmarks", lm.predicted, PRED_COLOR);
    make("ground_truth", lm.ground_truth, GT_COLOR);
    (this.scene.options || []).forEach(function (o, i) { make("option" + i, o.points, OPTION_COLOR); });
    if (lm.predicted && lm.ground_truth) {
      var seg = new Float32Array(lm.predicted.length * 6);
      lm.predicted.forEach(function (p, i) { seg.set(p, 6 * i); seg.set(lm.ground_truth[i], 6 * i + 3); });
      this.gtLines = { n: lm.predicted.length * 2, buf: buffer(gl, gl.ARRAY_BUFFER, seg) };
    }
  };

  // ------------------------------------------------------------------------------------------
  // camera

  Viewer.prototype._initCamera = function () {
    var c = [0, 0, 0], r = 0;
    var lo = this.bbMin.slice(), hi = this.bbMax.slice();
    if (this.state.layout === "beside" && this.scene.meshes.scan && this.scene.stages.length) hi[0] += this.besideOffset[0];
    for (var k = 0; k < 3; k++) { c[k] = (lo[k] + hi[k]) / 2; r = Math.max(r, (hi[k] - lo[k]) / 2); }
    var yaw = this.home ? this.home.yaw : 0;
    this.home = { target: c, yaw: yaw, pitch: 0.08, halfW: (hi[0] - lo[0]) / 2, halfH: (hi[1] - lo[1]) / 2, depth: hi[2] - lo[2] };
    this.fovy = 30 * Math.PI / 180;
    this.resetView();
  };
  Viewer.prototype.resetView = function () {
    var h = this.home, aspect = Math.max(0.2, this.canvas.clientWidth / Math.max(1, this.canvas.clientHeight));
    // distance at which the front view's box fits both vertically and horizontally, with a margin
    var t = Math.tan(this.fovy / 2), fitV = h.halfH / t, fitH = h.halfW / (t * aspect);
    this.cam = { target: h.target.slice(), dist: 1.1 * Math.max(fitV, fitH) + h.depth / 2, yaw: h.yaw, pitch: h.pitch };
    this.requestDraw();
  };
  Viewer.prototype._matrices = function () {
    var c = this.cam, cp = Math.cos(c.pitch);
    var eye = [c.target[0] + c.dist * cp * Math.sin(c.yaw), c.target[1] + c.dist * Math.sin(c.pitch),
      c.target[2] + c.dist * cp * Math.cos(c.yaw)];
    var w = this.canvas.width, h = this.canvas.height;
    return { view: lookAt(eye, c.target, [0, 1, 0]), proj: perspective(this.fovy, w / h, c.dist / 50, c.dist * 10), eye: eye };
  };

  Viewer.prototype._bindInput = function () {
    var self = this, cv = this.canvas, drag = null, pinch = null;
    cv.addEventListener("contextmenu", function (e) { e.preventDefault(); });
    cv.addEventListener("mousedown", function (e) {
      drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey || e.button === 1 };
      e.preventDefault();
    });
    window.addEventListener("mouseup", function () { drag = null; });
    window.addEventListener("mousemove", function (e) {
      if (!drag) return;
      self._dragBy(e.clientX - drag.x, e.clientY - drag.y, drag.pan);
      drag.x = e.clientX; drag.y = e.clientY;
    });
    cv.addEventListener("wheel", function (e) {
      e.preventDefault();
      self.cam.dist *= Math.exp(Math.max(-1, Math.min(1, e.deltaY * 0.0015)));
      self.requestDraw();
    }, { passive: false });
    cv.addEventListener("dblclick", function () { self.resetView(); });
    // touch: one finger orbits, two fingers pinch to zoom (and pan with their midpoint)
    cv.addEventListener("touchstart", function (e) {
      if (e.touches.length === 1) drag = { x: e.touches[0].clientX, y: e.touches[0].clientY, pan: false };
      if (e.touches.length === 2) {
        var a = e.touches[0], b = e.touches[1];
        pinch = { d: Math.hypot(a.clientX - b.clientX, a.clientY - b.clientY), x: (a.clientX + b.clientX) / 2, y: (a.clientY + b.clientY) / 2 };
        drag = null;
      }
      e.preventDefault();
    }, { passive: false });
    cv.addEventListener("touchmove", function (e) {
      if (drag && e.touches.length === 1) {
        self._dragBy(e.touches[0].clientX - drag.x, e.touches[0].clientY - drag.y, false);
        drag.x = e.touches[0].clientX; drag.y = e.touches[0].clientY;
      } else if (pinch && e.touches.length === 2) {
        var a = e.touches[0], b = e.touches[1], d = Math.hypot(a.clientX - b.clientX, a.clientY - b.clientY);
        var mx = (a.clientX + b.clientX) / 2, my = (a.clientY + b.clientY) / 2;
        self.cam.dist *= pinch.d / Math.max(1, d);
        self._dragBy(mx - pinch.x, my - pinch.y, true);
        pinch = { d: d, x: mx, y: my };
      }
      e.preventDefault();
    }, { passive: false });
    cv.addEventListener("touchend", function () { drag = null; pinch = null; });
  };
  /** Orbit (yaw about the subject's up, pitch clamped short of the poles) or pan, by pixels. */
  Viewer.prototype._dragBy = function (dx, dy, pan) {
    var c = this.cam;
    if (pan) {
      var m = this._matrices().view, s = 2 * c.dist * Math.tan(this.fovy / 2) / Math.max(1, this.canvas.clientHeight);
      // camera right = first row of the view rotation, camera up = second row
      for (var k = 0; k < 3; k++) c.target[k] += s * (-dx * m[4 * k] + dy * m[4 * k + 1]);
    } else {
      c.yaw -= dx * 0.008;
      c.pitch = Math.max(-1.5, Math.min(1.5, c.pitch + dy * 0.008));
    }
    this.requestDraw();
  };

  // ------------------------------------------------------------------------------------------
  // state changes

  /** Recompute vertex colours. Scan: correspondence colours, else the heat map of the current stage,
   *  else grey. Fits: correspondence colours, else plain orange. */
  Viewer.prototype.updateScanColors = function () {
    var gl = this.gl, L = this.state.layers, self = this;
    function upload(m, col) { gl.bindBuffer(gl.ARRAY_BUFFER, m.colBuf); gl.bufferData(gl.ARRAY_BUFFER, col, gl.DYNAMIC_DRAW); }
    function plain(m, c) { var col = new Float32Array(m.nv * 3); for (var v = 0; v < m.nv; v++) col.set(c, 3 * v); return col; }
    var m = this.meshes.scan;
    if (m) {
      var heat = L.heat && m.heat[this.state.stage], lut = this.scene.colormap, col;
      if (L.corr && m.corr) col = m.corr;
      else if (heat) {
        col = new Float32Array(m.nv * 3);
        for (var v = 0; v < m.nv; v++) col.set(lutColor(lut, heat[v] / this.state.heatMax), 3 * v);
      } else col = plain(m, SCAN_GREY);
      upload(m, col);
    }
    this.scene.stages.forEach(function (st) {
      var f = self.meshes[st], col = L.corr && f.corr ? f.corr : plain(f, FIT_COLOR);
      if (L.nodata && f.noData) {
        col = new Float32Array(col);
        for (var v = 0; v < f.nv; v++) if (f.noData[v]) col.set(NO_DATA_COLOR, 3 * v);
      }
      upload(f, col);
    });
    this.requestDraw();
  };
  Viewer.prototype.set = function (key, value) {
    if (key in this.state.layers) this.state.layers[key] = value; else this.state[key] = value;
    if (key === "heat" || key === "corr" || key === "nodata" || key === "stage" || key === "heatMax") this.updateScanColors();
    if (key === "layout") { this._initCamera(); }
    this.requestDraw();
    if (this.onchange) this.onchange(key, value);
  };

  // ------------------------------------------------------------------------------------------
  // drawing

  Viewer.prototype.requestDraw = function () {
    var self = this;
    if (this._pending) return;
    this._pending = true;
    window.requestAnimationFrame(function () { self._pending = false; self.draw(); });
  };
  Viewer.prototype._resize = function () {
    var dpr = window.devicePixelRatio || 1, cv = this.canvas;
    var w = Math.max(1, Math.round(cv.clientWidth * dpr)), h = Math.max(1, Math.round(cv.clientHeight * dpr));
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
    return dpr;
  };
  Viewer.prototype._drawMesh = function (m, M, offset, alpha) {
    var gl = this.gl, p = this.meshProg;
    gl.useProgram(p.prog);
    gl.uniformMatrix4fv(p.uni.uProj, false, M.proj);
    gl.uniformMatrix4fv(p.uni.uView, false, M.view);
    gl.uniform3fv(p.uni.uOffset, offset);
    gl.uniform1f(p.uni.uAlpha, alpha);
    bindAttr(gl, p.attr.aPos, m.posBuf, 3);
    bindAttr(gl, p.attr.aNormal, m.nrmBuf, 3);
    bindAttr(gl, p.attr.aColor, m.colBuf, 3);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.idxBuf);
    gl.drawElements(gl.TRIANGLES, m.count, gl.UNSIGNED_INT, 0);
  };
  /** Points in two passes: where visible, opaque; where behind a surface, faint (so never lost). */
  Viewer.prototype._drawPoints = function (set, M, size, lift) {
    var gl = this.gl, p = this.pointProg;
    gl.useProgram(p.prog);
    gl.uniformMatrix4fv(p.uni.uProj, false, M.proj);
    gl.uniformMatrix4fv(p.uni.uView, false, M.view);
    gl.uniform1f(p.uni.uSize, size);
    gl.uniform1f(p.uni.uLift, lift);
    bindAttr(gl, p.attr.aPos, set.posBuf, 3);
    bindAttr(gl, p.attr.aColor, set.colBuf, 3);
    gl.uniform1f(p.uni.uAlpha, 1.0);
    gl.depthFunc(gl.LEQUAL);
    gl.drawArrays(gl.POINTS, 0, set.n);
    gl.uniform1f(p.uni.uAlpha, 0.3);
    gl.depthFunc(gl.GREATER);
    gl.depthMask(false);
    gl.drawArrays(gl.POINTS, 0, set.n);
    gl.depthMask(true);
    gl.depthFunc(gl.LEQUAL);
  };

  Viewer.prototype.draw = function () {
    var gl = this.gl, st = this.state, L = st.layers, dpr = this._resize();
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LEQUAL);
    var M = this._matrices();
    var scan = this.meshes.scan, fit = st.stage ? this.meshes[st.stage] : null;
    var fitOffset = st.layout === "beside" && scan ? this.besideOffset : [0, 0, 0];
    if (scan && L.scan) this._drawMesh(scan, M, [0, 0, 0], 1.0);
    if (fit && L.fit) {
      var alpha = st.layout === "overlay" && scan && L.scan ? Math.min(st.fitAlpha, 0.55) : st.fitAlpha;
      if (alpha < 1) {  // transparent over the scan: blend, no depth writes
        gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false);
      }
      // over the scan, the fit wins depth ties (a small polygon offset) so coincident surfaces do not
      // flicker; where the fit lies clearly inside the scan it stays hidden, which is what one wants to see
      if (st.layout === "overlay") { gl.enable(gl.POLYGON_OFFSET_FILL); gl.polygonOffset(-1.0, -2.0); }
      this._drawMesh(fit, M, fitOffset, alpha);
      gl.disable(gl.POLYGON_OFFSET_FILL);
      gl.disable(gl.BLEND); gl.depthMask(true);
    }
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    var size = 11 * dpr, lift = 0.012;
    if (this.gtLines && L.landmarks && L.ground_truth) {
      var lp = this.lineProg;
      gl.useProgram(lp.prog);
      gl.uniformMatrix4fv(lp.uni.uProj, false, M.proj);
      gl.uniformMatrix4fv(lp.uni.uView, false, M.view);
      gl.uniform4fv(lp.uni.uColor, [0.1, 0.1, 0.1, 0.9]);
      bindAttr(gl, lp.attr.aPos, this.gtLines.buf, 3);
      gl.disable(gl.DEPTH_TEST);
      gl.drawArrays(gl.LINES, 0, this.gtLines.n);
      gl.enable(gl.DEPTH_TEST);
    }
    if (st.option >= 0 && this.pointSets["option" + st.option]) this._drawPoints(this.pointSets["option" + st.option], M, size * 0.8, lift);
    if (L.ground_truth && this.pointSets.ground_truth) this._drawPoints(this.pointSets.ground_truth, M, size, lift);
    if (L.landmarks && this.pointSets.landmarks) this._drawPoints(this.pointSets.landmarks, M, size, lift);
    gl.disable(gl.BLEND);
    this._placeLabels(M);
    if (!this.drawn) { this.drawn = true; this._firstDraw(); }
  };

  /** HTML labels next to the predicted (or ground-truth) landmarks, projected every frame. */
  Viewer.prototype._placeLabels = function (M) {
    var layer = document.getElementById("bodycorr-labels"), lm = this.scene.landmarks;
    var pts = (this.state.layers.landmarks && lm.predicted) || (this.state.layers.ground_truth && lm.ground_truth);
    if (!layer) return;
    if (!this.state.layers.labels || !pts) { layer.style.display = "none"; return; }
    layer.style.display = "block";
    if (!this.labels.length) {
      for (var i = 0; i < lm.names.length; i++) {
        var d = document.createElement("div");
        d.className = "lm-label"; d.textContent = lm.names[i];
        layer.appendChild(d); this.labels.push(d);
      }
    }
    var w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    for (var k = 0; k < this.labels.length; k++) {
      var c = apply(M.view, pts[k]); c = apply(M.proj, c);
      var x = (c[0] / c[3] * 0.5 + 0.5) * w, y = (0.5 - c[1] / c[3] * 0.5) * h;
      this.labels[k].style.transform = "translate(" + (x + 7).toFixed(1) + "px," + (y - 16).toFixed(1) + "px)";
    }
  };

  /** Fraction of the canvas's pixels that are not background (read back from the drawing buffer). */
  Viewer.prototype.nonBlankFraction = function () {
    var gl = this.gl, w = this.canvas.width, h = this.canvas.height, px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    var non = 0;
    for (var i = 0; i < px.length; i += 4) if (px[i] < 245 || px[i + 1] < 245 || px[i + 2] < 245) non++;
    return non / (w * h);
  };

  /** After the first frame: fraction of non-white pixels, written to the status element and title. */
  Viewer.prototype._firstDraw = function () {
    var w = this.canvas.width, h = this.canvas.height, frac = this.nonBlankFraction(), non = Math.round(frac * w * h);
    var st = document.getElementById("bodycorr-status");
    if (st) {
      st.setAttribute("data-nonblank", frac.toFixed(4));
      st.setAttribute("data-canvas", w + "x" + h);
    }
    if (frac <= 0.001) { reportError("the 3D view drew nothing (" + non + " non-background pixels)"); return; }
    if (document.title !== "bodycorr-viewer-error") {
      document.title = "bodycorr-viewer-ok";
      if (st) st.setAttribute("data-status", "ok");
    }
  };

  // ------------------------------------------------------------------------------------------
  // side panel

  function el(tag, attrs, children) {
    var e = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) {
      if (k === "text") e.textContent = attrs[k]; else if (k === "html") e.innerHTML = attrs[k]; else e.setAttribute(k, attrs[k]);
    });
    (children || []).forEach(function (c) { if (c) e.appendChild(c); });
    return e;
  }
  function section(title, children) { return el("section", {}, [el("h2", { text: title })].concat(children)); }
  function fmt(x, d) { return x === null || x === undefined ? "-" : Number(x).toFixed(d === undefined ? 1 : d); }

  function checkbox(viewer, key, label, enabled) {
    var box = el("input", { type: "checkbox", id: "layer-" + key });
    if (!enabled) viewer.state.layers[key] = false;  // nothing to show: off, and greyed out
    box.checked = !!viewer.state.layers[key];
    box.disabled = !enabled;
    box.addEventListener("change", function () { viewer.set(key, box.checked); });
    return el("label", { class: enabled ? "" : "disabled" }, [box, document.createTextNode(" " + label)]);
  }
  function radios(name, options, current, onpick) {
    return el("div", { class: "radios" }, options.map(function (o) {
      var r = el("input", { type: "radio", name: name, value: o[0], id: name + "-" + o[0] });
      r.checked = o[0] === current;
      r.addEventListener("change", function () { if (r.checked) onpick(o[0]); });
      return el("label", {}, [r, document.createTextNode(" " + o[1])]);
    }));
  }
  function table(columns, rows, cls) {
    var head = el("tr", {}, columns.map(function (c) { return el("th", { text: c }); }));
    return el("table", { class: cls || "" }, [el("thead", {}, [head]), el("tbody", {}, rows.map(function (r) {
      return el("tr", {}, r.map(function (c) { return el("td", { text: String(c) }); }));
    }))]);
  }

  function buildPanel(panel, viewer) {
    var sc = viewer.scene, st = viewer.state, parts = [];
    parts.push(el("h1", { text: sc.title }));
    if (sc.warnings && sc.warnings.length) {
      parts.push(el("div", { class: "warnings" }, sc.warnings.map(function (w) { return el("div", { text: "\u26a0 " + w }); })));
    }
    if (sc.stages.length) {
      var names = { posture: "posture fit", shape: "shape fit" };
      parts.push(section("Stage", [radios("stage", sc.stages.map(function (s) { return [s, names[s] || s]; }), st.stage,
        function (s) { viewer.set("stage", s); })]));
    }
    var lm = sc.landmarks, hasScan = !!sc.meshes.scan;
    var layerBoxes = [
      checkbox(viewer, "scan", "scan", hasScan), checkbox(viewer, "fit", "fitted template", sc.stages.length > 0),
      checkbox(viewer, "heat", "heat map on the scan", hasScan && sc.stages.length > 0),
      checkbox(viewer, "corr", "correspondence colours (template parts, carried to the scan)", !!sc.corr_colors),
      checkbox(viewer, "nodata", "no data: fit vertices without scan surface under them (blue)", !!sc.no_data),
      checkbox(viewer, "landmarks", "predicted landmarks (red)", !!lm.predicted),
      checkbox(viewer, "ground_truth", "ground-truth landmarks (green)", !!lm.ground_truth),
      checkbox(viewer, "labels", "landmark names", !!(lm.predicted || lm.ground_truth))];
    if (sc.options && sc.options.length) {
      var sel = el("select", { id: "option-select" }, [el("option", { value: "-1", text: "none" })].concat(
        sc.options.map(function (o, i) { return el("option", { value: String(i), text: o.label }); })));
      sel.addEventListener("change", function () { viewer.set("option", parseInt(sel.value, 10)); });
      layerBoxes.push(el("label", {}, [document.createTextNode("alternative option (purple): "), sel]));
    }
    parts.push(section("Layers", layerBoxes));
    if (hasScan && sc.stages.length) {
      var alphaSlider = el("input", { type: "range", min: "0.15", max: "1", step: "0.05", value: String(st.fitAlpha), id: "fit-alpha" });
      alphaSlider.addEventListener("input", function () { viewer.set("fitAlpha", parseFloat(alphaSlider.value)); });
      parts.push(section("Placement", [radios("layout", [["beside", "fit beside the scan"], ["overlay", "fit over the scan"]], st.layout,
        function (v) { viewer.set("layout", v); }), el("label", {}, [document.createTextNode("fit opacity "), alphaSlider])]));
      parts.push(section("Distance of each scan point to the fit", [legend(viewer)]));
    }
    if (lm.errors_mm) {
      var mean = lm.errors_mm.reduce(function (a, b) { return a + b; }, 0) / lm.errors_mm.length;
      parts.push(section("Landmark errors (predicted vs ground truth)", [
        el("p", { text: "mean " + fmt(mean) + " mm, max " + fmt(Math.max.apply(null, lm.errors_mm)) + " mm" }),
        table(["landmark", "mm"], lm.names.map(function (n, i) { return [n, fmt(lm.errors_mm[i])]; }), "compact")]));
    }
    if (sc.measurements && sc.measurements.length) {
      parts.push(section("Measurements (rest posture, bodycorr measure)", [table(["measurement", "cm"], sc.measurements, "compact")]));
    }
    if (sc.figures && sc.figures.length) parts.push(section("Report", [table(["key", "value"], sc.figures, "figures")]));
    (sc.tables || []).forEach(function (t) { parts.push(section(t.title, [el("div", { class: "scroll" }, [table(t.columns, t.rows, "compact")])])); });
    var files = Object.keys(sc.files || {}).map(function (k) { return [k, sc.files[k]]; });
    if (files.length) parts.push(section("Files read", [table(["file", "what"], files, "compact")]));
    parts.push(el("p", { class: "help", text: "Drag to orbit, shift- or right-drag to pan, wheel to zoom, double-click to reset. " +
      "Keys: 1/2 stage, s scan, f fit, h heat map, c correspondence colours, l landmarks, g ground truth, n names, " +
      "b beside/overlay, r reset." }));
    parts.forEach(function (p) { panel.appendChild(p); });
  }

  /** Legend of the heat map: gradient, ticks in mm, adjustable maximum, statistics of the stage. */
  function legend(viewer) {
    var sc = viewer.scene, lut = sc.colormap;
    var stops = lut.map(function (c, i) {
      return "rgb(" + Math.round(255 * c[0]) + "," + Math.round(255 * c[1]) + "," + Math.round(255 * c[2]) + ") " + (100 * i / (lut.length - 1)).toFixed(1) + "%";
    });
    var bar = el("div", { class: "legend-bar", style: "background: linear-gradient(to right, " + stops.join(", ") + ")" });
    var ticks = el("div", { class: "legend-ticks" }), stats = el("p", { class: "stats", id: "heat-stats" });
    var input = el("input", { type: "number", min: "0.1", step: "0.5", value: String(viewer.state.heatMax), id: "heat-max" });
    input.addEventListener("change", function () {
      var v = parseFloat(input.value);
      if (v > 0) viewer.set("heatMax", v);
    });
    function refresh() {
      ticks.innerHTML = "";
      // 4 intervals, or 5 or 2 when that makes round steps (2.5 -> 0.5, not 0.625)
      var max = viewer.state.heatMax, n = 4;
      [4, 5, 2].some(function (k) { var s10 = max / k * 10; if (Math.abs(s10 - Math.round(s10)) < 1e-6) { n = k; return true; } return false; });
      for (var i = 0; i <= n; i++) {
        var t = el("span", { text: String(Number((max * i / n).toFixed(2))) + (i === n ? "+" : "") });
        if (i < n) t.style.left = (100 * i / n) + "%"; else { t.style.right = "0"; t.style.transform = "none"; }
        ticks.appendChild(t);
      }
      var s = sc.heat_stats[viewer.state.stage], sd = sc.shape_distance_mm[viewer.state.stage];
      stats.textContent = s ? (viewer.state.stage + " fit, scan point to fitted surface: mean " + fmt(s.mean, 2) + " mm, median " +
        fmt(s.median, 2) + ", 95% " + fmt(s.p95, 2) + ", max " + fmt(s.max, 1) + " mm; both ways (scan to fit and fit to scan) " +
        fmt(sd, 2) + " mm") : "";
    }
    refresh();
    var prev = viewer.onchange;
    viewer.onchange = function (k, v) { if (prev) prev(k, v); if (k === "heatMax" || k === "stage") refresh(); };
    return el("div", { class: "legend" }, [bar, ticks, el("label", {}, [document.createTextNode("millimetres; scale maximum "), input]), stats]);
  }

  function bindKeys(viewer) {
    window.addEventListener("keydown", function (e) {
      if (e.target && (e.target.tagName === "INPUT" || e.target.tagName === "SELECT")) return;
      var L = viewer.state.layers, toggles = { s: "scan", f: "fit", h: "heat", c: "corr", l: "landmarks", g: "ground_truth", n: "labels" };
      if (toggles[e.key]) {
        var k = toggles[e.key]; viewer.set(k, !L[k]);
        var box = document.getElementById("layer-" + k); if (box) box.checked = L[k];
      } else if (e.key === "1" || e.key === "2") {
        var s = viewer.scene.stages[parseInt(e.key, 10) - 1];
        if (s) { viewer.set("stage", s); var r = document.getElementById("stage-" + s); if (r) r.checked = true; }
      } else if (e.key === "b") {
        var lay = viewer.state.layout === "beside" ? "overlay" : "beside"; viewer.set("layout", lay);
        var rb = document.getElementById("layout-" + lay); if (rb) rb.checked = true;
      } else if (e.key === "r") viewer.resetView();
    });
  }

  /** Options from the URL hash, e.g. #stage=posture&layout=overlay&labels=1&heat=0 (for links and tests). */
  function applyHash(viewer) {
    var h = (window.location.hash || "").replace(/^#/, "");
    if (!h) return;
    h.split("&").forEach(function (kv) {
      var p = kv.split("="), k = decodeURIComponent(p[0]), v = decodeURIComponent(p[1] || "");
      if (k === "stage" && viewer.scene.stages.indexOf(v) >= 0) viewer.state.stage = v;
      else if (k === "layout" && (v === "beside" || v === "overlay")) viewer.state.layout = v;
      else if (k === "yaw") viewer.home.yaw = parseFloat(v) * Math.PI / 180;
      else if (k in viewer.state.layers) viewer.state.layers[k] = v === "1" || v === "true";
    });
  }

  /**
   * In-browser check of the controls, run when the URL has #selftest=1 (the tests use it): a
   * synthetic mouse drag must orbit, the wheel must zoom, a shift-drag must pan, and clicking every
   * layer box and radio button must redraw without error. The outcome goes to data-selftest.
   */
  function selfTest(viewer) {
    var cv = viewer.canvas, r = cv.getBoundingClientRect(), x = r.left + r.width / 2, y = r.top + r.height / 2;
    var c0 = { yaw: viewer.cam.yaw, pitch: viewer.cam.pitch, dist: viewer.cam.dist, target: viewer.cam.target.slice() };
    function mouse(type, dx, dy, shift) {
      var target = type === "mousedown" ? cv : window;
      target.dispatchEvent(new MouseEvent(type, { clientX: x + dx, clientY: y + dy, button: 0, shiftKey: !!shift, bubbles: true }));
    }
    mouse("mousedown", 0, 0); mouse("mousemove", 120, 40); mouse("mouseup", 120, 40);
    var orbited = viewer.cam.yaw !== c0.yaw && viewer.cam.pitch !== c0.pitch;
    cv.dispatchEvent(new WheelEvent("wheel", { deltaY: -300, clientX: x, clientY: y, bubbles: true, cancelable: true }));
    var zoomed = viewer.cam.dist < c0.dist;
    mouse("mousedown", 0, 0, true); mouse("mousemove", 60, 0, true); mouse("mouseup", 60, 0, true);
    var moved = Math.hypot(viewer.cam.target[0] - c0.target[0], viewer.cam.target[1] - c0.target[1], viewer.cam.target[2] - c0.target[2]);
    var clicks = 0;
    Array.prototype.forEach.call(document.querySelectorAll("#bodycorr-panel input[type=checkbox]:not([disabled])"), function (b) {
      b.click(); viewer.draw(); b.click(); clicks += 2;
    });
    Array.prototype.forEach.call(document.querySelectorAll("#bodycorr-panel input[type=radio]"), function (b) {
      b.click(); viewer.draw(); clicks += 1;
    });
    viewer.resetView(); viewer.draw();
    var frac = viewer.nonBlankFraction();
    var ok = orbited && zoomed && moved > 0 && frac > 0.001;
    var st = document.getElementById("bodycorr-status");
    st.setAttribute("data-selftest", (ok ? "ok" : "fail") + " orbit=" + orbited + " zoom=" + zoomed + " pan=" + moved.toFixed(4) +
      " clicks=" + clicks + " nonblank=" + frac.toFixed(4));
  }

  function main() {
    var node = document.getElementById("bodycorr-data");
    if (!node) throw new Error("no scene data in the page");
    var scene = JSON.parse(node.textContent);
    var canvas = document.getElementById("bodycorr-canvas");
    var viewer = new Viewer(canvas, scene);
    applyHash(viewer);
    viewer._initCamera();
    viewer.updateScanColors();
    buildPanel(document.getElementById("bodycorr-panel"), viewer);
    bindKeys(viewer);
    window.addEventListener("resize", function () { viewer.resetView(); });
    viewer.draw();  // the first frame synchronously, so the status is set before the load event ends
    window.bodycorrViewer = viewer;
    if (/(^|[#&])selftest=1/.test(window.location.hash)) selfTest(viewer);
  }

  try {
    if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", function () {
      try { main(); } catch (e) { reportError(e && e.stack ? e.message : e); }
    });
    else main();
  } catch (e) {
    reportError(e && e.message ? e.message : e);
  }
})();
