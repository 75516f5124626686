// topomap's operator page: the map's places, edges, loop constraints, cells
// and vehicles from topomapd's JSON API, kept live by its Server-Sent Events
// (the same changes as WatchMap), with pan, zoom and path planning. Hand
// written, no framework; nothing is fetched from anywhere but this server.
// World frame: the map's (its graph's "frame"): "image" is x right, y down,
// as the SVG's own axes; "enu" is x east, y north (REP-103), drawn north up,
// so y is flipped on the screen and headings turn counter-clockwise.
'use strict';

(function () {
  const SVG = 'http://www.w3.org/2000/svg';
  const TRACK_COLOURS = ['#2d7fc1', '#d35400', '#16a085', '#8e44ad', '#c0392b',
                         '#2c3e50', '#7f8c00', '#e84393'];
  const REFRESH_MS = 10000;  // at most this long between full re-reads while live

  const params = new URLSearchParams(location.search);
  const token = params.get('token') || '';

  const $ = (id) => document.getElementById(id);
  const svg = $('view');
  const world = $('world');
  const statusEl = $('status');
  const select = $('map-select');
  const cellsBox = $('show-cells');

  // The map being shown.
  let model = emptyModel('');
  // Screen = world * scale + offset (pixels per metre; pixels).
  // `auto`: the view follows the map as it grows, until the user pans or zooms.
  const view = {scale: 100, tx: 40, ty: 40, fitted: false, auto: true};
  let source = null;          // the EventSource
  let changes = 0;            // changes received over SSE for this map
  let connState = 'connecting';
  let reloadTimer = null;
  let lastLoad = 0;
  let renderQueued = false;
  const pathSel = {from: null, to: null, result: null, error: ''};

  function emptyModel(map) {
    return {map: map, loaded: false, frames: 0, frame: 'image', places: new Map(),
            edges: [], edgeKeys: new Set(), vehicles: new Map(), cells: []};
  }

  function withToken(url) {
    if (!token) return url;
    return url + (url.includes('?') ? '&' : '?') + 'token=' + encodeURIComponent(token);
  }

  async function getJson(url) {
    const headers = token ? {'Authorization': 'Bearer ' + token} : {};
    const res = await fetch(url, {headers: headers, cache: 'no-store'});
    const body = await res.json().catch(() => ({error: res.statusText}));
    if (!res.ok) throw new Error(body.error || res.statusText);
    return body;
  }

  function api(map, what) {
    return 'api/maps/' + encodeURIComponent(map) + '/' + what;
  }

  // ---------------------------------------------------------------- maps --

  async function loadMapList() {
    let list;
    try {
      list = await getJson('api/maps');
    } catch (e) {
      setState('error', 'cannot list maps: ' + e.message);
      return;
    }
    const ids = list.maps.map((m) => m.id);
    const current = select.value;
    select.textContent = '';
    for (const m of list.maps) {
      const o = document.createElement('option');
      o.value = m.id;
      o.textContent = m.id;
      select.appendChild(o);
    }
    for (const u of list.unavailable) {
      const o = document.createElement('option');
      o.disabled = true;
      o.textContent = u.id + ' (unavailable)';
      o.title = u.reason;
      select.appendChild(o);
    }
    const wanted = ids.includes(current) ? current
                 : ids.includes(params.get('map')) ? params.get('map')
                 : ids[0];
    if (wanted === undefined) {
      setState('connecting', 'no maps yet');
      setTimeout(loadMapList, 2000);
      return;
    }
    select.value = wanted;
    if (wanted !== model.map) openMap(wanted);
  }

  function openMap(map) {
    if (source) source.close();
    model = emptyModel(map);
    changes = 0;
    view.fitted = false;
    view.auto = true;
    pathSel.from = pathSel.to = pathSel.result = null;
    pathSel.error = '';
    setState('connecting');
    // Subscribe first; the graph is read once the server says "ready", so
    // no change committed after that read is missed.
    source = new EventSource(withToken(api(map, 'events')));
    source.addEventListener('ready', () => {
      setState('live');
      loadGraph();
    });
    source.addEventListener('change', (ev) => {
      changes++;
      applyChange(JSON.parse(ev.data));
    });
    source.addEventListener('gap', () => scheduleReload(0));
    source.addEventListener('deleted', () => {
      source.close();
      setState('error', 'map deleted');
      setTimeout(loadMapList, 1000);
    });
    source.onerror = () => setState('connecting', 'reconnecting');
    queueRender();
  }

  async function loadGraph() {
    const map = model.map;
    lastLoad = Date.now();
    // Changes from now on are kept, to be applied again over the graph read
    // (those it already holds are skipped).
    if (!model.pending) model.pending = [];
    let g;
    try {
      g = await getJson(api(map, 'graph') + (cellsBox.checked ? '?cells=1' : ''));
    } catch (e) {
      setState('error', e.message);
      return;
    }
    if (map !== model.map) return;  // another map was picked meanwhile
    const pending = model.pending || [];
    const m = emptyModel(map);
    m.loaded = true;
    m.frames = g.frames;
    m.frame = g.frame || 'image';
    $('frame-note').textContent = m.frame === 'enu'
        ? 'world frame: ENU, x east, y north up (m)'
        : 'world frame: x right, y down (m)';
    for (const p of g.places) m.places.set(p.id, p);
    for (const e of g.edges) addEdge(m, e);
    for (const v of g.vehicles) m.vehicles.set(v.id, v);
    m.cells = g.cells || [];
    model = m;
    // Changes that arrived while the graph was on its way.
    for (const c of pending) applyChange(c);
    model.pending = null;
    if (!view.fitted || view.auto) fit();
    queueRender();
  }

  function scheduleReload(delay) {
    if (reloadTimer !== null) return;
    reloadTimer = setTimeout(() => {
      reloadTimer = null;
      loadGraph();
    }, delay);
  }

  function addEdge(m, e) {
    const key = Math.min(e.a, e.b) + '-' + Math.max(e.a, e.b) + '-' + e.kind;
    if (m.edgeKeys.has(key)) return;
    m.edgeKeys.add(key);
    m.edges.push(e);
  }

  // One committed frame. Applied only when newer than what the vehicle
  // already shows (the graph read may already hold it).
  function applyChange(c) {
    if (model.pending) model.pending.push(c);
    if (!model.loaded) return;
    let v = model.vehicles.get(c.vehicle);
    if (v && (c.run < v.run || (c.run === v.run && c.sequence <= v.sequence))) {
      return;
    }
    if (!v) {
      v = {id: c.vehicle, frames: 0, track: [], sigma: 0};
      model.vehicles.set(c.vehicle, v);
    }
    model.frames++;
    v.frames++;
    v.run = c.run;
    v.sequence = c.sequence;
    v.x = c.pose.x;
    v.y = c.pose.y;
    v.heading = c.pose.heading;
    v.tracking = c.tracking;
    v.placed = c.placed;
    if (c.placed) v.track.push([c.pose.x, c.pose.y]);
    if (c.place && !model.places.has(c.place.id)) model.places.set(c.place.id, c.place);
    for (const e of c.edges) addEdge(model, e);
    // A closed loop moved everything; loop constraints and cells are read
    // with the graph: re-read now and then while frames arrive.
    if (!view.fitted || view.auto) fit();
    if (c.map_optimized) scheduleReload(0);
    else if (Date.now() - lastLoad > REFRESH_MS) scheduleReload(0);
    queueRender();
  }

  // ---------------------------------------------------------------- view --

  // +1 for the image frame (y down, as the screen), -1 for ENU (north up).
  function ySign() {
    return model.frame === 'enu' ? -1 : 1;
  }

  function toScreen(x, y) {
    return [x * view.scale + view.tx, ySign() * y * view.scale + view.ty];
  }

  function fit() {
    const xs = [], ys = [];
    for (const p of model.places.values()) { xs.push(p.x); ys.push(p.y); }
    for (const v of model.vehicles.values()) {
      if (v.x !== undefined) { xs.push(v.x); ys.push(v.y); }
      for (const t of v.track) { xs.push(t[0]); ys.push(t[1]); }
    }
    if (xs.length === 0) return;
    const w = svg.clientWidth || 800, h = svg.clientHeight || 600;
    const minX = Math.min(...xs), maxX = Math.max(...xs);
    const minY = Math.min(...ys), maxY = Math.max(...ys);
    const span = Math.max(maxX - minX, maxY - minY, 0.5);
    view.scale = Math.min((w - 80) / Math.max(maxX - minX, span / 4),
                          (h - 80) / Math.max(maxY - minY, span / 4));
    view.tx = w / 2 - view.scale * (minX + maxX) / 2;
    view.ty = h / 2 - view.scale * ySign() * (minY + maxY) / 2;
    view.fitted = true;
    queueRender();
  }

  function queueRender() {
    if (renderQueued) return;
    renderQueued = true;
    requestAnimationFrame(() => {
      renderQueued = false;
      render();
    });
  }

  function el(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }

  function render() {
    world.textContent = '';
    const layers = {};
    for (const name of ['cells', 'edges', 'tracks', 'path', 'places', 'vehicles']) {
      layers[name] = el('g', {id: 'layer-' + name}, world);
    }
    if (cellsBox.checked) {
      const byId = new Map();
      for (const c of model.cells) byId.set(c.sensor + '/' + c.id, c);
      for (const c of model.cells) {
        const [x, y] = toScreen(c.x, c.y);
        for (const n of c.neighbours) {
          const o = byId.get(c.sensor + '/' + n);
          if (!o || n < c.id) continue;
          const [ox, oy] = toScreen(o.x, o.y);
          el('line', {x1: x, y1: y, x2: ox, y2: oy, class: 'cell-link'}, layers.cells);
        }
        el('circle', {cx: x, cy: y, r: 1.5, class: 'cell'}, layers.cells);
      }
    }
    for (const e of model.edges) {
      const a = model.places.get(e.a), b = model.places.get(e.b);
      if (!a || !b) continue;
      const [x1, y1] = toScreen(a.x, a.y), [x2, y2] = toScreen(b.x, b.y);
      el('line', {x1: x1, y1: y1, x2: x2, y2: y2, class: 'edge-' + e.kind}, layers.edges);
    }
    const vehicles = [...model.vehicles.values()].sort((a, b) => a.id < b.id ? -1 : 1);
    vehicles.forEach((v, i) => {
      if (v.track.length < 2) return;
      const pts = v.track.map((t) => toScreen(t[0], t[1]).join(',')).join(' ');
      const line = el('polyline', {points: pts, class: 'track', 'data-vehicle': v.id},
                      layers.tracks);
      line.style.stroke = TRACK_COLOURS[i % TRACK_COLOURS.length];
    });
    if (pathSel.result) {
      const pts = pathSel.result.positions.map((p) => toScreen(p[0], p[1]).join(',')).join(' ');
      el('polyline', {points: pts, class: 'path', id: 'planned-path'}, layers.path);
    }
    for (const p of model.places.values()) {
      const [x, y] = toScreen(p.x, p.y);
      let cls = 'place';
      if (p.id === pathSel.from) cls += ' from';
      if (p.id === pathSel.to) cls += ' to';
      const c = el('circle', {cx: x, cy: y, r: 4, class: cls, 'data-place': p.id},
                   layers.places);
      const t = el('title', {}, c);
      t.textContent = 'place ' + p.id + ' (' + p.vehicle + ') at ' +
          p.x.toFixed(2) + ', ' + p.y.toFixed(2) + ' m';
    }
    for (const v of vehicles) {
      if (v.x === undefined) continue;
      const [x, y] = toScreen(v.x, v.y);
      // SVG turns clockwise on the screen: the image frame's heading does
      // too, ENU's yaw the other way.
      const deg = ySign() * (v.heading || 0) * 180 / Math.PI;
      const g = el('g', {class: 'vehicle', 'data-vehicle': v.id,
                         'data-tracking': v.tracking,
                         transform: 'translate(' + x + ',' + y + ')'}, layers.vehicles);
      el('path', {d: 'M14,0 L-8,-8 L-4,0 L-8,8 Z', transform: 'rotate(' + deg + ')',
                  class: 'vehicle-' + v.tracking}, g);
      const label = el('text', {x: 12, y: -10}, g);
      label.textContent = v.id;
    }
    drawScale();
    drawPanel(vehicles);
    updateStatus();
  }

  function drawScale() {
    // The longest 1, 2 or 5 x 10^k metres that fits in 100 px.
    const metres = 100 / view.scale;
    const k = Math.pow(10, Math.floor(Math.log10(metres)));
    let nice = k;
    for (const f of [2, 5, 10]) if (f * k <= metres) nice = f * k;
    const px = nice * view.scale;
    $('scale-bar').setAttribute('x2', 2 + px);
    $('scale-tick').setAttribute('x1', 2 + px);
    $('scale-tick').setAttribute('x2', 2 + px);
    $('scale-label').textContent = nice >= 1 ? nice + ' m' : (nice * 100).toFixed(0) + ' cm';
  }

  function drawPanel(vehicles) {
    const body = $('vehicles').tBodies[0];
    body.textContent = '';
    for (const v of vehicles) {
      const tr = body.insertRow();
      tr.dataset.vehicle = v.id;
      tr.insertCell().textContent = v.id;
      const s = tr.insertCell();
      s.textContent = v.tracking;
      s.className = 'state state-' + v.tracking;
      const n = tr.insertCell();
      n.textContent = v.frames + ' fr';
      n.className = 'num';
      const pos = tr.insertCell();
      pos.className = 'num';
      pos.textContent = v.x === undefined ? '' : v.x.toFixed(2) + ', ' + v.y.toFixed(2);
    }
    const info = $('path-info');
    if (pathSel.error) info.textContent = pathSel.error;
    else if (pathSel.result) {
      const r = pathSel.result;
      info.textContent = 'place ' + pathSel.from + ' to ' + pathSel.to + ': ' +
          r.places.length + ' places, ' + r.cost.toFixed(2) + ' m (' + r.algorithm +
          ', ' + r.nodes_expanded + ' expanded)';
    } else if (pathSel.from !== null) {
      info.textContent = 'from place ' + pathSel.from + ': click the goal';
    } else {
      info.textContent = 'click a place to start, another to plan a path';
    }
  }

  function setState(state, note) {
    connState = state;
    statusEl.dataset.note = note || '';
    updateStatus();
  }

  function updateStatus() {
    const ids = [...model.vehicles.keys()].sort();
    const d = statusEl.dataset;
    d.state = connState;
    d.map = model.map;
    d.frames = model.frames;
    d.places = model.places.size;
    d.vehicles = ids.join(',');
    d.changes = changes;
    const note = d.note ? ' · ' + d.note : '';
    statusEl.textContent = model.map
        ? model.map + ': ' + model.frames + ' frames, ' + model.places.size +
          ' places, ' + ids.length + ' vehicles · ' + connState + note
        : connState + note;
  }

  // ---------------------------------------------------------------- path --

  async function clickPlace(id) {
    if (pathSel.from === null || pathSel.to !== null) {
      pathSel.from = id;
      pathSel.to = null;
      pathSel.result = null;
      pathSel.error = '';
    } else {
      pathSel.to = id;
      try {
        pathSel.result = await getJson(api(model.map, 'path') + '?from=' +
                                       pathSel.from + '&to=' + id);
      } catch (e) {
        pathSel.error = 'no path: ' + e.message;
      }
    }
    queueRender();
  }

  // ------------------------------------------------------ mouse and keys --

  let drag = null;
  svg.addEventListener('mousedown', (e) => {
    drag = {x: e.clientX, y: e.clientY, tx: view.tx, ty: view.ty, moved: false};
    svg.classList.add('dragging');
  });
  window.addEventListener('mousemove', (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 3) {
      drag.moved = true;
      view.auto = false;
    }
    view.tx = drag.tx + dx;
    view.ty = drag.ty + dy;
    queueRender();
  });
  window.addEventListener('mouseup', (e) => {
    if (!drag) return;
    const moved = drag.moved;
    drag = null;
    svg.classList.remove('dragging');
    const place = e.target.getAttribute && e.target.getAttribute('data-place');
    if (!moved && place !== null && place !== undefined) clickPlace(Number(place));
  });
  svg.addEventListener('wheel', (e) => {
    e.preventDefault();
    const r = svg.getBoundingClientRect();
    const mx = e.clientX - r.left, my = e.clientY - r.top;
    const f = Math.exp(-e.deltaY * 0.0015);
    // Zoom about the pointer: the world point under it stays there.
    view.tx = mx - (mx - view.tx) * f;
    view.ty = my - (my - view.ty) * f;
    view.scale *= f;
    view.auto = false;
    queueRender();
  }, {passive: false});
  $('fit').addEventListener('click', () => {
    view.auto = true;
    fit();
  });
  select.addEventListener('change', () => openMap(select.value));
  cellsBox.addEventListener('change', () => scheduleReload(0));
  window.addEventListener('resize', queueRender);

  updateStatus();
  loadMapList();
})();
