// The live preview: every frame of the overture (lead, skew, hold) computed on a canvas with the
// engine's shear (docs/design.md, "Coordinates and the paper's equations") and its frame plan,
// so a person judges the whole motion before anything is rendered.
//
// Image f[m, n]: m is the row, n the column. The paper's skews and the inverse mapping used:
//   vertical    m' = m + n tan(phi), n' = n      ->  m = m' - s (n - n0) tan(phi)
//   horizontal  n' = m tan(phi) + n, m' = m      ->  n = n' - s (m - m0) tan(phi)
// with n0 = 0 (edge left, the paper's) or N-1 (right), m0 = 0 (top) or M-1 (bottom), s the sign.
// Nearest neighbour rounds half away from zero, as the engine does; a source index outside the
// image leaves the output pixel uncovered (the paper's fill). Bilinear and bicubic (Keys,
// a = -0.5) resample the skew axis only, with the engine's taps (engine/skew_reference.py):
// the covered share of an output pixel is the sum of its in-range weights, clipped to 0..1.

/** Round half away from zero (Math.round alone rounds -2.5 to -2). */
export function roundHalfAway(x) {
  return x < 0 ? -Math.round(-x) : Math.round(x);
}

/**
 * The nearest source index of output position p on a line shifted by D: roundHalfAway(p - D)
 * computed exactly, as the engine does. D = K + F with K = floor(D) and F = D - K (both exact),
 * so p - D = (p - K) - F needs no rounding of its own.
 */
export function nearestSource(p, K, F) {
  const j = p - K;
  if (F < 0.5) return j;
  if (F > 0.5) return j - 1;
  return j >= 1 ? j : j - 1; // x = j - 0.5 exactly: away from zero
}

/** Keys' cubic convolution kernel, a = -0.5 (MATLAB's bicubic), as the engine's. */
export function keysWeight(x) {
  const a = -0.5;
  const d = Math.abs(x);
  if (d <= 1) return (a + 2) * d ** 3 - (a + 3) * d * d + 1;
  if (d < 2) return a * d ** 3 - 5 * a * d * d + 8 * a * d - 4 * a;
  return 0;
}

/** The taps of x = p - K - F: [first source offset from p, weights...] (skew_reference.tap_lines). */
function taps(K, F, interpolation) {
  if (interpolation === 'bilinear') return { base: -K - 1, weights: [F, 1 - F] };
  const u = 1 - F;
  return { base: -K - 2, weights: [1 + u, u, 1 - u, 2 - u].map(keysWeight) };
}

/**
 * Skew an RGBA image by `phi` degrees.
 *
 * @param {{width: number, height: number, data: Uint8ClampedArray}} src  RGBA pixels
 * @param {number} phi  skew angle in degrees, 0..90 (90 gives tan ~1.6e16: only the fixed line)
 * @param {{axis: string, edge: string|null, sign: number, interpolation: string}} shape
 * @returns {{data: Float32Array, coverage: Float32Array}}  premultiplied colour (the skewed
 *   image over 0) and the covered share of each pixel, 0..1
 */
export function skewImage(src, phi, { axis = 'vertical', edge = null, sign = 1,
                                      interpolation = 'nearest' } = {}) {
  const { width: N, height: M, data } = src;
  const out = new Float32Array(M * N * 3);
  const coverage = new Float32Array(M * N);
  // phi * (pi / 180) and not (phi * pi) / 180: the same rounding as NumPy's deg2rad.
  const t = Math.tan(phi * (Math.PI / 180));
  const s = sign < 0 ? -1 : 1;
  const horizontal = axis === 'horizontal';
  const lines = horizontal ? M : N; // rows shift along n, or columns along m
  const extent = horizontal ? N : M;
  const fixed = horizontal ? (edge === 'bottom' ? M - 1 : 0) : (edge === 'right' ? N - 1 : 0);
  // Source pixel q of line k, and output pixel p of line k, as flat indices.
  const at = horizontal ? (k, q) => k * N + q : (k, q) => q * N + k;
  for (let k = 0; k < lines; k++) {
    // Past the image by more than a kernel's reach every sample is outside; clamping keeps K exact.
    const D = Math.min(Math.max(s * (k - fixed) * t, -(extent + 8)), extent + 8);
    const K = Math.floor(D);
    const F = D - K;
    if (interpolation !== 'bilinear' && interpolation !== 'bicubic') {
      for (let p = 0; p < extent; p++) {
        const q = nearestSource(p, K, F);
        if (q < 0 || q >= extent) continue;
        const from = at(k, q) * 4;
        const to = at(k, p);
        const a = data[from + 3] / 255;
        out[to * 3] = data[from] * a;
        out[to * 3 + 1] = data[from + 1] * a;
        out[to * 3 + 2] = data[from + 2] * a;
        coverage[to] = a;
      }
      continue;
    }
    const { base, weights } = taps(K, F, interpolation);
    for (let p = 0; p < extent; p++) {
      let r = 0; let g = 0; let b = 0; let w = 0;
      for (let j = 0; j < weights.length; j++) {
        const q = p + base + j;
        if (q < 0 || q >= extent) continue;
        const from = at(k, q) * 4;
        const a = (weights[j] * data[from + 3]) / 255; // premultiplied by the alpha
        r += a * data[from];
        g += a * data[from + 1];
        b += a * data[from + 2];
        w += a;
      }
      const to = at(k, p);
      out[to * 3] = r;
      out[to * 3 + 1] = g;
      out[to * 3 + 2] = b;
      coverage[to] = Math.min(1, Math.max(0, w));
    }
  }
  return { data: out, coverage };
}

/**
 * Put the skewed foreground over its background, as the engine's composites do.
 *
 * Colour background, and `mask` over an image: out = clip(P + bg (1 - coverage)), P the
 * premultiplied skewed foreground. `paper-xor` over an image: the foreground is 0 where
 * uncovered, then per channel r2 (x) xor(r2, r1) + r1, xor being the logical xor of non-zero
 * values, saturated to 255.
 *
 * @param {{data: Float32Array, coverage: Float32Array}} skewed
 * @param {Uint8ClampedArray|null} background  RGBA pixels of the same size, or null
 * @param {number[]} color  [r, g, b] used when there is no background image
 * @param {string} composite  'mask' or 'paper-xor'
 * @returns {Uint8ClampedArray}  opaque RGBA pixels
 */
export function compositeFrame(skewed, background, color, composite = 'mask') {
  const { data: fg, coverage } = skewed;
  const out = new Uint8ClampedArray(coverage.length * 4);
  const xor = background !== null && composite === 'paper-xor';
  if (color === null && background === null) {
    // Transparent: the skewed foreground alone, its coverage as alpha (un-premultiplied).
    for (let p = 0; p < coverage.length; p++) {
      const a = coverage[p];
      for (let c = 0; c < 3; c++) out[p * 4 + c] = a > 0 ? fg[p * 3 + c] / a : 0;
      out[p * 4 + 3] = Math.floor(a * 255 + 0.5);
    }
    return out;
  }
  for (let p = 0; p < coverage.length; p++) {
    const i = p * 4;
    for (let c = 0; c < 3; c++) {
      const under = background === null ? color[c] : background[i + c];
      if (xor) {
        const r1 = coverage[p] > 0 ? Math.floor(fg[p * 3 + c] + 0.5) : 0;
        out[i + c] = (under !== 0) !== (r1 !== 0) ? under + r1 : r1; // clamped array saturates
      } else {
        out[i + c] = Math.floor(fg[p * 3 + c] + under * (1 - coverage[p]) + 0.5);
      }
    }
    out[i + 3] = 255;
  }
  return out;
}

const EASINGS = {
  linear: (u) => u,
  'ease-in': (u) => u * u,
  'ease-out': (u) => 1 - (1 - u) ** 2,
  'ease-in-out': (u) => (u < 0.5 ? 2 * u * u : 1 - 2 * (1 - u) ** 2),
};

/** The skew angles in showing order, as engine/schedule.py makes them (the paper's step 3). */
export function skewAngles(spec) {
  if (Array.isArray(spec.angles) && spec.angles.length && spec.angles.every(Number.isFinite)) {
    return spec.angles;
  }
  const n = Math.max(2, Math.floor(Number(spec.frames) || 24));
  const ease = EASINGS[spec.easing] ?? EASINGS.linear;
  const motion = Array.from({ length: n }, (_, k) => {
    if (ease === EASINGS.linear) return k === n - 1 ? 0 : 90 - k * (90 / (n - 1));
    return 90 * (1 - ease(k / (n - 1)));
  }).map((a) => Math.min(90, Math.max(0, a)));
  return spec.direction === 'out' ? motion.map((a) => 90 - a) : motion;
}

/**
 * The movie's frames in order (engine/plan.py, the paper's steps 4-6): each is
 * {kind: 'lead' | 'skew' | 'hold', angle: degrees | null}. `in`: lead, skew, hold;
 * `out`: hold, skew, lead.
 */
export function framePlan(spec) {
  const whole = (n) => Math.max(0, Math.floor(Number(n) || 0));
  const lead = Array.from({ length: whole(spec.lead) }, () => ({ kind: 'lead', angle: null }));
  const hold = Array.from({ length: whole(spec.hold) }, () => ({ kind: 'hold', angle: 0 }));
  const skew = skewAngles(spec).map((angle) => ({ kind: 'skew', angle }));
  return spec.direction === 'out' ? [...hold, ...skew, ...lead] : [...lead, ...skew, ...hold];
}

/** The frame that stands for the video (engine.pipeline.poster_frame): the first showing the
 *  whole image, else the skew frame of the smallest angle. */
export function posterFrame(spec) {
  const plan = framePlan(spec);
  const full = plan.findIndex((step) => step.kind === 'hold' || step.angle === 0);
  if (full >= 0) return full;
  let best = 0;
  plan.forEach((step, k) => {
    if (step.angle !== null && (plan[best].angle === null || step.angle < plan[best].angle)) best = k;
  });
  return best;
}

/**
 * The output frame size: the spec's width and height, else the background image's, else the
 * foreground's (engine/fit.py's output_size), scaled down to at most `maxSide` for speed.
 */
export function previewSize(fg, bg, spec, maxSide = 640) {
  let width = fg.width;
  let height = fg.height;
  const given = (v) => Number.isInteger(v) && v > 0;
  if (given(spec.width) && given(spec.height)) {
    width = spec.width;
    height = spec.height;
  } else if (bg) {
    width = bg.width;
    height = bg.height;
  }
  const scale = Math.min(1, maxSide / Math.max(width, height));
  return {
    width: Math.max(1, Math.round(width * scale)),
    height: Math.max(1, Math.round(height * scale)),
  };
}

/** Where an image of size `w x h` lands in a `W x H` frame for a fit mode (engine/fit.py). */
export function fitRect(w, h, W, H, fit) {
  if (fit === 'stretch' || (w === W && h === H)) return { x: 0, y: 0, width: W, height: H };
  if (fit === 'cover') {
    // Drawn centred and scaled past the frame; the canvas crops the overflow on both sides.
    const k = Math.max(W / w, H / h);
    const width = w * k;
    const height = h * k;
    return { x: (W - width) / 2, y: (H - height) / 2, width, height };
  }
  const k = Math.min(W / w, H / h);
  const width = Math.min(W, Math.max(1, Math.round(w * k)));
  const height = Math.min(H, Math.max(1, Math.round(h * k)));
  return { x: Math.floor((W - width) / 2), y: Math.floor((H - height) / 2), width, height };
}

function drawFitted(bitmap, width, height, fit) {
  const canvas = new OffscreenCanvas(width, height);
  const ctx = canvas.getContext('2d', { willReadFrequently: true });
  const r = fitRect(bitmap.width, bitmap.height, width, height, fit);
  ctx.drawImage(bitmap, r.x, r.y, r.width, r.height);
  return ctx.getImageData(0, 0, width, height);
}

function flatten(data, color) {
  for (let i = 0; i < data.length; i += 4) {
    const a = data[i + 3] / 255;
    if (a === 1) continue;
    for (let c = 0; c < 3; c++) data[i + c] = Math.round(data[i + c] * a + color[c] * (1 - a));
    data[i + 3] = 255;
  }
  return data;
}

/** Decode a chosen file to exact pixels (no colour-space conversion, no premultiplication). */
export function decodeImage(file) {
  return createImageBitmap(file, { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
}

/** Parse '#rrggbb' into [r, g, b]. */
export function parseHexColor(text) {
  const match = /^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(text || '');
  return match ? match.slice(1).map((h) => parseInt(h, 16)) : [0, 0, 0];
}

/**
 * The frames of one spec over one pair of images, each computed once when first shown.
 */
export class FrameSource {
  /**
   * @param {{foreground: ImageBitmap|OffscreenCanvas, background: ImageBitmap|null}} images
   * @param {object} spec  the form's spec (axis, edge, sign, composite, fit, interpolation, ...)
   */
  constructor({ foreground, background }, spec) {
    const { width, height } = previewSize(foreground, background, spec);
    this.width = width;
    this.height = height;
    this.spec = spec;
    this.plan = framePlan(spec);
    this.transparent = spec.background_color === 'transparent';
    this.color = this.transparent ? null : parseHexColor(spec.background_color);
    this.fg = drawFitted(foreground, width, height, spec.fit || 'contain');
    // As the engine does: the background image covers the frame, flattened over the colour.
    this.bg = background
      ? flatten(drawFitted(background, width, height, 'cover').data, this.color ?? [0, 0, 0])
      : null;
    this.cache = new Map(); // angle (or 'lead') -> ImageData
  }

  get count() {
    return this.plan.length;
  }

  /** Frame k's pixels (ImageData). */
  frame(k) {
    const step = this.plan[Math.min(Math.max(0, k), this.plan.length - 1)];
    const key = step.kind === 'lead' ? 'lead' : String(step.angle);
    let image = this.cache.get(key);
    if (!image) {
      let pixels;
      if (step.kind === 'lead') {
        pixels = new Uint8ClampedArray(this.width * this.height * 4);
        for (let i = 0; i < pixels.length; i += 4) {
          for (let c = 0; c < 3; c++) pixels[i + c] = this.bg ? this.bg[i + c] : (this.color?.[c] ?? 0);
          pixels[i + 3] = this.bg || this.color ? 255 : 0;
        }
      } else {
        const skewed = skewImage(this.fg, step.angle, this.spec);
        pixels = compositeFrame(skewed, this.bg, this.color, this.spec.composite);
      }
      image = new ImageData(pixels, this.width, this.height);
      // Bounded: a long overture of a large picture keeps only the frames seen last.
      if (this.cache.size >= 96) this.cache.delete(this.cache.keys().next().value);
      this.cache.set(key, image);
    }
    return image;
  }
}

/**
 * The frames of a sequence (README, "Sequences"): image 1 over the background as one overture
 * would, then each later image entering over the one before it (fitted by `fit` over the
 * background), with the same spec; the lead only before the first. Per-step fields are the
 * spec's own (the form sets none).
 */
export class SequenceSource {
  /**
   * @param {{foregrounds: Array<ImageBitmap|OffscreenCanvas>, background: ImageBitmap|null}} images
   * @param {object} spec  the form's spec
   */
  constructor({ foregrounds, background }, spec) {
    const first = new FrameSource({ foreground: foregrounds[0], background }, spec);
    this.width = first.width;
    this.height = first.height;
    this.spec = spec;
    this.transparent = first.transparent;
    this.parts = [first];
    for (let k = 1; k < foregrounds.length; k++) {
      const under = this.underneath(foregrounds[k - 1], background, spec);
      this.parts.push(new FrameSource({ foreground: foregrounds[k], background: under },
        { ...spec, lead: 0 }));
    }
    this.plan = this.parts.flatMap((part) => part.plan);
  }

  /** What image k enters over: image k-1 fitted by `fit` over the background (or colour). */
  underneath(previous, background, spec) {
    const { width, height } = this;
    const canvas = new OffscreenCanvas(width, height);
    const ctx = canvas.getContext('2d');
    if (spec.background_color !== 'transparent') {
      const [r, g, b] = parseHexColor(spec.background_color);
      ctx.fillStyle = `rgb(${r}, ${g}, ${b})`;
      ctx.fillRect(0, 0, width, height);
    }
    if (background) {
      const r = fitRect(background.width, background.height, width, height, 'cover');
      ctx.drawImage(background, r.x, r.y, r.width, r.height);
    }
    const r = fitRect(previous.width, previous.height, width, height, spec.fit || 'contain');
    ctx.drawImage(previous, r.x, r.y, r.width, r.height);
    return canvas;
  }

  get count() {
    return this.plan.length;
  }

  /** Frame k of the whole sequence (ImageData). */
  frame(k) {
    let rest = Math.min(Math.max(0, k), this.plan.length - 1);
    for (const part of this.parts) {
      if (rest < part.count) return part.frame(rest);
      rest -= part.count;
    }
    const last = this.parts[this.parts.length - 1];
    return last.frame(last.count - 1);
  }
}
