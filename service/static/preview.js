// The instant preview: one frame of the overture at a chosen angle, computed on a canvas with
// the engine's shear (docs/design.md, "Coordinates and the paper's equations"), so a person can
// judge the look before anything is rendered.
//
// Image f[m, n]: m is the row, n the column. The paper's skews and the inverse mapping used:
//   vertical    m' = m + n tan(phi), n' = n      ->  m = m' - s (n - n0) tan(phi)
//   horizontal  n' = m tan(phi) + n, m' = m      ->  n = n' - s (m - m0) tan(phi)
// with n0 = 0 (edge left, the paper's) or N-1 (right), m0 = 0 (top) or M-1 (bottom), s the sign.
// Nearest neighbour rounds half away from zero, as the engine does; a source index outside the
// image leaves the output pixel uncovered (the paper's fill).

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

/**
 * Skew an RGBA image by `phi` degrees with nearest neighbour.
 *
 * @param {{width: number, height: number, data: Uint8ClampedArray}} src  RGBA pixels
 * @param {number} phi  skew angle in degrees, 0..90 (90 gives tan ~1.6e16: only the fixed line)
 * @param {{axis: string, edge: string|null, sign: number}} shape
 * @returns {{data: Uint8ClampedArray, coverage: Uint8Array}}  pixels and 0/1 coverage
 */
export function skewNearest(src, phi, { axis = 'vertical', edge = null, sign = 1 } = {}) {
  const { width: N, height: M, data } = src;
  const out = new Uint8ClampedArray(M * N * 4);
  const coverage = new Uint8Array(M * N);
  // phi * (pi / 180) and not (phi * pi) / 180: the same rounding as NumPy's deg2rad.
  const t = Math.tan(phi * (Math.PI / 180));
  const s = sign < 0 ? -1 : 1;
  const horizontal = axis === 'horizontal';
  const lines = horizontal ? M : N; // rows shift along n, or columns along m
  const extent = horizontal ? N : M;
  const fixed = horizontal ? (edge === 'bottom' ? M - 1 : 0) : (edge === 'right' ? N - 1 : 0);
  for (let k = 0; k < lines; k++) {
    // Past the image by more than its length every sample is outside; clamping keeps K exact.
    const D = Math.min(Math.max(s * (k - fixed) * t, -(extent + 8)), extent + 8);
    const K = Math.floor(D);
    const F = D - K;
    for (let p = 0; p < extent; p++) {
      const q = nearestSource(p, K, F);
      if (q < 0 || q >= extent) continue;
      if (horizontal) copyPixel(data, (k * N + q) * 4, out, k * N + p, coverage);
      else copyPixel(data, (q * N + k) * 4, out, p * N + k, coverage);
    }
  }
  return { data: out, coverage };
}

function copyPixel(src, from, out, index, coverage) {
  const to = index * 4;
  out[to] = src[from];
  out[to + 1] = src[from + 1];
  out[to + 2] = src[from + 2];
  out[to + 3] = src[from + 3];
  coverage[index] = 1;
}

/**
 * Put the skewed foreground over its background, as the engine's composites do.
 *
 * Colour background, and `mask` over an image: out = fg a + bg (1 - a), a = coverage * alpha.
 * `paper-xor` over an image: the foreground is 0 where uncovered, then per channel
 * r2 (x) xor(r2, r1) + r1, xor being the logical xor of non-zero values, saturated to 255.
 *
 * @param {{data: Uint8ClampedArray, coverage: Uint8Array}} skewed
 * @param {Uint8ClampedArray|null} background  RGBA pixels of the same size, or null
 * @param {number[]} color  [r, g, b] used when there is no background image
 * @param {string} composite  'mask' or 'paper-xor'
 * @returns {Uint8ClampedArray}  opaque RGBA pixels
 */
export function compositeFrame(skewed, background, color, composite = 'mask') {
  const { data: fg, coverage } = skewed;
  const out = new Uint8ClampedArray(fg.length);
  const xor = background !== null && composite === 'paper-xor';
  for (let i = 0, p = 0; p < coverage.length; p++, i += 4) {
    if (xor) {
      for (let c = 0; c < 3; c++) {
        const r1 = coverage[p] ? fg[i + c] : 0;
        const r2 = background[i + c];
        out[i + c] = (r2 !== 0) !== (r1 !== 0) ? r2 + r1 : r1; // clamped array saturates
      }
    } else {
      const a = (coverage[p] * fg[i + 3]) / 255;
      for (let c = 0; c < 3; c++) {
        const under = background === null ? color[c] : background[i + c];
        out[i + c] = Math.round(fg[i + c] * a + under * (1 - a));
      }
    }
    out[i + 3] = 255;
  }
  return out;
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
 * Draw the frame at angle `phi` into `canvas`.
 *
 * @param {HTMLCanvasElement} canvas
 * @param {{foreground: ImageBitmap, background: ImageBitmap|null}} images
 * @param {object} spec  the form's spec (axis, edge, sign, composite, fit, background_color, ...)
 * @param {number} phi  degrees
 */
export function drawPreview(canvas, { foreground, background }, spec, phi) {
  const { width, height } = previewSize(foreground, background, spec);
  const fit = spec.fit || 'contain';
  const color = parseHexColor(spec.background_color);
  const fg = drawFitted(foreground, width, height, fit);
  // As the engine does: the background image covers the frame, flattened over the colour.
  const bg = background
    ? flatten(drawFitted(background, width, height, 'cover').data, color)
    : null;
  const skewed = skewNearest(fg, phi, spec);
  const pixels = compositeFrame(skewed, bg, color, spec.composite);
  canvas.width = width;
  canvas.height = height;
  canvas.getContext('2d').putImageData(new ImageData(pixels, width, height), 0, 0);
}
