// The job form: the spec's defaults, the paper's presets, reading the spec back, field errors.
// Field names are the API's (engine/spec.py): one vocabulary from the engine to this page.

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
  thumbnail_width: 160,
});

/** The paper's two example movies (its "Simulation results" section). */
export const PRESETS = Object.freeze({
  defaults: { spec: {}, note: 'The API\'s defaults.' },
  paper1: {
    spec: { axis: 'vertical', direction: 'in', frames: 7, hold: 3, lead: 0,
            background_color: '#ff0000', composite: 'mask' },
    note: 'Paper movie 1: 7 skew frames (90°, 75°, … 0°) and 3 hold frames over red; 10 frames.',
    clearBackground: true,
  },
  paper2: {
    spec: { axis: 'vertical', direction: 'in', frames: 7, hold: 3, lead: 3,
            composite: 'paper-xor' },
    note: 'Paper movie 2: 3 background frames, 7 skew frames, 3 hold frames (13), xor composite.',
    needsBackground: true,
  },
});

/** The edges each axis can keep fixed; the first is the paper's (index 0 fixed). */
export const EDGES_BY_AXIS = Object.freeze({
  vertical: ['left', 'right'],
  horizontal: ['top', 'bottom'],
});

const NUMBER_FIELDS = ['frames', 'hold', 'lead', 'fps', 'width', 'height', 'thumbnail_width'];

/**
 * Wraps the <form> element: every spec field is the control named like the field.
 */
export class JobForm {
  constructor(form) {
    this.form = form;
    this.axis = form.elements.axis;
    this.edge = form.elements.edge;
    this.axis.addEventListener('change', () => this.fillEdges());
    this.fillEdges();
  }

  control(name) {
    return this.form.elements[name] ?? null;
  }

  /** Offer the edges of the chosen axis, keeping the choice if it still applies. */
  fillEdges(wanted = this.edge.value) {
    const edges = EDGES_BY_AXIS[this.axis.value] ?? EDGES_BY_AXIS.vertical;
    this.edge.replaceChildren(...edges.map((edge, i) => {
      const option = document.createElement('option');
      option.value = edge;
      option.textContent = i === 0 ? `${edge} (paper's)` : edge;
      return option;
    }));
    this.edge.value = edges.includes(wanted) ? wanted : edges[0];
  }

  /** Put a full spec into the controls: the defaults overlaid with `spec`. */
  apply(spec) {
    const values = { ...DEFAULTS, ...spec };
    for (const [name, value] of Object.entries(values)) {
      const control = this.control(name);
      if (!control || name === 'edge') continue;
      if (name === 'angles') control.value = value ? value.join(', ') : '';
      else control.value = value === null ? '' : String(value);
    }
    this.fillEdges(values.edge ?? EDGES_BY_AXIS[values.axis][0]);
    this.form.dispatchEvent(new Event('input', { bubbles: true }));
  }

  /**
   * The spec the form describes, as the API's JSON. Numbers are sent as typed so that the
   * service, not the page, decides what is valid and reports it on the field.
   */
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
      background_color: el.background_color.value,
      format: el.format.value,
    };
    // A blank number is left out: the service's default applies.
    for (const name of NUMBER_FIELDS) {
      const text = el[name].value.trim();
      if (text !== '') spec[name] = numberOrText(text);
    }
    const angles = el.angles.value.trim();
    if (angles !== '') spec.angles = angles.split(/[\s,;]+/).filter(Boolean).map(numberOrText);
    return spec;
  }

  /** Numbers the browser could not read (a number box keeps those as ''), as API-like errors. */
  unreadable() {
    return NUMBER_FIELDS.filter((name) => this.form.elements[name].validity.badInput)
      .map((field) => ({ field, message: 'This is not a number.' }));
  }

  /** Show each error next to its field; the rest (and errors without a field) in `general`. */
  showErrors(problem, general) {
    this.clearErrors(general);
    const errors = Array.isArray(problem.errors) && problem.errors.length
      ? problem.errors
      : [{ field: problem.field, message: problem.detail || problem.title }];
    const leftover = [];
    let first = null;
    for (const { field, message } of errors) {
      const slot = field
        ? this.form.querySelector(`[data-error-for="${CSS.escape(field)}"]`)
        : null;
      if (!slot) {
        leftover.push(field ? `${field}: ${message}` : message);
        continue;
      }
      // A single-field problem's detail is the whole sentence; prefer it over the short message.
      const text = errors.length === 1 && problem.detail ? problem.detail : message;
      slot.textContent = slot.hidden ? text : `${slot.textContent} ${text}`;
      slot.hidden = false;
      const control = this.control(field);
      if (control) {
        control.setAttribute('aria-invalid', 'true');
        first ??= control;
      }
    }
    if (leftover.length) {
      showMessage(general, `${problem.title || 'Refused'}: ${leftover.join('; ')}`, 'error');
    }
    else showMessage(general, 'Please fix the marked fields.', 'error');
    first?.focus();
  }

  clearErrors(general) {
    for (const slot of this.form.querySelectorAll('[data-error-for]')) {
      slot.hidden = true;
      slot.textContent = '';
    }
    for (const control of this.form.querySelectorAll('[aria-invalid]')) {
      control.removeAttribute('aria-invalid');
    }
    if (general) showMessage(general, '');
  }
}

/** Show text in a message area (hidden when empty); kind is '', 'error' or 'ok'. */
export function showMessage(element, text, kind = '') {
  element.textContent = text;
  element.hidden = !text;
  element.dataset.kind = kind;
}

function numberOrText(text) {
  const trimmed = String(text).trim();
  const value = Number(trimmed);
  return trimmed !== '' && Number.isFinite(value) ? value : trimmed;
}
