// The library of recent jobs (GET /v1/jobs, a page at a time): a picture, the source file's
// name, a colour-coded status; open, cancel, or delete with a few seconds to undo.

import { connection, deleteJob, listJobs, mediaUrl, FINAL_STATUSES } from './api.js';
import { showMessage } from './form.js';
import { posterFrame } from './preview.js';

const PAGE_SIZE = 6;
const UNDO_SECONDS = 5;
export const STATUS_WORDS = {
  queued: 'Queued', running: 'Rendering', succeeded: 'Done', failed: 'Failed',
  canceled: 'Canceled',
};

export class JobList {
  /**
   * @param {HTMLElement} root  the library's section
   * @param {{onOpen: (job) => void, onCancel: (job) => Promise<void>,
   *          onDeleted: (id: string) => void, toast: (text, action) => void}} handlers
   */
  constructor(root, { onOpen, onCancel, onDeleted, toast }) {
    this.list = root.querySelector('#job-list');
    this.message = root.querySelector('#jobs-message');
    this.newer = root.querySelector('#jobs-newer');
    this.older = root.querySelector('#jobs-older');
    this.onOpen = onOpen;
    this.onCancel = onCancel;
    this.onDeleted = onDeleted;
    this.toast = toast;
    this.cursors = [null]; // the cursor of each page seen, the current last
    this.next = null;
    this.timer = null;
    this.hiding = new Map(); // job id -> timer of a delete that can still be undone
    this.newer.addEventListener('click', () => {
      this.cursors.pop();
      this.refresh();
    });
    this.older.addEventListener('click', () => {
      this.cursors.push(this.next);
      this.refresh();
    });
    // After an outage the list is fetched again by itself.
    connection.addEventListener('back', () => this.refresh());
  }

  async refresh() {
    clearTimeout(this.timer);
    try {
      const page = await listJobs({ limit: PAGE_SIZE, cursor: this.cursors.at(-1) });
      this.next = page?.next_cursor ?? null;
      this.render(page?.items ?? []);
    } catch (error) {
      const text = error.status === 0
        ? 'The service cannot be reached; the list comes back by itself when it answers.'
        : `Could not list the jobs: ${error.message}`;
      showMessage(this.message, text, 'error');
    }
  }

  render(jobs) {
    const shown = jobs.filter((job) => !this.hiding.has(job.id));
    const first = this.cursors.length === 1;
    showMessage(this.message, shown.length ? '' : (first ? 'Nothing rendered yet: your renders appear here.' : 'No more jobs.'));
    this.list.replaceChildren(...shown.map((job) => this.item(job)));
    this.newer.hidden = first;
    this.older.hidden = this.next === null;
    this.list.closest('section').dataset.page = String(this.cursors.length);
    // Statuses of jobs still queued or running (perhaps from another tab) are looked at again.
    if (jobs.some((job) => !FINAL_STATUSES.has(job.status))) {
      this.timer = setTimeout(() => this.refresh(), 3000);
    }
  }

  item(job) {
    const li = document.createElement('li');
    li.className = 'job-item';
    li.dataset.jobId = job.id;
    li.dataset.status = job.status;
    const name = job.foreground_name || 'Untitled image';

    const picture = document.createElement('div');
    picture.className = 'job-picture';
    if (job.status === 'succeeded') {
      const img = document.createElement('img');
      img.alt = '';
      img.loading = 'lazy';
      img.src = mediaUrl(job, 'poster') ?? mediaUrl(job, 'thumbnail', posterFrame(job.spec ?? {}));
      picture.append(img);
    } else {
      picture.dataset.status = job.status;
    }

    const text = document.createElement('div');
    text.className = 'job-text';
    const title = document.createElement('span');
    title.className = 'job-name';
    title.textContent = name;
    title.title = name;
    const status = document.createElement('span');
    status.className = `status status-${job.status}`;
    status.textContent = STATUS_WORDS[job.status] ?? job.status;
    const details = document.createElement('span');
    details.className = 'job-details';
    details.textContent = describe(job);
    const when = document.createElement('time');
    when.dateTime = job.created_at ?? '';
    when.textContent = job.created_at ? relativeTime(job.created_at) : '';
    text.append(title, status, details, when);

    const actions = document.createElement('div');
    actions.className = 'job-actions';
    const open = button('Open', `Open ${name} (${STATUS_WORDS[job.status] ?? job.status}, ${job.id.slice(0, 8)})`,
      () => this.onOpen(job));
    open.dataset.action = 'open';
    actions.append(open);
    if (FINAL_STATUSES.has(job.status)) {
      const remove = button('Delete', `Delete ${name} (${job.id.slice(0, 8)})`, () => this.remove(job, li));
      remove.dataset.action = 'delete';
      remove.classList.add('danger');
      actions.append(remove);
    } else {
      const cancel = button('Cancel', `Cancel ${name} (${job.id.slice(0, 8)})`, async () => {
        cancel.disabled = true;
        await this.onCancel(job);
        this.refresh();
      });
      cancel.dataset.action = 'cancel';
      cancel.classList.add('danger');
      actions.append(cancel);
    }
    li.append(picture, text, actions);
    return li;
  }

  /** Hide the job at once; delete it for good unless Undo is pressed within a few seconds. */
  remove(job, li) {
    const name = job.foreground_name || 'the job';
    const next = li.nextElementSibling ?? li.previousElementSibling;
    li.remove();
    const timer = setTimeout(async () => {
      this.hiding.delete(job.id);
      try {
        await deleteJob(job.id);
      } catch (error) {
        if (error.status !== 404) {
          showMessage(this.message, `Could not delete ${name}: ${error.message}`, 'error');
        }
      }
      this.refresh();
    }, UNDO_SECONDS * 1000);
    this.hiding.set(job.id, timer);
    this.onDeleted(job.id);
    this.toast(`Deleted ${name}.`, {
      label: 'Undo',
      run: () => {
        clearTimeout(this.hiding.get(job.id));
        this.hiding.delete(job.id);
        this.refresh();
      },
    });
    (next?.querySelector('button') ?? this.list.closest('section').querySelector('h2'))?.focus();
  }

  /** Deletes still waiting for their undo time are sent now (the page is being left). */
  flush() {
    for (const [id, timer] of this.hiding) {
      clearTimeout(timer);
      fetch(`/v1/jobs/${encodeURIComponent(id)}`, { method: 'DELETE', keepalive: true });
    }
    this.hiding.clear();
  }
}

function button(text, label, onClick) {
  const element = document.createElement('button');
  element.type = 'button';
  element.className = 'secondary small';
  element.textContent = text;
  element.setAttribute('aria-label', label);
  element.addEventListener('click', onClick);
  return element;
}

function describe(job) {
  const spec = job.spec ?? {};
  const total = job.progress?.frames_total ?? job.output?.frames;
  const format = (job.output?.format ?? spec.format ?? '').toUpperCase();
  const seconds = total && spec.fps ? `${(total / spec.fps).toFixed(1)} s` : '';
  const progress = job.status === 'running' && total
    ? `${Math.floor((100 * (job.progress.frames_done ?? 0)) / total)}%` : '';
  return [format, seconds, progress].filter(Boolean).join(' · ');
}

function relativeTime(iso) {
  const seconds = (Date.now() - new Date(iso).getTime()) / 1000;
  if (seconds < 60) return 'just now';
  if (seconds < 3600) return `${Math.round(seconds / 60)} min ago`;
  if (seconds < 86400) return `${Math.round(seconds / 3600)} h ago`;
  return new Date(iso).toLocaleDateString();
}
