// The finished job: the video at rest on its poster frame, play / loop / frame step / speed /
// full screen, a timeline whose hover shows the sprite-sheet tile of that moment (links.vtt),
// the frame strip drawn from the same sprite sheet (one Tab stop, arrow keys inside), and the
// download named after the foreground's file.

import { getText, mediaUrl } from './api.js';
import { posterFrame } from './preview.js';

const PLAYABLE = { mp4: 'video/mp4', webm: 'video/webm' };
const STILL = { gif: true, apng: true, webp: true };

/** Parse 'hh:mm:ss.mmm' or 'mm:ss.mmm' into seconds. */
export function parseTimestamp(text) {
  const parts = text.trim().split(':').map(Number);
  return parts.reduce((total, part) => total * 60 + part, 0);
}

/**
 * Parse the thumbnails WebVTT: each cue's payload is `sprite.jpg#xywh=x,y,w,h`.
 *
 * @param {string} text  the VTT file
 * @param {string} baseUrl  the VTT's URL, against which the sprite's relative URL resolves
 */
export function parseSpriteVtt(text, baseUrl) {
  const cues = [];
  const lines = text.replace(/\r\n?/g, '\n').split('\n');
  for (let i = 0; i < lines.length; i++) {
    const timing = /^\s*([\d:.]+)\s+-->\s+([\d:.]+)/.exec(lines[i]);
    if (!timing) continue;
    const payload = (lines[i + 1] ?? '').trim();
    const match = /^(.*)#xywh=(\d+),(\d+),(\d+),(\d+)$/.exec(payload);
    if (!match) continue;
    const [, url, x, y, w, h] = match;
    cues.push({
      start: parseTimestamp(timing[1]),
      end: parseTimestamp(timing[2]),
      url: new URL(url, baseUrl).href,
      x: Number(x), y: Number(y), w: Number(w), h: Number(h),
    });
  }
  return cues;
}

/** The cue showing at time `t` (the last one for t past the end). */
export function cueAt(cues, t) {
  if (!cues.length) return null;
  const found = cues.find((cue) => t >= cue.start && t < cue.end);
  return found ?? (t < cues[0].start ? cues[0] : cues.at(-1));
}

export class Player {
  constructor(root) {
    const $ = (id) => root.querySelector(`#${id}`);
    this.panel = root;
    this.box = $('player');
    this.video = $('result-video');
    this.still = $('result-still');
    this.note = $('player-note');
    this.controls = $('player-controls');
    this.track = $('scrub-track');
    this.fill = $('scrub-fill');
    this.thumb = $('scrub-thumb');
    this.tip = $('scrub-tip');
    this.tile = $('scrub-tile');
    this.tipTime = $('scrub-time');
    this.playToggle = $('play-toggle');
    this.loop = $('loop-toggle');
    this.speed = $('play-speed');
    this.clock = $('scrub-clock');
    this.meta = $('result-meta');
    this.download = $('download-link');
    this.strip = $('thumb-strip');
    this.stripNote = $('strip-note');
    this.large = $('frame-large');
    this.cues = [];
    this.fps = 24;
    this.frames = 0;
    this.poster = 0;
    this.active = 0;
    this.dragging = false;
    this.bind();
  }

  /** Show a succeeded job. */
  async show(job) {
    const output = job.output ?? {};
    const format = output.format ?? job.spec?.format ?? 'mp4';
    this.job = job;
    this.fps = output.fps || job.spec?.fps || 24;
    this.frames = output.frames || job.progress?.frames_total || 0;
    this.poster = Math.min(posterFrame(job.spec ?? {}), Math.max(0, this.frames - 1));
    this.active = this.poster;
    this.panel.hidden = false;
    this.cues = [];

    const video = mediaUrl(job, 'video');
    const playable = PLAYABLE[format] && this.video.canPlayType(PLAYABLE[format]) !== '';
    this.playable = Boolean(playable);
    this.video.hidden = !playable;
    this.controls.hidden = !playable;
    this.still.hidden = playable;
    this.box.dataset.format = format;
    this.box.dataset.alpha = job.spec?.background_color === 'transparent' ? 'true' : 'false';
    const posterUrl = mediaUrl(job, 'poster') ?? mediaUrl(job, 'thumbnail', this.poster);
    if (playable) {
      // At rest on the poster frame (the whole picture), not on frame 0 (often the background).
      this.video.poster = posterUrl;
      this.video.loop = this.loop.getAttribute('aria-pressed') === 'true';
      this.video.playbackRate = Number(this.speed.value);
      this.video.src = withQuery(video, 'inline=1');
      this.video.load();
      this.video.addEventListener('loadedmetadata', () => this.seekFrame(this.poster), { once: true });
    } else {
      this.video.removeAttribute('src');
      this.video.removeAttribute('poster');
      this.video.load();
      this.still.src = STILL[format] ? withQuery(video, 'inline=1') : posterUrl;
      this.still.alt = STILL[format]
        ? `The rendered overture (${format.toUpperCase()})`
        : `Frame ${this.poster + 1} of ${this.frames}`;
    }
    this.note.hidden = playable || STILL[format];
    this.note.textContent = `A ${format.toUpperCase()} file does not play in the browser: `
      + 'download it, or step through its frames below.';

    const size = output.width ? `${output.width} × ${output.height} px · ` : '';
    const duration = output.duration != null ? ` · ${Number(output.duration).toFixed(2)} s` : '';
    const bytes = output.bytes != null ? ` · ${formatBytes(output.bytes)}` : '';
    this.meta.textContent = `${size}${this.frames} frames at ${this.fps} fps${duration}${bytes}`;
    this.download.href = video;
    this.download.download = output.filename ?? `overture-${job.id}.${format}`;
    this.download.textContent = `Download ${format.toUpperCase()}`;
    this.download.setAttribute('aria-label', `Download ${this.download.download}`);
    this.download.title = this.download.download;

    await Promise.all([this.loadStrip(job), this.loadCues(job)]);
  }

  hide() {
    this.panel.hidden = true;
    this.video.pause();
    this.video.removeAttribute('src');
    this.video.load();
    this.job = null;
  }

  /** The frame strip: tiles of the sprite sheet (one request), else one thumbnail each. */
  async loadStrip(job) {
    const tiles = Array.from({ length: this.frames }, (_, k) => {
      const tile = document.createElement('div');
      tile.className = 'strip-frame';
      tile.id = `strip-frame-${k}`;
      tile.setAttribute('role', 'option');
      tile.setAttribute('aria-label', `Frame ${k + 1} of ${this.frames}`);
      tile.setAttribute('aria-selected', 'false');
      tile.addEventListener('click', () => {
        this.choose(k);
        this.strip.focus();
      });
      return tile;
    });
    this.strip.replaceChildren(...tiles);
    this.strip.setAttribute('aria-activedescendant', `strip-frame-${this.active}`);
    this.markActive();
  }

  async loadCues(job) {
    const vtt = mediaUrl(job, 'vtt');
    if (vtt) {
      try {
        const base = new URL(vtt, location.href).href;
        this.cues = parseSpriteVtt(await getText(vtt), base);
        // The cues name the sheet relative to the VTT: with signed links, the sheet's own.
        const sprite = job.signed_links?.sprite;
        if (sprite) {
          const signed = new URL(sprite, location.href).href;
          for (const cue of this.cues) cue.url = signed;
        }
      } catch {
        this.cues = []; // no sprite sheet: each tile loads its own thumbnail
      }
    }
    const tiles = this.strip.children;
    for (let k = 0; k < tiles.length; k++) {
      const cue = this.cues[k];
      const tile = tiles[k];
      if (cue) {
        tile.style.width = `${cue.w}px`;
        tile.style.height = `${cue.h}px`;
        tile.style.backgroundImage = `url("${cue.url}")`;
        tile.style.backgroundPosition = `${-cue.x}px ${-cue.y}px`;
      } else {
        const img = document.createElement('img');
        img.alt = '';
        img.loading = 'lazy';
        img.src = mediaUrl(job, 'thumbnail', k);
        tile.replaceChildren(img);
      }
    }
    this.strip.dataset.source = this.cues.length ? 'sprite' : 'thumbnails';
  }

  /** Make frame k the strip's chosen one, and show it in the player. */
  choose(k) {
    this.active = Math.min(Math.max(0, k), Math.max(0, this.frames - 1));
    this.markActive();
    if (this.playable) {
      this.video.pause();
      this.seekFrame(this.active);
    } else {
      this.still.src = mediaUrl(this.job, 'thumbnail', this.active);
      this.still.alt = `Frame ${this.active + 1} of ${this.frames}`;
    }
    this.stripNote.textContent = `Frame ${this.active + 1} of ${this.frames}`
      + ` (${(this.active / this.fps).toFixed(2)} s)`;
  }

  markActive() {
    for (const tile of this.strip.children) tile.setAttribute('aria-selected', 'false');
    const tile = this.strip.children[this.active];
    if (!tile) return;
    tile.setAttribute('aria-selected', 'true');
    this.strip.setAttribute('aria-activedescendant', tile.id);
    tile.scrollIntoView({ block: 'nearest', inline: 'nearest' });
  }

  /** Seek to the middle of frame k, not its edge, so no rounding of the clock lands on k - 1. */
  seekFrame(k) {
    const last = Math.max(0, this.frames - 1);
    const frame = Math.min(Math.max(0, k), last);
    this.video.currentTime = (frame + 0.5) / this.fps;
    this.sync();
  }

  /** The index of the frame showing at time t (from 0). */
  frameAt(t) {
    return Math.min(Math.max(0, this.frames - 1), Math.floor(t * this.fps + 1e-6));
  }

  duration() {
    const d = this.video.duration;
    return Number.isFinite(d) && d > 0 ? d : (this.job?.output?.duration ?? this.frames / this.fps);
  }

  toggle() {
    if (this.video.paused) this.video.play().catch(() => {});
    else this.video.pause();
  }

  step(by) {
    this.video.pause();
    this.seekFrame(this.frameAt(this.video.currentTime) + by);
  }

  bind() {
    const timeAt = (event) => {
      const box = this.track.getBoundingClientRect();
      const fraction = Math.min(1, Math.max(0, (event.clientX - box.left) / box.width));
      return { fraction, time: fraction * this.duration() };
    };
    const seek = (time) => {
      this.video.currentTime = Math.min(Math.max(0, time), this.duration());
      this.sync();
    };
    this.track.addEventListener('pointermove', (event) => {
      const { fraction, time } = timeAt(event);
      this.showTip(fraction, time);
      if (this.dragging) seek(time);
    });
    this.track.addEventListener('pointerleave', () => {
      if (!this.dragging) this.tip.hidden = true;
    });
    this.track.addEventListener('pointerdown', (event) => {
      this.dragging = true;
      this.track.setPointerCapture(event.pointerId);
      seek(timeAt(event).time);
    });
    const release = () => {
      this.dragging = false;
    };
    this.track.addEventListener('pointerup', release);
    this.track.addEventListener('pointercancel', release);
    this.track.addEventListener('keydown', (event) => {
      const now = this.frameAt(this.video.currentTime);
      const last = Math.max(0, this.frames - 1);
      const steps = {
        ArrowLeft: now - 1, ArrowDown: now - 1, ArrowRight: now + 1, ArrowUp: now + 1,
        PageDown: now - 10, PageUp: now + 10, Home: 0, End: last,
      };
      if (event.key in steps) {
        event.preventDefault();
        this.video.pause();
        const k = Math.min(Math.max(0, steps[event.key]), last);
        this.seekFrame(k);
        const t = (k + 0.5) / this.fps;
        this.showTip(t / this.duration(), t);
      } else if (event.key === 'Enter' || event.key === ' ') {
        event.preventDefault();
        this.toggle();
      }
    });
    this.track.addEventListener('blur', () => {
      this.tip.hidden = true;
    });
    this.strip.addEventListener('keydown', (event) => {
      const moves = {
        ArrowLeft: -1, ArrowUp: -1, ArrowRight: 1, ArrowDown: 1, PageUp: -10, PageDown: 10,
      };
      let k = null;
      if (event.key in moves) k = this.active + moves[event.key];
      else if (event.key === 'Home') k = 0;
      else if (event.key === 'End') k = this.frames - 1;
      if (k === null) return;
      event.preventDefault();
      this.choose(k);
    });
    for (const name of ['timeupdate', 'seeked', 'loadedmetadata', 'durationchange']) {
      this.video.addEventListener(name, () => this.sync());
    }
    this.playToggle.addEventListener('click', () => this.toggle());
    this.video.addEventListener('click', () => this.toggle());
    this.panel.querySelector('#frame-back').addEventListener('click', () => this.step(-1));
    this.panel.querySelector('#frame-forward').addEventListener('click', () => this.step(1));
    this.loop.addEventListener('click', () => {
      const on = this.loop.getAttribute('aria-pressed') !== 'true';
      this.loop.setAttribute('aria-pressed', String(on));
      this.video.loop = on;
    });
    this.speed.addEventListener('change', () => {
      this.video.playbackRate = Number(this.speed.value);
    });
    this.panel.querySelector('#full-screen').addEventListener('click', () => {
      if (document.fullscreenElement) document.exitFullscreen();
      else this.box.requestFullscreen?.().catch(() => {});
    });
    for (const name of ['play', 'pause', 'ended', 'emptied']) {
      this.video.addEventListener(name, () => {
        const paused = this.video.paused;
        this.playToggle.textContent = paused ? '▶' : '❚❚';
        this.playToggle.setAttribute('aria-label', paused ? 'Play' : 'Pause');
      });
    }
  }

  /** The floating box over the timeline: the sprite tile of time t. */
  showTip(fraction, time) {
    const cue = cueAt(this.cues, time);
    this.tipTime.textContent = `${time.toFixed(2)} s`;
    if (cue) {
      this.tile.hidden = false;
      this.tile.style.width = `${cue.w}px`;
      this.tile.style.height = `${cue.h}px`;
      this.tile.style.backgroundImage = `url("${cue.url}")`;
      this.tile.style.backgroundPosition = `${-cue.x}px ${-cue.y}px`;
    } else {
      this.tile.hidden = true;
    }
    this.tip.hidden = false;
    const row = this.track.parentElement;
    const centre = this.track.offsetLeft + fraction * this.track.clientWidth;
    const room = Math.max(0, row.clientWidth - this.tip.offsetWidth);
    this.tip.style.left = `${Math.min(Math.max(0, centre - this.tip.offsetWidth / 2), room)}px`;
  }

  sync() {
    const duration = this.duration();
    const t = this.video.currentTime || 0;
    const percent = duration ? Math.min(100, (100 * t) / duration) : 0;
    this.fill.style.width = `${percent}%`;
    this.thumb.style.left = `${percent}%`;
    this.track.setAttribute('aria-valuemax', duration.toFixed(2));
    this.track.setAttribute('aria-valuenow', t.toFixed(2));
    const frame = this.frameAt(t) + 1;
    this.track.setAttribute('aria-valuetext', `${t.toFixed(2)} s, frame ${frame} of ${this.frames}`);
    this.clock.textContent = `${frame} / ${this.frames}`;
  }
}

function withQuery(url, query) {
  return `${url}${url.includes('?') ? '&' : '?'}${query}`;
}

function formatBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1024 / 1024).toFixed(1)} MiB`;
}
