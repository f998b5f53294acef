// The finished job: the video, a scrub bar whose hover shows the sprite-sheet tile of that
// moment (from the WebVTT at links.vtt), the per-frame thumbnail strip and the download link.

import { getJson, getText } from './api.js';

const PLAYABLE = { mp4: 'video/mp4', webm: 'video/webm' };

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
 * @returns {{start: number, end: number, url: string,
 *            x: number, y: number, w: number, h: number}[]}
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
    this.video = $('result-video');
    this.gif = $('result-gif');
    this.note = $('player-note');
    this.scrub = $('scrub');
    this.track = $('scrub-track');
    this.fill = $('scrub-fill');
    this.thumb = $('scrub-thumb');
    this.tip = $('scrub-tip');
    this.tile = $('scrub-tile');
    this.tipTime = $('scrub-time');
    this.playToggle = $('play-toggle');
    this.clock = $('scrub-clock');
    this.meta = $('result-meta');
    this.download = $('download-link');
    this.strip = $('thumb-strip');
    this.large = $('frame-large');
    this.largeImg = $('frame-large-img');
    this.largeCaption = $('frame-large-caption');
    this.cues = [];
    this.fps = 24;
    this.frames = 0;
    this.dragging = false;
    this.bindScrub();
  }

  /** Show a succeeded job. */
  async show(job) {
    const output = job.output ?? {};
    const format = output.format ?? job.spec?.format ?? 'mp4';
    this.job = job;
    this.fps = output.fps || job.spec?.fps || 24;
    this.frames = output.frames || job.progress?.frames_total || 0;
    this.panel.hidden = false;
    this.large.hidden = true;
    this.cues = [];

    const video = job.links.video;
    const playable = PLAYABLE[format] && this.video.canPlayType(PLAYABLE[format]) !== '';
    this.video.hidden = !playable;
    this.scrub.hidden = !playable;
    this.gif.hidden = format !== 'gif';
    this.note.hidden = playable || format === 'gif';
    if (playable) {
      this.video.src = `${video}?inline=1`;
      this.video.load();
    } else {
      this.video.removeAttribute('src');
      this.video.load();
    }
    if (format === 'gif') this.gif.src = `${video}?inline=1`;
    else this.gif.removeAttribute('src');
    this.note.textContent =
      `A ${format} file does not play in the browser: download it, or browse its frames below.`;

    const size = output.width ? `${output.width} × ${output.height} px, ` : '';
    const duration = output.duration != null ? `, ${Number(output.duration).toFixed(2)} s` : '';
    const bytes = output.bytes != null ? `, ${formatBytes(output.bytes)}` : '';
    this.meta.textContent = `${size}${this.frames} frames at ${this.fps} fps${duration}${bytes}`;
    this.download.href = video;
    this.download.download = output.filename ?? `overture-${job.id}.${format}`;
    this.download.textContent = `Download ${this.download.download}`;

    await Promise.all([this.loadStrip(job), this.loadCues(job)]);
  }

  hide() {
    this.panel.hidden = true;
    this.video.pause();
    this.video.removeAttribute('src');
    this.video.load();
    this.job = null;
  }

  async loadStrip(job) {
    this.strip.replaceChildren();
    let page;
    try {
      page = await getJson(job.links.thumbnails);
    } catch {
      return; // a job without thumbnails still plays and downloads
    }
    const items = page?.items ?? [];
    this.strip.replaceChildren(...items.map((url, k) => {
      const li = document.createElement('li');
      const choose = document.createElement('button');
      choose.type = 'button';
      choose.className = 'strip-frame';
      choose.setAttribute('aria-label', `Frame ${k + 1} of ${items.length}`);
      const img = document.createElement('img');
      img.src = url;
      img.alt = '';
      img.loading = 'lazy';
      choose.append(img);
      choose.addEventListener('click', () => this.showFrame(k, url, items.length));
      li.append(choose);
      return li;
    }));
  }

  async loadCues(job) {
    if (!job.links.vtt) return;
    try {
      const base = new URL(job.links.vtt, location.href).href;
      this.cues = parseSpriteVtt(await getText(job.links.vtt), base);
    } catch {
      this.cues = []; // no hover previews, the scrub bar still seeks
    }
  }

  /** Show frame k large: in the player (full size) when the video plays here, else its
   *  thumbnail enlarged. */
  showFrame(k, url, count) {
    for (const [i, b] of [...this.strip.querySelectorAll('.strip-frame')].entries()) {
      b.setAttribute('aria-pressed', String(i === k));
    }
    const inPlayer = !this.video.hidden;
    const when = `Frame ${k + 1} of ${count} (t = ${(k / this.fps).toFixed(3)} s)`;
    this.largeImg.hidden = inPlayer;
    if (inPlayer) {
      this.video.pause();
      this.video.currentTime = (k + 0.5) / this.fps; // the middle of frame k, not its edge
      this.largeCaption.textContent = `${when}, shown in the player above.`;
      this.video.scrollIntoView({ block: 'nearest' });
    } else {
      this.largeImg.src = url;
      this.largeImg.alt = `Frame ${k + 1} of ${count}`;
      this.largeCaption.textContent = when;
    }
    this.large.hidden = false;
  }

  /** The index of the frame showing at time t (from 0). */
  frameAt(t) {
    return Math.min(Math.max(0, this.frames - 1), Math.floor(t * this.fps + 1e-6));
  }

  duration() {
    const d = this.video.duration;
    return Number.isFinite(d) && d > 0 ? d : (this.job?.output?.duration ?? this.frames / this.fps);
  }

  bindScrub() {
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
      // Keys move by whole frames, to the middle of the frame so that no rounding of the
      // media clock lands on the previous one.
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
        const t = (k + 0.5) / this.fps;
        seek(t);
        this.showTip(t / this.duration(), t);
      } else if (event.key === 'Enter' || event.key === ' ') {
        event.preventDefault();
        if (this.video.paused) this.video.play().catch(() => {});
        else this.video.pause();
      }
    });
    this.track.addEventListener('blur', () => {
      this.tip.hidden = true;
    });
    for (const name of ['timeupdate', 'seeked', 'loadedmetadata', 'durationchange']) {
      this.video.addEventListener(name, () => this.sync());
    }
    // Own controls instead of the native ones, whose timeline has no hover preview.
    const toggle = () => {
      if (this.video.paused) this.video.play().catch(() => {});
      else this.video.pause();
    };
    this.playToggle.addEventListener('click', toggle);
    this.video.addEventListener('click', toggle);
    for (const name of ['play', 'pause', 'ended', 'emptied']) {
      this.video.addEventListener(name, () => {
        const paused = this.video.paused;
        this.playToggle.textContent = paused ? '▶' : '❚❚';
        this.playToggle.setAttribute('aria-label', paused ? 'Play' : 'Pause');
      });
    }
  }

  /** The floating box over the scrub bar: the sprite tile of time t. */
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
    // Centred over the hovered point of the track, kept inside the scrub row.
    const centre = this.track.offsetLeft + fraction * this.track.clientWidth;
    const room = Math.max(0, this.scrub.clientWidth - this.tip.offsetWidth);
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
    const where = `${t.toFixed(2)} s, frame ${frame} of ${this.frames}`;
    this.track.setAttribute('aria-valuetext', where);
    this.clock.textContent = `${t.toFixed(2)} / ${duration.toFixed(2)} s`;
  }
}

function formatBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1024 / 1024).toFixed(1)} MiB`;
}
