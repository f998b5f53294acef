// Wires the page: files and drop zones, the form and its presets, the instant preview, the
// submission and its progress, the result and the recent jobs.

import { createJob, deleteJob, getJob, watchJob, ProblemError, FINAL_STATUSES } from './api.js';
import { JobForm, PRESETS, showMessage } from './form.js';
import { JobList } from './jobs.js';
import { Player } from './player.js';
import { decodeImage, drawPreview } from './preview.js';

const $ = (id) => document.getElementById(id);

const formEl = $('job-form');
const form = new JobForm(formEl);
const general = $('general-message');
const player = new Player($('result-panel'));
const images = { foreground: null, background: null };
const undecodable = { foreground: null, background: null }; // names of files it cannot decode
const sample = makeSample();
let watcher = null;
let currentJobId = null;

const jobs = new JobList($('job-list'), $('jobs-message'), {
  onOpen: (job) => openJob(job.id),
  onDeleted: (id) => {
    if (id === currentJobId) forgetCurrentJob();
  },
});

// Files: picker or drag and drop, each with a small preview.

for (const field of ['foreground', 'background']) {
  const input = formEl.elements[field];
  const zone = $(`${field}-zone`);
  input.addEventListener('change', () => chooseFile(field));
  zone.addEventListener('dragover', (event) => {
    event.preventDefault();
    event.dataTransfer.dropEffect = 'copy';
    zone.classList.add('dragging');
  });
  zone.addEventListener('dragleave', () => zone.classList.remove('dragging'));
  zone.addEventListener('drop', (event) => {
    event.preventDefault();
    zone.classList.remove('dragging');
    if (!event.dataTransfer.files.length) return;
    input.files = event.dataTransfer.files;
    input.dispatchEvent(new Event('change', { bubbles: true }));
  });
}

$('background-clear').addEventListener('click', () => {
  formEl.elements.background.value = '';
  chooseFile('background');
  formEl.elements.background.focus();
});

async function chooseFile(field) {
  const input = formEl.elements[field];
  const file = input.files[0] ?? null;
  const thumb = $(`${field}-preview`);
  if (thumb.src) URL.revokeObjectURL(thumb.src);
  thumb.hidden = !file;
  thumb.removeAttribute('src');
  if (field === 'background') $('background-clear').hidden = !file;
  clearFieldError(field);
  images[field] = null;
  undecodable[field] = null;
  if (file) {
    thumb.src = URL.createObjectURL(file);
    let bitmap = null;
    decoding += 1;
    markPending();
    try {
      bitmap = await decodeImage(file);
    } catch {
      // Only a note: the service decides whether the file is usable, and says so on the field.
      if (input.files[0] === file) undecodable[field] = file.name;
    } finally {
      decoding -= 1;
      markPending();
    }
    if (input.files[0] !== file) return; // another file was chosen meanwhile
    images[field] = bitmap;
    thumb.hidden = bitmap === null;
  }
  schedulePreview();
}

function clearFieldError(field) {
  const slot = formEl.querySelector(`[data-error-for="${field}"]`);
  slot.hidden = true;
  slot.textContent = '';
  formEl.elements[field].removeAttribute('aria-invalid');
}

// Presets and the frame count summary.

for (const button of document.querySelectorAll('[data-preset]')) {
  button.addEventListener('click', () => {
    const preset = PRESETS[button.dataset.preset];
    form.apply(preset.spec);
    let note = preset.note;
    if (preset.clearBackground && formEl.elements.background.files.length) {
      formEl.elements.background.value = '';
      chooseFile('background');
      note += ' The background image was removed: this movie skews over a colour.';
    }
    if (preset.needsBackground && !formEl.elements.background.files.length) {
      note += ' It needs a background image: choose one above.';
    }
    $('preset-note').textContent = note;
  });
}

function summarise() {
  const spec = form.spec();
  const skew = Array.isArray(spec.angles) ? spec.angles.length : (spec.frames ?? 24);
  const lead = spec.lead ?? 0;
  const hold = spec.hold ?? 12;
  const fps = Number(spec.fps ?? 24);
  const total = lead + skew + hold;
  const seconds = fps > 0 ? ` (${(total / fps).toFixed(2)} s at ${fps} fps)` : '';
  $('frame-summary').textContent = Number.isFinite(total)
    ? `${lead} lead + ${skew} skew + ${hold} hold = ${total} frames${seconds}.`
    : '';
}

// The instant preview, redrawn at most once per animation frame.

const canvas = $('preview-canvas');
const angle = $('preview-angle');
let previewQueued = false;
let decoding = 0;

// data-pending="0" says the canvas shows the current inputs (nothing decoding, no redraw due).
function markPending() {
  canvas.dataset.pending = previewQueued || decoding > 0 ? '1' : '0';
}

function schedulePreview() {
  if (previewQueued) return;
  previewQueued = true;
  markPending();
  requestAnimationFrame(() => {
    previewQueued = false;
    renderPreview();
    markPending();
  });
}

function renderPreview(phi = Number(angle.value)) {
  $('preview-angle-value').textContent = String(Math.round(phi * 100) / 100);
  const foreground = images.foreground ?? sample;
  drawPreview(canvas, { foreground, background: images.background }, form.spec(), phi);
  canvas.dataset.angle = String(Math.round(phi * 100) / 100);
  canvas.dataset.composite = images.background ? form.spec().composite : 'colour';
  canvas.dataset.source = images.foreground ? 'foreground' : 'sample';
  const which = images.foreground
    ? 'your foreground'
    : 'a sample image (choose a foreground to see yours)';
  const problems = Object.values(undecodable).filter(Boolean)
    .map((name) => ` The browser cannot read ${name} as an image.`).join('');
  $('preview-note').textContent = `The frame at φ = ${phi}° with ${which}, computed here in the`
    + ` browser with nearest neighbour.${problems}`;
}

// Playing the preview steps through the skew angles at the chosen fps, so the motion can be
// judged before rendering.
const play = $('preview-play');
let playing = null;

const EASINGS = {
  linear: (u) => u,
  'ease-in': (u) => u * u,
  'ease-out': (u) => 1 - (1 - u) ** 2,
  'ease-in-out': (u) => (u < 0.5 ? 2 * u * u : 1 - 2 * (1 - u) ** 2),
};

/** The skew angles in showing order, as engine/schedule.py makes them (the paper's step 3). */
function skewAngles(spec) {
  if (Array.isArray(spec.angles) && spec.angles.every(Number.isFinite)) return spec.angles;
  const n = Math.max(2, Math.floor(Number(spec.frames) || 24));
  const ease = EASINGS[spec.easing] ?? EASINGS.linear;
  const motion = Array.from({ length: n }, (_, k) => {
    if (ease === EASINGS.linear) return k === n - 1 ? 0 : 90 - k * (90 / (n - 1));
    return 90 * (1 - ease(k / (n - 1)));
  }).map((a) => Math.min(90, Math.max(0, a)));
  return spec.direction === 'out' ? motion.map((a) => 90 - a) : motion;
}

function stopPlaying() {
  clearInterval(playing);
  playing = null;
  play.setAttribute('aria-pressed', 'false');
  play.textContent = 'Play the skew frames';
}

play.addEventListener('click', () => {
  if (playing !== null) {
    stopPlaying();
    return;
  }
  const spec = form.spec();
  const angles = skewAngles(spec);
  const fps = Math.min(60, Math.max(1, Number(spec.fps) || 24));
  let k = 0;
  play.setAttribute('aria-pressed', 'true');
  play.textContent = 'Stop';
  playing = setInterval(() => {
    angle.value = String(Math.round(angles[k]));
    renderPreview(angles[k]);
    k += 1;
    if (k === angles.length) stopPlaying();
  }, 1000 / fps);
});

/** A small built-in picture, so the preview shows the shear before any file is chosen. */
function makeSample() {
  const c = new OffscreenCanvas(240, 160);
  const ctx = c.getContext('2d');
  const sky = ctx.createLinearGradient(0, 0, 0, 160);
  sky.addColorStop(0, '#5fa8e8');
  sky.addColorStop(1, '#e8f3ff');
  ctx.fillStyle = sky;
  ctx.fillRect(0, 0, 240, 160);
  ctx.fillStyle = '#f5c542';
  ctx.beginPath();
  ctx.arc(180, 45, 22, 0, 2 * Math.PI);
  ctx.fill();
  ctx.fillStyle = '#3f8f4f';
  ctx.fillRect(0, 110, 240, 50);
  ctx.fillStyle = '#1d3557';
  ctx.font = 'bold 34px sans-serif';
  ctx.fillText('Overture', 34, 95);
  return c;
}

formEl.addEventListener('input', () => {
  summarise();
  schedulePreview();
});
formEl.addEventListener('change', () => {
  summarise();
  schedulePreview();
});
angle.addEventListener('input', schedulePreview);

// Submitting, following progress, showing the result.

formEl.addEventListener('submit', async (event) => {
  event.preventDefault();
  form.clearErrors(general);
  const foreground = formEl.elements.foreground.files[0];
  const errors = form.unreadable();
  if (!foreground) errors.unshift({ field: 'foreground', message: 'Choose a foreground image.' });
  if (errors.length) {
    form.showErrors({ title: 'Check the form', errors }, general);
    return;
  }
  const submit = $('submit');
  submit.disabled = true;
  showMessage(general, 'Sending…');
  try {
    const job = await createJob({
      foreground,
      background: formEl.elements.background.files[0] ?? null,
      spec: form.spec(),
    });
    showMessage(general, `Job ${job.id} queued.`, 'ok');
    follow(job);
    jobs.refresh();
  } catch (error) {
    if (error instanceof ProblemError) form.showErrors(error.problem, general);
    else showMessage(general, `Something went wrong: ${error.message}`, 'error');
  } finally {
    submit.disabled = false;
  }
});

function follow(job) {
  watcher?.stop();
  player.hide();
  currentJobId = job.id;
  history.replaceState(null, '', `#job=${encodeURIComponent(job.id)}`);
  $('progress-panel').hidden = false;
  watcher = watchJob(job, onJobUpdate);
}

function onJobUpdate(job) {
  if (job.id !== currentJobId) return;
  showProgress(job);
  if (job.status === 'succeeded') {
    showMessage(general, `Job ${job.id} is done.`, 'ok');
    player.show(job);
    jobs.refresh();
  } else if (job.status === 'failed') {
    const why = job.error?.detail ?? 'no reason given';
    showMessage(general, `The render failed: ${why}`, 'error');
    jobs.refresh();
  } else if (job.status === 'canceled') {
    showMessage(general, `Job ${job.id} was canceled.`);
    jobs.refresh();
  }
}

function showProgress(job) {
  const bar = $('progress-bar');
  const panel = $('progress-panel');
  const done = job.progress?.frames_done ?? 0;
  const total = job.progress?.frames_total ?? job.output?.frames ?? 0;
  bar.max = Math.max(1, total);
  bar.value = job.status === 'succeeded' ? bar.max : Math.min(done, bar.max);
  panel.dataset.status = job.status;
  const shown = job.status === 'succeeded' ? total : done;
  let text = `${statusWord(job.status)}: ${shown} of ${total} frames`;
  const eta = job.progress?.eta_seconds;
  if (job.status === 'running' && eta != null) text += `, about ${formatSeconds(eta)} left`;
  $('progress-text').textContent = `${text}.`;
  $('progress-cancel').hidden = FINAL_STATUSES.has(job.status);
}

$('progress-cancel').addEventListener('click', async () => {
  if (!currentJobId) return;
  try {
    await deleteJob(currentJobId); // the job's updates then bring the canceled status
  } catch (error) {
    showMessage(general, `Could not cancel: ${error.message}`, 'error');
  }
});

function statusWord(status) {
  return { queued: 'Queued', running: 'Rendering', succeeded: 'Done', failed: 'Failed',
           canceled: 'Canceled' }[status] ?? status;
}

function formatSeconds(s) {
  if (s < 1) return 'less than a second';
  if (s < 90) return `${Math.round(s)} s`;
  return `${Math.round(s / 60)} min`;
}

async function openJob(id) {
  try {
    follow(await getJob(id));
  } catch (error) {
    showMessage(general, `Could not open job ${id}: ${error.message}`, 'error');
  }
}

function forgetCurrentJob() {
  watcher?.stop();
  watcher = null;
  currentJobId = null;
  player.hide();
  $('progress-panel').hidden = true;
  history.replaceState(null, '', location.pathname);
}

$('jobs-refresh').addEventListener('click', () => jobs.refresh());

form.apply({});
summarise();
schedulePreview();
jobs.refresh();
const opened = /^#job=(.+)$/.exec(location.hash);
if (opened) openJob(decodeURIComponent(opened[1]));
