// Wires the page: the images (dropped anywhere, pasted, chosen), the live preview of the whole
// overture, the settings and their presets, the render and its progress (through outages), the
// result and the library (the API key, when the service asks for one: auth.js).

import {
  connection, createJob, deleteJob, fetchInputs, getFormats, getJob, newIdempotencyKey,
  watchJob, ProblemError, FINAL_STATUSES,
} from './api.js';
import { ensureAuth } from './auth.js';
import { JobForm, LIMITS, PRESETS, showMessage, totalFrames } from './form.js';
import { JobList, STATUS_WORDS } from './jobs.js';
import { Player } from './player.js';
import { decodeImage, FrameSource, SequenceSource, skewAngles } from './preview.js';

const $ = (id) => document.getElementById(id);

const formEl = $('job-form');
const form = new JobForm(formEl, $('error-summary'));
const general = $('general-message');
const player = new Player($('result-panel'));
const images = { foreground: null, background: null }; // decoded bitmaps
const files = { foreground: null, background: null }; // the File objects being used
// The later images of a sequence, in order, after files.foreground: {file, bitmap}.
let later = [];
// job id -> {foreground, sequence, background} Files, for "Edit these settings"
const kept = new Map();
const undecodable = { foreground: null, background: null }; // files this browser cannot show
const sample = makeSample();
const BASE_TITLE = document.title;
const reducedMotion = matchMedia('(prefers-reduced-motion: reduce)');

let watcher = null;
let current = null; // the job followed: the last Job JSON seen
let submitting = false;
let draftKey = newIdempotencyKey(); // one key per set of inputs: a resubmit is the same job
let announced = new Set();
// Job ids whose cancel waits for the connection; kept for the tab, so a reload keeps them too.
const CANCELS_ITEM = 'overture.pending-cancels';
const pendingCancels = new Set(JSON.parse(sessionStorage.getItem(CANCELS_ITEM) ?? '[]'));
const keepCancels = () => sessionStorage.setItem(CANCELS_ITEM, JSON.stringify([...pendingCancels]));

const jobs = new JobList($('library'), {
  onOpen: (job) => openJob(job.id, { focus: true }),
  onCancel: (job) => cancelJob(job.id),
  onDeleted: (id) => {
    if (id === current?.id) forgetCurrentJob();
  },
  toast,
});

// Announcements for screen readers: milestones only (start, half way, the end, the connection).
function announce(text) {
  const region = $('announcer');
  region.textContent = '';
  requestAnimationFrame(() => {
    region.textContent = text;
  });
}

// Images: dropped anywhere on the page, pasted, or chosen.

function useFile(field, file) {
  files[field] = file;
  draftKey = newIdempotencyKey();
  form.clearErrors();
  const slot = $(`error-${field}`);
  slot.hidden = true;
  loadImage(field, file);
}

for (const field of ['foreground', 'background']) {
  const input = formEl.elements[field];
  input.addEventListener('change', () => {
    // Several chosen at once: they are the sequence; one replaces the first image only.
    if (field === 'foreground' && input.files.length > 1) setForegrounds([...input.files]);
    else if (input.files[0]) useFile(field, input.files[0]);
  });
}
$('f-more').addEventListener('change', (event) => {
  const chosen = [...event.target.files];
  event.target.value = ''; // the same file may be added again
  if (chosen.length) setForegrounds([...foregroundFiles(), ...chosen]);
});

// A sequence: the foreground and the later images, each entering over the one before.

/** Every foreground image in order: files.foreground, then the later ones. */
function foregroundFiles() {
  return [files.foreground, ...later.map((e) => e.file)].filter(Boolean);
}

/** Make `list` (Files, in order) the images of the sequence; the first is the foreground. */
function setForegrounds(list) {
  const [first, ...rest] = list;
  const decoded = new Map(later.map((e) => [e.file, e.bitmap]));
  if (files.foreground) decoded.set(files.foreground, images.foreground);
  later = rest.map((file) => ({ file, bitmap: decoded.get(file) ?? null }));
  for (const entry of later) if (!entry.bitmap) decodeLater(entry);
  draftKey = newIdempotencyKey();
  if (!first) {
    files.foreground = null;
    images.foreground = null;
    undecodable.foreground = null;
    formEl.elements.foreground.value = '';
    showSource('foreground', null);
  } else if (first !== files.foreground) {
    if (decoded.get(first)) {
      files.foreground = first;
      images.foreground = decoded.get(first);
      undecodable.foreground = null;
      showSource('foreground', first);
    } else {
      useFile('foreground', first);
    }
  }
  showSequence();
  summarise();
  schedulePreview();
}

async function decodeLater(entry) {
  decoding += 1;
  markPending();
  try {
    entry.bitmap = await decodeImage(entry.file);
  } catch {
    entry.bitmap = null; // the service says whether it can use it
  } finally {
    decoding -= 1;
  }
  schedulePreview();
}

let sequenceUrls = [];
function showSequence() {
  const all = foregroundFiles();
  const box = $('sequence');
  box.hidden = all.length < 2;
  $('more-choose').textContent = files.foreground ? 'Add images after it' : 'Add images';
  $('sequence-limit').textContent = String(LIMITS.max_sequence_images);
  $('sequence-title').textContent = `A sequence of ${all.length} images (at most `
    + `${LIMITS.max_sequence_images}): each enters over the one before.`;
  for (const url of sequenceUrls) URL.revokeObjectURL(url);
  sequenceUrls = [];
  const focused = document.activeElement?.dataset?.seqAction
    ? [document.activeElement.dataset.seqAction, document.activeElement.dataset.seqIndex] : null;
  $('sequence-list').replaceChildren(...(all.length < 2 ? [] : all.map((file, i) => {
    const li = document.createElement('li');
    li.className = 'sequence-item';
    const thumb = document.createElement('img');
    thumb.className = 'source-thumb';
    thumb.alt = '';
    const url = URL.createObjectURL(file);
    sequenceUrls.push(url);
    thumb.src = url;
    const name = document.createElement('span');
    name.className = 'source-name';
    name.textContent = `${i + 1}. ${file.name}`;
    const button = (action, text, label, disabled, run) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'secondary small';
      b.textContent = text;
      b.setAttribute('aria-label', label);
      b.dataset.seqAction = action;
      b.dataset.seqIndex = String(i);
      b.disabled = disabled;
      b.addEventListener('click', run);
      return b;
    };
    const move = (to) => () => {
      const list = foregroundFiles();
      const [item] = list.splice(i, 1);
      list.splice(to, 0, item);
      setForegrounds(list);
      const again = document.querySelector(`[data-seq-index="${to}"][data-seq-action="${to < i ? 'up' : 'down'}"]`);
      (again && !again.disabled ? again : $('sequence-list').querySelector(`[data-seq-index="${to}"]`))?.focus();
    };
    li.append(thumb, name,
      button('up', 'Earlier', `Move ${file.name} earlier`, i === 0, move(i - 1)),
      button('down', 'Later', `Move ${file.name} later`, i === all.length - 1, move(i + 1)),
      button('remove', 'Remove', `Remove ${file.name} from the sequence`, false, () => {
        const list = foregroundFiles();
        list.splice(i, 1);
        setForegrounds(list);
        ($('sequence-list').querySelector('[data-seq-action="remove"]') ?? $('more-choose'))?.focus();
      }));
    return li;
  })));
  if (focused) {
    document.querySelector(`[data-seq-action="${focused[0]}"][data-seq-index="${focused[1]}"]`)?.focus();
  }
}

let dragDepth = 0;
const overlay = $('drop-overlay');
document.addEventListener('dragenter', (event) => {
  if (![...(event.dataTransfer?.types ?? [])].includes('Files')) return;
  dragDepth += 1;
  overlay.hidden = false;
});
document.addEventListener('dragleave', () => {
  dragDepth = Math.max(0, dragDepth - 1);
  if (dragDepth === 0) overlay.hidden = true;
});
// A file dropped anywhere is taken, never opened by the browser in place of the page.
document.addEventListener('dragover', (event) => {
  event.preventDefault();
  if (event.dataTransfer) event.dataTransfer.dropEffect = 'copy';
});
document.addEventListener('drop', (event) => {
  event.preventDefault();
  dragDepth = 0;
  overlay.hidden = true;
  const dropped = [...(event.dataTransfer?.files ?? [])];
  const pictures = dropped.filter((f) => f.type.startsWith('image/'));
  const file = pictures[0] ?? dropped[0];
  if (!file) return;
  const onBackground = event.target instanceof Element && event.target.closest('#background-source');
  if (!onBackground && pictures.length > 1) setForegrounds(pictures); // several: a sequence
  else useFile(onBackground ? 'background' : 'foreground', file);
});
document.addEventListener('paste', (event) => {
  const file = [...(event.clipboardData?.files ?? [])].find((f) => f.type.startsWith('image/'));
  if (!file) return; // text pasted into a field stays text
  event.preventDefault();
  useFile('foreground', file);
});

$('background-clear').addEventListener('click', () => {
  formEl.elements.background.value = '';
  files.background = null;
  images.background = null;
  draftKey = newIdempotencyKey();
  showSource('background', null);
  schedulePreview();
  $('background-choose').focus();
});

let decoding = 0;
async function loadImage(field, file) {
  images[field] = null;
  showSource(field, file);
  decoding += 1;
  markPending();
  let bitmap = null;
  try {
    bitmap = await decodeImage(file);
  } catch {
    // Only a note: the service decides whether the file is usable, and says so on the field.
  } finally {
    decoding -= 1;
  }
  if (files[field] !== file) return; // another file was chosen meanwhile
  images[field] = bitmap;
  undecodable[field] = bitmap ? null : file.name;
  schedulePreview();
}

function showSource(field, file) {
  const thumb = $(`${field}-preview`);
  if (thumb.src) URL.revokeObjectURL(thumb.src);
  thumb.removeAttribute('src');
  if (file) thumb.src = URL.createObjectURL(file);
  if (field === 'foreground') {
    $('foreground-name').textContent = file?.name ?? 'No image yet';
    $('foreground-choose').textContent = file ? 'Change image' : 'Choose an image';
    $('viewer').dataset.empty = file ? 'false' : 'true';
  } else {
    $('background-name').textContent = file
      ? file.name : 'No background image: a colour fills the frame.';
    $('background-clear').hidden = !file;
    $('background-choose').textContent = file ? 'Change background' : 'Add a background image';
  }
}

// Presets as cards, the chosen one marked.

const cards = [...document.querySelectorAll('#preset-cards [data-preset]')];
for (const card of cards) card.addEventListener('click', () => choosePreset(card.dataset.preset));

let presetApplying = false;
function choosePreset(name) {
  const preset = PRESETS[name];
  presetApplying = true;
  form.apply(preset.spec);
  presetApplying = false;
  markPreset(name);
  let note = '';
  if (preset.clearBackground && files.background) {
    $('background-clear').click();
    note = 'The background image was removed: this movie skews over a colour.';
  }
  if (preset.needsBackground && !files.background) {
    note = 'It needs a background image: add one under the preview.';
  }
  $('preset-note').textContent = note;
}

function markPreset(name) {
  for (const card of cards) card.setAttribute('aria-pressed', String(card.dataset.preset === name));
}

// The frame count summary and the Render button's words.

function summarise() {
  const spec = form.spec();
  const count = foregroundFiles().length || 1;
  const total = totalFrames(spec, count);
  const fps = Number(spec.fps);
  const ok = total !== null && Number.isFinite(fps) && fps > 0;
  const lead = spec.lead ?? 0;
  const skew = Array.isArray(spec.angles) ? spec.angles.length : spec.frames;
  const hold = spec.hold ?? 0;
  const parts = `${lead ? `${lead} background, ` : ''}${skew} skew, ${hold} held`;
  $('frame-summary').textContent = ok
    ? `${total} frames in all (${count > 1 ? `${count} images; ${parts} each` : parts}): `
      + `${(total / fps).toFixed(2)} s.`
    : 'Frames and timing need fixing before the length is known.';
  const format = formEl.elements.format.selectedOptions[0]?.value.toUpperCase() ?? '';
  $('submit').textContent = ok ? `Render ${format} · ${(total / fps).toFixed(1)} s` : `Render ${format}`;
}

// The live preview: the whole overture at its frame rate, looping, redrawn on every change.

const canvas = $('preview-canvas');
const scrubber = $('preview-frame');
const playButton = $('preview-play');
let frames = null; // FrameSource of the current inputs
let previewQueued = false;
let playing = !reducedMotion.matches;
let shown = -1;
let startedAt = 0; // performance.now() of frame 0 of the loop
let pausedAt = 0;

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
    rebuildPreview();
    markPending();
  });
}

function rebuildPreview() {
  const spec = form.spec();
  const valid = totalFrames(spec) !== null && Number(spec.fps) > 0
    && skewAngles(spec).every((a) => Number.isFinite(a) && a >= 0 && a <= 90);
  if (!valid) return; // the last good preview stays while a field is being fixed
  const foreground = images.foreground ?? sample;
  const rest = images.foreground ? later.map((e) => e.bitmap).filter(Boolean) : [];
  frames = rest.length
    ? new SequenceSource({ foregrounds: [foreground, ...rest], background: images.background }, spec)
    : new FrameSource({ foreground, background: images.background }, spec);
  canvas.width = frames.width;
  canvas.height = frames.height;
  canvas.dataset.source = images.foreground ? 'foreground' : 'sample';
  canvas.dataset.composite = images.background ? spec.composite : 'colour';
  canvas.dataset.interpolation = spec.interpolation;
  $('canvas-box').dataset.transparent = String(frames.transparent && !images.background);
  scrubber.max = String(frames.count - 1);
  canvas.dataset.frames = String(frames.count);
  canvas.dataset.images = String(1 + rest.length);
  if (!playing) startedAt = performance.now() - pausedAt;
  shown = -1;
  drawFrame(playing ? frameNow() : Math.min(Number(scrubber.value), frames.count - 1));
  const unreadable = Object.values(undecodable).filter(Boolean)
    .map((name) => ` This browser cannot show ${name}; the service says whether it can use it.`)
    .join('');
  $('preview-note').textContent = (images.foreground
    ? `Every frame as the service will render it, at ${spec.fps} frames per second.`
    : 'A sample picture: drop, paste or choose yours. The preview follows every setting at the real frame rate.')
    + unreadable;
}

function fps() {
  return Math.min(240, Math.max(0.01, Number(form.spec().fps) || 24));
}

function frameNow() {
  return Math.floor(((performance.now() - startedAt) / 1000) * fps()) % frames.count;
}

function drawFrame(k) {
  if (!frames) return;
  const step = frames.plan[k];
  canvas.getContext('2d').putImageData(frames.frame(k), 0, 0);
  shown = k;
  scrubber.value = String(k);
  canvas.dataset.frame = String(k);
  canvas.dataset.angle = step.angle === null ? '' : String(Math.round(step.angle * 100) / 100);
  const what = step.kind === 'lead' ? 'background only' : step.kind === 'hold' ? 'held' : `${Math.round(step.angle * 10) / 10}°`;
  $('preview-where').textContent = `Frame ${k + 1} of ${frames.count} · ${what}`;
}

function tick() {
  if (playing && frames && !document.hidden) {
    const k = frameNow();
    if (k !== shown) drawFrame(k);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

function setPlaying(on) {
  if (on === playing) return;
  playing = on;
  if (on) startedAt = performance.now() - (shown / fps()) * 1000;
  else pausedAt = performance.now() - startedAt;
  playButton.textContent = on ? '❚❚' : '▶';
  playButton.setAttribute('aria-label', on ? 'Pause the preview' : 'Play the preview');
  canvas.dataset.playing = String(on);
}
canvas.dataset.playing = String(playing);
if (!playing) {
  playButton.textContent = '▶';
  playButton.setAttribute('aria-label', 'Play the preview');
}
playButton.addEventListener('click', () => setPlaying(!playing));
scrubber.addEventListener('input', () => {
  setPlaying(false);
  drawFrame(Number(scrubber.value));
  pausedAt = (shown / fps()) * 1000;
});

/** A small built-in picture, so the preview shows the motion before any file is chosen. */
function makeSample() {
  const c = new OffscreenCanvas(320, 180);
  const ctx = c.getContext('2d');
  const sky = ctx.createLinearGradient(0, 0, 0, 180);
  sky.addColorStop(0, '#3d7fd9');
  sky.addColorStop(1, '#cfe6ff');
  ctx.fillStyle = sky;
  ctx.fillRect(0, 0, 320, 180);
  ctx.fillStyle = '#ffd166';
  ctx.beginPath();
  ctx.arc(240, 52, 26, 0, 2 * Math.PI);
  ctx.fill();
  ctx.fillStyle = '#2f8f5b';
  ctx.beginPath();
  ctx.moveTo(0, 140);
  ctx.quadraticCurveTo(90, 95, 180, 135);
  ctx.quadraticCurveTo(250, 160, 320, 120);
  ctx.lineTo(320, 180);
  ctx.lineTo(0, 180);
  ctx.fill();
  ctx.fillStyle = '#ffffff';
  ctx.font = 'bold 40px sans-serif';
  ctx.fillText('Overture', 24, 100);
  return c;
}

function onEdit(event) {
  if (event.target === scrubber || event.target?.closest?.('#preview-controls')) return;
  if (event.target?.type === 'file') return;
  draftKey = newIdempotencyKey();
  if (!presetApplying && event.isTrusted) markPreset(null);
  summarise();
  schedulePreview();
}
formEl.addEventListener('input', onEdit);
formEl.addEventListener('change', onEdit);

// Submitting: checked here first, then one job per submit however fast the clicks.

formEl.addEventListener('submit', async (event) => {
  event.preventDefault();
  if (submitting) return;
  const errors = form.check({ foreground: files.foreground, images: foregroundFiles().length });
  if (errors.length) {
    form.showErrors(errors);
    showMessage(general, '');
    return;
  }
  form.clearErrors();
  submitting = true;
  const submit = $('submit');
  submit.disabled = true;
  submit.setAttribute('aria-busy', 'true');
  showMessage(general, 'Uploading…');
  const sent = {
    foreground: files.foreground, sequence: later.map((e) => e.file), background: files.background,
  };
  try {
    const job = await createJob({ ...sent, spec: form.spec(), key: draftKey });
    kept.set(job.id, sent);
    showMessage(general, '');
    follow(job, { focus: true });
    jobs.refresh();
  } catch (error) {
    if (error instanceof ProblemError && error.status >= 400 && error.status < 500
        && error.status !== 429) {
      const problem = error.problem;
      const items = Array.isArray(problem.errors) && problem.errors.length
        ? problem.errors
        : [{ field: problem.field ?? null, message: problem.detail || problem.title }];
      form.showErrors(items, { problem });
      showMessage(general, '');
    } else {
      let text = `Something went wrong: ${error.message}`;
      if (error.status === 429 || error.status === 503 || error.status === 507) {
        text = `The service is busy (${error.problem.detail}). Try again in a moment.`;
      } else if (error.status === 0) {
        text = 'The service cannot be reached. Nothing was sent; press Render again when it is back.';
      }
      showMessage(general, text, 'error');
      announce(text);
    }
  } finally {
    submitting = false;
    submit.disabled = false;
    submit.removeAttribute('aria-busy');
  }
});

// Following a job: the progress bar, the tab title, milestones, through an outage.

function follow(job, { focus = false } = {}) {
  watcher?.stop();
  player.hide();
  current = job;
  announced = new Set();
  history.replaceState(null, '', `#job=${encodeURIComponent(job.id)}`);
  const panel = $('progress-panel');
  panel.hidden = false;
  $('progress-note').hidden = true;
  showProgress(job);
  if (focus) {
    panel.focus({ preventScroll: true });
    panel.scrollIntoView({ block: 'center', behavior: reducedMotion.matches ? 'auto' : 'smooth' });
  }
  watcher = watchJob(job, onJobUpdate);
}

function onJobUpdate(job) {
  if (job.id !== current?.id) return;
  // While the connection is down, the job as last seen stays what the reconnection compares.
  if (!connection.online) return;
  const before = current;
  current = job;
  if (before.attempts != null && job.attempts > before.attempts && !FINAL_STATUSES.has(job.status)) {
    note(`The job is rendering again from the start (attempt ${job.attempts}): its worker stopped.`);
  }
  showProgress(job);
  if (FINAL_STATUSES.has(job.status)) finished(job);
}

function finished(job) {
  const inPanel = $('progress-panel').contains(document.activeElement)
    || document.activeElement === document.body;
  if (pendingCancels.delete(job.id)) keepCancels();
  if (job.status === 'succeeded') {
    $('progress-panel').hidden = true;
    player.show(job);
    announce('The render is done.');
    if (inPanel) $('result-panel').focus({ preventScroll: true });
    $('result-panel').scrollIntoView({ block: 'nearest' });
  } else if (job.status === 'failed') {
    const why = job.error?.detail ?? 'no reason given';
    note(`The render failed: ${why}`, 'error');
    announce(`The render failed: ${why}`);
  } else {
    note('The render was canceled.');
    announce('The render was canceled.');
  }
  document.title = `${STATUS_WORDS[job.status]} · ${BASE_TITLE}`;
  jobs.refresh();
}

function note(text, kind = '') {
  const slot = $('progress-note');
  slot.textContent = text;
  slot.dataset.kind = kind;
  slot.hidden = false;
}

function percentOf(job) {
  const total = job.progress?.frames_total ?? 0;
  if (job.status === 'succeeded') return 100;
  return total ? Math.floor((100 * (job.progress?.frames_done ?? 0)) / total) : 0;
}

function showProgress(job) {
  const panel = $('progress-panel');
  const bar = $('progress-bar');
  const percent = percentOf(job);
  const total = job.progress?.frames_total ?? 0;
  const done = job.status === 'succeeded' ? total : (job.progress?.frames_done ?? 0);
  panel.dataset.status = job.status;
  $('progress-title').textContent = {
    queued: 'Waiting for a worker', running: 'Rendering', succeeded: 'Rendered', failed: 'Failed',
    canceled: 'Canceled',
  }[job.status] ?? job.status;
  bar.setAttribute('aria-valuenow', String(percent));
  let words = `${done} of ${total} frames`;
  const eta = job.progress?.eta_seconds;
  if (job.status === 'running' && eta != null) words += ` · ${formatEta(eta)}`;
  if (job.status === 'queued') words += ' · queued';
  bar.setAttribute('aria-valuetext', `${percent}%, ${words}`);
  $('progress-fill').style.width = `${percent}%`;
  $('progress-percent').textContent = `${percent}%`;
  $('progress-text').textContent = words;
  const cancel = $('progress-cancel');
  cancel.hidden = FINAL_STATUSES.has(job.status);
  cancel.disabled = pendingCancels.has(job.id);
  if (!FINAL_STATUSES.has(job.status)) document.title = `${percent}% · ${BASE_TITLE}`;
  const milestone = job.status === 'running' ? (percent >= 50 ? 'half' : 'started') : job.status;
  if (!announced.has(milestone) && !FINAL_STATUSES.has(job.status)) {
    announced.add(milestone);
    if (milestone === 'started') announce('Rendering started.');
    else if (milestone === 'half') announce('Half way.');
  }
}

function formatEta(s) {
  if (s < 5) return 'a few seconds left';
  if (s < 90) return `about ${Math.round(s)} s left`;
  return `about ${Math.round(s / 60)} min left`;
}

// Cancel: one way for the progress panel and the library; never dropped in an outage.

async function cancelJob(id) {
  try {
    await deleteJob(id);
    pendingCancels.delete(id);
    keepCancels();
    if (id === current?.id) {
      const job = await getJob(id).catch(() => null);
      if (job) onJobUpdate(job);
    }
  } catch (error) {
    if (error.status === 0) {
      pendingCancels.add(id);
      keepCancels();
      if (id === current?.id) {
        $('progress-cancel').disabled = true;
        note('Cancel requested: it will be sent as soon as the service answers again.');
      } else {
        toast('Cancel requested: it will be sent as soon as the service answers again.');
      }
    } else {
      if (pendingCancels.delete(id)) keepCancels(); // refused or gone: not to be sent again
      if (error.status !== 404) {
        const text = `Could not cancel: ${error.message}`;
        if (id === current?.id) note(text, 'error');
        else toast(text);
      }
    }
  }
}
$('progress-cancel').addEventListener('click', () => {
  if (current) cancelJob(current.id);
});

connection.addEventListener('lost', () => {
  const banner = $('connection-banner');
  banner.dataset.kind = 'lost';
  $('connection-text').textContent = 'Connection lost, retrying… Your render goes on, or waits, on the service.';
  $('connection-dismiss').hidden = true;
  banner.hidden = false;
  $('progress-panel').dataset.connection = 'lost';
  document.title = `Connection lost · ${BASE_TITLE}`;
});

connection.addEventListener('back', async () => {
  $('progress-panel').dataset.connection = 'ok';
  const told = [];
  for (const id of [...pendingCancels]) {
    try {
      await deleteJob(id);
    } catch (error) {
      if (error.status !== 404) continue; // tried again at the next reconnection
    }
    pendingCancels.delete(id);
    keepCancels();
    told.push(id === current?.id ? 'your cancel was sent' : 'a cancel was sent');
  }
  if (current) {
    const before = current;
    try {
      const job = await getJob(current.id);
      current = job;
      if (job.status === 'canceled') told.push('the render is canceled');
      else if (job.status === 'succeeded') told.push('the render finished meanwhile');
      else if (job.status === 'failed') told.push('the render failed');
      else if (job.attempts > before.attempts || (job.progress?.frames_done ?? 0) < (before.progress?.frames_done ?? 0)) {
        told.push(`the service restarted and the render started again from frame 0 (now ${percentOf(job)}%)`);
      } else if (job.status === 'queued') {
        told.push('the render is queued again');
      } else {
        told.push(`the render went on (now ${percentOf(job)}%)`);
      }
      showProgress(job);
      if (FINAL_STATUSES.has(job.status)) finished(job);
      else follow(job);
    } catch {
      // the next poll says it
    }
  }
  const banner = $('connection-banner');
  banner.dataset.kind = 'ok';
  const text = `Connection back${told.length ? `: ${told.join('; ')}` : ''}.`;
  $('connection-text').textContent = text;
  $('connection-dismiss').hidden = false;
  if (current && !FINAL_STATUSES.has(current.status)) note(text);
  announce(text);
});
$('connection-dismiss').addEventListener('click', () => {
  $('connection-banner').hidden = true;
});

// The result: "Edit these settings" brings the job's spec back (and its images while kept).

$('edit-settings').addEventListener('click', async () => {
  const job = player.job ?? current;
  if (!job) return;
  form.apply(job.spec);
  markPreset(null);
  let saved = kept.get(job.id);
  let why = 'is not kept in this tab';
  if (!saved?.foreground && job.inputs?.length) {
    // Not in this tab (another tab, a reload): the service keeps them until the job expires.
    $('preset-note').textContent = 'Fetching the images of that render…';
    try {
      const got = await fetchInputs(job);
      const number = (role) => Number(role.slice('sequence-'.length));
      const sequence = Object.keys(got).filter((r) => r.startsWith('sequence-'))
        .sort((a, b) => number(a) - number(b)).map((r) => got[r]);
      saved = { foreground: got.foreground, sequence, background: got.background ?? null };
      kept.set(job.id, saved);
    } catch {
      why = 'could not be fetched from the service';
    }
  } else if (!saved?.foreground) {
    why = 'is no longer kept by the service';
  }
  if (saved?.foreground) {
    setForegrounds([saved.foreground, ...(saved.sequence ?? [])]);
    if (saved.background) useFile('background', saved.background);
    else $('background-clear').click();
    $('preset-note').textContent = 'The settings and images of that render are back: change anything and render again.';
  } else {
    $('preset-note').textContent = `The settings of that render are back; its image${job.foreground_name ? ` (${job.foreground_name})` : ''} ${why}: choose it again.`;
  }
  formEl.querySelector('.presets legend')?.scrollIntoView({ block: 'nearest' });
  $('f-direction').focus();
});

async function openJob(id, { focus = false } = {}) {
  try {
    const job = await getJob(id);
    follow(job);
    if (focus) {
      const target = job.status === 'succeeded' ? $('result-panel') : $('progress-panel');
      target.focus({ preventScroll: true });
      target.scrollIntoView({ block: 'nearest' });
    }
  } catch (error) {
    toast(`Could not open the job: ${error.message}`);
  }
}

function forgetCurrentJob() {
  watcher?.stop();
  watcher = null;
  current = null;
  player.hide();
  $('progress-panel').hidden = true;
  document.title = BASE_TITLE;
  history.replaceState(null, '', location.pathname);
}

// A short message with one action (Undo), for a few seconds.

let toastTimer = null;
function toast(text, action = null) {
  const box = $('toast');
  $('toast-text').textContent = text;
  const button = $('toast-action');
  button.hidden = !action;
  button.onclick = null;
  if (action) {
    button.textContent = action.label;
    button.onclick = () => {
      box.hidden = true;
      action.run();
    };
  }
  box.hidden = false;
  announce(text);
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => {
    box.hidden = true;
  }, 8000);
}
addEventListener('pagehide', () => jobs.flush());

form.apply({});
markPreset('defaults');
summarise();
schedulePreview();
showSequence();
// The formats, their codecs, crf ranges and presets: the service's list, read once.
getFormats().then((items) => {
  form.setFormats(items);
  summarise();
}).catch(() => {
  $('hint-codec').textContent = 'The formats could not be read: the defaults are used.';
});
// With API keys on, auth.js asks for one first (and the requests wait for it).
ensureAuth().catch(() => null).then(() => {
  jobs.refresh();
  // Cancels pressed before a reload, while the service was away, are sent now.
  for (const id of [...pendingCancels]) {
    cancelJob(id);
  }
  const opened = /^#job=(.+)$/.exec(location.hash);
  if (opened) openJob(decodeURIComponent(opened[1]));
});
