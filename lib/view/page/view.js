// pprt view: draws the mesh lit by the newest published level (per-vertex radiance relit on the
// server), polls /api/state for new levels, and measures input-to-screen latency of relighting.
// window.pprtView exposes the page's state for tests (tests/view/test_view_browser.py).
'use strict';
(function () {
  const pv = (window.pprtView = {
    errors: [], // uncaught errors and failed requests
    latencies: [], // ms from an input event to the frame after its new colours were uploaded
    serverMs: [], // the server's relight time for each of those inputs (X-PPRT-Relight-Ms)
    // per input: ms from the input to the response's colours (fetch), to the start of the frame
    // drawing them (draw), to the GPU having drawn them (rasterised) and to the frame after it
    // (total = latencies)
    breakdown: [],
    state: null,
    shownLevel: -1, // level drawn (left half in split view)
    shownSplitLevel: -1, // level drawn in the right half of the split view
    shown: null, // {level, env, rotate} of the colours on screen
    frames: 0,
  });
  window.addEventListener('error', (e) => pv.errors.push(String(e.message)));
  window.addEventListener('unhandledrejection', (e) => pv.errors.push('unhandled rejection: ' + e.reason));
  function report(message) {
    pv.errors.push(message);
    console.error('pprt view: ' + message);
    document.getElementById('progress').textContent = message;
  }

  const $ = (id) => document.getElementById(id);
  const canvas = $('view');
  const renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: false, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setClearColor(0x202020);
  renderer.autoClear = false;
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.addEventListener('change', requestRender);

  // Radiance is linear; the shader applies the exposure and the sRGB curve.
  const meshMaterial = new THREE.ShaderMaterial({
    uniforms: { exposure: { value: 1.0 } },
    vertexShader:
      'attribute vec3 radiance; varying vec3 vRadiance;\n' +
      'void main() { vRadiance = radiance; gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0); }',
    fragmentShader:
      'precision highp float; uniform float exposure; varying vec3 vRadiance;\n' +
      'vec3 srgb(vec3 c) { c = clamp(c, 0.0, 1.0);\n' +
      '  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c)); }\n' +
      'void main() { gl_FragColor = vec4(srgb(vRadiance * exposure), 1.0); }',
  });
  // The environment behind the scene: a lat-long preview (OpenEXR's LatLongMap), turned with the light.
  const envTexture = new THREE.DataTexture(new Uint8Array(4 * 256 * 128), 256, 128, THREE.RGBAFormat);
  envTexture.wrapS = THREE.RepeatWrapping;
  envTexture.magFilter = THREE.LinearFilter;
  envTexture.minFilter = THREE.LinearFilter;
  envTexture.flipY = false;
  const background = new THREE.Mesh(
    new THREE.SphereBufferGeometry(1, 32, 16),
    new THREE.ShaderMaterial({
      uniforms: { map: { value: envTexture }, rotate: { value: 0.0 } },
      vertexShader:
        'varying vec3 vDir;\n' +
        'void main() { vDir = position; gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0); }',
      fragmentShader:
        'precision highp float; uniform sampler2D map; uniform float rotate; varying vec3 vDir;\n' +
        'void main() { vec3 d = normalize(vDir);\n' +
        '  float lon = atan(d.x, d.z) - rotate, lat = asin(clamp(d.y, -1.0, 1.0));\n' +
        '  gl_FragColor = texture2D(map, vec2(0.5 - lon / 6.2831853, 0.5 - lat / 3.1415927)); }',
      side: THREE.BackSide,
      depthWrite: false,
      depthTest: false,
    })
  );
  background.renderOrder = -1;
  background.frustumCulled = false;
  scene.add(background);

  let mesh = null, meshB = null, positions = null, index = null, vertices = 0;
  let envPreview = null; // {width, height, rgb: Float32Array}

  function makeMesh() {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', positions);
    g.setIndex(index);
    g.setAttribute('radiance', new THREE.BufferAttribute(new Float32Array(3 * vertices), 3));
    const m = new THREE.Mesh(g, meshMaterial);
    scene.add(m);
    return m;
  }

  async function fetchOk(url) {
    const r = await fetch(url);
    if (!r.ok) {
      let message = r.status + ' ' + r.statusText;
      try { message = (await r.json()).error; } catch (e) { /* not JSON */ }
      throw new Error(url + ': ' + message);
    }
    return r;
  }

  async function loadMesh() {
    const buf = await (await fetchOk('api/mesh')).arrayBuffer();
    const magic = String.fromCharCode.apply(null, new Uint8Array(buf, 0, 8));
    if (magic !== 'PPRTMESH') throw new Error('api/mesh: bad header');
    const counts = new Uint32Array(buf, 8, 2);
    vertices = counts[0];
    const nt = counts[1];
    const pos = new Float32Array(buf, 16, 3 * vertices);
    positions = new THREE.BufferAttribute(pos, 3);
    index = new THREE.BufferAttribute(new Uint32Array(buf, 16 + 24 * vertices, 3 * nt), 1);
    mesh = makeMesh();
    meshB = makeMesh();
    meshB.visible = false;
    // Frame the mesh from -50 degrees azimuth (about +Y, 0 = from +Z), 30 up: across the shadows
    // the embedded sky's sun (from 34 degrees azimuth) casts.
    mesh.geometry.computeBoundingSphere();
    const s = mesh.geometry.boundingSphere;
    const dist = (s.radius / Math.sin((camera.fov * Math.PI) / 360)) * 0.8;
    const az = (-50 * Math.PI) / 180, el = (30 * Math.PI) / 180;
    controls.target.copy(s.center);
    camera.position.set(
      s.center.x + dist * Math.cos(el) * Math.sin(az),
      s.center.y + dist * Math.sin(el),
      s.center.z + dist * Math.cos(el) * Math.cos(az)
    );
    camera.near = dist / 100;
    camera.far = dist * 10;
    camera.updateProjectionMatrix();
    controls.update();
  }

  async function loadEnvPreview() {
    const buf = await (await fetchOk('api/envmap?env=' + $('env').value)).arrayBuffer();
    const size = new Uint32Array(buf, 8, 2);
    envPreview = { width: size[0], height: size[1], rgb: new Float32Array(buf, 16, 3 * size[0] * size[1]) };
    toneMapPreview();
  }

  function toneMapPreview() {
    if (!envPreview) return;
    const k = meshMaterial.uniforms.exposure.value, n = envPreview.width * envPreview.height;
    const out = envTexture.image.data;
    const toSrgb = (c) => {
      c = Math.min(1, Math.max(0, c * k));
      return 255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055);
    };
    for (let i = 0; i < n; ++i) {
      out[4 * i] = toSrgb(envPreview.rgb[3 * i]);
      out[4 * i + 1] = toSrgb(envPreview.rgb[3 * i + 1]);
      out[4 * i + 2] = toSrgb(envPreview.rgb[3 * i + 2]);
      out[4 * i + 3] = 255;
    }
    envTexture.needsUpdate = true;
    // The inset shows the map unturned (the rotation is shown by the background and the relit mesh).
    const ctx = $('inset').getContext('2d');
    const img = ctx.createImageData(envPreview.width, envPreview.height);
    img.data.set(out);
    ctx.putImageData(img, 0, 0);
    requestRender();
  }

  // ---- relighting: one request per level shown, newer inputs coalesced while one is in flight ----
  let inflight = false, dirty = false, inputT0 = null;
  const uploaded = []; // input times whose colours were uploaded, waiting for their frame
  function levelA() {
    const v = $('level').value;
    return v === 'newest' ? newestLevel() : Number(v);
  }
  function levelB() { return Number($('splitLevel').value); }
  function newestLevel() {
    const ls = pv.state ? pv.state.levels : [];
    return ls.length ? ls[ls.length - 1].level : -1;
  }
  function requestRelight(t0) {
    if (t0 !== undefined && inputT0 === null) inputT0 = t0;
    dirty = true;
    if (!inflight) pump();
  }
  async function fetchRadiance(level, env, rotate) {
    const r = await fetchOk('api/radiance?level=' + level + '&env=' + env + '&rotate=' + rotate);
    return { rgb: new Float32Array(await r.arrayBuffer()), ms: Number(r.headers.get('X-PPRT-Relight-Ms')) };
  }
  async function pump() {
    inflight = true;
    try {
      while (dirty && mesh) {
        dirty = false;
        const t0 = inputT0;
        inputT0 = null;
        const a = levelA(), split = $('split').checked, b = levelB(), env = Number($('env').value);
        const rotate = Number($('rotate').value);
        if (a < 0) continue;
        const jobs = [fetchRadiance(a, env, rotate)];
        if (split && b >= 0) jobs.push(fetchRadiance(b, env, rotate));
        const got = await Promise.all(jobs);
        mesh.geometry.attributes.radiance.array.set(got[0].rgb);
        mesh.geometry.attributes.radiance.needsUpdate = true;
        if (pv.shownLevel < 0) autoExposure(got[0].rgb);
        pv.shownLevel = a;
        if (got.length > 1) {
          meshB.geometry.attributes.radiance.array.set(got[1].rgb);
          meshB.geometry.attributes.radiance.needsUpdate = true;
          pv.shownSplitLevel = b;
        }
        pv.shown = { level: a, env: env, rotate: rotate, split: got.length > 1 ? b : -1 };
        background.material.uniforms.rotate.value = (rotate * Math.PI) / 180;
        // An input whose colours were overtaken by a newer one is timed when the newest arrive.
        if (t0 !== null) {
          if (dirty && inputT0 === null) inputT0 = t0;
          else if (!dirty) uploaded.push({ t0: t0, ms: got[0].ms, fetch: performance.now() - t0 });
        }
        showStatus();
        requestRender();
      }
    } catch (e) {
      report(String(e.message || e));
    } finally {
      inflight = false;
    }
  }

  // The first colours set the exposure as pprt's pictures do: the 93rd percentile of the
  // luminance to 0.55 (here over vertices rather than pixels).
  function autoExposure(rgb) {
    const lum = [];
    for (let i = 0; i < rgb.length; i += 3) lum.push(0.2126 * rgb[i] + 0.7152 * rgb[i + 1] + 0.0722 * rgb[i + 2]);
    lum.sort((x, y) => x - y);
    const p = lum[Math.floor(0.93 * (lum.length - 1))];
    if (!(p > 0)) return;
    const ev = Math.max(-10, Math.min(10, Math.round(4 * Math.log2(0.55 / p)) / 4));
    $('exposure').value = String(ev);
    $('exposure').dispatchEvent(new Event('input'));
  }

  // ---- drawing: on demand. A frame that draws new colours waits for the GPU to finish them (a
  // one-pixel read) and the next animation frame closes that input's latency; that frame draws
  // nothing unless asked, so it does not hold back the next input's colours. ----
  let frameQueued = false, drawQueued = false;
  const drawn = [];
  const pixel = new Uint8Array(4);
  function queueFrame() {
    if (frameQueued) return;
    frameQueued = true;
    requestAnimationFrame(frame);
  }
  function requestRender() {
    drawQueued = true;
    queueFrame();
  }
  function frame() {
    frameQueued = false;
    const now = performance.now();
    while (drawn.length) {
      const d = drawn.shift();
      pv.latencies.push(now - d.t0);
      pv.serverMs.push(d.ms);
      pv.breakdown.push({ fetch: d.fetch, draw: d.draw, rasterised: d.rasterised, total: now - d.t0 });
    }
    if (drawQueued) {
      drawQueued = false;
      draw();
      if (uploaded.length) {
        const gl = renderer.getContext();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
        const done = performance.now();
        while (uploaded.length) {
          const u = uploaded.shift();
          u.draw = now - u.t0;
          u.rasterised = done - u.t0;
          drawn.push(u);
        }
        queueFrame(); // the next frame: these colours are on screen
      }
    }
    $('latency').textContent = latencyText();
  }
  function draw() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== w || canvas.height !== h) renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(1, h);
    camera.updateProjectionMatrix();
    background.position.copy(camera.position);
    background.scale.setScalar(camera.far * 0.5);
    background.visible = $('background').value === 'background';
    $('inset').hidden = $('background').value !== 'inset';
    renderer.setScissorTest(true);
    const split = mesh && $('split').checked && pv.shownSplitLevel >= 0;
    const half = split ? Math.floor(w / 2) : w;
    renderer.setViewport(0, 0, w, h);
    renderer.setScissor(0, 0, half, h);
    renderer.clear();
    if (mesh) { mesh.visible = true; meshB.visible = false; }
    renderer.render(scene, camera);
    if (split) {
      renderer.setScissor(half, 0, w - half, h);
      renderer.clear();
      mesh.visible = false;
      meshB.visible = true;
      renderer.render(scene, camera);
      mesh.visible = true;
      meshB.visible = false;
      renderer.setScissor(half - 1, 0, 2, h); // the dividing line
      renderer.setClearColor(0xffffff);
      renderer.clear();
      renderer.setClearColor(0x202020);
    }
    renderer.setScissorTest(false);
    pv.frames++;
  }
  function latencyText() {
    const n = pv.latencies.length;
    if (!n) return '';
    const med = (a) => a.slice().sort((x, y) => x - y)[Math.floor(a.length / 2)];
    return 'relight: input to screen ' + med(pv.latencies).toFixed(1) + ' ms (median of ' + n + '), server ' +
      med(pv.serverMs).toFixed(1) + ' ms';
  }

  // ---- state ----
  function levelInfo(level) {
    const ls = pv.state ? pv.state.levels : [];
    let rays = 0;
    for (const l of ls) {
      rays += l.rays_traced;
      if (l.level === level) return { l: l, rays: rays };
    }
    return null;
  }
  function showStatus() {
    const i = levelInfo(pv.shownLevel);
    if (i) {
      $('status').textContent = 'level ' + i.l.level + ' · ' + i.l.cells + ' directions · ' +
        (i.l.published_ms / 1000).toFixed(2) + ' s · ' + (i.rays / 1e6).toFixed(2) + ' M rays traced' +
        (pv.shown && pv.shown.split >= 0 ? ' | right: level ' + pv.shown.split : '');
    }
    const b = pv.state && pv.state.bake;
    if (!b) return;
    if (b.error) $('progress').textContent = 'bake failed: ' + b.error;
    else if (b.running)
      $('progress').textContent = 'baking level ' + b.level + ' of ' + pv.state.target_level + ': ' + b.stage + ' ' +
        (b.total > 0 ? ((100 * b.done) / b.total).toFixed(0) : 0) + '%';
    else $('progress').textContent = 'bake complete: levels 0..' + pv.state.target_level;
  }
  function syncLevelChoices() {
    for (const id of ['level', 'splitLevel']) {
      const sel = $(id);
      for (const l of pv.state.levels) {
        if (!sel.querySelector('option[value="' + l.level + '"]')) {
          const o = document.createElement('option');
          o.value = String(l.level);
          o.textContent = 'level ' + l.level + ' (' + l.cells + ')';
          sel.appendChild(o);
        }
      }
    }
  }

  async function poll() {
    try {
      const st = await (await fetchOk('api/state')).json();
      const before = newestLevel();
      pv.state = st;
      if ($('env').options.length === 0) {
        st.envs.forEach((e, k) => {
          const o = document.createElement('option');
          o.value = String(k);
          o.textContent = e.name;
          $('env').appendChild(o);
        });
        await loadEnvPreview();
      }
      syncLevelChoices();
      if (!mesh && st.levels.length) await loadMesh();
      if (mesh && newestLevel() !== before && $('level').value === 'newest') requestRelight();
      showStatus();
      if (st.bake.running || !mesh) setTimeout(poll, 300);
    } catch (e) {
      report(String(e.message || e));
      setTimeout(poll, 2000);
    }
  }

  $('rotate').addEventListener('input', (e) => {
    $('rotateValue').textContent = $('rotate').value + '°';
    requestRelight(e.timeStamp);
  });
  $('env').addEventListener('change', (e) => {
    requestRelight(e.timeStamp);
    loadEnvPreview().catch((err) => report(String(err.message || err)));
  });
  $('exposure').addEventListener('input', () => {
    const ev = Number($('exposure').value);
    $('exposureValue').textContent = ev + ' EV';
    meshMaterial.uniforms.exposure.value = Math.pow(2, ev);
    toneMapPreview();
  });
  for (const id of ['level', 'split', 'splitLevel']) $(id).addEventListener('change', (e) => requestRelight(e.timeStamp));
  $('background').addEventListener('change', requestRender);
  window.addEventListener('resize', requestRender);
  poll();
})();
