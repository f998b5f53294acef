// The HTTP API v1 (docs/design.md, "HTTP API"): requests with the API key when the service
// asks for one (auth.js), problem+json errors, the connection's state, job updates, and the
// links of a job's media.

import { authHeaders, ensureAuth, keyRefused } from './auth.js';

export const FINAL_STATUSES = new Set(['succeeded', 'failed', 'canceled']);

/** A refusal from the service; `problem` is its problem+json body (status 0: unreachable). */
export class ProblemError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || `HTTP ${problem.status}`);
    this.problem = problem;
    this.status = problem.status;
  }
}

/**
 * Whether the service answers. Any request that cannot reach it marks the connection lost;
 * then /healthz is asked every second until it answers, and 'back' is dispatched.
 */
class Connection extends EventTarget {
  constructor() {
    super();
    this.online = true;
    this.since = null;
    this.timer = null;
  }

  lost() {
    if (!this.online) return;
    this.online = false;
    this.since = Date.now();
    this.dispatchEvent(new Event('lost'));
    this.probe();
  }

  probe() {
    clearTimeout(this.timer);
    this.timer = setTimeout(async () => {
      try {
        const answer = await fetch('/healthz', { cache: 'no-store' });
        if (answer.ok) {
          this.online = true;
          this.dispatchEvent(new Event('back'));
          return;
        }
      } catch {
        // still away
      }
      this.probe();
    }, 1000);
  }
}
export const connection = new Connection();

async function request(url, options = {}, retried = false) {
  let response;
  try {
    await ensureAuth();
    const headers = { Accept: 'application/json', ...(options.headers ?? {}), ...authHeaders() };
    response = await fetch(url, { ...options, headers });
  } catch (error) {
    connection.lost();
    throw new ProblemError({
      title: 'Service unreachable',
      status: 0,
      detail: `Could not reach the service (${error.message}).`,
    });
  }
  if (response.status === 502 || response.status === 504) connection.lost(); // a proxy alone
  if (response.status === 401 && !retried) {
    keyRefused(); // revoked meanwhile: ask for a key, then try once more
    return request(url, options, true);
  }
  if (response.status === 204) return null;
  const type = response.headers.get('Content-Type') || '';
  const body = type.includes('json') ? await response.json().catch(() => null) : null;
  if (!response.ok) {
    const problem = body && typeof body === 'object' ? { status: response.status, ...body } : {
      title: response.statusText || 'Error',
      status: response.status,
      detail: `The service answered ${response.status} ${response.statusText}.`,
    };
    throw new ProblemError(problem);
  }
  return body;
}

/** A fresh key that makes a retried submission return the same job instead of a second one. */
export function newIdempotencyKey() {
  if (globalThis.crypto?.randomUUID) return crypto.randomUUID();
  const bytes = crypto.getRandomValues(new Uint8Array(16)); // randomUUID needs a secure context
  return Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');
}

/**
 * POST /v1/jobs (multipart: foreground, repeated for the later images of a sequence, in order;
 * background?; spec JSON) -> the Job.
 */
export async function createJob({ foreground, sequence = [], background, spec, key }) {
  const body = new FormData();
  body.append('foreground', foreground);
  for (const file of sequence) body.append('foreground', file);
  if (background) body.append('background', background);
  body.append('spec', JSON.stringify(spec));
  return request('/v1/jobs', { method: 'POST', body, headers: { 'Idempotency-Key': key } });
}

export const getJob = (id) => request(`/v1/jobs/${encodeURIComponent(id)}`);
export const listJobs = ({ limit = 8, cursor = null } = {}) =>
  request(`/v1/jobs?limit=${limit}${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ''}`);
export const deleteJob = (id) =>
  request(`/v1/jobs/${encodeURIComponent(id)}`, { method: 'DELETE' });
export const getJson = (url) => request(url);

/** GET /v1/formats: the output formats with their codecs, crf ranges and presets (no key). */
export async function getFormats() {
  const response = await fetch('/v1/formats', { headers: { Accept: 'application/json' } });
  if (!response.ok) throw new ProblemError({ status: response.status, title: response.statusText });
  return (await response.json()).items;
}

/**
 * The job's stored inputs (Job.inputs) as Files named as they were uploaded, by role
 * (foreground, sequence-N, background); each fetched by its signed link when the job has one.
 */
export async function fetchInputs(job) {
  await ensureAuth();
  const found = {};
  for (const item of job.inputs ?? []) {
    const url = item.signed_link ?? item.link;
    const response = await fetch(url, { headers: item.signed_link ? {} : authHeaders() });
    if (!response.ok) {
      throw new ProblemError({ status: response.status, title: response.statusText,
        detail: `The ${item.role} image is no longer kept by the service.` });
    }
    const blob = await response.blob();
    found[item.role] = new File([blob], item.name ?? `${item.role}`, { type: blob.type });
  }
  return found;
}

/** GET a text resource (the WebVTT of the sprite sheet); redirects are followed. */
export async function getText(url) {
  await ensureAuth();
  const response = await fetch(url, { headers: authHeaders() });
  if (!response.ok) throw new ProblemError({ status: response.status, title: response.statusText });
  return response.text();
}

/**
 * The URL of a job's media: its signed link when the service gives one (usable without the
 * key: <video>, <img> and EventSource cannot send it), else the plain link.
 *
 * @param {object} job
 * @param {'video'|'sprite'|'vtt'|'events'|'poster'|'thumbnail'} kind
 * @param {number} k  the frame, for a thumbnail
 */
export function mediaUrl(job, kind, k = 0) {
  const signed = job.signed_links ?? {};
  if (kind === 'thumbnail') {
    if (signed.thumbnails?.includes('{k}')) return signed.thumbnails.replace('{k}', String(k));
    return `${job.links.self}/thumbnails/${k}`;
  }
  return signed[kind] ?? job.links?.[kind] ?? null;
}

/**
 * Follow a job until it is final: its event stream (`event: progress` / `event: status`, the
 * Job JSON as data); when the stream fails, GET /v1/jobs/{id} every second, which also notices
 * an outage (see `connection`) and goes on through it.
 *
 * @param {object} job  the Job as last seen
 * @param {(job: object) => void} onUpdate  called with every newer Job, last with the final one
 * @returns {{stop: () => void}}
 */
export function watchJob(job, onUpdate, { pollMs = 1000 } = {}) {
  let stopped = false;
  let source = null;
  let timer = null;

  const update = (next) => {
    if (stopped) return;
    onUpdate(next);
    if (FINAL_STATUSES.has(next.status)) stop();
  };

  const poll = async () => {
    timer = null;
    if (stopped) return;
    try {
      update(await getJob(job.id));
    } catch (error) {
      if (error.status === 404) {
        update({ ...job, status: 'failed', error: { detail: 'The job no longer exists.' } });
        return;
      }
    }
    if (!stopped) timer = setTimeout(poll, pollMs);
  };

  const fallBack = () => {
    source?.close();
    source = null;
    if (!stopped && timer === null) poll();
  };

  function stop() {
    stopped = true;
    source?.close();
    clearTimeout(timer);
  }

  if (FINAL_STATUSES.has(job.status)) {
    onUpdate(job);
    return { stop };
  }
  const events = mediaUrl(job, 'events');
  if (typeof EventSource === 'function' && events) {
    source = new EventSource(events);
    const onEvent = (event) => {
      try {
        update(JSON.parse(event.data));
      } catch {
        fallBack();
      }
    };
    source.addEventListener('progress', onEvent);
    source.addEventListener('status', onEvent);
    source.addEventListener('message', onEvent);
    // The server ends the stream after the final status; an error before that (an outage, a
    // proxy that buffers, no stream support) switches to polling for good.
    source.addEventListener('error', () => {
      if (!stopped) fallBack();
    });
  } else {
    poll();
  }
  return { stop };
}
