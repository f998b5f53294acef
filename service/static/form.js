// The job form: the spec's defaults, the presets, reading the spec back, checking it before any
// upload, and showing every problem next to its field in plain words (the service's
// problem+json mapped to the same words). Field names are the API's (engine/spec.py).

/** The API's defaults (OvertureSpec plus the job's format and thumbnail_width). */
export const DEFAULTS = Object.freeze({
  axis: 'vertical',
  direction: 'in',
  frames: 24,
  hold: 12,
  lead: 0,
  fps: 24,
  interpolation: 'nearest',
  composite: 'mask',
  background_color: '#000000',
  fit: 'contain',
  width: null,
  height: null,
  edge: null, // the paper's: left for vertical, top for horizontal
  sign: 1,
  angles: null,
  easing: 'linear',
  format: 'mp4',
  codec: null, // the format's first (GET /v1/formats)
  crf: null, // the codec's default
  preset: null, // the codec's default
  thumbnail_width: 160,
});

/** The presets offered as cards; `spec` overlays the defaults. */
export const PRESETS = Object.freeze({
  defaults: {
    title: 'Skew in', text: 'The picture swings into view from its left edge, then holds.',
    spec: {},
  },
  smooth: {
    title: 'Smooth slide', text: 'Eased, anti-aliased, entering sideways over 2 s.',
    spec: { axis: 'horizontal', frames: 36, hold: 12, easing: 'ease-out',
            interpolation: 'bicubic' },
  },
  exit: {
    title: 'Exit', text: 'Holds, then skews out of the frame.',
    spec: { direction: 'out', frames: 24, hold: 12, easing: 'ease-in', interpolation: 'bilinear' },
  },
  paper1: {
    title: 'Paper movie 1', text: '7 skew frames and 3 held, over red: the paper\'s first movie.',
    spec: { frames: 7, hold: 3, lead: 0, background_color: '#ff0000' },
    clearBackground: true,
  },
  paper2: {
    title: 'Paper movie 2', text: '3 background frames, 7 skew, 3 held; the paper\'s xor blend.',
    spec: { frames: 7, hold: 3, lead: 3, composite: 'paper-xor' },
    needsBackground: true,
  },
});

/** The edges each axis can keep fixed; the first is the paper's (index 0 fixed). */
export const EDGES_BY_AXIS = Object.freeze({
  vertical: ['left', 'right'],
  horizontal: ['top', 'bottom'],
});
const EDGE_WORDS = { left: 'Left', right: 'Right', top: 'Top', bottom: 'Bottom' };

/** The service's limits as it ships them (README, "Settings"); a refusal names the real one. */
export const LIMITS = {
  max_frames: 2000, max_side: 8192, max_output_pixels: 8294400,
  min_thumbnail_width: 16, max_thumbnail_width: 1024, max_fps: 240, min_fps: 0.01, gif_fps: 50,
  max_sequence_images: 20,
};

/**
 * The output formats as the service lists them (GET /v1/formats, read from the engine's one
 * table): name -> {alpha, max_fps, codecs: [{name, crf: {min, max, default} | null, presets,
 * default_preset}]}. Empty until the list arrives; the form then offers codec, quality and
 * speed only where the chosen format takes them.
 */
export const FORMATS = new Map();

/** Plain words for the codecs of the list (a codec the page does not know shows its name). */
export const CODEC_WORDS = {
  h264: 'H.264', hevc: 'HEVC (H.265)', av1: 'AV1', vp9: 'VP9', prores: 'ProRes 4444',
  rawvideo: 'Uncompressed', gif: 'GIF', apng: 'APNG', webp: 'WebP', png: 'PNG',
};

/** The codec row of the chosen format and codec name (null: the list is not known yet). */
export function codecOf(spec) {
  const format = FORMATS.get(spec.format);
  if (!format) return null;
  return format.codecs.find((c) => c.name === spec.codec) ?? format.codecs[0];
}

function codecName(codec) {
  return CODEC_WORDS[codec.name] ? CODEC_WORDS[codec.name].replace(/ \(.*\)$/, '') : codec.name;
}

/** The sentence for a bad codec, crf or preset, in the words of the form's labels. */
function encodingRule(field, spec) {
  const codec = codecOf(spec);
  const format = FORMATS.get(spec.format);
  if (field === 'codec') {
    const names = format ? format.codecs.map(codecName).join(', ') : '';
    return `Codec must be one of those offered for ${String(spec.format).toUpperCase()}`
      + `${names ? `: ${names}` : ''}.`;
  }
  if (field === 'crf') {
    if (codec && !codec.crf) return `${String(spec.format).toUpperCase()} takes no quality setting: leave it empty.`;
    const crf = codec?.crf ?? { min: 0, max: 63, default: 32 };
    return `Quality (CRF, lower is better) must be a whole number from ${crf.min} to ${crf.max}`
      + ` for ${codec ? codecName(codec) : 'this codec'}, or empty for the default (${crf.default}).`;
  }
  if (field === 'preset') {
    if (codec && !codec.presets.length) return `${String(spec.format).toUpperCase()} takes no encoding speed: leave it at the default.`;
    return `Encoding speed must be one of those offered for ${codec ? codecName(codec) : 'this codec'}.`;
  }
  return null;
}

const NUMBER_FIELDS = ['frames', 'hold', 'lead', 'fps', 'width', 'height', 'thumbnail_width'];

/** Plain-language names of the fields, as their labels say. */
export const FIELD_NAMES = {
  foreground: 'Image', background: 'Background image', background_color: 'Background colour',
  axis: 'Skew', direction: 'Motion', frames: 'Skew frames', hold: 'Held frames',
  lead: 'Background-only frames', fps: 'Frames per second', interpolation: 'Edges',
  composite: 'Blend', fit: 'Fit', format: 'Format', width: 'Width', height: 'Height',
  thumbnail_width: 'Thumbnail width', edge: 'Fixed edge', sign: 'Lean', easing: 'Pace',
  angles: 'Angles', spec: 'Settings', codec: 'Codec', crf: 'Quality (CRF, lower is better)',
  preset: 'Encoding speed',
};

const whole = (v) => Number.isInteger(v);
const isNumber = (v) => typeof v === 'number' && Number.isFinite(v);

/** The rule of each field: the plain sentence shown when a value breaks it. */
function rule(field, limits = LIMITS, spec = {}) {
  const fpsMax = spec.format === 'gif' ? limits.gif_fps : limits.max_fps;
  return {
    frames: [(v) => whole(v) && v >= 2 && v <= limits.max_frames,
      `Skew frames must be a whole number from 2 to ${limits.max_frames}.`],
    hold: [(v) => whole(v) && v >= 0 && v <= limits.max_frames,
      `Held frames must be a whole number from 0 to ${limits.max_frames}.`],
    lead: [(v) => whole(v) && v >= 0 && v <= limits.max_frames,
      `Background-only frames must be a whole number from 0 to ${limits.max_frames}.`],
    fps: [(v) => isNumber(v) && v >= limits.min_fps && v <= fpsMax,
      spec.format === 'gif'
        ? `Frames per second must be from 0.01 to ${fpsMax} for a GIF (browsers play no faster).`
        : `Frames per second must be a number from 0.01 to ${fpsMax}.`],
    width: [(v) => v === undefined || (whole(v) && v >= 1 && v <= limits.max_side),
      `Width must be a whole number of pixels from 1 to ${limits.max_side}, or empty.`],
    height: [(v) => v === undefined || (whole(v) && v >= 1 && v <= limits.max_side),
      `Height must be a whole number of pixels from 1 to ${limits.max_side}, or empty.`],
    thumbnail_width: [(v) => v === undefined
      || (whole(v) && v >= limits.min_thumbnail_width && v <= limits.max_thumbnail_width),
    `Thumbnail width must be a whole number of pixels from ${limits.min_thumbnail_width} to `
      + `${limits.max_thumbnail_width}.`],
    angles: [(v) => v === undefined || (Array.isArray(v) && v.length > 0
      && v.every((a) => isNumber(a) && a >= 0 && a <= 90)),
    'Angles must be numbers of degrees from 0 to 90, separated by commas.'],
  }[field];
}

/** The sentence for a field the service refused (its problem+json `errors` item). */
export function plainMessage(item, problem = {}, spec = {}) {
  const { field } = item;
  const limits = { ...LIMITS };
  if (problem.limit) limits[problem.limit] = problem.limit_value;
  if (problem.limit === 'max_output_pixels' || problem.limit === 'max_output_side') {
    const most = problem.limit === 'max_output_side'
      ? `${problem.limit_value} pixels on a side`
      : `${(problem.limit_value / 1e6).toFixed(1)} megapixels (3840 × 2160)`;
    const size = /(\d+)x(\d+)/.exec(problem.detail || '');
    const was = size ? `${size[1]} × ${size[2]} pixels` : 'too large';
    return `The video would be ${was}; the most it can be is ${most}. `
      + 'Give a smaller width and height, or a smaller image.';
  }
  if (problem.limit === 'max_frames') {
    return `That is too many frames in all: the most is ${problem.limit_value}.`;
  }
  if (problem.limit === 'max_sequence_images') {
    return `That is too many images for one sequence: the most is ${problem.limit_value}.`;
  }
  if (problem.limit === 'max_image_pixels') {
    return `This image is too large: the most is ${(problem.limit_value / 1e6).toFixed(0)}`
      + ' megapixels. Choose a smaller one.';
  }
  if (field === 'foreground' || field === 'background') {
    const which = field === 'foreground' ? 'This file' : 'The background file';
    if ((problem.type || '').endsWith('/invalid-image') || /image/i.test(item.message || '')) {
      return `${which} is not a picture the service can read. Choose a PNG, JPEG, WebP, GIF, `
        + 'BMP or TIFF image.';
    }
  }
  if (field === 'edge') return 'Choose one of the fixed edges offered.';
  if (field === 'background_color') return 'Choose a colour with the colour picker.';
  const encoding = ['codec', 'crf', 'preset'].includes(field) ? encodingRule(field, spec) : null;
  if (encoding) return encoding;
  if (field === 'Idempotency-Key') return 'This render was already sent with other settings; send it again.';
  const known = rule(field, limits);
  if (known) return known[1];
  const name = FIELD_NAMES[field];
  return name ? `${name}: ${item.message}` : item.message;
}

/**
 * Wraps the <form> element: every spec field is the control named like the field.
 */
export class JobForm {
  constructor(form, summary) {
    this.form = form;
    this.summary = summary; // the error summary at the top of the form
    this.axis = form.elements.axis;
    this.edge = form.elements.edge;
    this.axis.addEventListener('change', () => this.fillEdges());
    this.fillEdges();
    const el = form.elements;
    el.format.addEventListener('change', () => this.fillEncoding());
    el.codec.addEventListener('change', () => this.fillEncoding());
    this.fillEncoding();
  }

  /** Take the service's format list (GET /v1/formats) and offer what the chosen format allows. */
  setFormats(items) {
    FORMATS.clear();
    for (const item of items) FORMATS.set(item.name, item);
    this.fillEncoding();
  }

  /**
   * Offer the chosen format's codecs, the chosen codec's crf range and presets; a field the
   * format takes none of is hidden and disabled. `wanted` keeps (or sets) the choices.
   */
  fillEncoding(wanted = null) {
    const el = this.form.elements;
    const want = wanted ?? { codec: el.codec.value, crf: el.crf.value, preset: el.preset.value };
    const format = FORMATS.get(el.format.value);
    const codecs = format?.codecs ?? [];
    el.codec.replaceChildren(...codecs.map((codec) => {
      const option = document.createElement('option');
      option.value = codec.name;
      option.textContent = CODEC_WORDS[codec.name] ?? codec.name;
      return option;
    }));
    const names = codecs.map((c) => c.name);
    el.codec.value = names.includes(want.codec) ? want.codec : (names[0] ?? '');
    el.codec.disabled = codecs.length < 2;
    const hintCodec = this.form.ownerDocument.getElementById('hint-codec');
    hintCodec.textContent = !format ? 'Loading the formats…'
      : codecs.length < 2 ? `The only one for ${el.format.value.toUpperCase()}.`
        : `${CODEC_WORDS[codecs[0].name] ?? codecs[0].name} plays everywhere (the default); the others make smaller files, more slowly.`;
    const codec = codecs.find((c) => c.name === el.codec.value) ?? null;
    const crf = codec?.crf ?? null;
    this.showField('crf', Boolean(crf));
    el.crf.min = crf ? String(crf.min) : '';
    el.crf.max = crf ? String(crf.max) : '';
    el.crf.placeholder = crf ? `default ${crf.default}` : '';
    el.crf.value = crf && want.crf !== null && want.crf !== undefined ? String(want.crf) : '';
    this.form.ownerDocument.getElementById('hint-crf').textContent = crf
      ? `${crf.min} to ${crf.max}; empty for the default (${crf.default})` : '';
    const presets = codec?.presets ?? [];
    this.showField('preset', presets.length > 0);
    const numeric = presets.every((p) => /^\d+$/.test(p));
    const words = (p) => {
      if (!numeric) return p;
      if (p === presets[0]) return `${p} (slowest)`;
      if (p === presets[presets.length - 1]) return `${p} (fastest)`;
      return p;
    };
    const fallback = document.createElement('option');
    fallback.value = '';
    fallback.textContent = codec?.default_preset ? `Default (${codec.default_preset})` : 'Default';
    el.preset.replaceChildren(fallback, ...presets.map((p) => {
      const option = document.createElement('option');
      option.value = p;
      option.textContent = words(p);
      return option;
    }));
    const preset = want.preset === null || want.preset === undefined ? '' : String(want.preset);
    el.preset.value = presets.includes(preset) ? preset : '';
  }

  /** Show a field and enable its control, or hide and disable it. */
  showField(name, on) {
    const control = this.form.elements[name];
    control.disabled = !on;
    const field = control.closest('.field');
    if (field) field.hidden = !on;
  }

  control(name) {
    const control = this.form.elements[name];
    return control instanceof RadioNodeList ? control[0] : control ?? null;
  }

  /** Offer the edges of the chosen axis, keeping the choice if it still applies. */
  fillEdges(wanted = this.edge.value) {
    const edges = EDGES_BY_AXIS[this.axis.value] ?? EDGES_BY_AXIS.vertical;
    this.edge.replaceChildren(...edges.map((edge, i) => {
      const option = document.createElement('option');
      option.value = edge;
      option.textContent = i === 0 ? `${EDGE_WORDS[edge]} (paper's)` : EDGE_WORDS[edge];
      return option;
    }));
    this.edge.value = edges.includes(wanted) ? wanted : edges[0];
  }

  /** Put a full spec into the controls: the defaults overlaid with `spec`. */
  apply(spec) {
    const values = { ...DEFAULTS, ...spec };
    for (const [name, value] of Object.entries(values)) {
      const control = this.form.elements[name];
      if (!control || ['edge', 'codec', 'crf', 'preset'].includes(name)) continue;
      if (name === 'background_color') this.form.elements.transparent.checked = value === 'transparent';
      if (name === 'angles') control.value = value ? value.join(', ') : '';
      else if (name === 'background_color') control.value = toHex(value);
      else control.value = value === null ? '' : String(value);
    }
    this.fillEdges(values.edge ?? EDGES_BY_AXIS[values.axis][0]);
    this.fillEncoding({ codec: values.codec, crf: values.crf, preset: values.preset });
    this.form.dispatchEvent(new Event('input', { bubbles: true }));
  }

  /** The spec the form describes, as the API's JSON (a blank number is left out). */
  spec() {
    const el = this.form.elements;
    const spec = {
      axis: el.axis.value,
      direction: el.direction.value,
      edge: el.edge.value,
      sign: Number(el.sign.value),
      easing: el.easing.value,
      interpolation: el.interpolation.value,
      composite: el.composite.value,
      fit: el.fit.value,
      background_color: el.transparent.checked ? 'transparent' : el.background_color.value,
      format: el.format.value,
    };
    for (const name of NUMBER_FIELDS) {
      const text = el[name].value.trim();
      if (text !== '') spec[name] = numberOrText(text);
    }
    // Only what the format takes, and only a choice the form offers (else the defaults).
    if (!el.codec.disabled && el.codec.value) spec.codec = el.codec.value;
    const crf = el.crf.value.trim();
    if (!el.crf.disabled && crf !== '') spec.crf = numberOrText(crf);
    if (!el.preset.disabled && el.preset.value) spec.preset = el.preset.value;
    const angles = el.angles.value.trim();
    if (angles !== '') spec.angles = angles.split(/[\s,;]+/).filter(Boolean).map(numberOrText);
    return spec;
  }

  /** Every problem of the form as {field, message}, checked here before any upload. */
  check({ foreground, images = 1 } = {}) {
    const spec = this.spec();
    const errors = [];
    if (!foreground) errors.push({ field: 'foreground', message: 'Choose an image to animate.' });
    if (images > LIMITS.max_sequence_images) {
      errors.push({ field: 'foreground', message: `A sequence takes at most `
        + `${LIMITS.max_sequence_images} images; remove ${images - LIMITS.max_sequence_images}.` });
    }
    const codec = codecOf(spec);
    if (spec.crf !== undefined) {
      const crf = codec?.crf;
      const ok = crf && whole(spec.crf) && spec.crf >= crf.min && spec.crf <= crf.max;
      if (this.form.elements.crf.validity?.badInput || !ok) {
        errors.push({ field: 'crf', message: encodingRule('crf', spec) });
      }
    }
    for (const field of [...NUMBER_FIELDS, 'angles']) {
      const control = this.form.elements[field];
      const [ok, message] = rule(field, LIMITS, spec);
      if (control.validity?.badInput || !ok(spec[field])) errors.push({ field, message });
    }
    const noAlpha = FORMATS.size
      ? [...FORMATS.values()].filter((f) => !f.alpha).map((f) => f.name) : ['mp4', 'avi'];
    if (spec.background_color === 'transparent' && noAlpha.includes(spec.format)) {
      errors.push({ field: 'format', message: 'MP4 and AVI cannot keep a transparent background: '
        + 'choose WebM, MOV, GIF, animated PNG or WebP, or ZIP.' });
    }
    const bad = new Set(errors.map((e) => e.field));
    if (!bad.has('width') && !bad.has('height') && (spec.width === undefined) !== (spec.height === undefined)) {
      const field = spec.width === undefined ? 'width' : 'height';
      errors.push({ field, message: 'Give both width and height, or leave both empty.' });
    }
    if (!bad.has('width') && !bad.has('height') && spec.width * spec.height > LIMITS.max_output_pixels) {
      errors.push({ field: 'width', message: `${spec.width} × ${spec.height} is too large: the `
        + 'most is 8.3 megapixels (3840 × 2160).' });
    }
    const total = totalFrames(spec, images);
    if (total !== null && total > LIMITS.max_frames && !['frames', 'hold', 'lead'].some((f) => bad.has(f))) {
      errors.push({ field: 'frames', message: `That makes ${total} frames in all; the most is `
        + `${LIMITS.max_frames}.` });
    }
    return errors;
  }

  /** Show each error next to its field and all of them in the summary; focus the summary. */
  showErrors(errors, { problem = null, focus = true } = {}) {
    this.clearErrors();
    const shown = [];
    for (const { field, message } of errors) {
      const slot = field ? document.querySelector(`[data-error-for="${CSS.escape(field)}"]`) : null;
      const text = problem ? plainMessage({ field, message }, problem, this.spec()) : message;
      shown.push({ field: slot ? field : null, text });
      if (!slot) continue;
      slot.textContent = slot.hidden ? text : `${slot.textContent} ${text}`;
      slot.hidden = false;
      const control = this.form.elements[field];
      control?.setAttribute?.('aria-invalid', 'true');
      const fold = slot.closest('details');
      if (fold) fold.open = true;
    }
    const list = this.summary.querySelector('ul');
    list.replaceChildren(...shown.map(({ field, text }) => {
      const li = document.createElement('li');
      if (field) {
        const link = document.createElement('a');
        link.href = `#f-${field}`;
        link.textContent = text;
        link.addEventListener('click', (event) => {
          event.preventDefault();
          this.form.ownerDocument.getElementById(`f-${field}`)?.focus();
        });
        li.append(link);
      } else {
        li.textContent = text;
      }
      return li;
    }));
    this.summary.querySelector('h2').textContent = shown.length === 1
      ? 'One thing to fix before rendering'
      : `${shown.length} things to fix before rendering`;
    this.summary.hidden = shown.length === 0;
    if (focus && shown.length) this.summary.focus();
  }

  clearErrors() {
    for (const slot of document.querySelectorAll('[data-error-for]')) {
      slot.hidden = true;
      slot.textContent = '';
    }
    for (const control of document.querySelectorAll('[aria-invalid]')) {
      control.removeAttribute('aria-invalid');
    }
    this.summary.hidden = true;
  }
}

/**
 * Lead + skew + hold (a sequence of `images`: lead + each image's skew and hold), or null when
 * a part is not a valid count.
 */
export function totalFrames(spec, images = 1) {
  const skew = Array.isArray(spec.angles) ? spec.angles.length : (spec.frames ?? DEFAULTS.frames);
  const lead = spec.lead ?? DEFAULTS.lead;
  const hold = spec.hold ?? DEFAULTS.hold;
  const ok = (v, min) => whole(v) && v >= min;
  return ok(skew, 1) && ok(lead, 0) && ok(hold, 0) ? lead + images * (skew + hold) : null;
}

/** Show text in a message area (hidden when empty); kind is '', 'error' or 'ok'. */
export function showMessage(element, text, kind = '') {
  element.textContent = text;
  element.hidden = !text;
  element.dataset.kind = kind;
}

function toHex(value) {
  if (Array.isArray(value)) {
    return `#${value.slice(0, 3).map((c) => Number(c).toString(16).padStart(2, '0')).join('')}`;
  }
  return typeof value === 'string' && /^#[0-9a-f]{6}$/i.test(value) ? value : '#000000';
}

function numberOrText(text) {
  const trimmed = String(text).trim();
  const value = Number(trimmed);
  return trimmed !== '' && Number.isFinite(value) ? value : trimmed;
}
