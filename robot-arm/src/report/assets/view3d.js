// The 3-D view of each run: a 2-D canvas, an orthographic camera that the
// mouse orbits and zooms, and the painter's algorithm (farthest first).
// Every position comes from the report's data: this script only draws.
"use strict";

(function () {
  const COLORS = {
    link: "#1f4e8c",
    joint: "#0b2545",
    column: "#6b7a8f",
    path: "#8a8a8a",
    trace: "#1f77b4",
    obstacle: [214, 39, 40],
    hot: "#e6002a",
    ghost: "rgba(230, 0, 42, 0.35)",
    grid: "#e3e3e3",
  };

  function project(cam, p) {
    const sa = Math.sin(cam.azimuth), ca = Math.cos(cam.azimuth);
    const se = Math.sin(cam.elevation), ce = Math.cos(cam.elevation);
    const x = p[0] - cam.center[0], y = p[1] - cam.center[1], z = p[2] - cam.center[2];
    const right = -sa * x + ca * y;
    const up = -se * ca * x - se * sa * y + ce * z;
    const toward = ce * ca * x + ce * sa * y + se * z;
    return [cam.width / 2 + right * cam.scale, cam.height / 2 - up * cam.scale, -toward];
  }

  function bounds(scene) {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const add = (p, r) => {
      for (let k = 0; k < 3; k++) {
        lo[k] = Math.min(lo[k], p[k] - r);
        hi[k] = Math.max(hi[k], p[k] + r);
      }
    };
    scene.path.forEach((p) => add(p, 0));
    scene.joints.forEach((js) => js.forEach((p) => add(p, 0)));
    scene.obstacles.forEach((o) => o.centers.forEach((c) => add(c, o.radius)));
    return { lo, hi };
  }

  function View(root, scene) {
    this.root = root;
    this.scene = scene;
    this.frame = 0;
    this.playing = false;
    this.speed = 4;
    this.canvas = root.querySelector("canvas");
    this.slider = root.querySelector("input[type=range]");
    this.label = root.querySelector(".view3d-time");
    this.playButton = root.querySelector(".view3d-play");
    this.leastButton = root.querySelector(".view3d-least");
    this.speedSelect = root.querySelector(".view3d-speed");
    const b = bounds(scene);
    const size = Math.max(b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2], 0.1);
    this.floor = b.lo[2];
    this.extent = b;
    this.camera = {
      azimuth: -0.61,
      elevation: 0.44,
      center: [0.5 * (b.lo[0] + b.hi[0]), 0.5 * (b.lo[1] + b.hi[1]), 0.5 * (b.lo[2] + b.hi[2])],
      scale: 1,
      baseScale: 0,
      size,
      width: this.canvas.width,
      height: this.canvas.height,
    };
    this.camera.baseScale = 0.8 * Math.min(this.canvas.width, this.canvas.height) / size;
    this.camera.scale = this.camera.baseScale;
    this.slider.max = String(Math.max(scene.t.length - 1, 0));
    this.slider.value = "0";
    this.bind();
    this.draw();
  }

  View.prototype.bind = function () {
    const view = this;
    this.slider.addEventListener("input", function () {
      view.frame = Number(view.slider.value);
      view.draw();
    });
    this.playButton.addEventListener("click", function () {
      view.setPlaying(!view.playing);
    });
    if (this.speedSelect) {
      this.speedSelect.addEventListener("change", function () {
        view.speed = Number(view.speedSelect.value);
      });
    }
    if (this.leastButton) {
      if (!this.scene.least) {
        this.leastButton.disabled = true;
      }
      this.leastButton.addEventListener("click", function () {
        if (view.scene.least) {
          view.setPlaying(false);
          view.setFrame(view.scene.least.frame);
        }
      });
    }
    let drag = null;
    this.canvas.addEventListener("mousedown", function (e) {
      drag = { x: e.clientX, y: e.clientY };
      e.preventDefault();
    });
    window.addEventListener("mousemove", function (e) {
      if (!drag) return;
      const cam = view.camera;
      cam.azimuth -= (e.clientX - drag.x) * 0.01;
      cam.elevation = Math.max(-1.5, Math.min(1.5, cam.elevation + (e.clientY - drag.y) * 0.01));
      drag = { x: e.clientX, y: e.clientY };
      view.draw();
    });
    window.addEventListener("mouseup", function () {
      drag = null;
    });
    this.canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      const cam = view.camera;
      const factor = Math.exp(-e.deltaY * 0.0015);
      cam.scale = Math.max(0.2 * cam.baseScale, Math.min(20 * cam.baseScale, cam.scale * factor));
      view.draw();
    }, { passive: false });
    this.canvas.addEventListener("dblclick", function () {
      view.camera.azimuth = -0.61;
      view.camera.elevation = 0.44;
      view.camera.scale = view.camera.baseScale;
      view.draw();
    });
  };

  View.prototype.setFrame = function (frame) {
    const n = this.scene.t.length;
    this.frame = Math.max(0, Math.min(n - 1, frame));
    this.slider.value = String(this.frame);
    this.draw();
  };

  View.prototype.setPlaying = function (playing) {
    const view = this;
    this.playing = playing;
    this.playButton.textContent = playing ? "pause" : "play";
    if (!playing) return;
    const t = this.scene.t;
    if (this.frame >= t.length - 1) this.setFrame(0);
    let last = null;
    let time = t[this.frame];
    function tick(now) {
      if (!view.playing) return;
      if (last !== null) {
        time += ((now - last) / 1000) * view.speed;
        let f = view.frame;
        while (f < t.length - 1 && t[f + 1] <= time) f++;
        if (f !== view.frame) view.setFrame(f);
        if (f >= t.length - 1) {
          view.setPlaying(false);
          return;
        }
      }
      last = now;
      window.requestAnimationFrame(tick);
    }
    window.requestAnimationFrame(tick);
  };

  View.prototype.draw = function () {
    const scene = this.scene, cam = this.camera, ctx = this.canvas.getContext("2d");
    const f = this.frame;
    const least = scene.least;
    const atLeast = least && least.frame === f;
    ctx.clearRect(0, 0, cam.width, cam.height);
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, cam.width, cam.height);
    ctx.lineCap = "round";
    if (scene.t.length === 0) {
      this.label.textContent = "no samples";
      return;
    }
    const P = (p) => project(cam, p);

    // Floor grid under the scene, 0.1 m spacing.
    ctx.strokeStyle = COLORS.grid;
    ctx.lineWidth = 1;
    const g = 0.1;
    const e = this.extent;
    const gx0 = Math.floor(e.lo[0] / g) * g, gx1 = Math.ceil(e.hi[0] / g) * g;
    const gy0 = Math.floor(e.lo[1] / g) * g, gy1 = Math.ceil(e.hi[1] / g) * g;
    ctx.beginPath();
    for (let x = gx0; x <= gx1 + 1e-9; x += g) {
      const a = P([x, gy0, this.floor]), b = P([x, gy1, this.floor]);
      ctx.moveTo(a[0], a[1]);
      ctx.lineTo(b[0], b[1]);
    }
    for (let y = gy0; y <= gy1 + 1e-9; y += g) {
      const a = P([gx0, y, this.floor]), b = P([gx1, y, this.floor]);
      ctx.moveTo(a[0], a[1]);
      ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();

    const shapes = [];
    const polyline = (points, color, width, upTo) => {
      const n = upTo === undefined ? points.length : upTo + 1;
      for (let i = 1; i < n; i++) {
        const a = P(points[i - 1]), b = P(points[i]);
        shapes.push({ depth: 0.5 * (a[2] + b[2]) + 1e-3, kind: "line", a, b, color, width });
      }
    };
    polyline(scene.path, COLORS.path, 1.5);
    const tips = scene.joints.map((js) => js[4]);
    polyline(tips, COLORS.trace, 2.5, f);

    scene.obstacles.forEach((o, k) => {
      const c = P(o.centers[f]);
      const hot = atLeast && least.obstacle === k;
      shapes.push({ depth: c[2], kind: "sphere", c, r: o.radius * cam.scale, hot });
      if (least && least.obstacle === k && !atLeast && o.moving) {
        const g = P(o.centers[least.frame]);
        shapes.push({ depth: g[2], kind: "ghostSphere", c: g, r: o.radius * cam.scale });
      }
    });

    const arm = (joints, ghost) => {
      const pts = joints.map(P);
      for (let i = 0; i < 4; i++) {
        const hot = least && least.link === i + 1 && (ghost || atLeast);
        let color = i === 0 ? COLORS.column : COLORS.link;
        if (ghost) color = hot ? COLORS.ghost : "rgba(31, 78, 140, 0.18)";
        else if (hot) color = COLORS.hot;
        const width = (hot ? 9 : 7) * Math.sqrt(cam.scale / cam.baseScale);
        shapes.push({ depth: 0.5 * (pts[i][2] + pts[i + 1][2]), kind: "line", a: pts[i], b: pts[i + 1], color, width });
      }
      if (!ghost) {
        for (let i = 1; i < 5; i++) {
          shapes.push({ depth: pts[i][2] - 1e-4, kind: "joint", c: pts[i], r: 5 * Math.sqrt(cam.scale / cam.baseScale) });
        }
      }
    };
    if (least && !atLeast) arm(scene.joints[least.frame], true);
    if (scene.joints.length > 0) arm(scene.joints[f], false);

    shapes.sort((a, b) => b.depth - a.depth);
    for (const s of shapes) {
      if (s.kind === "line") {
        ctx.strokeStyle = s.color;
        ctx.lineWidth = s.width;
        ctx.beginPath();
        ctx.moveTo(s.a[0], s.a[1]);
        ctx.lineTo(s.b[0], s.b[1]);
        ctx.stroke();
      } else if (s.kind === "joint") {
        ctx.fillStyle = COLORS.joint;
        ctx.beginPath();
        ctx.arc(s.c[0], s.c[1], s.r, 0, 2 * Math.PI);
        ctx.fill();
      } else if (s.kind === "sphere") {
        const [r, gg, bb] = COLORS.obstacle;
        const grad = ctx.createRadialGradient(s.c[0] - 0.35 * s.r, s.c[1] - 0.35 * s.r, 0.1 * s.r, s.c[0], s.c[1], s.r);
        grad.addColorStop(0, "rgba(255, 235, 235, 0.95)");
        grad.addColorStop(1, `rgba(${r}, ${gg}, ${bb}, 0.85)`);
        ctx.fillStyle = grad;
        ctx.beginPath();
        ctx.arc(s.c[0], s.c[1], Math.max(s.r, 1), 0, 2 * Math.PI);
        ctx.fill();
        if (s.hot) {
          ctx.strokeStyle = COLORS.hot;
          ctx.lineWidth = 4;
          ctx.stroke();
        }
      } else if (s.kind === "ghostSphere") {
        ctx.strokeStyle = COLORS.ghost;
        ctx.lineWidth = 2;
        ctx.setLineDash([6, 4]);
        ctx.beginPath();
        ctx.arc(s.c[0], s.c[1], Math.max(s.r, 1), 0, 2 * Math.PI);
        ctx.stroke();
        ctx.setLineDash([]);
      }
    }

    // Axes triad in the lower left corner.
    const o = [40, cam.height - 40];
    [[1, 0, 0, "x", "#c0392b"], [0, 1, 0, "y", "#27ae60"], [0, 0, 1, "z", "#2c3e9b"]].forEach((a) => {
      const p0 = project({ ...cam, center: [0, 0, 0], width: 0, height: 0, scale: 1 }, [0, 0, 0]);
      const p1 = project({ ...cam, center: [0, 0, 0], width: 0, height: 0, scale: 1 }, [a[0], a[1], a[2]]);
      const dx = (p1[0] - p0[0]) * 26, dy = (p1[1] - p0[1]) * 26;
      ctx.strokeStyle = a[4];
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(o[0], o[1]);
      ctx.lineTo(o[0] + dx, o[1] + dy);
      ctx.stroke();
      ctx.fillStyle = a[4];
      ctx.font = "13px sans-serif";
      ctx.fillText(a[3], o[0] + dx * 1.25 - 4, o[1] + dy * 1.25 + 4);
    });

    const t = scene.t.length > 0 ? scene.t[f] : 0;
    const c = scene.clearance[f];
    const parts = [`t = ${t.toFixed(1)} s`, `error ${(1000 * (scene.error[f] || 0)).toFixed(1)} mm`];
    if (c !== null && c !== undefined) parts.push(`clearance ${(1000 * c).toFixed(1)} mm`);
    this.label.textContent = parts.join(", ");
    if (least) {
      ctx.fillStyle = atLeast ? COLORS.hot : "#555";
      ctx.font = "14px sans-serif";
      ctx.fillText(
        `least clearance ${(1000 * least.clearance).toFixed(1)} mm at t = ${least.t.toFixed(1)} s: link ${least.link}, obstacle ${least.obstacle + 1}` +
          (atLeast ? " (now)" : " (red ghost)"),
        12,
        22
      );
    }
  };

  function start() {
    const views = [];
    document.querySelectorAll(".view3d").forEach(function (root) {
      try {
        const data = document.getElementById(root.dataset.scene);
        views.push(new View(root, JSON.parse(data.textContent)));
      } catch (e) {
        console.error("3-D view " + root.dataset.scene + ": " + e);
      }
    });
    window.reportViews = views;
    if (window.location.hash === "#selftest") selfTest(views);
  }

  // With the URL's fragment `#selftest` (the browser test), the page checks
  // itself and writes the result as JSON into #selftest-result: for each
  // view, whether its canvas and slider exist and whether moving the slider
  // changes the picture, and every script error seen since the page began.
  function selfTest(views) {
    const results = views.map(function (view) {
      const before = view.canvas.toDataURL();
      const n = view.scene.t.length;
      view.slider.value = String(Math.floor(n / 2));
      view.slider.dispatchEvent(new Event("input"));
      const after = view.canvas.toDataURL();
      return {
        canvas: view.canvas instanceof HTMLCanvasElement,
        slider: view.slider.type === "range",
        frames: n,
        frame: view.frame,
        changed: before !== after,
      };
    });
    // The first view goes to the top of the page, where a screenshot of the
    // window shows it.
    const first = document.querySelector(".view3d");
    if (first) document.body.prepend(first);
    const out = document.getElementById("selftest-result");
    out.textContent = JSON.stringify({ views: results, errors: window.reportErrors || [] });
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
