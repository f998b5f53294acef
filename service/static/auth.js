// API keys in the page (issue 11). With auth off (GET /v1/me says so) nothing changes. With
// auth on the page asks for a key once, keeps it for the tab (sessionStorage) or, when the
// user ticks "remember", on this device (localStorage), sends it as a Bearer header, and uses
// the job's signed links where a header cannot be sent: <video>, <img>, EventSource.

const STORAGE_NAME = 'overture-api-key';
let auth = null; // null until known: {on: boolean}
let pending = null; // the one question to the user at a time

function storedKey() {
  return sessionStorage.getItem(STORAGE_NAME) || localStorage.getItem(STORAGE_NAME) || '';
}

function forget() {
  sessionStorage.removeItem(STORAGE_NAME);
  localStorage.removeItem(STORAGE_NAME);
}

function keep(key, remember) {
  forget();
  (remember ? localStorage : sessionStorage).setItem(STORAGE_NAME, key);
}

/** The Authorization header to send (none with auth off or before a key is known). */
export function authHeaders() {
  const key = storedKey();
  return key ? { Authorization: `Bearer ${key}` } : {};
}

async function askMe() {
  const response = await fetch('/v1/me', { headers: { Accept: 'application/json', ...authHeaders() } });
  if (response.status === 401) return null;
  const body = await response.json().catch(() => ({}));
  return { on: body.auth === 'on' };
}

/** A dialog asking for the key; resolves with {key, remember}. */
function promptForKey(message) {
  // Styled by app.css (.auth-dialog): the page's CSP allows no inline <style>.
  const dialog = document.createElement('dialog');
  dialog.className = 'auth-dialog';
  dialog.setAttribute('aria-labelledby', 'auth-title');
  dialog.innerHTML = `
    <form method="dialog" class="auth-form">
      <h2 id="auth-title">API key</h2>
      <p class="auth-message"></p>
      <label for="auth-key">Key (<code>ov_...</code>)</label>
      <input id="auth-key" name="key" type="password" autocomplete="off" required spellcheck="false">
      <label class="auth-remember"><input id="auth-remember" type="checkbox"> Remember on this device</label>
      <div class="button-row"><button type="submit">Use this key</button></div>
    </form>`;
  dialog.querySelector('.auth-message').textContent = message;
  document.body.append(dialog);
  return new Promise((resolve) => {
    dialog.querySelector('form').addEventListener('submit', (event) => {
      const key = dialog.querySelector('#auth-key').value.trim();
      if (!key) {
        event.preventDefault();
        return;
      }
      resolve({ key, remember: dialog.querySelector('#auth-remember').checked });
      dialog.close();
      dialog.remove();
    });
    dialog.addEventListener('cancel', (event) => event.preventDefault()); // a key is needed
    dialog.showModal();
    dialog.querySelector('#auth-key').focus();
  });
}

/** Resolves once the page may call the API: auth off, or a key the service accepts. */
export function ensureAuth() {
  if (auth !== null) return Promise.resolve(auth);
  if (pending) return pending;
  pending = (async () => {
    let known;
    try {
      known = await askMe();
    } catch (error) {
      pending = null; // unreachable: asked again with the next request
      throw error;
    }
    let message = 'This service needs an API key. Ask its operator for one.';
    while (known === null) {
      if (storedKey()) message = 'The service refused that key (unknown or revoked).';
      forget();
      const { key, remember } = await promptForKey(message);
      keep(key, remember);
      known = await askMe();
    }
    auth = known;
    pending = null;
    return auth;
  })();
  return pending;
}

/** The key stopped working (revoked): ask again before the next request. */
export function keyRefused() {
  forget();
  auth = null;
}

/** The link to give an element that cannot send a header: the signed one with auth on. */
export function mediaLink(job, name) {
  if (auth?.on && job.signed_links?.[name]) return job.signed_links[name];
  return job.links?.[name];
}

/** ``url`` with one more query parameter (a signed link already has a query). */
export function withParam(url, param) {
  return `${url}${url.includes('?') ? '&' : '?'}${param}`;
}
