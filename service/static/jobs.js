// The list of recent jobs (GET /v1/jobs?limit=20), to reopen or delete one.

import { deleteJob, listJobs, FINAL_STATUSES } from './api.js';
import { showMessage } from './form.js';

export class JobList {
  /**
   * @param {HTMLUListElement} list
   * @param {HTMLElement} message
   * @param {{onOpen: (job: object) => void, onDeleted: (id: string) => void}} handlers
   */
  constructor(list, message, { onOpen, onDeleted }) {
    this.list = list;
    this.message = message;
    this.onOpen = onOpen;
    this.onDeleted = onDeleted;
    this.timer = null;
  }

  async refresh() {
    try {
      const page = await listJobs(20);
      this.render(page?.items ?? []);
    } catch (error) {
      showMessage(this.message, `Could not list the jobs: ${error.message}`, 'error');
    }
  }

  render(jobs) {
    showMessage(this.message, jobs.length ? '' : 'No jobs yet.');
    this.list.replaceChildren(...jobs.map((job) => this.item(job)));
    // Statuses of jobs still queued or running (perhaps from another tab) are looked at again.
    clearTimeout(this.timer);
    if (jobs.some((job) => !FINAL_STATUSES.has(job.status))) {
      this.timer = setTimeout(() => this.refresh(), 3000);
    }
  }

  item(job) {
    const li = document.createElement('li');
    li.className = 'job-item';
    li.dataset.jobId = job.id;
    li.dataset.status = job.status;

    const summary = document.createElement('div');
    summary.className = 'job-summary';
    const status = document.createElement('span');
    status.className = `status status-${job.status}`;
    status.textContent = job.status;
    const what = document.createElement('span');
    what.className = 'job-what';
    what.textContent = describe(job);
    const when = document.createElement('time');
    when.dateTime = job.created_at ?? '';
    when.textContent = job.created_at ? new Date(job.created_at).toLocaleString() : '';
    summary.append(status, what, when);

    const open = button('Open', `Open job ${job.id}`, () => this.onOpen(job));
    const remove = button(
      FINAL_STATUSES.has(job.status) ? 'Delete' : 'Cancel',
      `${FINAL_STATUSES.has(job.status) ? 'Delete' : 'Cancel'} job ${job.id}`,
      () => this.remove(job, remove),
    );
    remove.classList.add('danger');
    const actions = document.createElement('div');
    actions.className = 'job-actions';
    actions.append(open, remove);
    li.append(summary, actions);
    return li;
  }

  async remove(job, control) {
    control.disabled = true;
    try {
      await deleteJob(job.id);
      this.onDeleted(job.id);
    } catch (error) {
      showMessage(this.message, `Could not delete job ${job.id}: ${error.message}`, 'error');
    }
    await this.refresh();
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
  const parts = [job.output?.format ?? spec.format, spec.axis, spec.direction];
  if (total) parts.push(`${total} frames`);
  return `${parts.filter(Boolean).join(' · ')} (${job.id.slice(0, 8)})`;
}
