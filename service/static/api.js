// The HTTP API v1 (docs/design.md, "HTTP API"): requests, problem+json errors, job updates.

export const FINAL_STATUSES = new Set(['succeeded', 'failed', 'canceled']);

/** A refusal from the service; `problem` is its problem+json body. */
export class ProblemError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || `HTTP ${problem.status}`);
    this.problem = problem;
    this.status = problem.status;
  }
}

async function request(url, options = {}) {
  let response;
  try {
    response = await fetch(url, { headers: { Accept: 'application/json' }, ...options });
  } catch (error) {
    throw new ProblemError({
      title: 'Service unreachable',
      status: 0,
      detail: `Could not reach the service (${error.message}).`,
    });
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

/** A key that makes a retried submission return the same job instead of a second one. */
function idempotencyKey() {
  if (globalThis.crypto?.randomUUID) return crypto.randomUUID();
  const bytes = crypto.getRandomValues(new Uint8Array(16)); // randomUUID needs a secure context
  return Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');
}

/** POST /v1/jobs (multipart: foreground, background?, spec JSON) -> the queued Job. */
export function createJob({ foreground, background, spec }) {
  const body = new FormData();
  body.append('foreground', foreground);
  if (background) body.append('background', background);
  body.append('spec', JSON.stringify(spec));
  return request('/v1/jobs', {
    method: 'POST',
    body,
    headers: { Accept: 'application/json', 'Idempotency-Key': idempotencyKey() },
  });
}

export const getJob = (id) => request(`/v1/jobs/${encodeURIComponent(id)}`);
export const listJobs = (limit = 20) => request(`/v1/jobs?limit=${limit}`);
export const deleteJob = (id) =>
  request(`/v1/jobs/${encodeURIComponent(id)}`, { method: 'DELETE' });
export const getJson = (url) => request(url);

/** GET a text resource (the WebVTT of the sprite sheet). */
export async function getText(url) {
  const response = await fetch(url);
  if (!response.ok) throw new ProblemError({ status: response.status, title: response.statusText });
  return response.text();
}

/**
 * Follow a job until it is final: its event stream (`event: progress` / `event: status`, the
 * Job JSON as data), falling back to polling GET /v1/jobs/{id} if the stream fails.
 *
 * @param {object} job  the Job as last seen (its links.events is used)
 * @param {(job: object) => void} onUpdate  called with every newer Job, last with the final one
 * @param {{pollMs?: number}} options
 * @returns {{stop: () => void}}
 */
export function watchJob(job, onUpdate, { pollMs = 500 } = {}) {
  let stopped = false;
  let source = null;
  let timer = null;

  const update = (next) => {
    if (stopped) return;
    onUpdate(next);
    if (FINAL_STATUSES.has(next.status)) stop();
  };

  const poll = async () => {
    if (stopped) return;
    try {
      update(await getJob(job.id));
    } catch (error) {
      // A passing hiccup is retried; a job that is gone is reported as such and not polled.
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
  if (typeof EventSource === 'function' && job.links?.events) {
    source = new EventSource(job.links.events);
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
    // The server ends the stream after the final status; an error before that (a proxy that
    // buffers, a dropped connection, no stream support) switches to polling for good.
    source.addEventListener('error', () => {
      if (!stopped) fallBack();
    });
  } else {
    poll();
  }
  return { stop };
}
