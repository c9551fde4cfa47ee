// The page of `printprep view`: the part in 3D, a slider over the alpha spectrum, the mesh's figures, and a
// button that writes the mesh shown. It talks to printprep's local server (printprep/view/server.py).
(() => {
  const $ = (id) => document.getElementById(id);
  const viewer = printprepViewer.create($('view'));
  let state = null, wanted = null, shown = null, drawn = null, solid = true, timer = null;
  const page = { shownJob: null, wantedJob: null, errors: [] };
  window.printprepPage = page;

  async function api(path, body) {
    const init = body === undefined ? {} : { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) };
    const reply = await fetch(path, init);
    const type = reply.headers.get('Content-Type') || '';
    const data = type.startsWith('application/json') ? await reply.json() : await reply.arrayBuffer();
    if (!reply.ok) throw new Error((data && data.error) || reply.statusText);
    return data;
  }
  function status(text, kind) {
    const el = $('status');
    el.textContent = text;
    el.className = kind || '';
  }
  // the slider walks the sorted radii: step k is the radius at quantile k / steps (from the spectrum's
  // minimum to its maximum), so that every step passes as many simplices
  const toValue = (pos) => state.marks.steps[pos];
  const toPos = (value) => {
    const steps = state.marks.steps;
    let a = 0, b = steps.length - 1;
    while (a < b) { const m = (a + b) >> 1; if (steps[m] < value) a = m + 1; else b = m; }
    return a;
  };
  function alphaText(value) {
    const text = String(Number(value.toPrecision(6)));
    if (Number(text) < Number(state.marks.min)) return state.marks.min;
    if (Number(text) > Number(state.marks.max)) return state.marks.max;
    return text;
  }
  const fmt = (x, d = 4) => (typeof x === 'number' ? Number(x.toPrecision(d)).toLocaleString('en') : String(x));
  function yesNo(el, ok, extra) { el.textContent = (ok ? 'yes' : 'no') + (extra || ''); el.className = ok ? 'yes' : 'no'; }

  function figures(job) {
    const f = job.figures;
    $('f-alpha').textContent = `${job.alpha}` + (f.alpha_value !== undefined && String(f.alpha_value) !== job.alpha ? ` = ${fmt(f.alpha_value, 6)}` : '');
    $('f-faces').textContent = f.faces.toLocaleString('en');
    $('f-shells').textContent = f.shells;
    yesNo($('f-watertight'), f.watertight);
    if (f.printable === null) { $('f-printable').textContent = f.pending; $('f-printable').className = 'busy'; }
    else yesNo($('f-printable'), f.printable, f.printable ? '' : `: ${f.failed.join(', ')}` + (f.pending ? `; ${f.pending}` : ''));
    $('f-volume').textContent = `${fmt(f.volume_mm3, 6)} mm³`;
    $('f-size').textContent = f.size_mm.map((x) => fmt(x)).join(' × ') + ' mm';
    $('f-fidelity').textContent = f.fidelity
      ? `${f.fidelity.within.toLocaleString('en')} of ${f.fidelity.points.toLocaleString('en')} points within ${fmt(f.fidelity.tolerance_mm)} mm; ${(100 * f.fidelity.unscanned_share).toFixed(1)}% of the surface unscanned`
      : '–';
  }

  async function follow(id) {
    // wait for job `id`; a newer request makes this one moot
    for (;;) {
      if (id !== wanted) return;
      let job;
      try { job = await api(`/api/job/${id}`); } catch (e) { status(e.message, 'error'); return; }
      if (job.drawable && drawn !== id) {
        // the mesh is there before its checks: draw it now, the figures follow
        const bytes = await api(`/api/job/${id}/mesh`);
        if (id !== wanted) return;
        viewer.setMesh(bytes);
        drawn = id;
      }
      if (job.state === 'running' && job.figures && job.figures.faces !== undefined) figures(job);
      if (job.state === 'done') {
        shown = id; page.shownJob = id;
        figures(job);
        if (job.figures.alpha_value !== undefined) $('slider').value = toPos(job.figures.alpha_value);
        $('command').textContent = job.command;
        document.body.dataset.shown = String(id);
        status(`alpha ${job.alpha}: ${job.figures.faces.toLocaleString('en')} faces in ${job.seconds.toFixed(1)} s`);
        return;
      }
      if (job.state === 'failed') { status(job.message, 'error'); page.errors.push(job.message); return; }
      if (job.state === 'superseded') return;
      status(`alpha ${job.alpha}: ${job.message || job.state}`, 'busy');
      await new Promise((r) => setTimeout(r, 50));
    }
  }

  async function request(text) {
    $('alpha').value = text;
    const number = Number(text);
    if (Number.isFinite(number) && number > 0) $('slider').value = toPos(number);
    try {
      const job = await api('/api/mesh', { alpha: text, solid });
      wanted = job.id; page.wantedJob = job.id;
      follow(job.id);
    } catch (e) { status(e.message, 'error'); page.errors.push(e.message); }
  }

  function drawMarks() {
    // the ladder's rungs (numbered) and the rules' alphas, each label on the first of three rows where it fits
    const box = $('marks');
    box.textContent = '';
    const width = box.clientWidth || 340, last = [-1e9, -1e9, -1e9];
    const marks = state.marks.rungs.map((v, i) => [v, `${i + 1}`, 'rung', alphaText(v)])
      .concat(Object.entries(state.marks.rules).map(([rule, v]) => [v, rule, 'rule', rule]))
      .filter((m) => m[0] > 0)
      .map((m) => [...m, (width * toPos(m[0])) / (state.marks.steps.length - 1)])
      .sort((a, b) => a[4] - b[4]);
    for (const [value, label, cls, text, x] of marks) {
      const half = (label.length * 6 + 8) / 2;
      const row = Math.max(0, last.findIndex((right) => right < x - half));
      last[row] = x + half;
      const b = document.createElement('button');
      b.type = 'button'; b.className = cls; b.textContent = label;
      b.style.left = `${x}px`; b.style.top = `${row * 20}px`;
      b.title = `alpha ${text}` + (text === String(value) ? '' : ` = ${fmt(value, 6)}`);
      b.dataset.alpha = text;
      b.addEventListener('click', () => request(text));
      box.appendChild(b);
    }
  }

  function setup() {
    $('source').textContent = state.source;
    if (state.kind === 'mesh') {
      status('ready');
      api('/api/job/0').then(async (job) => { viewer.setMesh(await api('/api/job/0/mesh')); figures(job); page.shownJob = 0; document.body.dataset.shown = '0'; });
      return;
    }
    $('slider').max = String(state.marks.steps.length - 1);
    $('units').textContent = state.units;
    $('spectrum').textContent = `spectrum ${fmt(state.spectrum.min)} … ${fmt(state.spectrum.max)}, median ${fmt(state.spectrum.median)}; ` +
      `${state.points.toLocaleString('en')} points${state.planar ? ' (planar)' : ''}. Numbered marks: auto's ladder.`;
    $('alpha-panel').hidden = false;
    $('export-panel').hidden = false;
    $('name').value = state.output.split('/').pop();
    api('/api/points').then((b) => viewer.setPoints(b)).catch(() => {});
    $('slider').addEventListener('input', () => {
      $('alpha').value = alphaText(toValue(Number($('slider').value)));
      clearTimeout(timer);
      timer = setTimeout(() => request($('alpha').value), 350);
    });
    $('go').addEventListener('click', () => request($('alpha').value.trim()));
    $('alpha').addEventListener('keydown', (e) => { if (e.key === 'Enter') request($('alpha').value.trim()); });
    for (const radio of document.querySelectorAll('input[name=kind]')) {
      radio.addEventListener('change', () => {
        solid = document.querySelector('input[name=kind]:checked').value === 'solid';
        request($('alpha').value.trim() || 'auto');
      });
    }
    $('points').addEventListener('change', () => viewer.showPoints($('points').checked));
    $('write').addEventListener('click', async () => {
      if (shown === null) return;
      $('wrote').textContent = 'writing…';
      try {
        const done = await api('/api/export', { job: shown, name: $('name').value.trim() });
        $('wrote').textContent = `wrote ${done.wrote} (${done.faces.toLocaleString('en')} faces): ${done.command}`;
      } catch (e) { $('wrote').textContent = e.message; page.errors.push(e.message); }
    });
    wanted = state.latest ? state.latest.id : null;
    page.wantedJob = wanted;
    drawMarks();
    if (wanted !== null) {
      $('alpha').value = state.latest.alpha;
      // auto's ladder is known once auto has been meshed
      follow(wanted).then(() => api('/api/state')).then((s) => { state.marks = s.marks; drawMarks(); });
    }
  }

  async function poll() {
    try { state = await api('/api/state'); } catch (e) { status(`the server stopped (${e.message})`, 'error'); return; }
    if (state.error) { status(state.error, 'error'); return; }
    if (!state.ready) { status(state.stage, 'busy'); setTimeout(poll, 300); return; }
    setup();
  }
  poll();
})();
